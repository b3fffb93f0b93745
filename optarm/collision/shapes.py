"""The obstacles of a collision model: spheres, capsules and half-spaces, in the world frame.

Each has a parameter vector (`parameters()`), the numbers the compiled distance function takes,
so moving an obstacle changes numbers, not code.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from optarm._validate import as_float, as_vector
from optarm.errors import InputError

__all__ = ["Sphere", "Capsule", "Plane", "Obstacle", "SIZES", "checked_obstacles"]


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


Obstacle = Sphere | Capsule | Plane
SIZES = {Sphere: 4, Capsule: 7, Plane: 4}
"""Parameters of each kind of obstacle."""




def checked_obstacles(obstacles) -> tuple[Obstacle, ...]:
    """`obstacles` as a tuple, each checked to be a Sphere, Capsule or Plane."""
    try:
        out = tuple(obstacles)
    except TypeError:
        raise InputError("The 'obstacles' of collision.CollisionModel must be a list of "
                         f"collision.Sphere, Capsule or Plane. Got {obstacles!r}.") from None
    for i, o in enumerate(out):
        if not isinstance(o, Sphere | Capsule | Plane):
            raise InputError(f"Obstacle {i} of collision.CollisionModel must be a "
                             f"collision.Sphere, Capsule or Plane. Got {type(o).__name__}.")
    return out
