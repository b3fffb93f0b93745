"""The result of an IK solve."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["IKResult", "BatchResult", "IKWarning", "STATUSES"]

STATUSES = {
    "converged": "the gradient vanished and the task error is within error_tol",
    "local_minimum": "the gradient vanished but the task error is above error_tol "
                     "(target out of reach, or a posture weight that pulls away)",
    "max_iter": "max_iter iterations without meeting the stopping test",
    "line_search_failed": "no step along the search direction decreased the error",
    "diverged": "the iterate became non-finite",
    "solver_failed": "the underlying NLP or QP solver reported a failure",
    "in_collision": "the best q found is closer than min_distance to a collision (with a "
                    "collision model: no collision-free solution found from these guesses)",
    "infeasible": "no q found that keeps every constraint within its tolerance (from these "
                  "guesses; the constraints may contradict each other or the limits)",
}


class IKWarning(UserWarning):
    """An IK solve that did not converge (the result says how and why)."""


@dataclass(frozen=True)
class IKResult:
    """What `ik.solve` found.

    Attributes:
        q: (nq,) final joint positions [rad, m] (wrapped when asked).
        converged: True when the status is "converged".
        status: one of `STATUSES`.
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
    status: str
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
    def of(cls, q: np.ndarray, status: str, iterations: int, error: float, errors: np.ndarray,
           gradients: np.ndarray, solve_time: float, method: str, restarts: int,
           rows: np.ndarray | None, problem: Any) -> IKResult:
        """A result, built without the frozen dataclass's per-field checks (hot paths)."""
        result = object.__new__(cls)
        result.__dict__.update(q=q, converged=status == "converged", status=status,
                               iterations=iterations, error=error, errors=errors,
                               gradients=gradients, solve_time=solve_time, method=method,
                               restarts=restarts, rows=rows, problem=problem)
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
