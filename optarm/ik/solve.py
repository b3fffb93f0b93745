"""`ik.solve`: one entry point, methods chosen by name from a registry."""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_int, as_vector
from optarm.errors import InputError, SolverNotFound
from optarm.ik import gauss_newton, nlp, qp
from optarm.ik.limits import RESTARTS
from optarm.ik.result import STATUSES, IKResult, IKWarning
from optarm.ik.tasks import Posture, Task
from optarm.rotations import wrap_angles

__all__ = ["solve", "METHODS", "wrap_joints"]

_WHERE = "ik.solve"

METHODS: dict[str, Callable[..., IKResult]] = {
    "gauss-newton": gauss_newton.solve,
    "nlp": nlp.solve,
    "qp": qp.solve,
}
"""Registered IK methods by name."""


def wrap_joints(robot, q: np.ndarray) -> np.ndarray:
    """Wrap the angles of revolute and continuous joints into [−π, π) (prismatic untouched)."""
    angular = np.array([kind != "prismatic" for kind in robot.joint_types])
    return np.where(angular, wrap_angles(q), q)


def _hint(status: str, line_search: bool) -> str:
    if status == "local_minimum":
        return ("the target may be out of reach; check it, or lower the posture weight")
    if status == "line_search_failed":
        return "try another q_init or a larger damping"
    if status == "diverged":
        return "try line_search=True or a larger damping"
    return ("try line_search=True, a larger damping, more max_iter or another q_init"
            if not line_search else "try a larger damping, more max_iter or another q_init")


def solve(robot, task: Task, q_init: ArrayLike, method: str = "gauss-newton", *,
          line_search: bool = False, damping: float = 1e-8, tol: float = 1e-6,
          max_iter: int = 200, beta: float = 0.5, wrap: bool = False,
          posture: Posture | None = None, limits: tuple[ArrayLike, ArrayLike] | None = None,
          solver: str | None = None, error_tol: float = 1e-4, restarts: int | None = None,
          time_budget: float | None = None, seed: int = 0) -> IKResult:
    """Solve an inverse kinematics problem.

    Gauss-Newton (the lab's Fig. 3): e = x(q) − x_d, step Δq = −(J̄ᵀJ̄ + λI)⁻¹J̄ᵀē, stop when
    ‖J̄ᵀē‖ < tol or after max_iter steps; optional backtracking line search (α ← βα while the
    error does not decrease, failing below `ALPHA_MIN`).

    Args:
        robot: the `optarm.Robot`.
        task: `Position`, `PositionRoll` or `Pose`.
        q_init: (nq,) initial guess [rad, m].
        method: a name of `METHODS`.
        line_search: backtracking line search on ½‖ē‖².
        damping: λ >= 0 added to the Gauss-Newton Hessian.
        tol: ε > 0 on the gradient norm ‖J̄ᵀē‖.
        max_iter: maximum number of steps.
        beta: line-search reduction factor in (0, 1).
        wrap: wrap revolute joints of the result into [−π, π).
        posture: optional `Posture` (redundancy resolution, the lab's section 2.6).
        limits: (lower, upper) joint limits of "nlp" and "qp" (default: the robot's; ±inf for
            continuous joints). Every q they return is within them.
        solver: "nlp": an nlpsol plugin of `nlp.SOLVERS` (default "ipopt"); "qp": a
            qpsolvers backend (default "proxqp") or "box", optarm's compiled box-QP solver
            (the fastest here).
        error_tol: task-error norm below which a stationary point counts as converged.
        restarts: "nlp"/"qp": restarts from seeded random guesses within the limits when a
            solve fails (default `RESTARTS`).
        time_budget: "nlp"/"qp": stop restarting after this many seconds.
        seed: seed of the restart guesses.

    Returns:
        An `IKResult`. Not converging is a status and an `IKWarning`, never an exception.

    Raises:
        InputError: a malformed argument (names it and what was expected).
        SolverNotFound: an unknown method (lists the registered ones).
    """
    from optarm.model import Robot

    if not isinstance(robot, Robot):
        raise InputError(f"The 'robot' argument of {_WHERE} must be an optarm.Robot. Got {robot!r}.")
    if not isinstance(task, Task):
        raise InputError(f"The 'task' argument of {_WHERE} must be an ik task (Position, "
                         f"PositionRoll, Pose). Got {task!r}.")
    if method not in METHODS:
        raise SolverNotFound("IK method", str(method), sorted(METHODS))
    robot._frame(task.frame)
    q0 = as_vector("q_init", q_init, robot.nq, _WHERE)
    damping = as_float("damping", damping, _WHERE, minimum=0.0)
    tol = as_float("tol", tol, _WHERE, minimum=0.0, strict=True)
    error_tol = as_float("error_tol", error_tol, _WHERE, minimum=0.0, strict=True)
    beta = as_float("beta", beta, _WHERE, minimum=0.0, strict=True)
    if beta >= 1:
        raise InputError(f"The 'beta' option of {_WHERE} must be a float in (0, 1). Got {beta!r}.")
    max_iter = as_int("max_iter", max_iter, _WHERE, minimum=0)
    if posture is None:
        q_posture, weight = np.zeros(robot.nq), 0.0
    elif isinstance(posture, Posture):
        q_posture = as_vector("posture", posture.q_posture, robot.nq, _WHERE)
        weight = posture.weight
    else:
        raise InputError(f"The 'posture' option of {_WHERE} must be an ik.Posture or None. "
                         f"Got {posture!r}.")
    common = dict(line_search=bool(line_search), damping=damping, tol=tol, max_iter=max_iter,
                  beta=beta, q_posture=q_posture, weight=weight, error_tol=error_tol)
    if method == "gauss-newton":
        extra = [k for k, v in (("limits", limits), ("solver", solver), ("restarts", restarts),
                                ("time_budget", time_budget)) if v is not None]
        if extra:
            raise InputError(f"The option(s) {extra} of {_WHERE} do not apply to method "
                             "'gauss-newton' (they are for 'nlp' and 'qp').")
        result = METHODS[method](robot, task, q0, **common)
    else:
        restarts = RESTARTS if restarts is None else as_int("restarts", restarts, _WHERE)
        if time_budget is not None:
            time_budget = as_float("time_budget", time_budget, _WHERE, minimum=0.0)
        seed = as_int("seed", seed, _WHERE)
        if solver is not None and not isinstance(solver, str):
            raise InputError(f"The 'solver' option of {_WHERE} must be a string. Got {solver!r}.")
        result = METHODS[method](robot, task, q0, limits=limits, solver=solver,
                                 restarts=restarts, time_budget=time_budget, seed=seed,
                                 **common)
    if wrap:
        result = dataclasses.replace(result, q=wrap_joints(robot, result.q))
    if not result.converged:
        warnings.warn(IKWarning(
            f"ik.solve ({result.method}) did not converge: status '{result.status}' "
            f"({STATUSES[result.status]}) after {result.iterations} iterations, task error "
            f"{result.error:.3g}; {_hint(result.status, line_search)}."), stacklevel=2)
    return result
