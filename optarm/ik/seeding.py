"""``seeds="analytic"``: a constrained solve started from the closed-form branches first.

For a problem whose first goal task is a `Pose` on a frame whose chain decomposes
(`optarm.ik.analytic`), the guesses are every branch of that pose, each as its 2π-equivalent
inside the limits nearest `q_init`, nearest first; each is polished by one attempt of the
method (no random restarts: the limits, constraints, obstacles and other tasks decide), and
the first that converges is the answer. When none does (or there is no such task), the solve
from `q_init` with the method's random restarts follows, within what is left of the time
budget. The result counts the branch attempts in ``restarts`` and every iteration.

A batch (`seeded_batch`) does the same in rounds that stay in the compiled batch solver: the
branches of every pose in one call (`all_solutions_batch`; a 7-joint arm, whose held joint
takes each problem's q_init value, pose by pose), then round r solves, for every
problem not yet converged, its r-th nearest branch; the problems left are solved from their
`q_init` with the random restarts. (The time budget then bounds each attempt, not the sum.)
"""

from __future__ import annotations

import dataclasses
import math
import time
import weakref
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from optarm.ik.analytic import all_solutions, all_solutions_batch
from optarm.ik.analytic.api import held_joints
from optarm.ik.result import BatchResult, IKResult
from optarm.ik.solvers import Prepared
from optarm.ik.tasks import Pose, Task
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["branch_guesses", "seeded", "seeded_batch", "nearest_equivalents", "goal_pose"]

_SINGLE: weakref.WeakKeyDictionary[Prepared, Prepared] = weakref.WeakKeyDictionary()
"""Per prepared solve, its twin without random restarts (one attempt per branch)."""


SWEEP = 8
"""A 7-joint chain's held joint is taken at q_init's value and at this many values across
its limits (`ik.analytic.api.sweep_values`): every branch of each is a guess."""


def goal_pose(robot: Robot, tasks: Sequence[Task]) -> Pose | None:
    """The first goal `Pose` of tasks when its frame's chain has a closed form, else None.

    (Six joints that decompose, or seven of which one held leaves six that do: the Panda.)
    """
    pose = next((t for t in tasks if isinstance(t, Pose) and t.goal), None)
    if pose is None or held_joints(robot, robot.frame(pose.frame).name) is None:
        return None
    return pose


def _branches(robot: Robot, pose: Pose, q_init: np.ndarray) -> np.ndarray:
    """(m, nq) every branch of a goal Pose; a held joint at q_init's value and swept."""
    T = pose.target.reshape(4, 4)
    held = held_joints(robot, robot.frame(pose.frame).name)
    if not held:
        return all_solutions(robot, T, pose.frame).q
    k = robot.joint_names.index(held[0])
    return np.vstack([all_solutions(robot, T, pose.frame, {held[0]: float(q_init[k])}).q,
                      all_solutions(robot, T, pose.frame, {held[0]: None}, SWEEP).q])


def _limits(ready: Prepared) -> tuple[np.ndarray, np.ndarray]:
    lower = getattr(ready.options, "lower", None)
    upper = getattr(ready.options, "upper", None)
    robot = ready.robot
    return (robot.lower if lower is None else lower), (robot.upper if upper is None else upper)


