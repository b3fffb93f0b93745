"""Every IK branch in closed form, for chains whose axes decompose (issue 33).

`decomposition(robot)` says which class a frame's chain (`chains`) falls in (or why none),
from the joint screws of the symbolic model (`decompose`); `all_solutions(robot, T)` returns
every branch of a pose by the Paden–Kahan subproblems (`all_solutions_batch`: of many poses
at once), in generated C (`export`: also ``codegen.generate(robot, ("ik_all",), ...)``) or,
without a compiler, in NumPy (`subproblems`, `branches`, `solutions`).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from optarm.ik.analytic.api import all_solutions, all_solutions_batch
from optarm.ik.analytic.chains import Decomposition, chain
from optarm.ik.analytic.decompose import decompose
from optarm.ik.analytic.records import AnalyticBatch, AnalyticSolutions
from optarm.ik.analytic.solutions import RESIDUAL

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["all_solutions", "all_solutions_batch", "AnalyticSolutions", "AnalyticBatch",
           "decomposition", "Decomposition", "RESIDUAL"]


_TRIAL_VALUES = (0.0, 0.7, -1.3)
"""A held joint is proposed when the rest decomposes at each of these values [rad] (a joint
between the solved ones may leave a chain that decomposes at 0 only: the Panda's joint 5)."""


def decomposition(robot: Robot, frame: str | None = None,
                  free: dict[str, float] | None = None) -> Decomposition:
    """The closed-form class of a frame's chain, or why it has none (never raises for that).

    Args:
        robot: the robot.
        frame: the frame (None: the ee frame).
        free: {joint name: value [rad]} of joints held (a 7-joint arm's redundant joint).

    Returns:
        A `Decomposition`; ``str()`` of it reads e.g. "analytic: three parallel axes (2, 3, 4;
        axes 5 and 6 meet); up to 8 solutions" or "not decomposable: axes 4 and 5 neither
        intersect nor are parallel (0.012 m apart) ...".

    Raises:
        FrameNotFound: no such frame; InputError: a bad free joint.
    """
    c = chain(robot, frame, free)
    found = decompose(c)
    if found.kind is None and len(c.coordinates) == 7:   # which joint to hold, if any
        held = [name for name in c.names if all(
            decompose(chain(robot, frame, {**(free or {}), name: value})).kind
            for value in _TRIAL_VALUES)]
        hint = (f"hold one of {held} (free={{name: value}})" if held else
                "holding any one of them leaves a chain that does not decompose either")
        found = dataclasses.replace(found, reason=found.reason.split(" (hold")[0] + "; "
                                    + hint)
    return found
