"""A whole closed loop of differential IK: tick, integrate, log — `servo`.

Each tick the targets are updated (a callable of the time), the controller returns q̇ and q
advances by q̇·dt (the ideal velocity-controlled robot). With fixed targets the whole loop is
one call of C (`VelocityController.loop_in_c`); with a targets callable it runs in Python.
The log holds q, q̇, the goal error before each tick and each tick's status, for checks and
plots.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_vector, sample_count
from optarm.errors import InputError
from optarm.ik.velocity.controller import TICK_STATUSES, VelocityController

__all__ = ["ServoLog", "servo"]

_WHERE = "ik.servo"


@dataclass(frozen=True)
class ServoLog:
    """The record of a closed loop.

    Attributes:
        t: (N + 1,) times [s]; q: (N + 1, nq) joint positions (q[0] the start).
        qd: (N, nq) the velocity of each tick.
        error: (N + 1,) the tasks' goal-error norm at each q (the last one after the loop).
        status: (N,) each tick's status (an index into `TICK_STATUSES`).
        run_time: wall time of the loop [s].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    error: np.ndarray
    status: np.ndarray
    run_time: float = field(default=0.0)

    @property
    def final_error(self) -> float:
        """The goal error at the end."""
        return float(self.error[-1])

    def statuses(self) -> dict[str, int]:
        """How many ticks ended with each status."""
        return {name: int(np.sum(self.status == k)) for k, name in enumerate(TICK_STATUSES)
                if np.any(self.status == k)}


def servo(controller: VelocityController, q0: ArrayLike, duration: float,
          targets: Callable[[float], Sequence | None] | None = None) -> ServoLog:
    """Run `controller` in closed loop from q0 for `duration` seconds (one tick per dt).

    Args:
        controller: the `VelocityController` (its dt is the tick).
        q0: (nq,) the start.
        duration: [s] (> 0): round(duration / dt) ticks.
        targets: None (the tasks keep their targets), or a callable of the time t [s]
            returning one new target per task (None to keep one), called before each tick.

    Returns:
        A `ServoLog`: times, joint positions and velocities, goal errors and tick statuses
        (the whole loop runs in C when the targets are fixed and the C tick is there).

    Raises:
        InputError: q0 not (nq,) finite numbers, a duration <= 0 or too many ticks, targets
            that are not callable or return the wrong count.
    """
    if not isinstance(controller, VelocityController):
        raise InputError(f"The 'controller' of {_WHERE} must be an ik.VelocityController. "
                         f"Got {controller!r}.")
    if targets is not None and not callable(targets):
        raise InputError(f"The 'targets' of {_WHERE} must be a callable of the time or None. "
                         f"Got {targets!r}.")
    robot, dt = controller.robot, controller.dt
    q = as_vector("q0", q0, robot.nq, _WHERE)
    duration = as_float("duration", duration, _WHERE, 0.0, strict=True)
    ticks = sample_count(duration, dt, _WHERE)
    code = {name: k for k, name in enumerate(TICK_STATUSES)}
    t = np.arange(ticks + 1) * dt
    qs, qds = np.empty((ticks + 1, robot.nq)), np.empty((ticks, robot.nq))
    errors, status = np.empty(ticks + 1), np.empty(ticks, dtype=np.int8)
    tasks = controller.tasks
    controller.reset()
    start = time.perf_counter()
    if targets is None:   # fixed targets: the whole loop in C when it is there
        out = controller.loop_in_c(q, ticks)
        if out is not None:
            qs, qds, errors, codes = out
            return ServoLog(t, qs, qds, errors, codes.astype(np.int8),
                            time.perf_counter() - start)
    qs[0] = q
    for k in range(ticks):
        if targets is not None:
            _assign(tasks, targets(float(t[k])))
        qd = controller.step(q)
        info = controller.info
        q = q + qd * dt
        qs[k + 1], qds[k], errors[k], status[k] = q, qd, info.error, code[info.status]
    run_time = time.perf_counter() - start
    errors[ticks] = controller.end_error(q)
    return ServoLog(t, qs, qds, errors, status, run_time)


def _assign(tasks: Sequence, new: Sequence | None) -> None:
    if new is None:
        return
    if isinstance(new, str | bytes) or not isinstance(new, Sequence):
        raise InputError(f"The targets callable of {_WHERE} must return a list of one target "
                         f"per task ({len(tasks)}, None to keep one). Got {new!r}.")
    if len(new) != len(tasks):
        raise InputError(f"The targets callable of {_WHERE} must return one target per task "
                         f"({len(tasks)}, None to keep one). Got {len(new)}.")
    for task, target in zip(tasks, new, strict=True):
        if target is not None:
            task.target = target
