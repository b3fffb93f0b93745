"""`ik.solve` and `ik.solve_batch`: one-shot solves; methods are chosen by name.

Both prepare their problem as a held `ik.Solver` does (`optarm.ik.solver.prepared`: the
method's program and validated options, kept on the robot per structure and options) and pass
the tasks' numbers to it. Their options are the keywords of the method's options class, each
declared once there (`optarm.ik.options`), validated once per robot and combination.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

from numpy.typing import ArrayLike

from optarm.errors import InputError
from optarm.ik.arguments import (
    checked_guess,
    guesses,
    seeds_of,
    workers_of,
    wrap_joints,
    wrapped,
)
from optarm.ik.options import posture_task, rules
from optarm.ik.problem import Problem, as_problem, lower
from optarm.ik.result import BatchResult, IKResult
from optarm.ik.solver import Solver, prepared, solved, warn_unconverged
from optarm.ik.solvers import METHODS, get_method
from optarm.ik.tasks import Posture, Task
from optarm.robot import Robot, as_robot

__all__ = ["solve", "solve_batch", "wrap_joints"]

_WHERE = "ik.solve"


def solve(robot: Robot, task: Task | Sequence[Task] | Problem, q_init: ArrayLike,
          method: str = "gauss-newton", *, constraints: Sequence[Task] = (),
          wrap: bool = False, posture: Posture | None = None, **options: Any) -> IKResult:
    """Solve an inverse kinematics problem: tasks to reach, constraints to hold.

    The tasks are a weighted least-squares problem, ½Σ‖w ⊙ dz(e)‖² (dz: each row's dead zone
    of ±tolerance); each constraint row must stay within ±its tolerance. Gauss-Newton (the
    lab's Fig. 3): Δq = −(J̄ᵀJ̄ + λI)⁻¹J̄ᵀē, stop when ‖J̄ᵀē‖ < tol or after max_iter steps;
    optional backtracking line search. "nlp" and "qp" keep q within joint limits and the
    constraints (and, with a collision model, every distance >= min_distance). Only the joints
    that move a task's frames (or that a joint task names) take part; the others keep their
    `q_init` values. An option left out (or None) takes the method's default; an option the
    method does not take raises `InputError`. A loop that solves one problem again and again
    should hold an `ik.Solver` (its numbers written in place, no per-call lookups).

    Args:
        robot: the `optarm.Robot`.
        task: one task (`Position`, `Pose`, `Axis`, ... or an `ik.Task` subclass), a list of
            them, or an `ik.Problem`.
        q_init: (nq,) initial guess [rad, m].
        method: a name of `METHODS` ("gauss-newton", "nlp", "qp").
        constraints: tasks that must hold, each row within ±its tolerance ("nlp", "qp").
        wrap: wrap revolute joints of the result into [−π, π) ("nlp", "qp": only where the
            wrapped angle stays within the limits).
        posture: an `ik.Posture`, appended to the tasks: redundancy resolution (the lab's
            section 2.6; every joint it names takes part).
        **options: the method's options (the Note below lists them by method, with their
            defaults; each option's meaning is in its options class, e.g. `QPOptions`).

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
    q_init = checked_guess(q_init, robot.nq, _WHERE, finite=False)
    given = {k: v for k, v in options.items() if v is not None} if options else {}
    lowered, chosen, validated, ready = prepared(robot, tasks, hard, method, given, _WHERE)
    chosen.check(lowered, tasks, validated)
    parameters = lowered.parameters(tasks, hard)
    result = solved(ready, parameters, q_init, _WHERE, tasks + hard)
    if wrap:
        result = dataclasses.replace(result, q=wrapped(robot, result.q, validated))
    if not result.converged:
        warn_unconverged(result, chosen, validated, _WHERE)
    return result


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
        workers: threads (default: the cores this process may use).
        wrap: wrap revolute joints of the results into [−π, π).
        seeds: optional (N,) restart seeds, one per problem (default: the `seed` option), or
            the option of `solve`: "random" (the default) or "analytic" (each from its first
            goal `Pose`'s closed-form branches: `optarm.ik.seeding.seeded_batch`).
        **options: the options of `solve` (`line_search`, `max_iter`, `limits`, `posture`...).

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
    digests = {lower(robot, *p).digest for p in problems}
    if len(digests) > 1:
        raise InputError(f"The problems of {where} must share one structure (the same task "
                         f"kinds, frames and rows); got {len(digests)} structures.")
    start = time.perf_counter()
    if isinstance(seeds, str):   # (ik.solve's option "random" or "analytic", not (N,) seeds)
        options["seeds"], seeds = seeds, None
    q_init = guesses(q_init, robot.nq, len(problems), where)
    seeds, workers = seeds_of(seeds, len(problems), where), workers_of(workers, where)
    chosen = get_method(method)
    validated = chosen.options_type.from_keywords(
        robot, where, **{k: v for k, v in options.items() if v is not None})
    solver = Solver(robot, problems[0][0], problems[0][1], method, validated, wrap=wrap)
    for soft, _ in problems[1:]:
        solver.method.check(solver.problem, soft, solver.options)
    result = solver.solve_batch(q_init, seeds, workers,
                                [Problem(soft, hard) for soft, hard in problems])
    return dataclasses.replace(result, wall_time=time.perf_counter() - start)


def _defaults_note() -> str:
    """The options of every registered method, read from their options classes.

    So that the documentation cannot drift from them.
    """
    lines = ["", "", "    Note:",
             "        Options by method (their defaults), from each method's options class:", ""]
    for name, method in METHODS.items():
        fields = [f for f in dataclasses.fields(method.options_type)
                  if f.init and f.name in rules(method.options_type)]
        shown = ", ".join(f"{f.name}={f.default!r}" if f.default is not dataclasses.MISSING
                          else f"{f.name}" for f in fields)
        lines.append(f"        - ``{name}`` (`{method.options_type.__name__}`): {shown}.")
    return "\n".join(lines) + "\n"


if solve.__doc__:
    solve.__doc__ = solve.__doc__.rstrip() + _defaults_note()
