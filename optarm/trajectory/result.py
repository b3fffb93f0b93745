"""The result of a trajectory optimization: `Trajectory`, knots and the exact motion between."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_array
from optarm.status import Status
from optarm.trajectory.limits import TrajectoryLimits

__all__ = ["Trajectory"]


@dataclass
class Trajectory:
    """An optimized motion: knots and the exact piecewise polynomial between them.

    Attributes:
        status: "converged", "ok" (an accepted real-time iteration, `Optimizer(mode="rti")`),
            "infeasible", "max_iter", "solver_failed", "solver_error" (the
            solver raised, e.g. fatrop on a problem shape it does not take; IPOPT is tried
            next) or "constraint_violation" (the solver stopped on a point that breaks a
            limit). A goal task with more rows than joints (a pose on a 4-joint arm) goes to
            IPOPT at once (fatrop does not take it; `attempts` says "not_applicable").
        duration: [s]; solve_time: wall time of the solver call [s]; iterations.
        solver: "fatrop" or "ipopt"; model: "acceleration" or "jerk".
        t: (K,) knot times [s]; q, qd, qdd: (K, nq) at the knots (q̈ of the acceleration model
            is the interval's, the last knot's that of the last interval); tau: (K, nq) torques
            RNEA(q, q̇, q̈) at the knots [N·m]; controls: (K−1, nq) q̈ or jerk per interval.
        limits: the limits it was solved with; cost: the objective value.
        attempts: (solver, status, iterations, solve time) of each solver call (a fatrop
            failure followed by IPOPT, see `optimize`'s fallback); solve_time is their sum.
        multipliers: (lam_x, lam_g) of the last solver call, for a warm start
            (`Optimizer.solve`); None when the solver was not called.
    """

    status: str
    duration: float
    solve_time: float
    iterations: int
    solver: str
    model: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    controls: np.ndarray
    limits: TrajectoryLimits
    cost: float
    attempts: list[tuple[str, str, int, float]]
    multipliers: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def converged(self) -> bool:
        """Whether the solve converged to a point within every limit."""
        return self.status == Status.CONVERGED

    @property
    def usable(self) -> bool:
        """Whether the plan keeps every limit: converged, or an accepted real-time iteration.

        (Status "ok": one QP step from the last plan, within every limit, not iterated to
        convergence.)
        """
        return self.status in (Status.CONVERGED, Status.OK)

    def sample(self, times: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ (len(times), nq) of the represented motion at `times` (clamped to [0, T])."""
        t = np.clip(np.atleast_1d(as_array("times", times, "Trajectory.sample")), 0.0,
                    self.duration)
        h = self.t[1] - self.t[0]
        k = np.minimum((t / h).astype(int), len(self.t) - 2)
        s = (t - self.t[k])[:, None]
        u, qd = self.controls[k], self.qd[k]
        if self.model == "acceleration":   # (Horner's rule: fewer temporaries)
            return self.q[k] + s * (qd + 0.5 * s * u), qd + s * u, u
        a = self.qdd[k]
        return (self.q[k] + s * (qd + s * (0.5 * a + s * u / 6)), qd + s * (a + 0.5 * s * u),
                a + s * u)
