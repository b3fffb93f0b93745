"""Point clouds as obstacles: a depth camera's points, as a bounded set of balls.

A `PointCloud` of N points (each a ball of `radius`) is covered by at most `spheres` balls
(a k-centre cover: Gonzalez's farthest-point centres, each ball then the smallest around its
points that a few Bădoiu–Clarkson steps find), whose centres and radii are the obstacle's
parameters: a new cloud of the same capacity (`with_points`), or the same cloud moved
(`moved`), changes numbers, never code. Its distance to a link's capsule is the least over
the balls: never above the distance to the points' balls (every point is inside a ball), and
below it by at most `margin`, twice the largest ball's excess over the point radius.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from optarm._validate import as_float, as_int
from optarm.collision.shapes import ObstacleKind, rigid_transform
from optarm.errors import InputError
from optarm.symbolic.collision import least, segment_point

__all__ = ["PointCloud", "CLOUD_SPHERES", "cover"]

CLOUD_SPHERES = 64
"""The default most balls covering a point cloud (`PointCloud`)."""

_FAR = 1e6   # where the balls of an empty cloud are [m]: no link comes near


def cover(points: np.ndarray, count: int, steps: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """At most `count` balls that hold every point: (centres (count, 3), radii (count,)) [m].

    Farthest-point centres (a k-centre cover within twice the least largest radius), every
    point with its nearest centre, each ball then moved by Bădoiu–Clarkson steps towards the
    smallest around its points. Fewer distinct balls than `count` repeat the first.
    """
    n = len(points)
    if n == 0:
        return np.full((count, 3), _FAR), np.zeros(count)
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    nearest = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(min(count, n) - 1):
        far = int(np.argmax(nearest))
        if nearest[far] == 0:
            break
        chosen.append(far)
        nearest = np.minimum(nearest, np.linalg.norm(points - points[far], axis=1))
    centres = points[chosen].copy()
    owner = np.argmin(np.sum(centres**2, axis=1)[None] - 2 * points @ centres.T, axis=1)
    radii = np.zeros(len(centres))
    for k in range(len(centres)):
        mine = points[owner == k]
        c = centres[k]
        for step in range(steps):   # towards the farthest point: the least ball's centre
            far = mine[np.argmax(np.linalg.norm(mine - c, axis=1))]
            c = c + (far - c) / (step + 2)
        centres[k], radii[k] = c, float(np.linalg.norm(mine - c, axis=1).max())
    extra = count - len(centres)
    return (np.vstack([centres, np.repeat(centres[:1], extra, axis=0)]),
            np.r_[radii, np.repeat(radii[:1], extra)])


@dataclasses.dataclass(frozen=True, eq=False)
class PointCloud(ObstacleKind):
    """Points (N, 3) [m] in the world, each a ball of `radius`, as at most `spheres` balls.

    Args:
        points: (N, 3) the points [m] (N may be 0: an empty view).
        radius: each point's ball [m] (a depth camera's noise, a voxel's half diagonal).
        spheres: the most balls (1 to 256): the capacity, part of the compiled code; more
            balls fit the points closer and cost more per call and to compile (a UR5 with
            one capsule per link, 5 000 points: 64 balls 15 µs per call, compiled in ~10 s;
            128 balls still compiling after 5 minutes, ~50 µs interpreted meanwhile).

    Attributes:
        centres: (spheres, 3) the balls' centres [m]; radii: (spheres,) their radii [m]
            (the point radius included).
    """

    points: np.ndarray
    radius: float = 0.0
    spheres: int = CLOUD_SPHERES
    centres: np.ndarray = dataclasses.field(init=False, repr=False)
    radii: np.ndarray = dataclasses.field(init=False, repr=False)
    layout: ClassVar[str] = "balls' centres (3) and radii, ball by ball"
    curved: ClassVar[bool] = False

    def __post_init__(self):
        where = "collision.PointCloud"
        try:
            points = np.array(self.points, dtype=float)
        except (TypeError, ValueError):
            points = None
        if points is not None and points.size == 0:
            points = np.zeros((0, 3))
        if points is None or points.ndim != 2 or points.shape[1] != 3 or \
                not np.isfinite(points).all():
            got = type(self.points).__name__ if points is None else (
                f"shape {points.shape}" if points.ndim != 2 or points.shape[1] != 3 else
                "non-finite entries")
            raise InputError(f"The 'points' of {where} must be a finite (N, 3) array [m]. Got "
                             f"{got}.")
        points.setflags(write=False)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "radius", as_float("radius", self.radius, where, 0))
        object.__setattr__(self, "spheres", as_int("spheres", self.spheres, where, 1, 256))
        centres, radii = cover(points, self.spheres)
        object.__setattr__(self, "centres", centres)
        object.__setattr__(self, "radii", radii + self.radius)

    @property
    def n_parameters(self) -> int:
        """4 per ball: its centre and radius."""
        return 4 * self.spheres

    def parameters(self) -> np.ndarray:
        """(4 spheres,) each ball's centre (3) and radius."""
        return np.c_[self.centres, self.radii].ravel()

    def signature(self) -> tuple:
        """("PointCloud", its capacity): any cloud of as many balls shares the code."""
        return ("PointCloud", self.spheres)

    def distance(self, x, a, b, radius, length):
        """The least over the balls of the capsule's distance to each."""
        return least([segment_point(a, b, x[4 * k:4 * k + 3]) - radius - x[4 * k + 3]
                      for k in range(self.spheres)])

    @property
    def margin(self) -> float:
        """How much [m] a distance to the balls may fall below the distance to the points.

        At most twice the largest ball's excess over the point radius (the points' own
        balls counted in both).
        """
        return float(2 * (self.radii - self.radius).max()) if len(self.points) else 0.0

    def with_points(self, points) -> PointCloud:
        """Another cloud (any number of points) with this one's radius and capacity."""
        return PointCloud(points, self.radius, self.spheres)

    def moved(self, pose) -> PointCloud:
        """The cloud moved rigidly by the (4, 4) transform `pose` (its balls moved too)."""
        T = rigid_transform(pose, "collision.PointCloud.moved")
        out = PointCloud.__new__(PointCloud)
        for name, value in (("points", self.points @ T[:3, :3].T + T[:3, 3]),
                            ("radius", self.radius), ("spheres", self.spheres),
                            ("centres", self.centres @ T[:3, :3].T + T[:3, 3]),
                            ("radii", self.radii)):
            object.__setattr__(out, name, value)
        return out
