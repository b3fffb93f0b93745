"""Seeded random configurations within joint limits (one sampler for the whole library)."""

from __future__ import annotations

import numpy as np

__all__ = ["random_configuration", "UNBOUNDED_RANGE"]

UNBOUNDED_RANGE = np.pi
"""An unbounded joint is drawn in [−UNBOUNDED_RANGE, UNBOUNDED_RANGE) (a full turn)."""


def random_configuration(rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray,
                         size: int | None = None) -> np.ndarray:
    """Uniform random configuration(s) within [lower, upper].

    A joint without limits is drawn over a full turn, [−π, π); one with a single finite limit
    over the full turn next to it.

    Args:
        rng: the seeded generator.
        lower: (nq,) lower limits; ±inf allowed.
        upper: (nq,) upper limits; ±inf allowed.
        size: None for one (nq,) configuration, else N for an (N, nq) array.

    Returns:
        (nq,) or (N, nq) joint positions [rad, m].
    """
    span = 2 * UNBOUNDED_RANGE
    lo = np.where(np.isfinite(lower), lower,
                  np.where(np.isfinite(upper), upper - span, -UNBOUNDED_RANGE))
    hi = np.where(np.isfinite(upper), upper, lo + span)
    u = rng.random(lo.shape if size is None else (size, len(lo)))
    with np.errstate(over="ignore", invalid="ignore"):
        width = hi - lo
        q = lo + width * u   # (what rng.uniform(lo, hi) draws, number for number)
    huge = ~np.isfinite(width)   # limits like ±1e308: their difference overflows
    return np.where(huge, lo * (1 - u) + hi * u, q) if huge.any() else q
