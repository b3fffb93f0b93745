"""``seeds="analytic"``: a constrained solve started from the closed-form branches first.

For a problem whose first goal task is a `Pose` on a frame whose chain decomposes
(`optarm.ik.analytic`), the guesses are every branch of that pose, each as its 2π-equivalent
inside the limits nearest `q_init`, nearest first; each is polished by one attempt of the
method (no random restarts: the limits, constraints, obstacles and other tasks decide), and
the first that converges is the answer. When none does (or there is no such task), the solve
from `q_init` with the method's random restarts follows, within what is left of the time
budget. The result counts the branch attempts in ``restarts`` and every iteration.
"""

from __future__ import annotations

import dataclasses
import math
import time
import weakref
from collections.abc import Callable, Sequence

import numpy as np

from optarm.ik.analytic import all_solutions
from optarm.ik.analytic.api import decomposed
from optarm.ik.result import IKResult
from optarm.ik.solvers import Prepared
from optarm.ik.tasks import Pose, Task

__all__ = ["branch_guesses", "seeded", "NOT_IN_BATCHES"]

NOT_IN_BATCHES = ("does not take seeds='analytic' yet (each solve would leave the compiled "
                  "batch for Python): solve one by one with ik.solve or Solver.solve")
"""What the batch solves say of analytic seeds (after their name)."""

_SINGLE: weakref.WeakKeyDictionary[Prepared, Prepared] = weakref.WeakKeyDictionary()
"""Per prepared solve, its twin without random restarts (one attempt per branch)."""


def branch_guesses(ready: Prepared, tasks: Sequence[Task], q_init: np.ndarray) -> np.ndarray:
    """(m, nq) the branches of the first goal `Pose`, nearest `q_init` first (m = 0: none).

    Each branch is its 2π-equivalent inside the solve's limits nearest q_init; a branch with
    none inside is left out.
    """
    robot = ready.robot
    pose = next((t for t in tasks if isinstance(t, Pose) and t.goal), None)
    if pose is None or decomposed(robot, robot.frame(pose.frame).name)[1].kind is None:
        return np.zeros((0, robot.nq))
    sols = all_solutions(robot, pose.target.reshape(4, 4), pose.frame)
    lower = getattr(ready.options, "lower", None)
    upper = getattr(ready.options, "upper", None)
    guesses = []
    for equivalents in sols.equivalents:
        inside = equivalents if lower is None else equivalents[
            ((equivalents >= lower) & (equivalents <= upper)).all(axis=1)]
        if len(inside):
            guesses.append(inside[np.argmin(np.linalg.norm(inside - q_init, axis=1))])
    if not guesses:
        return np.zeros((0, robot.nq))
    guesses_arr = np.array(guesses)
    return guesses_arr[np.argsort(np.linalg.norm(guesses_arr - q_init, axis=1), kind="stable")]


def _single(ready: Prepared) -> Prepared:
    single = _SINGLE.get(ready)
    if single is None:
        options = dataclasses.replace(ready.options, restarts=0, seeds="random")
        single = _SINGLE[ready] = ready.method.prepare(ready.robot, ready.problem, options)
    return single


def seeded(ready: Prepared, parameters: np.ndarray, q_init: np.ndarray, tasks: Sequence[Task],
           solve: Callable[[Prepared, np.ndarray, np.ndarray], IKResult]) -> IKResult:
    """The solve of `ready` from the analytic branches first (the module docstring).

    Args:
        ready: the prepared solve (its options' `seeds` is "analytic").
        parameters: the problem's parameter vector.
        q_init: (nq,) the guess.
        tasks: the problem's tasks (the first goal `Pose` gives the branches).
        solve: ``solve(prepared, parameters, q)`` -> `IKResult`, one solve.
    """
    start = time.perf_counter()
    budget = getattr(ready.options, "time_budget", math.inf)
    iterations, attempts = 0, 0
    for guess in branch_guesses(ready, tasks, q_init):
        result = solve(_single(ready), parameters, guess)
        iterations += result.iterations
        attempts += 1
        if result.converged:
            return dataclasses.replace(result, iterations=iterations, restarts=attempts - 1,
                                       solve_time=time.perf_counter() - start)
        if time.perf_counter() - start >= budget:
            break
    left = max(budget - (time.perf_counter() - start), 0.0)
    fallback = ready if not attempts or not math.isfinite(budget) else \
        ready.method.prepare(ready.robot, ready.problem,
                             dataclasses.replace(ready.options, time_budget=left))
    result = solve(fallback, parameters, q_init)
    return dataclasses.replace(result, iterations=iterations + result.iterations,
                               restarts=attempts + result.restarts,
                               solve_time=time.perf_counter() - start)
