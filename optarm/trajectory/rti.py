"""Real-time iterations of an `Optimizer`: prepare before the state is measured, feed back after.

`RealTimeIterations` holds what one `trajectory.Optimizer(mode="rti")` carries from step to
step: the linearization `prepare` left for `feedback` (`optarm.trajectory.condensed`), the
bounds of each goal and duration, and the safeguard's count of steps without progress. A step
is accepted when its QP solved and the new plan keeps every limit within `CONSTRAINT_TOL` (the
torque and clearance rows, which the QP only linearized, checked at every knot); otherwise, or
after `RTI_PATIENCE` steps in a row whose goal error grew beyond `RTI_RESIDUAL`, the optimizer
solves in full from the same guess.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from optarm._validate import as_float
from optarm.status import Status
from optarm.trajectory.condensed import Linearization, RealTimeIteration
from optarm.trajectory.guess import Posed, bounds, check_plan, resampled
from optarm.trajectory.outcome import CONSTRAINT_TOL, Outcome, violation

if TYPE_CHECKING:
    from optarm.robot import Robot
    from optarm.trajectory.limits import TrajectoryLimits
    from optarm.trajectory.result import Trajectory
    from optarm.trajectory.transcription import Transcription

__all__ = ["RealTimeIterations", "PreparedStep", "RTI_PATIENCE", "RTI_RESIDUAL",
           "RTI_MAX_KNOTS"]

RTI_MAX_KNOTS = 100
"""The most knots of an RTI optimizer: the condensed QP is dense (its matrices grow as K², its
Hessian's factorization as K³: ~50 MB at 100 knots on a UR5)."""
_KEPT = 16   # goals' bounds and transcriptions' QPs kept per optimizer
RTI_PATIENCE = 5
RTI_RESIDUAL = 1e-3
"""A full solve takes over after `RTI_PATIENCE` real-time iterations in a row whose goal error
(the largest equality row at the new plan: metres, radians) grew and exceeds `RTI_RESIDUAL`.
(A goal that moves leaves a small error at the plan's end, which each step reduces: UR5,
example 10, 5e-5 to 1.3e-4 m.)"""


@dataclass
class PreparedStep:
    """A prepared step: the posed goal, its QP, its linearization and the bounds of w."""

    posed: Posed
    qp: RealTimeIteration
    linearization: Linearization
    lbx: np.ndarray
    ubx: np.ndarray


class RealTimeIterations:
    """The step-to-step state of an optimizer's real-time iterations.

    Args:
        robot: the optimizer's robot; limits: its limits; fixed: the start state's size (q, q̇
            and, with the jerk model, q̈).
    """

    def __init__(self, robot: Robot, limits: TrajectoryLimits, fixed: int):
        self.robot, self.limits, self.fixed = robot, limits, fixed
        self.prepared: PreparedStep | None = None
        self.plan: Trajectory | None = None
        """The last usable plan (a full solve's or an accepted step's): `prepare`'s default."""
        self.stalled, self.residual = 0, np.inf
        self._bounds: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}   # by goal and duration
        self._qps: list[tuple[Transcription, object, RealTimeIteration]] = []
        """This optimizer's own QPs (their buffers and warm starts are its state, not the
        shared transcription's), with the transcription's compiled stages they were built on."""

    def qp(self, tr: Transcription) -> RealTimeIteration:
        """The QP of a transcription, built once per optimizer (again once it is compiled)."""
        tr.upgrade()
        for held, compiled, qp in self._qps:
            if held is tr and compiled is tr.compiled:
                return qp
        self._qps = [entry for entry in self._qps if entry[0] is not tr][-_KEPT:]
        qp = RealTimeIteration(self.robot, tr, self.fixed)
        self._qps.append((tr, tr.compiled, qp))
        return qp

    def restart(self) -> None:
        """Forget the progress count (after a full solve)."""
        self.stalled, self.residual = 0, np.inf

    def build(self, posed: Posed, plan: Trajectory) -> None:
        """Build the posed goal's QP now and condense it once around `plan`.

        `plan` is the first, full solve's; the steps that follow then start fast (Γ, Φ and the
        linear rows ready).
        """
        if plan.usable:
            self.plan = plan
            self.prepare(posed, plan, 0.0, "RealTimeIterations.build")
            self.prepared = None
        else:
            self.qp(posed.tr)

    def prepare(self, posed: Posed, warm_start: Trajectory, shift: float | None,
                where: str) -> None:
        """Linearize around `warm_start` advanced by `shift` [s], for the next `step`.

        `shift` is any time (None: one interval).

        Raises:
            InputError: `warm_start` of another knot count or model, a bad shift.
        """
        tr = posed.tr
        layout = tr.layout
        check_plan(layout, warm_start, where)
        h = warm_start.t[1] - warm_start.t[0]
        shift = h if shift is None else as_float("shift", shift, where, 0.0)
        w = resampled(layout, warm_start, shift, posed.duration / layout.intervals)
        key = (layout, posed.duration, None if posed.end is None else posed.end.tobytes())
        if key not in self._bounds:   # (the start state free: `step` fixes it)
            if len(self._bounds) >= _KEPT:
                self._bounds.clear()
            zero = np.zeros(self.robot.nq)
            lbx, ubx = bounds(layout, self.limits, (zero,) * 3, posed.end, posed.duration)
            lbx[:self.fixed], ubx[:self.fixed] = -np.inf, np.inf
            self._bounds[key] = lbx, ubx
        lbx, ubx = self._bounds[key]
        qp = self.qp(tr)
        linearization = qp.prepare(np.clip(w, lbx, ubx), posed.p, lbx, ubx, posed.lbg, posed.ubg)
        self.prepared = PreparedStep(posed, qp, linearization, lbx, ubx)

    def step(self, start: np.ndarray) -> tuple[PreparedStep, Outcome, list, np.ndarray | None]:
        """The prepared QP with the measured start state `start` ((fixed,)).

        Returns:
            (the prepared step, the outcome (status "ok" when accepted, else why not), the
            attempts so far, the new plan's torques at the knots (None when not accepted)).
        """
        prepared, self.prepared = self.prepared, None
        posed, qp, lin = prepared.posed, prepared.qp, prepared.linearization
        step = qp.feedback(lin, start)
        seconds = lin.time + step.time
        status, cost, tau = Status.SOLVER_FAILED, float("nan"), None
        if step.solved:
            g, cost, tau = qp.residuals(step.w, posed.p)
            m, free, gaps = self.fixed, ~qp.equality, qp.dynamics
            broken = max(violation(g[free], posed.lbg[free], posed.ubg[free]),
                         violation(step.w[m:], prepared.lbx[m:], prepared.ubx[m:]),
                         violation(g[gaps], posed.lbg[gaps], posed.ubg[gaps]),
                         0.0 if np.isfinite(tau).all() and np.isfinite(cost) else np.inf)
            residual = float(np.max(np.abs(g[qp.equality]), initial=0.0))
            grew = residual > max(self.residual, RTI_RESIDUAL)
            self.stalled, self.residual = (self.stalled + 1 if grew else 0), residual
            status = (Status.CONSTRAINT_VIOLATION if broken > CONSTRAINT_TOL else
                      Status.MAX_ITER if self.stalled >= RTI_PATIENCE else Status.OK)
        attempts = [("rti", status, step.iterations, seconds)]
        outcome = Outcome(status, step.w, None, None, cost, seconds, 1)
        return prepared, outcome, attempts, tau if status == Status.OK else None
