"""The obstacles of a collision model: spheres, capsules, half-spaces and boxes, in the world.

Each has a parameter vector (`parameters()`), the numbers the compiled distance function takes,
so moving an obstacle changes numbers, not code.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from optarm._validate import as_float, as_vector
from optarm.errors import InputError

__all__ = ["Sphere", "Capsule", "Plane", "Box", "Obstacle", "SIZES", "checked_obstacles"]


@dataclasses.dataclass(frozen=True)
class Sphere:
    """A ball: center (3,) [m], radius [m]."""

    center: np.ndarray
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "center", as_vector("center", self.center, 3, "collision.Sphere"))
        object.__setattr__(self, "radius", as_float("radius", self.radius, "collision.Sphere", 0))

    def parameters(self) -> np.ndarray:
        """(4,) center, radius."""
        return np.r_[self.center, self.radius]


@dataclasses.dataclass(frozen=True)
class Capsule:
    """A segment [a, b] (3,) [m] swept by a ball of `radius` [m]."""

    a: np.ndarray
    b: np.ndarray
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "a", as_vector("a", self.a, 3, "collision.Capsule"))
        object.__setattr__(self, "b", as_vector("b", self.b, 3, "collision.Capsule"))
        object.__setattr__(self, "radius", as_float("radius", self.radius, "collision.Capsule",
                                                    0))

    def parameters(self) -> np.ndarray:
        """(7,) a, b, radius."""
        return np.r_[self.a, self.b, self.radius]


@dataclasses.dataclass(frozen=True)
class Plane:
    """The plane n·x = offset; the half-space n·x >= offset is free (n is normalised)."""

    normal: np.ndarray
    offset: float = 0.0

    def __post_init__(self):
        n = as_vector("normal", self.normal, 3, "collision.Plane")
        length = float(np.linalg.norm(n))
        if length < 1e-9:
            raise InputError("The 'normal' of collision.Plane must not be zero.")
        object.__setattr__(self, "normal", n / length)
        object.__setattr__(self, "offset", as_float("offset", self.offset, "collision.Plane"))

    def parameters(self) -> np.ndarray:
        """(4,) normal, offset."""
        return np.r_[self.normal, self.offset]


@dataclasses.dataclass(frozen=True)
class Box:
    """A box: `size` (3,) its full extents [m] along its own axes, placed by `pose`.

    `pose` (4, 4): its centre and orientation in the world (default the identity). The
    distance of a link's capsule to it is exact outside (`symbolic.collision.segment_box`).
    """

    size: np.ndarray
    pose: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        size = as_vector("size", self.size, 3, "collision.Box")
        if (size <= 0).any():
            raise InputError(f"The 'size' of collision.Box must be 3 positive lengths [m]. Got "
                             f"{size.tolist()}.")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "pose", _rigid(self.pose, "collision.Box"))

    def parameters(self) -> np.ndarray:
        """(15,) centre (3), rotation (9, row by row), half sizes (3)."""
        return np.r_[self.pose[:3, 3], self.pose[:3, :3].ravel(), self.size / 2]


def _rigid(pose, where: str) -> np.ndarray:
    try:
        T = np.array(pose, dtype=float)
    except (TypeError, ValueError):
        T = None
    if T is None or T.shape != (4, 4) or not np.isfinite(T).all():
        got = type(pose).__name__ if T is None else (f"shape {T.shape}" if T.shape != (4, 4)
                                                     else "non-finite entries")
        raise InputError(f"The 'pose' of {where} must be a finite (4, 4) homogeneous transform. "
                         f"Got {got}.")
    R = T[:3, :3]
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or abs(np.linalg.det(R) - 1) > 1e-6 or \
            not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise InputError(f"The 'pose' of {where} must be a rigid transform: a rotation "
                         "(orthonormal, det +1) and a last row [0, 0, 0, 1]. Got det "
                         f"{np.linalg.det(R):.3g} and last row {T[3].tolist()}.")
    return T


Obstacle = Sphere | Capsule | Plane | Box
SIZES = {Sphere: 4, Capsule: 7, Plane: 4, Box: 15}
"""Parameters of each kind of obstacle."""




def checked_obstacles(obstacles) -> tuple[Obstacle, ...]:
    """`obstacles` as a tuple, each checked to be a Sphere, Capsule, Plane or Box."""
    try:
        out = tuple(obstacles)
    except TypeError:
        raise InputError("The 'obstacles' of collision.CollisionModel must be a list of "
                         f"collision.Sphere, Capsule, Plane or Box. Got {obstacles!r}.") from None
    for i, o in enumerate(out):
        if not isinstance(o, Sphere | Capsule | Plane | Box):
            raise InputError(f"Obstacle {i} of collision.CollisionModel must be a "
                             f"collision.Sphere, Capsule, Plane or Box. Got "
                             f"{type(o).__name__}.")
    return out
