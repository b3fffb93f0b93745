"""Restarts of the constrained IK methods: attempts from seeded random guesses within limits."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from optarm.ik.limits import clip_guess
from optarm.ik.result import IKResult
from optarm.robot import random_configuration

if TYPE_CHECKING:
    from optarm.ik.options import ConstrainedOptions
    from optarm.robot import Robot

__all__ = ["Attempt", "with_restarts", "solve_with_restarts", "RESTARTS"]

RESTARTS = 5
"""Default number of restarts from random guesses when a constrained solve fails."""


@dataclass
class Attempt:
    """One constrained solve from one guess."""

    q: np.ndarray
    error: float
    status: str          # "converged", "local_minimum", "max_iter", "solver_failed", ...
    iterations: int
    errors: list
    gradients: list


def with_restarts(attempt: Callable[[np.ndarray], Attempt], q0: np.ndarray,
                  lower: np.ndarray, upper: np.ndarray, restarts: int,
                  time_budget: float | None, seed: int) -> tuple[Attempt, int, int]:
    """Run `attempt` from q0, then from seeded random guesses until one converges.

    The guesses are `random_configuration(np.random.default_rng(seed), lower, upper)` drawn in
    turn. Stops at the first converged attempt, after `restarts` restarts, or once
    `time_budget` seconds have passed. Returns (the best attempt: converged, else least error;
    restarts used; total iterations).
    """
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    best = attempt(q0)
    total = best.iterations
    used = 0
    while (best.status != "converged" and used < restarts
           and (time_budget is None or time.perf_counter() - start < time_budget)):
        used += 1
        trial = attempt(random_configuration(rng, lower, upper))
        total += trial.iterations
        if trial.status == "converged" or trial.error < best.error:
            best = trial
    return best, used, total


def solve_with_restarts(robot: Robot, attempt: Callable[[np.ndarray], Attempt],
                        q_init: np.ndarray, options: ConstrainedOptions, method: str,
                        start: float) -> IKResult:
    """The `IKResult` of a constrained method: an attempt from the clipped guess, restarts.

    Restarts as `with_restarts`; `start` is the solve's perf_counter start time.
    """
    q0 = clip_guess(robot, q_init, options.lower, options.upper, "ik.solve")
    best, used, total = with_restarts(attempt, q0, options.lower, options.upper,
                                      options.restarts, options.time_budget, options.seed)
    return IKResult(q=best.q, converged=best.status == "converged", status=best.status,
                    iterations=total, error=best.error, errors=np.array(best.errors),
                    gradients=np.array(best.gradients),
                    solve_time=time.perf_counter() - start, method=method, restarts=used)
