"""The differential-IK tick without a compiler: the Python reference of the compiled tick.

The tick kernel (its QP objective and its bounds, `optarm.ik.velocity.kernel`) in CasADi's
virtual machine, the QP by daqp (`optarm.ik.backends.QP`): the same QP as the C tick's, which
is the implementation.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from optarm.collision import CollisionModel
from optarm.compile import fast_evaluator
from optarm.ik.backends import QP
from optarm.ik.options import BOX
from optarm.ik.problem import Lowered
from optarm.ik.velocity.kernel import LIMIT_INPUTS, gain_rows, tick_function
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["ReferenceTick"]


class ReferenceTick:
    """A tick in Python: ``step(parameters, q, qd_prev) -> (qd, status, rows, error, time)``.

    Args:
        robot, lowered: the robot and the tasks' lowered problem.
        values: the tick's options by C member (`optarm.ik.velocity.options.TICK_OPTIONS`).
        collision: the collision model whose pairs it keeps clear (None: none).
    """

    def __init__(self, robot: Robot, lowered: Lowered, values: dict[str, Any],
                 collision: CollisionModel | None):
        self.robot, self.values, self.cm = robot, values, collision
        self.active = list(lowered.active)
        self.ev = fast_evaluator(tick_function(robot, lowered), compiled=False)
        starts = gain_rows(lowered)
        gains = np.broadcast_to(values["gains"], (len(starts) - 1,))
        self.ev.input["gain"][:] = np.concatenate(
            [np.full(b - a, g) for a, b, g in zip(starts[:-1], starts[1:], gains, strict=True)]
            or [np.zeros(0)])
        for name in ("damping", "dt", "configuration_gain"):
            self.ev.input[name][...] = values[name]
        for name in LIMIT_INPUTS:
            self.ev.input[name][:] = np.broadcast_to(values[name], (robot.nq,))[self.active]
        self.qp = QP(BOX)

    def step(self, parameters: np.ndarray, q: np.ndarray,
             qd_prev: np.ndarray) -> tuple[np.ndarray, Status, int, float, float]:
        """One tick: (qd (nq,), status, collision rows, goal error, seconds)."""
        start, a, v, ev = time.perf_counter(), self.active, self.values, self.ev
        ev.input["x"][:], ev.input["p"][:], ev.input["v_prev"][:] = q[a], parameters, qd_prev[a]
        ev.evaluate()
        out = ev.output
        lo, hi = out["lo"].copy(), out["hi"].copy()
        A, lo_rows = np.zeros((0, len(a))), np.zeros(0)
        if self.cm is not None:
            d, J = self.cm.distances_and_jacobian(q)
            clearance = v["min_distance"] + v["margin"]
            near = d < clearance + v["detection"]
            A, lo_rows = J[near][:, a], -v["collision_gain"] * (d[near] - clearance)
        status = Status.CLAMPED if out["crossed"][0] else \
            Status.OUTSIDE_LIMITS if out["outside"][0] else Status.OK
        rows = len(lo_rows)
        H, c = out["H"], out["c"]
        solved = self.qp(H, c, lo, hi, A, lo_rows, np.full(rows, math.inf))
        if rows and solved is None:   # pairs inside their clearance: only "no closer"
            solved = self.qp(H, c, lo, hi, A, np.minimum(lo_rows, 0.0), np.full(rows, math.inf))
            status = Status.INFEASIBLE
        if solved is None or not np.all(np.isfinite(solved[0])):
            status = Status.INFEASIBLE if rows else Status.SOLVER_FAILED
            step = np.clip(0.0, lo, hi)
        else:
            step = np.clip(solved[0], lo, hi)   # (its rounding never beyond a limit, as C)
        qd = np.zeros(self.robot.nq)
        qd[a] = step / v["dt"]
        return qd, status, rows, float(out["error"][0]), time.perf_counter() - start
