"""The collision matrix's rules: which self pairs a `CollisionModel` leaves out, by sampling.

See `optarm.collision.model` for the rules ("default", "always", "fixed", "never").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Sampling"]


@dataclass(frozen=True)
class Sampling:
    """The collision matrix's rules (the module docstring): which self pairs to leave out."""

    touching: float
    samples: int
    near: float
    seed: int
    always: float = 0.95   # the share of samples closer than `touching` that makes "always"

    def sample(self, probe: ca.Function, robot: Robot) -> tuple[np.ndarray, np.ndarray | None]:
        """`probe` (q -> (R,) distances) at q = 0 (R,) and at the samples (R, samples).

        The samples' distances are None with no samples.
        """
        at_zero = np.asarray(probe(np.zeros(robot.nq))).ravel()
        if self.samples == 0:
            return at_zero, None
        low = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
        high = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
        rng = np.random.default_rng(self.seed)
        q = rng.uniform(low, high, (self.samples, robot.nq))
        return at_zero, np.asarray(probe.map(self.samples)(q.T)).reshape(len(at_zero),
                                                                         self.samples)

    def reasons(self, at_zero: np.ndarray, d: np.ndarray | None) -> list[str | None]:
        """Why each candidate pair is left out (None: kept).

        Its distance at q = 0 (P,) and at the samples (P, samples) or None decide.
        """
        reasons: list[str | None] = [None if x > self.touching else "default" for x in at_zero]
        if d is None:
            return reasons
        for k, row in enumerate(d):
            if reasons[k] is not None:
                continue
            if np.mean(row < self.touching) >= self.always:
                reasons[k] = "always"
            elif row.max() - row.min() < self.touching:
                reasons[k] = "fixed"
            elif row.min() > self.near:
                reasons[k] = "never"
        return reasons
