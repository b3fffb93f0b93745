"""`ik.solve`: one entry point; methods are chosen by name from the registry."""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_array, as_int, as_vector
from optarm.collision import CollisionModel
from optarm.errors import InputError
from optarm.ik.result import STATUSES, BatchResult, IKResult, IKWarning
from optarm.ik.solvers import get_method
from optarm.ik.tasks import Posture, Task
from optarm.robot import Robot, as_robot
from optarm.rotations import wrap_angles

__all__ = ["solve", "solve_batch", "wrap_joints"]

_WHERE = "ik.solve"


def wrap_joints(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Wrap the angles of revolute and continuous joints into [−π, π) (prismatic untouched)."""
    angular = np.array([kind != "prismatic" for kind in robot.joint_types])
    return np.where(angular, wrap_angles(q), q)


def solve(robot: Robot, task: Task, q_init: ArrayLike, method: str = "gauss-newton", *,
          line_search: bool | None = None, damping: float | None = None,
          tol: float | None = None, max_iter: int | None = None, beta: float | None = None,
          wrap: bool = False, posture: Posture | None = None,
          limits: tuple[ArrayLike, ArrayLike] | None = None, solver: str | None = None,
          error_tol: float | None = None, restarts: int | None = None,
          time_budget: float | None = None, seed: int | None = None,
          error_damping: float | None = None, collision: CollisionModel | None = None,
          min_distance: float | None = None) -> IKResult:
    """Solve an inverse kinematics problem.

    Gauss-Newton (the lab's Fig. 3): e = x(q) − x_d, step Δq = −(J̄ᵀJ̄ + λI)⁻¹J̄ᵀē, stop when
    ‖J̄ᵀē‖ < tol or after max_iter steps; optional backtracking line search (α ← βα while the
    error does not decrease, failing below `ALPHA_MIN`). "nlp" and "qp" keep q within joint
    limits. An option left at None takes the method's default (in brackets); an option the
    method does not take raises `InputError`.

    Args:
        robot: the `optarm.Robot`.
        task: `Position`, `PositionRoll` or `Pose`.
        q_init: (nq,) initial guess [rad, m].
        method: a name of `METHODS` ("gauss-newton", "nlp", "qp").
        line_search: "gauss-newton", "qp": backtracking line search on ½‖ē‖² [False].
        damping: "gauss-newton", "qp": λ >= 0 added to the Gauss-Newton Hessian [1e-8].
        tol: ε > 0 on the gradient norm ‖J̄ᵀē‖ (projected for "qp") [1e-6].
        max_iter: maximum number of steps [200].
        beta: "gauss-newton", "qp": line-search reduction factor in (0, 1) [0.5].
        wrap: wrap revolute joints of the result into [−π, π) ("nlp", "qp": only where the
            wrapped angle stays within the limits).
        posture: optional `Posture` (redundancy resolution, the lab's section 2.6).
        limits: "nlp", "qp": (lower, upper) joint limits [the robot's; ±inf for continuous
            joints]. Every q they return is within them.
        solver: "nlp": an nlpsol plugin of `nlp.SOLVERS` ["ipopt"]; "qp": a qpsolvers backend
            ["proxqp"] or "box", optarm's compiled box-QP solver (the fastest here).
        error_tol: task-error norm below which a stationary point counts as converged [1e-4].
        restarts: "nlp", "qp": restarts from seeded random guesses within the limits when a
            solve fails [`RESTARTS`].
        time_budget: "nlp", "qp": stop restarting after this many seconds [None: no limit].
        seed: "nlp", "qp": seed of the restart guesses [0].
        error_damping: "qp": μ >= 0, damping μ‖ē‖² that grows with the squared task error and
            vanishes at a solution (Sugihara's Levenberg-Marquardt rule) [0.01].
        collision: "nlp", "qp": an `optarm.collision.CollisionModel`; every converged q keeps
            all its distances >= min_distance ("nlp": hard constraints; "qp": linearised
            rows of the pairs near contact, in the velocity-damper form, with a line search
            on the true distances) [None].
        min_distance: "nlp", "qp": the clearance kept from collisions [m] [0].

    Returns:
        An `IKResult`. Not converging is a status and an `IKWarning`, never an exception.

    Raises:
        InputError: a malformed argument (names it and what was expected).
        SolverNotFound: an unknown method (lists the registered ones).
    """
    robot = as_robot(robot, _WHERE)
    if not isinstance(task, Task):
        raise InputError(f"The 'task' argument of {_WHERE} must be an ik task (Position, "
                         f"PositionRoll, Pose). Got {task!r}.")
    chosen = get_method(method)
    robot.frame(task.frame)
    q0 = as_vector("q_init", q_init, robot.nq, _WHERE)
    given = {"line_search": line_search, "damping": damping, "tol": tol, "max_iter": max_iter,
             "beta": beta, "posture": posture, "limits": limits, "solver": solver,
             "error_tol": error_tol, "restarts": restarts, "time_budget": time_budget,
             "seed": seed, "error_damping": error_damping, "collision": collision,
             "min_distance": min_distance}
    options = chosen.options_type.from_keywords(
        robot, _WHERE, **{k: v for k, v in given.items() if v is not None})
    result = chosen.solve(robot, task, q0, options)
    if wrap:
        result = dataclasses.replace(result, q=_wrapped(robot, result.q, options))
    if not result.converged:
        warnings.warn(IKWarning(
            f"ik.solve ({result.method}) did not converge: status '{result.status}' "
            f"({STATUSES[result.status]}) after {result.iterations} iterations, task error "
            f"{result.error:.3g}; {chosen.hint(result.status, options)}."), stacklevel=2)
    return result


def solve_batch(robot: Robot, tasks: Sequence[Task], q_init: ArrayLike, method: str = "qp", *,
                workers: int | None = None, wrap: bool = False,
                seeds: ArrayLike | None = None, **options: Any) -> BatchResult:
    """Solve N tasks of one kind and frame, with the options of `solve`.

    With a C compiler, "gauss-newton" and "qp" (solver "box") run the C solver over all tasks
    across threads; other methods solve one after the other. Each task gets the same result
    as a single `solve` with the same options (and seed), whatever the number of workers.

    Args:
        robot: the `optarm.Robot`.
        tasks: N tasks of one kind and frame (e.g. ``[ik.Pose(T) for T in targets]``).
        q_init: (nq,) guess for all, or (N, nq), one per task.
        method: a name of `METHODS` (default "qp").
        workers: threads (default: all cores).
        wrap: wrap revolute joints of the results into [−π, π).
        seeds: optional (N,) restart seeds, one per task (default: the `seed` option for all).
        **options: the options of `solve` (`line_search`, `max_iter`, `limits`, ...).

    Returns:
        A `BatchResult` of arrays (N, ...), with each solve's time.

    Raises:
        InputError: malformed arguments, or tasks of different kinds or frames.
        SolverNotFound: an unknown method.
    """
    where = "ik.solve_batch"
    robot = as_robot(robot, where)
    tasks = list(tasks) if not isinstance(tasks, Task) else [tasks]
    if not tasks or not all(isinstance(t, Task) for t in tasks):
        raise InputError(f"The 'tasks' argument of {where} must be a non-empty list of ik tasks.")
    kinds = {(type(t), t.frame) for t in tasks}
    if len(kinds) > 1:
        raise InputError(f"The tasks of {where} must be of one kind and frame. Got "
                         f"{sorted(f'{k.__name__}@{f}' for k, f in kinds)}.")
    chosen = get_method(method)
    robot.frame(tasks[0].frame)
    q_inits = _guesses(q_init, robot.nq, len(tasks), where)
    if workers is None:
        workers = os.cpu_count() or 1
    workers = as_int("workers", workers, where, minimum=1)
    if seeds is not None:
        seeds = np.asarray(seeds)
        if seeds.shape != (len(tasks),) or not np.issubdtype(seeds.dtype, np.integer) \
                or (seeds < 0).any():
            raise InputError(f"The 'seeds' option of {where} must be {len(tasks)} integers "
                             ">= 0.")
    validated = chosen.options_type.from_keywords(
        robot, where, **{k: v for k, v in options.items() if v is not None})
    result = chosen.solve_batch(robot, tasks, q_inits, validated, seeds, workers)
    if wrap:
        result = dataclasses.replace(result, q=np.array([_wrapped(robot, q, validated)
                                                         for q in result.q]))
    return result


def _wrapped(robot: Robot, q: np.ndarray, options: object) -> np.ndarray:
    """The wrapped q (into [−π, π)), except joints that wrapping would move out of limits."""
    wrapped = wrap_joints(robot, q)
    lower, upper = getattr(options, "lower", None), getattr(options, "upper", None)
    if lower is None:
        return wrapped
    return np.where((wrapped >= lower) & (wrapped <= upper), wrapped, q)


def _guesses(q_init: ArrayLike, nq: int, count: int, where: str) -> np.ndarray:
    array = as_array("q_init", q_init, where)
    if array.shape == (nq,):
        return np.tile(array, (count, 1))
    if array.shape != (count, nq):
        raise InputError(f"The 'q_init' argument of {where} must have shape ({nq},) or "
                         f"({count}, {nq}). Got shape {array.shape}.")
    return array