def nearest_equivalents(robot: Robot, q: np.ndarray, q_init: np.ndarray, lower: np.ndarray,
                        upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the 2π-equivalent of q inside [lower, upper] nearest q_init, joint by joint.

    Exact for any q_init (inside the limits or not): the turns that keep a revolute joint
    inside its limits are an interval, and the nearest of them is the nearest turn clipped.

    Args:
        robot: the robot (its joint kinds).
        q: (m, nq) branches [rad].
        q_init: (m, nq) the guesses they are brought near [rad].
        lower: (nq,) the lower limits.
        upper: (nq,) the upper limits.

    Returns:
        ((m, nq) the equivalents, (m,) whether each row has one inside the limits).
    """
    revolute = np.array([k in ("revolute", "continuous") for k in robot.joint_types])
    turn = 2 * np.pi
    with np.errstate(invalid="ignore"):   # (infinite limits: every turn allowed)
        lowest = np.where(revolute, np.ceil((lower - q) / turn), 0.0)
        highest = np.where(revolute, np.floor((upper - q) / turn), 0.0)
    # |q + 2πn − q_init| is convex in n: the nearest allowed turn is the nearest one clipped
    n = np.clip(np.where(revolute, np.round((q_init - q) / turn), 0.0), lowest, highest)
    near = q + turn * n
    ok = ((lowest <= highest) & (near >= lower) & (near <= upper)).all(axis=1)
    return near, ok


def branch_guesses(ready: Prepared, tasks: Sequence[Task], q_init: np.ndarray) -> np.ndarray:
    """(m, nq) the branches of the first goal `Pose`, nearest `q_init` first (m = 0: none).

    Each branch is its 2π-equivalent inside the solve's limits nearest q_init; a branch with
    none inside is left out.
    """
    robot = ready.robot
    pose = goal_pose(robot, tasks)
    if pose is None:
        return np.zeros((0, robot.nq))
    return _ordered(robot, _branches(robot, pose, q_init), q_init, *_limits(ready))


def _ordered(robot: Robot, q: np.ndarray, q_init: np.ndarray, lower: np.ndarray,
             upper: np.ndarray) -> np.ndarray:
    near, ok = nearest_equivalents(robot, q, np.broadcast_to(q_init, q.shape), lower, upper)
    near = near[ok]
    return near[np.argsort(np.linalg.norm(near - q_init, axis=1), kind="stable")]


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


def seeded_batch(ready: Prepared, parameters: np.ndarray, q_inits: np.ndarray,
                 seeds: np.ndarray | None, workers: int,
                 goals: Sequence[Pose] | None) -> BatchResult:
    """The batch solves of `ready` from the analytic branches first (the module docstring).

    Args:
        ready: the prepared solve (its options' `seeds` is "analytic").
        parameters: (N, P) the problems' parameter vectors.
        q_inits: (N, nq) the guesses.
        seeds: (N,) restart seeds or None.
        workers: threads.
        goals: each problem's first goal `Pose` (`goal_pose`), or None (no such task).
    """
    start = time.perf_counter()
    if goals is None:
        return ready.solve_batch(parameters, q_inits, seeds, workers)
    robot, count = ready.robot, len(q_inits)
    frame = goals[0].frame
    if held_joints(robot, robot.frame(frame).name):   # (a held joint: pose by pose)
        branches = [_branches(robot, g, q) for g, q in zip(goals, q_inits, strict=True)]
    else:
        found = all_solutions_batch(robot, np.array([g.target.reshape(4, 4) for g in goals]),
                                    frame)
        branches = [found[k].q for k in range(count)]
    lower, upper = _limits(ready)
    order = [_ordered(robot, b, q, lower, upper) for b, q in zip(branches, q_inits, strict=True)]
    q, error = q_inits.copy(), np.full(count, np.inf)
    status = np.array([Status.MAX_ITER] * count, dtype=object)   # (each row is set below)
    iterations, attempts = np.zeros(count, int), np.zeros(count, int)
    solve_time, done = np.zeros(count), np.zeros(count, bool)
    single = _single(ready)
    for r in range(max((len(o) for o in order), default=0)):
        rows = np.array([k for k in range(count) if not done[k] and r < len(order[k])], int)
        if not len(rows):
            break
        res = single.solve_batch(parameters[rows], np.array([order[k][r] for k in rows]),
                                 None if seeds is None else seeds[rows], workers)
        iterations[rows] += res.iterations
        solve_time[rows] += res.solve_time
        attempts[rows] += 1
        won = rows[res.converged]
        q[won], error[won], status[won] = res.q[res.converged], res.error[res.converged], \
            res.status[res.converged]
        done[won] = True
    restarts = np.maximum(attempts - 1, 0)
    rest = np.flatnonzero(~done)
    if len(rest):
        res = ready.solve_batch(parameters[rest], q_inits[rest],
                                None if seeds is None else seeds[rest], workers)
        q[rest], error[rest], status[rest] = res.q, res.error, res.status
        iterations[rest] += res.iterations
        solve_time[rest] += res.solve_time
        restarts[rest] = attempts[rest] + res.restarts
    return BatchResult(q=q, converged=status == Status.CONVERGED, status=status.astype(str),
                       iterations=iterations, error=error, solve_time=solve_time,
                       restarts=restarts, method=ready.method.name,
                       wall_time=time.perf_counter() - start)
