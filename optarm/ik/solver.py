"""`ik.Solver`: an IK problem you hold, its compiled program built once, its numbers in place.

A solver lowers its tasks and constraints once, validates its options once, prepares its
method's program once (the compiled whole solve of "qp" and "gauss-newton", with its C
options) and keeps the problem's parameter vector as one buffer that its tasks write into:
``solver.tasks[0].target = T`` copies T into the buffer (no re-pack, no rebuild), and
``solver.solve(q0)`` passes the buffer to the program. What is structure (a task's frame, the
shape of its target, the tasks themselves) is fixed for the solver's life: build another
solver for another structure (its compiled program is shared, keyed by the structure).

`ik.solve` is a one-shot solver: the same preparation, kept on the robot per structure and
options.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
import weakref
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

import optarm.ik.problem  # (qualified in hints: the API reference has two Problems)
from optarm.compile.constants import CONSTRAINT_TOLERANCE
from optarm.errors import InputError, caller_level
from optarm.ik.arguments import (
    checked_guess,
    guesses,
    seeds_of,
    workers_of,
    wrapped,
)
from optarm.ik.kernels import cost_evaluator
from optarm.ik.options import IKOptions, posture_task
from optarm.ik.problem import Lowered, Problem, as_problem, lower, structure
from optarm.ik.result import STATUSES, BatchResult, IKResult, IKWarning
from optarm.ik.seeding import goal_pose, seeded, seeded_batch
from optarm.ik.solvers import Method, Prepared, get_method
from optarm.ik.tasks import Posture, Task, is_built_in
from optarm.robot import Robot, as_robot
from optarm.status import Status

__all__ = ["Solver", "prepared", "solved", "warn_unconverged", "unmoved"]


def solved(ready: Prepared, parameters: np.ndarray, q_init: np.ndarray, where: str,
           tasks: Sequence[Task]) -> IKResult:
    """``ready.solve(parameters, q_init)``; a refusal of the compiled program named.

    A program that checks its numbers itself (the C) refuses a non-finite guess or an unusable
    target with a status: the guess and then the tasks' numbers are checked here to name it.
    Without a solve: a problem no joint moves (q_init is the answer, good or not), or one
    whose constraints of no joint are violated as they stand (infeasible at once).
    """
    problem = ready.problem
    fixed = problem.fixed_violation
    if not problem.n or (fixed is not None
                         and not float(fixed(parameters)) <= CONSTRAINT_TOLERANCE):
        return unmoved(ready.robot, problem, parameters, checked_guess(q_init, len(q_init),
                                                                       where),
                       ready.options, ready.method.name)
    if not ready.checks_numbers:
        checked_guess(q_init, len(q_init), where)
        for task in tasks:
            task.check_target(np.array(task.target))

    def once(prepared: Prepared, parameters: np.ndarray, q: np.ndarray) -> IKResult:
        try:
            return prepared.solve(parameters, q)
        except InputError:
            checked_guess(q_init, len(q_init), where)
            for task in tasks:
                task.check_target(np.array(task.target))
            raise

    if getattr(ready.options, "seeds", "random") == "analytic":
        checked_guess(q_init, len(q_init), where)
        return seeded(ready, parameters, q_init, tasks, once)
    return once(ready, parameters, q_init)


def warn_unconverged(result: IKResult, method: Method, options: IKOptions, where: str) -> None:
    """The `IKWarning` of a result that did not converge: its status, what it means, a hint."""
    hint = method.hint(result.status, options)
    fixed = getattr(result.problem, "fixed", ())
    if fixed and result.status == Status.INFEASIBLE and result.iterations == 0:
        hint = (f"the constraints {list(fixed)} depend on no joint and are violated as they "
                "stand, whatever q (two frames joined rigidly, say): change their targets "
                "or tolerances")
    warnings.warn(IKWarning(
        f"{where} ({result.method}) did not converge: status '{result.status}' "
        f"({STATUSES[result.status]}) after {result.iterations} iterations, task error "
        f"{result.error:.3g}; {hint}."), stacklevel=caller_level())


def unmoved(robot: Robot, lowered: Lowered, parameters: np.ndarray, q_init: np.ndarray,
            options: IKOptions, method: str) -> IKResult:
    """The result of q_init (clipped) without a solve: its errors there.

    (A problem no joint can change, or one infeasible as it stands.)
    """
    start = time.perf_counter()
    lower_, upper = getattr(options, "lower", None), getattr(options, "upper", None)
    q = q_init.copy() if lower_ is None else np.clip(q_init, lower_, upper)
    ev = cost_evaluator(robot, lowered)
    ev.input["x"][:], ev.input["p"][:] = q[list(lowered.active)], parameters
    ev.evaluate()
    error, violation = float(ev.output["error"][0]), float(ev.output["violation"][0])
    status = (Status.INFEASIBLE if violation > CONSTRAINT_TOLERANCE else
              Status.CONVERGED if error <= options.error_tol else Status.LOCAL_MINIMUM)
    return IKResult.of(q=q, status=status, iterations=0, error=error, errors=np.array([error]),
                       gradients=np.zeros(1), solve_time=time.perf_counter() - start,
                       method=method, restarts=0, rows=ev.output["rows"].copy(),
                       problem=lowered)


_PREPARED_KEEP = 64
"""Prepared solves `ik.solve` keeps per robot (the most recent ones)."""


def _options_key(method: str, given: dict[str, Any]) -> tuple | None:
    if not given:
        return (method,)
    items = tuple(sorted(given.items()))
    if not all(isinstance(v, (bool, int, float, str)) for _, v in items):
        return None   # (arrays, a collision model: validated and prepared per call)
    return (method, items, tuple(type(v) for _, v in items))   # (True is not 1)


def prepared(robot: Robot, tasks: tuple[Task, ...], constraints: tuple[Task, ...],
             method: str, given: dict[str, Any],
             where: str) -> tuple[Lowered, Method, IKOptions, Prepared]:
    """The lowered problem, method, validated options and prepared solve of a one-shot solve.

    Kept on the robot per structure and scalar options (the `_PREPARED_KEEP` most recent), so
    that every `ik.solve` of one structure with the same options reuses them: one look-up.
    """
    options_key = _options_key(method, given)
    kept = robot.build_cache.get(prepared, (), dict)
    key = None if options_key is None else (structure(tasks, constraints), options_key)
    entry = None if key is None else kept.get(key)
    if entry is not None and get_method(method) is entry[1]:   # (not re-registered)
        return entry
    lowered = lower(robot, tasks, constraints)
    chosen = get_method(method)
    options = chosen.options_type.from_keywords(robot, where, **given)
    entry = (lowered, chosen, options, chosen.prepare(robot, lowered, options))
    if key is not None:
        if len(kept) >= _PREPARED_KEEP:
            kept.pop(next(iter(kept)))
        kept[key] = entry
    return entry


class Solver:
    """An IK problem held: built once, re-solved with new numbers.

    Args:
        robot: the `optarm.Robot`.
        tasks: one task, a list of them, or an `optarm.ik.problem.Problem` (then no `constraints`).
        constraints: tasks that must hold, each row within ±its tolerance ("nlp", "qp").
        method: a name of `ik.METHODS` ("qp", "gauss-newton", "nlp").
        options: the method's options object (``ik.QPOptions(max_iter=10)``, validated here);
            or give them as keywords (those of `ik.solve`), not both.
        posture: an `ik.Posture` appended to the tasks.
        wrap: wrap revolute joints of the results into [−π, π) (within the limits).

    Attributes:
        robot, method, options: as given (the options validated, limits resolved).
        tasks, constraints: the tasks it holds (tuples): set their targets, weights and
            tolerances between solves; they are written into `parameters`.
        problem: the lowered problem (`optarm.ik.problem.Lowered`).
        parameters: (P,) the problem's parameter vector, which the tasks write into.

    Raises:
        InputError: malformed tasks or options (named), options of another method.
        SolverNotFound: an unknown method.
    """

    def __init__(self, robot: Robot, tasks: Task | Sequence[Task] | optarm.ik.problem.Problem,
                 constraints: Sequence[Task] = (), method: str = "qp",
                 options: IKOptions | None = None, *, posture: Posture | None = None,
                 wrap: bool = False, **keywords: Any):
        where = "ik.Solver"
        self.robot = robot = as_robot(robot, where)
        soft, hard = as_problem(tasks, constraints, where)
        if posture is not None:
            soft = (*soft, posture_task(posture, where))
        self.tasks, self.constraints = soft, hard
        self.method = get_method(method)
        if options is not None and keywords:
            raise InputError(f"{where}: give the options as one object or as keywords, not "
                             f"both (got options and {sorted(keywords)}).")
        if options is None:
            options = self.method.options_type.from_keywords(
                robot, where, **{k: v for k, v in keywords.items() if v is not None})
        elif type(options) is not self.method.options_type:
            raise InputError(f"The 'options' of {where} must be a "
                             f"{self.method.options_type.__name__} for method "
                             f"'{self.method.name}'. Got {type(options).__name__}.")
        else:
            options = _validated(robot, options, where)
        self.options = options
        if not isinstance(wrap, (bool, np.bool_)):
            raise InputError(f"The 'wrap' option of {where} must be True or False. "
                             f"Got {wrap!r}.")
        self.wrap = bool(wrap)
        self.problem = problem = lower(robot, soft, hard)
        self.method.check(problem, soft, options)
        self.parameters = problem.parameters(soft, hard).copy()
        owner = weakref.ref(self)
        for task, binding in zip((*soft, *hard), problem.layout.bindings(self.parameters, owner),
                                 strict=True):
            task.bind(binding)
        self._everything = (*soft, *hard)
        self._fingerprints = [(task, task.fingerprint()) for task in self._everything
                              if not is_built_in(task)]
        self._prepared = self.method.prepare(robot, problem, options)

    def __repr__(self) -> str:
        return (f"Solver({self.robot.name!r}, {len(self.tasks)} tasks, {len(self.constraints)} "
                f"constraints, method={self.method.name!r})")

    def compiled(self, wait: bool = True) -> bool:
        """Whether its solves run its compiled program (not the Python reference).

        A large robot's program is compiled in the background while the reference answers;
        with `wait`, this waits for that build (this program's only: one nobody has started
        yet is built at once). False without a compiler, for a method without a program
        ("nlp"), or when its build failed (it warned).
        """
        return self._prepared.compiled(wait)

    def solve(self, q_init: ArrayLike) -> IKResult:
        """Solve from `q_init` with the tasks' current numbers.

        Args:
            q_init: (nq,) initial guess [rad, m].

        Returns:
            An `IKResult` (not converging is a status and an `IKWarning`, never an
            exception).

        Raises:
            InputError: a malformed guess, or a task's numbers that the program refuses
                (named: a target that is not a pose, a NaN, ...).
        """
        q_init = checked_guess(q_init, self.robot.nq, "ik.Solver.solve", finite=False)
        if self._fingerprints:
            self._check_structure()
        result = solved(self._prepared, self.parameters, q_init, "ik.Solver.solve",
                        self._everything)
        if self.wrap:
            result = dataclasses.replace(result, q=wrapped(self.robot, result.q, self.options))
        if not result.converged:
            warn_unconverged(result, self.method, self.options, "ik.Solver.solve")
        return result

    def solve_batch(self, q_inits: ArrayLike, seeds: ArrayLike | None = None,
                    workers: int | None = None,
                    problems: Sequence[Sequence[Task] | optarm.ik.problem.Problem] | None = None,
                    ) -> BatchResult:
        """Solve the held problem from many guesses, or many problems of its structure.

        Args:
            q_inits: (nq,) for every solve, or (N, nq), one per solve.
            seeds: optional (N,) restart seeds (default: the `seed` option).
            workers: threads (default: the cores this process may use).
            problems: N lists of tasks (or `optarm.ik.problem.Problem` s) of the held
                structure, whose numbers the solves take (default: N solves of the held
                numbers).

        Returns:
            A `BatchResult` of arrays (N, ...).
        """
        where = "ik.Solver.solve_batch"
        if problems is None:
            count = 1 if np.ndim(q_inits) == 1 else len(np.asarray(q_inits))
            parameters = np.tile(self.parameters, (count, 1))
            soft_tasks = [self._everything] * count
        else:
            parameters, items = _parameters_of(self.robot, self.problem, problems,
                                               self.constraints, where)
            count = len(parameters)
            soft_tasks = [soft for soft, _ in items]
        self._check_structure()
        analytic = getattr(self.options, "seeds", "random") == "analytic"
        if not self._prepared.checks_numbers:
            self._check_numbers()
        q_inits = guesses(q_inits, self.robot.nq, count, where)
        seeds = seeds_of(seeds, count, where)
        workers = workers_of(workers, where)
        if not self.problem.n:   # nothing moves: each guess is its answer
            start = time.perf_counter()
            result = BatchResult.of([unmoved(self.robot, self.problem, p, q, self.options,
                                             self.method.name)
                                     for p, q in zip(parameters, q_inits, strict=True)],
                                    self.method.name, time.perf_counter() - start)
        elif analytic:
            goals = [goal_pose(self.robot, tasks) for tasks in soft_tasks]
            result = seeded_batch(self._prepared, parameters, q_inits, seeds, workers,
                                  None if not goals or goals[0] is None else goals)
        else:
            result = self._prepared.solve_batch(parameters, q_inits, seeds, workers)
        if self.wrap:
            result = dataclasses.replace(result, q=np.array([
                wrapped(self.robot, q, self.options) for q in result.q]))
        return result

    def _check_structure(self) -> None:
        for task, fingerprint in self._fingerprints:   # (a user task's own attributes)
            if task.fingerprint() != fingerprint:
                raise InputError(f"{task!r} changed its structure (an attribute its error "
                                 "reads) after an ik.Solver took it: build a new solver.")

    def _check_numbers(self) -> None:
        for task in self._everything:
            task.check_target(np.array(task.target))


def _validated(robot: Robot, options: IKOptions, where: str) -> IKOptions:
    """Options a caller built, validated like keywords (None limits: the robot's)."""
    given = {}
    for f in dataclasses.fields(options):
        value = getattr(options, f.name)
        if f.name in ("lower", "upper"):
            continue
        if value is not None and not (f.default is not dataclasses.MISSING
                                      and _same(value, f.default)):
            given[f.name] = value
    if getattr(options, "lower", None) is not None or getattr(options, "upper", None) is not None:
        given["limits"] = (robot.lower if options.lower is None else options.lower,
                           robot.upper if options.upper is None else options.upper)
    if math.isinf(given.get("time_budget", 0.0)):
        given.pop("time_budget")
    return type(options).from_keywords(robot, where, **given)


def _same(value: Any, default: Any) -> bool:
    try:
        return bool(value == default) and type(value) is type(default)
    except (TypeError, ValueError):
        return False


def _parameters_of(robot: Robot, problem: Lowered, problems, constraints, where: str):
    if isinstance(problems, (Task, Problem)) or isinstance(problems, (str, bytes)):
        problems = [problems]
    items = [as_problem(p, constraints if not isinstance(p, Problem) else (), where)
             for p in problems]
    if not items:
        raise InputError(f"The 'problems' of {where} must be a non-empty list.")
    for soft, hard in items:
        if lower(robot, soft, hard).digest != problem.digest:
            raise InputError(f"The problems of {where} must share one structure (the same "
                             "task kinds, frames and rows) with the solver's.")
    return np.array([problem.parameters(soft, hard) for soft, hard in items]).reshape(
        len(items), problem.layout.size), items
