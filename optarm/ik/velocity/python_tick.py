"""The differential-IK tick without a compiler.

Its kernel in CasADi's virtual machine and the QP by a qpsolvers backend (daqp): the same QP
as the C tick's (`optarm.ik.velocity.native`).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from optarm._validate import all_finite
from optarm.compile import fast_evaluator
from optarm.ik.solvers.qp_loop import qpsolvers_module
from optarm.ik.velocity.kernel import gain_rows, tick_function
from optarm.ik.velocity.limits import tick_bounds
from optarm.ik.velocity.native import DETECTION

if TYPE_CHECKING:
    from optarm.ik.velocity.controller import VelocityController

__all__ = ["PythonTick"]


class PythonTick:
    """The tick without a compiler: the kernel in CasADi's VM, a qpsolvers backend.

    Args:
        controller: the `VelocityController` whose problem, limits and options it reads.
    """

    def __init__(self, controller: VelocityController):
        self.c = controller
        self.ev = fast_evaluator(tick_function(controller.robot, controller.lowered),
                                 compiled=False)
        starts = gain_rows(controller.lowered)
        self.gain = np.concatenate([np.full(b - a, g) for a, b, g in
                                    zip(starts[:-1], starts[1:], controller.gains, strict=True)]
                                   or [np.zeros(0)])
        self.active = list(controller.lowered.active)
        self.qpsolvers = qpsolvers_module()

    def step(self, parameters: np.ndarray, q: np.ndarray,
             qd_prev: np.ndarray) -> tuple[np.ndarray, str, int, float, float]:
        """One tick: (qd (nq,), status, collision rows, goal error, seconds)."""
        c, a = self.c, self.active
        start = time.perf_counter()
        ev = self.ev
        ev.input["x"][:], ev.input["p"][:] = q[a], parameters
        ev.input["gain"][:], ev.input["damping"][...] = self.gain, c.damping
        ev.evaluate()
        lo, hi, clamped = tick_bounds(c.limits, q, qd_prev, c.dt)
        lo, hi = lo[a], hi[a]
        rows = {}
        if c.collision is not None:
            d, J = c.collision.distances_and_jacobian(q)
            near = d < c.min_distance + c.margin + DETECTION
            if near.any():   # J_d Δq >= −ξ(d − d_min − d_s), as −J_d Δq <= ξ(...)
                rows = {"G": -J[near][:, a],
                        "h": c.collision_gain * (d[near] - c.min_distance - c.margin)}
        H, g = ev.output["H"].copy(), ev.output["c"].copy()
        solution = self._solve(H, g, lo, hi, rows)
        status = "clamped" if clamped else "ok"
        if rows and not solution.found:   # pairs inside their clearance: only "no closer"
            solution = self._solve(H, g, lo, hi, {"G": rows["G"],
                                                  "h": np.maximum(rows["h"], 0.0)})
            status = "infeasible"
        if not solution.found or solution.x is None or not all_finite(solution.x):
            status = "infeasible" if rows else "solver_failed"
            step = np.clip(0.0, lo, hi)
        else:
            step = np.clip(solution.x, lo, hi)   # (its rounding never beyond a limit, as C)
        qd = np.zeros(c.robot.nq)
        qd[a] = step / c.dt
        return (qd, status, len(rows.get("h", ())), float(ev.output["error"][0]),
                time.perf_counter() - start)

    def _solve(self, H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray, rows: dict):
        """The QP by daqp at tolerances near the C QP's (its defaults leave ~1e-4 of a step)."""
        return self.qpsolvers.solve_problem(self.qpsolvers.Problem(H, g, lb=lo, ub=hi, **rows),
                                            solver="daqp", primal_tol=1e-12, dual_tol=1e-12)
