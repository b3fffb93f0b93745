"""The joint tree as optarm reads it from a URDF: moving joints, their bodies, named frames.

Plain frozen dataclasses of NumPy data; the symbolic model (`kinematics`, `dynamics`) is built
from them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Joint", "Mimic", "Body", "Frame"]


@dataclass(frozen=True)
class Mimic:
    """A joint that follows another (URDF ``<mimic>``): θ = multiplier · θ_joint + offset.

    Attributes:
        joint: name of the joint it follows (an independent one).
        multiplier: [rad/rad, m/m, or mixed for a rack and pinion].
        offset: [rad or m].
    """

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Joint:
    """One moving joint of the tree.

    Attributes:
        name: URDF joint name.
        kind: "revolute", "continuous" or "prismatic".
        parent: index of the parent joint in the tree, -1 for the fixed base.
        rotation: (3, 3) rotation of the joint frame in the parent joint's frame (at q = 0).
        translation: (3,) origin of the joint frame in the parent joint's frame [m].
        axis: (3,) unit axis in the joint frame.
        lower, upper: position limits [rad or m] (infinite for continuous joints).
        velocity_limit: [rad/s or m/s]; effort_limit: [N·m or N].
        mimic: for a joint that follows another, how; None for an independent joint (one
            coordinate of q). A mimic joint's own limits are not imposed (as in Pinocchio).
    """

    name: str
    kind: str
    parent: int
    rotation: np.ndarray
    translation: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    velocity_limit: float
    effort_limit: float
    mimic: Mimic | None = None


@dataclass(frozen=True)
class Body:
    """The rigid body moved by a joint (fixed children lumped in).

    Attributes:
        mass: [kg].
        com: (3,) centre of mass in the joint frame [m].
        inertia: (3, 3) rotational inertia about the centre of mass, joint-frame axes [kg·m²].
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Frame:
    """A named frame attached to a joint (or to the base when `joint` is -1)."""

    name: str
    joint: int
    rotation: np.ndarray
    translation: np.ndarray
