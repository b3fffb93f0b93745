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
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_int, as_vector
from optarm.errors import InputError, SolveWarning
from optarm.ik import Task
from optarm.robot import as_robot
from optarm.status import Status
from optarm.trajectory.optimizer import Optimizer
from optarm.trajectory.outcome import violation
from optarm.trajectory.result import Trajectory

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["RecedingLog", "receding_horizon"]


@dataclass
class RecedingLog:
    """The record of a model-predictive loop.

    Attributes:
        t: (S + 1,) times of the executed states [s].
        q, qd, qdd: (S + 1, nq) the executed states (the start, then one per re-solve).
        solve_times: (S,) wall time of each re-solve, Python included [s].
        iterations: (S,) solver iterations of each re-solve (all attempts).
        statuses: (S,) each re-solve's status ("converged"; "ok": an accepted real-time
            iteration); a failed one keeps the last plan running.
        plan: the last usable plan.
        plans: (S,) the plan executed during each control period (the last usable one).
        periods: (S,) where each period started in its plan [s] (0 after a usable re-solve;
            later when a failed re-solve kept an older plan running).
        robot: the robot's name.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    solve_times: np.ndarray
    iterations: np.ndarray
    statuses: list[str] = field(default_factory=list)
    plan: Trajectory | None = None
    plans: list[Trajectory] = field(default_factory=list)
    periods: np.ndarray = field(default_factory=lambda: np.zeros(0))
    robot: str = ""

    def largest_violation(self, robot: Robot, samples: int = 20) -> float:
        """The largest limit violation of the executed motion, on a dense resampling.

        Each executed period of each plan is sampled at `samples` instants (its ends
        included); q, q̇, q̈ against the plan's limits and the torques RNEA(q, q̇, q̈) against
        its effort limits, relative to the limit where it is above 1 (`outcome.violation`).

        Args:
            robot: the loop's robot (for the torques).
            samples: instants per period (>= 2).

        Returns:
            0 when every sampled instant is within every limit.
        """
        where = "RecedingLog.largest_violation"
        robot = as_robot(robot, where)
        samples = as_int("samples", samples, where, 2)
        if samples > 10_000:
            raise InputError(f"The 'samples' of {where} must be <= 10000. Got {samples}.")
        if self.robot and robot.name != self.robot:
            raise InputError(f"{where} was given {robot.name!r}; the loop ran {self.robot!r}.")
        worst = 0.0
        for plan, begin, dt in zip(self.plans, self.periods, np.diff(self.t), strict=False):
            q, qd, qdd = plan.sample(np.linspace(begin, begin + dt, samples))
            limits = plan.limits
            tau = robot.batch("rnea", q, qd, qdd)
            for values, lo, hi in ((q, limits.lower, limits.upper),
                                   (qd, -limits.velocity, limits.velocity),
                                   (qdd, -limits.acceleration, limits.acceleration),
                                   (tau, -limits.effort, limits.effort)):
                worst = max(worst, violation(values.ravel(), np.tile(lo, samples),
                                             np.tile(hi, samples)))
        return worst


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
        The `RecedingLog`. Failed re-solves keep the last usable plan running (status
        recorded, one `SolveWarning` at the end); the loop stops when no plan was ever usable.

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
    states, times, iterations, statuses, executed = [(q, qd, qdd)], [], [], [], []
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
            if new.usable:
                plan, started = new, 0.0
            elif plan is None:
                break
            dt = period or plan.t[1] - plan.t[0]
            executed.append((plan, started))
            started += dt
            q, qd, qdd = (x[0] for x in plan.sample([started]))
            q = np.clip(q, limits.lower, limits.upper)   # (rounding at a limit)
            qd = np.clip(qd, -limits.velocity, limits.velocity)
            qdd = np.clip(qdd, -limits.acceleration, limits.acceleration)
            states.append((q, qd, qdd))
            clock.append(clock[-1] + dt)
    failed = sum(s not in (Status.CONVERGED, Status.OK) for s in statuses)
    if failed:
        warnings.warn(f"{where}: {failed} of {len(statuses)} re-solves did not converge (the "
                      "last plan kept running); see the log's statuses.", SolveWarning,
                      stacklevel=2)
    q_all, qd_all, qdd_all = (np.array([s[i] for s in states]) for i in range(3))
    return RecedingLog(np.array(clock), q_all, qd_all, qdd_all, np.array(times),
                       np.array(iterations), statuses, plan, [p for p, _ in executed],
                       np.array([s for _, s in executed]), robot.name)
