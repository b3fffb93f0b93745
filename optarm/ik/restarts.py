"""Restarts of the constrained IK methods: attempts from seeded random guesses within limits."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from optarm.ik.limits import clip_guess
from optarm.ik.problem import CONSTRAINT_TOLERANCE, Lowered
from optarm.ik.result import IKResult

if TYPE_CHECKING:
    from optarm.ik.options import ConstrainedOptions
    from optarm.robot import Robot

__all__ = ["clear", "CLEARANCE_TOL", "Attempt", "with_restarts", "solve_with_restarts",
           "RESTARTS", "restart_guesses", "RestartGuesses", "polished", "FATAL"]

RESTARTS = 5
"""Default number of restarts from random guesses when a constrained solve fails."""


_MASK = (1 << 64) - 1


class RestartGuesses:
    """The restart guesses of every constrained method: SplitMix64 seeded with `seed`.

    Guess k is, joint by joint, ``lo + (hi − lo)·u`` with u the generator's next number (its
    top 53 bits over 2⁵³) and [lo, hi] the limits (an unbounded side spans a full turn
    next to the other, or [−π, π)). The C solvers (`optarm.ik.solvers.native`) draw the same
    sequence, so a seed gives the same restarts in C and in Python.
    """

    def __init__(self, seed: int, lower: np.ndarray, upper: np.ndarray):
        self.state = int(seed) & _MASK
        self.lo = np.where(np.isfinite(lower), lower,
                           np.where(np.isfinite(upper), upper - 2 * np.pi, -np.pi))
        self.hi = np.where(np.isfinite(upper), upper, self.lo + 2 * np.pi)

    def uniform(self) -> float:
        """The next number in [0, 1)."""
        self.state = (self.state + 0x9E3779B97F4A7C15) & _MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
        z ^= z >> 31
        return (z >> 11) * 2.0**-53

    def next(self) -> np.ndarray:
        """The next guess (nq,)."""
        return np.array([lo + (hi - lo) * self.uniform() for lo, hi in
                         zip(self.lo, self.hi, strict=True)])


def restart_guesses(seed: int, lower: np.ndarray, upper: np.ndarray, count: int) -> np.ndarray:
    """The first `count` restart guesses (count, nq) for `seed` (see `RestartGuesses`)."""
    guesses = RestartGuesses(seed, lower, upper)
    return np.array([guesses.next() for _ in range(count)]).reshape(count, len(guesses.lo))


@dataclass
class Attempt:
    """One constrained solve from one guess (q: the active joints)."""

    q: np.ndarray
    error: float
    status: str          # "converged", "local_minimum", "max_iter", "solver_failed", ...
    iterations: int
    errors: list
    gradients: list
    violation: float = 0.0
    rows: np.ndarray | None = None

    @property
    def excess(self) -> float:
        """The constraint violation beyond `CONSTRAINT_TOLERANCE` (0 when within)."""
        return self.violation if self.violation > CONSTRAINT_TOLERANCE else 0.0

    def better_than(self, other: Attempt) -> bool:
        """Converged, else less violation beyond the tolerance, then less error (as in C)."""
        return self.status == "converged" or self.excess < other.excess or (
            self.excess == other.excess and self.error < other.error)


FATAL = ("diverged", "solver_failed")
"""Statuses after which an attempt stops (no polishing stage)."""


def polished(attempt_with: Callable[[np.ndarray], Callable[[np.ndarray], Attempt]],
             lowered: Lowered, parameters: np.ndarray,
             polish_with: Callable[[np.ndarray], Callable[[np.ndarray], Attempt]] | None = None,
             ) -> Callable[[np.ndarray], Attempt]:
    """The attempt of a problem, in two stages when it has secondary tasks (`Lowered.polish`).

    `attempt_with(parameters)` is a method's attempt for a parameter vector (it may bind shared
    evaluators: it is called again for each stage). Without secondary tasks it is that attempt;
    with them, each attempt runs the weighted problem, then the problem without them from where
    it stopped: its status, q and rows are the second stage's, its iterations and logs both
    stages' (as the C solvers do). `polish_with` (default `attempt_with`) makes the second
    stage's attempt.
    """
    if not lowered.polish:
        return attempt_with(parameters)
    primary = lowered.primary(parameters)

    def attempt(guess: np.ndarray) -> Attempt:
        weighted = attempt_with(parameters)(guess)
        if weighted.status in FATAL:
            return weighted
        out = (polish_with or attempt_with)(primary)(weighted.q)
        out.iterations += weighted.iterations
        out.errors = [*weighted.errors, *out.errors]
        out.gradients = [*weighted.gradients, *out.gradients]
        return out
    return attempt


def with_restarts(attempt: Callable[[np.ndarray], Attempt], q0: np.ndarray,
                  lower: np.ndarray, upper: np.ndarray, restarts: int,
                  time_budget: float | None, seed: int) -> tuple[Attempt, int, int]:
    """Run `attempt` from q0, then from seeded random guesses until one converges.

    The guesses are those of `RestartGuesses(seed, lower, upper)`, in turn. Stops at the
    first converged attempt, after `restarts` restarts, or once `time_budget` seconds have
    passed. Returns (the best attempt (`Attempt.better_than`); restarts used; total
    iterations).
    """
    start = time.perf_counter()
    guesses = RestartGuesses(seed, lower, upper)
    best = attempt(q0)
    total = best.iterations
    used = 0
    while (best.status != "converged" and used < restarts
           and (time_budget is None or time.perf_counter() - start < time_budget)):
        used += 1
        trial = attempt(guesses.next())
        total += trial.iterations
        if trial.better_than(best):
            best = trial
    return best, used, total


CLEARANCE_TOL = 1e-6
"""How far inside min_distance a converged q may be [m] (the solvers' constraint tolerance)."""


def clear(collision, q: np.ndarray, min_distance: float) -> bool:
    """Whether every distance of the collision model at q is >= min_distance − CLEARANCE_TOL."""
    distances = collision.distances(q)
    return bool(distances.size == 0 or distances.min() >= min_distance - CLEARANCE_TOL)


def solve_with_restarts(robot: Robot, lowered: Lowered, attempt: Callable[[np.ndarray], Attempt],
                        q_init: np.ndarray, options: ConstrainedOptions, method: str,
                        start: float) -> IKResult:
    """The `IKResult` of a constrained method: an attempt from the clipped guess, restarts.

    Attempts work on the problem's active joints (the others keep the clipped guess);
    restarts as `with_restarts`; `start` is the solve's perf_counter start time. A result
    whose constraints are violated beyond `CONSTRAINT_TOLERANCE` is "infeasible".
    """
    q0 = clip_guess(robot, q_init, options.lower, options.upper, "ik.solve")
    active = list(lowered.active)
    best, used, total = with_restarts(attempt, q0[active], options.lower[active],
                                      options.upper[active], options.restarts,
                                      options.time_budget, options.seed)
    q = q0.copy()
    q[active] = best.q
    return IKResult(q=q, converged=best.status == "converged", status=best.status,
                    iterations=total, error=best.error, errors=np.array(best.errors),
                    gradients=np.array(best.gradients),
                    solve_time=time.perf_counter() - start, method=method, restarts=used,
                    rows=best.rows, problem=lowered)
