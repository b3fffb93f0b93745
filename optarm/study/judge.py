"""How a study judges one sample: the pose error in the target's frame, the limits, the reason.

Every solver is judged by these functions, the same way (`failure`): the largest component of
the error twist in the target's frame below the study's tolerance (`pose_errors`, TRAC-IK's
own test), the joint limits with one float32 ulp of slack (`within_limits`), the budget.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from optarm.ik.analytic import all_solutions
from optarm.ik.analytic.api import decomposed
from optarm.ik.seeding import nearest_equivalents

if TYPE_CHECKING:
    from optarm.robot import Robot
    from optarm.study.config import Study

__all__ = ["pose_errors", "within_limits", "failure", "branch_reached", "LIMIT_SLACK",
           "ON_BRANCH", "UNAMBIGUOUS"]


def pose_errors(T_reached: np.ndarray, T_target: np.ndarray,
                tolerance: np.ndarray | None = None) -> tuple[float, float]:
    """The largest position [m] and rotation [rad] component of the pose error, target frame.

    The error twist expressed in the target's frame, (R_dᵀ(p − p_d), log3(R_dᵀR)): KDL's
    ``diffRelative(target, reached)``, the test TRAC-IK's solvers stop on (each component
    below epsilon). Its rotation part has the norm of the world-frame log3(R R_dᵀ), not its
    components, so a per-axis test must pick a frame: this one judges every solver as TRAC-IK
    judges itself.

    Args:
        T_reached: (4, 4) the pose reached.
        T_target: (4, 4) the target pose.
        tolerance: (6,) per-row tolerances (that of `ik.Pose`): each component counts beyond
            its tolerance only (inf: not at all).
    """
    R_d = T_target[:3, :3]
    rows = np.abs(np.r_[R_d.T @ (T_reached[:3, 3] - T_target[:3, 3]),
                        pin.log3(R_d.T @ T_reached[:3, :3])])
    if tolerance is not None:
        rows = np.maximum(rows - tolerance, 0.0)
    return float(rows[:3].max()), float(rows[3:].max())


def failure(position: float, orientation: float, inside: bool, elapsed: float, study: Study,
            message: str = "", collided: bool = False) -> str:
    """The failure reason of one sample (one of `report.FAILURES`), or "" for a success.

    `collided`: the solution is closer than a study's clearance to a collision.
    """
    if message:
        return "error"
    if not (position < study.tolerance and orientation < study.tolerance):
        return "budget" if elapsed >= study.time_budget else "tolerance"
    if not inside:
        return "limits"
    return "collision" if collided else ""


LIMIT_SLACK = 2.0**-23
"""Limits are judged with a slack of this times ``|limit|`` (one float32 ulp) plus 1e-12, the same
for every method: KDL (under TRAC-IK) keeps URDF limits as float32, and a solution on a bound
is not charged a failure for that rounding."""


def within_limits(robot: Robot, q: np.ndarray) -> bool:
    """Whether q is within the robot's limits, up to `LIMIT_SLACK`."""
    lower = robot.lower - (np.abs(robot.lower) * LIMIT_SLACK + 1e-12)
    upper = robot.upper + (np.abs(robot.upper) * LIMIT_SLACK + 1e-12)
    return bool((q >= lower).all() and (q <= upper).all())


ON_BRANCH = 1e-4
"""A solution lies on an analytic branch when every joint is within this [rad] of it (modulo
2π): the study's pose tolerances leave joint errors far below it away from singularities."""

UNAMBIGUOUS = 0.25
"""Near a singularity (two branches close, a pose error that allows larger joint errors): a
solution lies on the branch it is nearest when it is within this fraction of its distance to
the next one."""


def branch_reached(robot: Robot, q: np.ndarray, seed: np.ndarray, T_target: np.ndarray) -> str:
    """Whether a solution is the closed-form branch nearest the seed.

    The branches of the target (`ik.all_solutions` of the ee frame), each as its
    2π-equivalent inside the limits nearest the seed: "nearest" when q lies on
    (`ON_BRANCH`, `UNAMBIGUOUS`) the one nearest the seed, "other" when on another, "" when
    the chain does not decompose, no branch is inside the limits, or q lies on none (not a
    solution, or between two branches near a singularity).

    Args:
        robot: the robot.
        q: (nq,) a solution.
        seed: (nq,) the guess it was solved from.
        T_target: (4, 4) the ee frame's target.
    """
    if decomposed(robot, robot.ee_frame)[1].kind is None:
        return ""
    branches = all_solutions(robot, T_target).q
    if not len(branches):
        return ""
    anywhere = np.full(robot.nq, np.inf)
    to_q, _ = nearest_equivalents(robot, branches, np.broadcast_to(q, branches.shape),
                                  -anywhere, anywhere)
    gaps = np.abs(to_q - q).max(axis=1)
    order = np.argsort(gaps)
    mine = int(order[0])
    second = float(gaps[order[1]]) if len(gaps) > 1 else math.inf
    to_seed, inside = nearest_equivalents(robot, branches, np.broadcast_to(seed, branches.shape),
                                          robot.lower, robot.upper)
    if not (gaps[mine] <= ON_BRANCH or gaps[mine] <= UNAMBIGUOUS * second) or not inside.any():
        return ""
    distance = np.where(inside, np.linalg.norm(to_seed - seed, axis=1), np.inf)
    return "nearest" if mine == int(np.argmin(distance)) else "other"
