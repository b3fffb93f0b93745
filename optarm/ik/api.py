"""`ik.solve` and `ik.solve_batch`: the entry points; methods are chosen by name."""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import all_finite, as_array, as_int, as_vector
from optarm.collision import CollisionModel
from optarm.errors import InputError
from optarm.ik.line_search import line_search
from optarm.ik.options import IKOptions, posture_task
from optarm.ik.problem import CONSTRAINT_TOLERANCE, Lowered, Problem, as_problem, lower
from optarm.ik.result import STATUSES, BatchResult, IKResult, IKWarning
from optarm.ik.solvers import METHODS, get_method
from optarm.ik.tasks import Posture, Task
from optarm.robot import Robot, as_robot
from optarm.rotations import wrap_angles

__all__ = ["solve", "solve_batch", "wrap_joints"]

_WHERE = "ik.solve"


def wrap_joints(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Wrap the angles of revolute and continuous joints into [−π, π) (prismatic untouched).

    Args:
        robot: the `optarm.Robot` (its ``joint_types``).
        q: (nq,) joint positions [rad, m].

    Returns:
        (nq,) q with every non-prismatic joint wrapped [rad, m].
    """
    angular = np.array([kind != "prismatic" for kind in robot.joint_types])
    return np.where(angular, wrap_angles(q), q)


def solve(robot: Robot, task: Task | Sequence[Task] | Problem, q_init: ArrayLike,
          method: str = "gauss-newton", *, constraints: Sequence[Task] = (),
          line_search: bool | None = None, damping: float | None = None,
          tol: float | None = None, max_iter: int | None = None, beta: float | None = None,
          wrap: bool = False, posture: Posture | None = None,
          limits: tuple[ArrayLike, ArrayLike] | None = None, solver: str | None = None,
          error_tol: float | None = None, restarts: int | None = None,
          time_budget: float | None = None, seed: int | None = None,
          error_damping: float | None = None, collision: CollisionModel | None = None,
          min_distance: float | None = None) -> IKResult:
    """Solve an inverse kinematics problem: tasks to reach, constraints to hold.

    The tasks are a weighted least-squares problem, ½Σ‖w ⊙ dz(e)‖² (dz: each row's dead zone
    of ±tolerance); each constraint row must stay within ±its tolerance. Gauss-Newton (the
    lab's Fig. 3): Δq = −(J̄ᵀJ̄ + λI)⁻¹J̄ᵀē, stop when ‖J̄ᵀē‖ < tol or after max_iter steps;
    optional backtracking line search (α ← βα while the error does not decrease, failing below
    `ALPHA_MIN`). "nlp" and "qp" keep q within joint limits and the constraints. Only the
    joints that move a task's frames (or that a joint task names) take part; the others keep
    their `q_init` values. An option left at None takes the method's default (the method's
    options class, e.g. `QPOptions`, holds them); an option the method does not take raises
    `InputError`.

    Args:
        robot: the `optarm.Robot`.
        task: one task (`Position`, `Pose`, `Axis`, ... or an `ik.Task` subclass), a list of
            them, or an `ik.Problem`.
        q_init: (nq,) initial guess [rad, m].
        method: a name of `METHODS` ("gauss-newton", "nlp", "qp").
        constraints: tasks that must hold, each row within ±its tolerance ("nlp", "qp").
        line_search: "gauss-newton", "qp": backtracking line search on ½‖ē‖².
        damping: "gauss-newton", "qp": λ >= 0 added to the Gauss-Newton Hessian.
        tol: ε > 0 on the gradient norm ‖J̄ᵀē‖ (projected for "qp"; the step with rows).
        max_iter: maximum number of steps (of one attempt).
        beta: "gauss-newton", "qp": line-search reduction factor in (0, 1).
        wrap: wrap revolute joints of the result into [−π, π) ("nlp", "qp": only where the
            wrapped angle stays within the limits).
        posture: an `ik.Posture`, appended to the tasks: redundancy resolution (the lab's
            section 2.6; every joint it names takes part).
        limits: "nlp", "qp": (lower, upper) joint limits (default the robot's; ±inf for
            continuous joints). Every q they return is within them.
        solver: "nlp": an nlpsol plugin of `nlp.SOLVERS`; "qp": "box" (optarm's own QP
            solvers, in C) or a qpsolvers backend.
        error_tol: goal-error norm below which a stationary point counts as converged.
        restarts: "nlp", "qp": restarts from seeded random guesses within the limits when a
            solve fails.
        time_budget: "nlp", "qp": stop restarting after this many seconds (None: no limit).
        seed: "nlp", "qp": seed of the restart guesses.
        error_damping: "qp": μ >= 0, damping μ‖ē‖² that grows with the squared error and
            vanishes at a solution (Sugihara's Levenberg-Marquardt rule).
        collision: "nlp", "qp": an `optarm.collision.CollisionModel`; every converged q keeps
            all its distances >= min_distance ("nlp": hard constraints; "qp": linearised
            rows of the pairs near contact, in the velocity-damper form, with a line search
            on the true distances).
        min_distance: "nlp", "qp": the clearance kept from collisions [m].

    Returns:
        An `IKResult` (``res.task_errors``: each task's error rows). Converged means every
        constraint within its tolerance (`CONSTRAINT_TOLERANCE`), the goal tasks' error beyond
        their tolerances within `error_tol` and q within the limits; not converging is a
        status and an `IKWarning`, never an exception.

    Raises:
        InputError: a malformed argument (names it and what was expected).
        FrameNotFound: a task names a frame the robot does not have.
        SolverNotFound: an unknown method (lists the registered ones).
    """
    if type(robot) is not Robot:
        robot = as_robot(robot, _WHERE)
    if isinstance(task, Task) and not constraints:
        tasks, hard = (task,), ()
    else:
        tasks, hard = as_problem(task, constraints, _WHERE)
    if posture is not None:
        tasks = (*tasks, posture_task(posture, _WHERE))
    lowered = lower(robot, tasks, hard)
    if type(q_init) is not np.ndarray or q_init.shape != (robot.nq,) or q_init.dtype != float:
        q_init = as_vector("q_init", q_init, robot.nq, _WHERE)
    elif not all_finite(q_init):
        raise InputError(f"The 'q_init' argument of {_WHERE} must be finite. "
                         f"Got {q_init.tolist()}.")
    # scalar options (the usual case) are validated once per robot and combination
    key = (method, line_search, damping, tol, max_iter, beta, solver, error_tol, restarts,
           time_budget, seed, error_damping, min_distance)
    key = (key, tuple(map(type, key)))   # True is not 1 here
    try:
        prepared = None if limits is not None else _PREPARED.get((robot, key, collision))
    except TypeError:   # an unhashable value (a list): validated below, never kept
        key = prepared = None
    if prepared is None or METHODS.get(method) is not prepared[0]:   # (re-registered)
        chosen = get_method(method)
        given = {"line_search": line_search, "damping": damping, "tol": tol,
                 "max_iter": max_iter, "beta": beta, "limits": limits, "solver": solver,
                 "error_tol": error_tol, "restarts": restarts, "time_budget": time_budget,
                 "seed": seed, "error_damping": error_damping, "collision": collision,
                 "min_distance": min_distance}
        options = chosen.options_type.from_keywords(
            robot, _WHERE, **{k: v for k, v in given.items() if v is not None})
        if limits is None and key is not None and _hashable(key[0]) and (
                collision is None or isinstance(collision, CollisionModel)):
            if len(_PREPARED) > _PREPARED_MAX:
                _PREPARED.clear()
            _PREPARED[robot, key, collision] = (chosen, options)
    else:
        chosen, options = prepared
    chosen.check(lowered, tasks, options)
    if lowered.n:
        result = chosen.solve(robot, lowered, lowered.parameters(tasks, hard), q_init, options)
    else:   # no joint moves the problem's frames: q_init is the answer, good or not
        result = _unmoved(robot, lowered, lowered.parameters(tasks, hard), q_init, options,
                          chosen.name)
    if wrap:
        result = dataclasses.replace(result, q=_wrapped(robot, result.q, options))
    if not result.converged:
        warnings.warn(IKWarning(
            f"ik.solve ({result.method}) did not converge: status '{result.status}' "
            f"({STATUSES[result.status]}) after {result.iterations} iterations, task error "
            f"{result.error:.3g}; {chosen.hint(result.status, options)}."), stacklevel=2)
    return result


_PREPARED: dict[tuple, tuple] = {}
"""(robot, scalar options) -> (method, validated options): what every solve with them reuses."""
_PREPARED_MAX = 256


def _hashable(key: tuple) -> bool:
    try:
        hash(key)
    except TypeError:
        return False
    return all(v is None or isinstance(v, (bool, int, float, str)) for v in key)


def _problems(tasks, constraints, where: str) -> list[tuple[tuple[Task, ...], tuple[Task, ...]]]:
    if isinstance(tasks, (Task, Problem)):
        tasks = [tasks]
    if tasks is None or isinstance(tasks, (str, bytes)):
        raise InputError(f"The 'tasks' argument of {where} must be a non-empty list of ik "
                         f"tasks or problems. Got {tasks!r}.")
    try:
        items = list(tasks)
    except TypeError:
        raise InputError(f"The 'tasks' argument of {where} must be a non-empty list of ik "
                         f"tasks or problems. Got {tasks!r}.") from None
    if not items:
        raise InputError(f"The 'tasks' argument of {where} must be a non-empty list of ik "
                         "tasks or problems.")
    return [as_problem(item, constraints, where) for item in items]


def solve_batch(robot: Robot, tasks: Sequence[Task | Sequence[Task] | Problem],
                q_init: ArrayLike, method: str = "qp", *, constraints: Sequence[Task] = (),
                workers: int | None = None, wrap: bool = False,
                seeds: ArrayLike | None = None, **options: Any) -> BatchResult:
    """Solve N problems of one structure, with the options of `solve`.

    With a C compiler, "gauss-newton" and "qp" (solver "box") run the C solver over all of
    them across threads; other methods solve one after the other. Each problem gets the same
    result as a single `solve` with the same options (and seed), whatever the number of
    workers.

    Args:
        robot: the `optarm.Robot`.
        tasks: N problems of one structure: tasks (``[ik.Pose(T) for T in targets]``), lists
            of tasks (``[[ik.Pose(Ta, frame="left"), ik.Pose(Tb, frame="right")], ...]``) or
            `ik.Problem` s.
        q_init: (nq,) guess for all, or (N, nq), one per problem.
        method: a name of `METHODS` (default "qp").
        constraints: constraints shared by every problem (with tasks or lists of tasks).
        workers: threads (default: all cores).
        wrap: wrap revolute joints of the results into [−π, π).
        seeds: optional (N,) restart seeds, one per problem (default: the `seed` option).
        **options: the options of `solve` (`line_search`, `max_iter`, `limits`, ...).

    Returns:
        A `BatchResult` of arrays (N, ...), with each solve's time.

    Raises:
        InputError: malformed arguments, or problems of different structures (kinds, frames,
            numbers of rows).
        SolverNotFound: an unknown method.
    """
    where = "ik.solve_batch"
    robot = as_robot(robot, where)
    problems = _problems(tasks, constraints, where)
    posture = options.pop("posture", None)
    if posture is not None:
        extra = posture_task(posture, where)
        problems = [((*soft, extra), hard) for soft, hard in problems]
    lowered = {id(p): lower(robot, *p) for p in problems}
    digests = {low.digest for low in lowered.values()}
    if len(digests) > 1:
        raise InputError(f"The problems of {where} must share one structure (the same task "
                         f"kinds, frames and rows); got {len(digests)} structures.")
    problem = lowered[id(problems[0])]
    chosen = get_method(method)
    q_inits = _guesses(q_init, robot.nq, len(problems), where)
    if workers is None:
        workers = os.cpu_count() or 1
    workers = as_int("workers", workers, where, minimum=1)
    if seeds is not None:
        seeds = np.asarray(seeds)
        if seeds.shape != (len(problems),) or not np.issubdtype(seeds.dtype, np.integer) \
                or (seeds < 0).any():
            raise InputError(f"The 'seeds' option of {where} must be {len(problems)} integers "
                             ">= 0.")
    validated = chosen.options_type.from_keywords(
        robot, where, **{k: v for k, v in options.items() if v is not None})
    for soft, _ in problems:
        chosen.check(problem, soft, validated)
    parameters = np.array([problem.parameters(*p) for p in problems]).reshape(
        len(problems), problem.layout.size)
    if problem.n:
        result = chosen.solve_batch(robot, problem, parameters, q_inits, validated, seeds,
                                    workers)
    else:   # nothing moves: each guess is its answer
        start = time.perf_counter()
        result = BatchResult.of([_unmoved(robot, problem, p, q, validated, chosen.name)
                                 for p, q in zip(parameters, q_inits, strict=True)],
                                chosen.name, time.perf_counter() - start)
    if wrap:
        result = dataclasses.replace(result, q=np.array([_wrapped(robot, q, validated)
                                                         for q in result.q]))
    return result


def _unmoved(robot: Robot, lowered: Lowered, parameters: np.ndarray, q_init: np.ndarray,
             options: IKOptions, method: str) -> IKResult:
    """The result of a problem no joint can change: its errors at q_init (clipped)."""
    start = time.perf_counter()
    q = np.clip(q_init, options.lower, options.upper) if hasattr(options, "lower") else q_init
    search = line_search(robot, lowered)
    search.bind(parameters, np.zeros(0), 0.0)
    out = search.evaluate(np.zeros(0))
    error, violation = float(out["error"][0]), float(out["violation"][0])
    status = ("infeasible" if violation > CONSTRAINT_TOLERANCE else
              "converged" if error <= options.error_tol else "local_minimum")
    return IKResult(q.copy(), status == "converged", status, 0, error, np.array([error]),
                    np.zeros(1), time.perf_counter() - start, method, 0, out["rows"].copy(),
                    lowered)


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


def _defaults_note() -> str:
    """The options' defaults of every registered method, read from their options classes.

    So that the documentation cannot drift from them.
    """
    lines = ["", "", "    Note:",
             "        Defaults by method, from each method's options class:", ""]
    for name, method in METHODS.items():
        fields = [f for f in dataclasses.fields(method.options_type)
                  if f.default is not dataclasses.MISSING and f.init]
        shown = ", ".join(f"{f.name}={f.default!r}" for f in fields)
        lines.append(f"        - ``{name}`` (`{method.options_type.__name__}`): {shown}.")
    return "\n".join(lines) + "\n"


if solve.__doc__:
    solve.__doc__ = solve.__doc__.rstrip() + _defaults_note()
