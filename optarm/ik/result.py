"""The result of an IK solve."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from optarm.compile.tables import StatusRow, StatusTable
from optarm.status import Status

__all__ = ["IKResult", "BatchResult", "IKWarning", "STATUSES", "IK_STATUSES"]

_TUNE = "try more max_iter, a larger damping, line_search=True or another q_init"

IK_STATUSES = StatusTable([
    StatusRow(Status.CONVERGED, 0, "SOLVED", "the gradient vanished (or the iterations ran "
              "out) with the task error within error_tol: q solves it"),
    StatusRow(Status.LOCAL_MINIMUM, 1, "LOCAL_MINIMUM", "the gradient vanished but the task "
              "error is above error_tol (target out of reach, or a posture weight that pulls "
              "away)", "the target may be out of reach; check it, or lower the posture weight"),
    StatusRow(Status.MAX_ITER, 2, "MAX_ITER", "max_iter iterations (or the time budget) used "
              "up without meeting the stopping test", _TUNE),
    StatusRow(Status.LINE_SEARCH_FAILED, 3, "LINE_SEARCH_FAILED", "no step along the search "
              "direction decreased the error", "try another q_init or a larger damping"),
    StatusRow(Status.DIVERGED, 4, "DIVERGED", "the iterate became non-finite",
              "try line_search=True or a larger damping"),
    StatusRow(Status.SOLVER_FAILED, 5, "SOLVER_FAILED", "the underlying NLP or QP solver "
              "reported a failure (a non-finite step)", _TUNE),
    StatusRow(Status.IN_COLLISION, 6, "IN_COLLISION", "the best q found is closer than "
              "min_distance to a collision (no collision-free solution found from these "
              "guesses)", "try more restarts, a smaller min_distance or another q_init"),
    StatusRow(Status.INFEASIBLE, 7, "INFEASIBLE", "no q found that keeps every constraint "
              "within its tolerance (from these guesses; the constraints may contradict each "
              "other or the limits)", "check that the constraints can hold together within the "
              "limits, or try more restarts"),
    StatusRow(Status.BAD_INPUT, -1, "BAD_INPUT", "refused: a NaN/inf target or guess, a pose "
              "that is no rotation, a negative weight or tolerance, a bad count (q_out "
              "untouched)"),
    StatusRow(Status.BAD_OPTIONS, -2, "BAD_OPTIONS", "refused: lower > upper, NaN limits, a "
              "negative budget, an unknown method, ... (q_out untouched)"),
])
"""The statuses of an IK solve (the compiled solvers' enum ``<prefix>_ik_status`` too)."""

STATUSES = {row.status: row.meaning for row in IK_STATUSES if row.code >= 0}
"""What each status of an `IKResult` means."""


class IKWarning(UserWarning):
    """An IK solve that did not converge (the result says how and why)."""


@dataclass(frozen=True)
class IKResult:
    """What `ik.solve` found.

    Attributes:
        q: (nq,) final joint positions [rad, m] (wrapped when asked).
        converged: True when the status is "converged".
        status: a `optarm.status.Status` of `STATUSES` (a str, equal to its name).
        iterations: steps taken (all restarts included for constrained solvers).
        error: final task-error norm ‖e‖.
        errors: (iterations + 1,) task-error norm at each iterate (the lab's plot data).
        gradients: (iterations + 1,) norm of the gradient J̄ᵀē at each iterate.
        solve_time: wall time of the solve [s].
        method: the method that produced it.
        restarts: restarts used (constrained methods).
        rows: every raw error row at q, tasks then constraints (see `task_errors`).
        problem: the lowered problem it solved (`optarm.ik.problem.Lowered`).
    """

    q: np.ndarray
    converged: bool
    status: Status
    iterations: int
    error: float
    errors: np.ndarray = field(repr=False)
    gradients: np.ndarray = field(repr=False)
    solve_time: float
    method: str = "gauss-newton"
    restarts: int = 0
    rows: np.ndarray = field(default=None, repr=False)
    problem: Any = field(default=None, repr=False)

    @classmethod
    def of(cls, **values: Any) -> IKResult:
        """A result by keyword, without the frozen dataclass's per-field checks (hot paths).

        `converged` follows from the status.
        """
        result = object.__new__(cls)
        result.__dict__.update(values, converged=values["status"] == Status.CONVERGED)
        return result

    @property
    def task_errors(self) -> list[np.ndarray]:
        """Each task's error rows at q (raw, before weights and tolerances), in task order."""
        return self.problem.split(self.rows)[0]

    @property
    def constraint_errors(self) -> list[np.ndarray]:
        """Each constraint's error rows at q, in order (each within ±tolerance if converged)."""
        return self.problem.split(self.rows)[1]


@dataclass(frozen=True)
class BatchResult:
    """What `ik.solve_batch` found, one row per task.

    Attributes:
        q: (N, nq) final joint positions.
        converged: (N,) True where the status is "converged".
        status: (N,) one of `STATUSES` each.
        iterations: (N,) steps taken (restarts included).
        error: (N,) final task-error norms.
        solve_time: (N,) time of each solve [s] (measured inside C for the compiled solvers).
        restarts: (N,) restarts used.
        method: the method.
        wall_time: wall time of the whole batch [s].
    """

    q: np.ndarray
    converged: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    error: np.ndarray
    solve_time: np.ndarray
    restarts: np.ndarray
    method: str
    wall_time: float

    def __len__(self) -> int:
        return len(self.q)

    @classmethod
    def of(cls, results: list[IKResult], method: str, wall_time: float) -> BatchResult:
        """Stack single results."""
        return cls(q=np.array([r.q for r in results]),
                   converged=np.array([r.converged for r in results], dtype=bool),
                   status=np.array([r.status for r in results]),
                   iterations=np.array([r.iterations for r in results], dtype=int),
                   error=np.array([r.error for r in results]),
                   solve_time=np.array([r.solve_time for r in results]),
                   restarts=np.array([r.restarts for r in results], dtype=int), method=method,
                   wall_time=wall_time)
