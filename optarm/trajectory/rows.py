"""The constraint groups of a trajectory NLP: each owns its rows' bounds.

`optarm.trajectory.transcription` builds each group's rows with the stage and the last knot
(kind and count, in their order); `group_bounds` gives their bounds from the limits and the
clearance at solve time, and the equalities are the groups bounded to zero.
"""

from __future__ import annotations

import numpy as np

from optarm.trajectory.limits import TrajectoryLimits

__all__ = ["GROUPS", "EQUALITIES", "group_bounds"]

GROUPS = ("dynamics", "position", "velocity", "effort", "goal", "clearance")
EQUALITIES = ("dynamics", "goal")
"""The constraint groups, each owning its rows and their bounds (`group_bounds`): shooting
continuity and the goal error are equalities; hull points of position and velocity within
their limits, torques within the effort limits, distances at least the clearance."""


def group_bounds(kind: str, size: int, limits: TrajectoryLimits,
                 min_distance: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) (size,) bounds of `size` rows of the group `kind`.

    Per-joint groups ("position", "velocity", "effort") are whole multiples of nq rows.
    """
    nq = len(limits.lower)
    if kind in EQUALITIES:
        return np.zeros(size), np.zeros(size)
    if kind == "clearance":
        return np.full(size, float(min_distance)), np.full(size, np.inf)
    low, high = {"position": (limits.lower, limits.upper),
                 "velocity": (-limits.velocity, limits.velocity),
                 "effort": (-limits.effort, limits.effort)}[kind]
    return np.tile(low, size // nq), np.tile(high, size // nq)
