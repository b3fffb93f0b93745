"""A model-predictive loop of trajectory optimizations: `receding_horizon` and its log.

Each step re-solves the `Optimizer`'s problem from the state the last plan reached after one
control period, warm (the last plan shifted, with its multipliers), toward a goal that may move
between steps; the first period of each plan is executed. Each re-solve's wall time (Python
included) and iterations are logged, so that a controller's budget can be judged on them.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_int, as_vector
from optarm.errors import InputError, SolveWarning
from optarm.ik import Task
from optarm.status import Status
from optarm.trajectory.optimizer import Optimizer
from optarm.trajectory.result import Trajectory

__all__ = ["RecedingLog", "receding_horizon"]


@dataclass
class RecedingLog:
    """The record of a model-predictive loop.

    Attributes:
        t: (S + 1,) times of the executed states [s].
        q, qd, qdd: (S + 1, nq) the executed states (the start, then one per re-solve).
        solve_times: (S,) wall time of each re-solve, Python included [s].
        iterations: (S,) solver iterations of each re-solve (all attempts).
        statuses: (S,) each re-solve's status; a failed one keeps the last plan running.
        plan: the last converged plan.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    solve_times: np.ndarray
    iterations: np.ndarray
    statuses: list[str] = field(default_factory=list)
    plan: Trajectory | None = None


def receding_horizon(optimizer: Optimizer, q_start: ArrayLike,
                     goal: ArrayLike | Task | Callable[[int], ArrayLike | Task], steps: int,
                     duration: float | None = None, period: float | None = None,
                     start_velocity: ArrayLike | None = None) -> RecedingLog:
    """Run `steps` re-solves of `optimizer`, executing one control period of each plan.

    Args:
        optimizer: the `Optimizer` (built once: the loop only re-solves).
        q_start: (nq,) start configuration [rad, m].
        goal: a configuration or task goal, or a callable step → goal (a moving goal).
        steps: the number of re-solves S >= 1.
        duration: the horizon [s] of each plan (None: free, with a time cost).
        period: the control period [s] executed of each plan; None: one interval of the plan.
        start_velocity: (nq,) q̇ at the start [rad/s] (None: at rest).

    Returns:
        The `RecedingLog`. Failed re-solves keep the last converged plan running (status
        recorded, one `SolveWarning` at the end); the loop stops when no plan ever converged.

    Raises:
        InputError: bad arguments (named), as `Optimizer.solve`'s.
    """
    where = "trajectory.receding_horizon"
    if not isinstance(optimizer, Optimizer):
        raise InputError(f"The 'optimizer' of {where} must be a trajectory.Optimizer. Got "
                         f"{type(optimizer).__name__}.")
    steps = as_int("steps", steps, where, 1)
    if period is not None:
        period = as_float("period", period, where, 0.0, strict=True)
    robot, limits = optimizer.robot, optimizer.limits
    q = as_vector("q_start", q_start, robot.nq, where)
    qd = np.zeros(robot.nq) if start_velocity is None else as_vector(
        "start_velocity", start_velocity, robot.nq, where)
    qdd = np.zeros(robot.nq)
    jerk = optimizer.model == "jerk"
    states, times, iterations, statuses = [(q, qd, qdd)], [], [], []
    plan, started, clock = None, 0.0, [0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolveWarning)
        for step in range(steps):
            target = goal(step) if callable(goal) else goal
            begin = time.perf_counter()
            new = optimizer.solve(q, target, duration, start_velocity=qd,
                                  start_acceleration=qdd if jerk else None, warm_start=plan,
                                  shift=None if plan is None else started)
            times.append(time.perf_counter() - begin)
            iterations.append(sum(a[2] for a in new.attempts))
            statuses.append(new.status)
            if new.converged:
                plan, started = new, 0.0
            elif plan is None:
                break
            dt = period or plan.t[1] - plan.t[0]
            started += dt
            q, qd, qdd = (x[0] for x in plan.sample([started]))
            q = np.clip(q, limits.lower, limits.upper)   # (rounding at a limit)
            qd = np.clip(qd, -limits.velocity, limits.velocity)
            qdd = np.clip(qdd, -limits.acceleration, limits.acceleration)
            states.append((q, qd, qdd))
            clock.append(clock[-1] + dt)
    failed = sum(s != Status.CONVERGED for s in statuses)
    if failed:
        warnings.warn(f"{where}: {failed} of {len(statuses)} re-solves did not converge (the "
                      "last plan kept running); see the log's statuses.", SolveWarning,
                      stacklevel=2)
    q_all, qd_all, qdd_all = (np.array([s[i] for s in states]) for i in range(3))
    return RecedingLog(np.array(clock), q_all, qd_all, qdd_all, np.array(times),
                       np.array(iterations), statuses, plan)
