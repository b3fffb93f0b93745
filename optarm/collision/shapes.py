"""The obstacles of a collision model: spheres, capsules, half-spaces, boxes and meshes.

Each has a parameter vector (`parameters()`, `n_parameters` numbers laid out as `layout` says), the
numbers the compiled distance function takes, so moving an obstacle changes numbers, not code;
`distance` writes the signed distance of a link's capsule to it as a CasADi expression of those
parameters, and `signature` is what that expression depends on besides them (a mesh's fitted
capsules): two obstacles of one signature share the compiled code.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import os
from typing import ClassVar

import casadi as ca
import coal
import numpy as np

from optarm._validate import as_float, as_int, as_vector
from optarm.collision.geometry import mesh_triangles, stored_fit
from optarm.errors import InputError
from optarm.symbolic.collision import (
    least,
    segment_box,
    segment_plane,
    segment_point,
    segment_segment,
)

__all__ = ["Sphere", "Capsule", "Plane", "Box", "Mesh", "Obstacle", "ObstacleKind",
           "checked_obstacles", "rigid_transform", "MESH_FIT"]

MESH_FIT = 16
"""The default number of capsules fitted to a mesh obstacle (`Mesh`)."""


class ObstacleKind:
    """What every obstacle has: its parameters' size and layout, signature and distance.

    A new kind of obstacle subclasses it (`optarm.collision.cloud.PointCloud` does).
    """

    n_parameters: ClassVar[int]
    layout: ClassVar[str]
    curved: ClassVar[bool] = True
    """Whether the solvers' Hessians keep this distance's own curvature in the capsule's ends
    (`CollisionModel.curvature`); False for kinds whose distance is a least over many pieces
    (boxes, meshes, point clouds): their exact second derivatives are tens of thousands of
    instructions per capsule (a box: 43 000 against its value's 1 900)."""

    def signature(self) -> tuple:
        """What the distance expression depends on besides the parameters (its kind)."""
        return (type(self).__name__,)

    def distance(self, x: ca.SX, a: ca.SX, b: ca.SX, radius: float, length: float) -> ca.SX:
        """The signed distance [m] of the capsule (a, b, radius) to this kind of obstacle.

        Args:
            x: the obstacle's parameters (`n_parameters`,), symbolic.
            a: the capsule's first end in the world (3,) [m], symbolic.
            b: its other end [m].
            radius: its radius [m].
            length: its squared length ‖b − a‖² [m²] (a number: the capsule is rigid).
        """
        raise NotImplementedError


@dataclasses.dataclass(frozen=True)
class Sphere(ObstacleKind):
    """A ball: center (3,) [m], radius [m]."""

    center: np.ndarray
    radius: float
    n_parameters: ClassVar[int] = 4
    layout: ClassVar[str] = "x, y, z, radius"

    def __post_init__(self):
        object.__setattr__(self, "center", as_vector("center", self.center, 3, "collision.Sphere"))
        object.__setattr__(self, "radius", as_float("radius", self.radius, "collision.Sphere", 0))

    def parameters(self) -> np.ndarray:
        """(4,) center, radius."""
        return np.r_[self.center, self.radius]

    def distance(self, x, a, b, radius, length):
        """The capsule's distance to the ball (see `ObstacleKind.distance`)."""
        return segment_point(a, b, x[0:3]) - radius - x[3]


@dataclasses.dataclass(frozen=True)
class Capsule(ObstacleKind):
    """A segment [a, b] (3,) [m] swept by a ball of `radius` [m]."""

    a: np.ndarray
    b: np.ndarray
    radius: float
    n_parameters: ClassVar[int] = 7
    layout: ClassVar[str] = "a (3), b (3), radius"

    def __post_init__(self):
        object.__setattr__(self, "a", as_vector("a", self.a, 3, "collision.Capsule"))
        object.__setattr__(self, "b", as_vector("b", self.b, 3, "collision.Capsule"))
        object.__setattr__(self, "radius", as_float("radius", self.radius, "collision.Capsule",
                                                    0))

    def parameters(self) -> np.ndarray:
        """(7,) a, b, radius."""
        return np.r_[self.a, self.b, self.radius]

    def distance(self, x, a, b, radius, length):
        """The capsule's distance to the capsule (`ObstacleKind.distance`)."""
        return segment_segment(a, b, x[0:3], x[3:6]) - radius - x[6]


@dataclasses.dataclass(frozen=True)
class Plane(ObstacleKind):
    """The plane n·x = offset; the half-space n·x >= offset is free (n is normalised)."""

    normal: np.ndarray
    offset: float = 0.0
    n_parameters: ClassVar[int] = 4
    layout: ClassVar[str] = "normal (3), offset"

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

    def distance(self, x, a, b, radius, length):
        """The capsule's distance to the half-space (its lower end's)."""
        return segment_plane(a, b, x[0:3], x[3]) - radius


@dataclasses.dataclass(frozen=True)
class Box(ObstacleKind):
    """A box: `size` (3,) its full extents [m] along its own axes, placed by `pose`.

    `pose` (4, 4): its centre and orientation in the world (default the identity). The
    distance of a link's capsule to it is exact outside (`symbolic.collision.segment_box`).
    """

    size: np.ndarray
    pose: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    n_parameters: ClassVar[int] = 15
    layout: ClassVar[str] = "centre (3), rotation (9, row by row), half sizes (3)"
    curved: ClassVar[bool] = False

    def __post_init__(self):
        size = as_vector("size", self.size, 3, "collision.Box")
        if (size <= 0).any():
            raise InputError(f"The 'size' of collision.Box must be 3 positive lengths [m]. Got "
                             f"{size.tolist()}.")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "pose", rigid_transform(self.pose, "collision.Box"))

    def parameters(self) -> np.ndarray:
        """(15,) centre (3), rotation (9, row by row), half sizes (3)."""
        return np.r_[self.pose[:3, 3], self.pose[:3, :3].ravel(), self.size / 2]

    def distance(self, x, a, b, radius, length):
        """The capsule's distance to the box (exact outside it)."""
        return segment_box(a, b, x[0:3], ca.reshape(x[3:12], 3, 3).T, x[12:15]) - radius


@dataclasses.dataclass(frozen=True, eq=False)
class Mesh(ObstacleKind):
    """A rigid mesh (convex or not: a fixture, a bin), as capsules whose union holds it.

    The capsules are fitted to its triangles once (`optarm.collision.fit.fit_capsules`, kept in
    the store), in the mesh's frame; `pose` places them, and is the obstacle's parameters, so
    moving the mesh (`moved`) changes numbers, not code. Distances to it are the least over its
    capsules: never more than the distance to the mesh itself (the union holds it), and less
    by at most `margin`, how far the union reaches beyond the mesh.

    Args:
        triangles: (T, 3, 3) corners [m] in the mesh's frame (`from_file` reads a mesh file).
        pose: (4, 4) the mesh's frame in the world (default the identity).
        count: the most capsules (1 to 64; `MESH_FIT` by default).
        name: what the mesh is (its file), for messages and drawings.

    Attributes:
        capsules: ((a (3,), b (3,), radius), ...) [m] in the mesh's frame.
    """

    triangles: np.ndarray
    pose: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    count: int = MESH_FIT
    name: str = "mesh"
    capsules: tuple = dataclasses.field(init=False, repr=False)
    n_parameters: ClassVar[int] = 12
    layout: ClassVar[str] = "position (3), rotation (9, row by row) of its frame"
    curved: ClassVar[bool] = False

    def __post_init__(self):
        where = "collision.Mesh"
        try:
            triangles = np.array(self.triangles, dtype=float)
        except (TypeError, ValueError):
            triangles = None
        if triangles is None or triangles.ndim != 3 or triangles.shape[1:] != (3, 3) or \
                not len(triangles) or not np.isfinite(triangles).all():
            got = type(self.triangles).__name__ if triangles is None else \
                f"shape {triangles.shape}"
            raise InputError(f"The 'triangles' of {where} must be a non-empty finite (T, 3, 3) "
                             f"array of corners [m]. Got {got}.")
        triangles.setflags(write=False)
        object.__setattr__(self, "triangles", triangles)
        object.__setattr__(self, "pose", rigid_transform(self.pose, where))
        object.__setattr__(self, "count", as_int("count", self.count, where, 1, 64))
        fitted = stored_fit({"mesh": triangles}, self.count, f"the capsules of {self.name}",
                            thin=True)
        object.__setattr__(self, "capsules", fitted["mesh"])

    @classmethod
    def from_file(cls, path: str | os.PathLike, pose=None, scale: float = 1.0,
                  count: int = MESH_FIT) -> Mesh:
        """A mesh obstacle from a mesh file (STL, OBJ, DAE, ...), scaled, placed by `pose`.

        Raises:
            InputError: the file does not exist or has no triangles; a bad pose or count.
        """
        scale = as_float("scale", scale, "collision.Mesh.from_file", 0)
        return cls(mesh_triangles(path, scale), np.eye(4) if pose is None else pose, count,
                   os.fspath(path))

    def moved(self, pose) -> Mesh:
        """The same mesh (and capsules: no refit, no rebuild) at another (4, 4) pose."""
        out = copy.copy(self)
        object.__setattr__(out, "pose", rigid_transform(pose, "collision.Mesh.moved"))
        return out

    def parameters(self) -> np.ndarray:
        """(12,) the position (3) and rotation (9, row by row) of the mesh's frame."""
        return np.r_[self.pose[:3, 3], self.pose[:3, :3].ravel()]

    def signature(self) -> tuple:
        """("Mesh", a digest of its capsules): another mesh is other code."""
        digest = hashlib.sha256(np.array([np.r_[a, b, r] for a, b, r in self.capsules])
                                .tobytes()).hexdigest()[:16]
        return ("Mesh", digest)

    def distance(self, x, a, b, radius, length):
        """The least over the mesh's capsules, placed by the pose in x."""
        p, R = x[0:3], ca.reshape(x[3:12], 3, 3).T
        return least([segment_segment(a, b, p + R @ ca.DM(c), p + R @ ca.DM(d),
                                      (length, float(np.sum((d - c) ** 2)))) - radius - rc
                      for c, d, rc in self.capsules])

    @functools.cached_property
    def margin(self) -> float:
        """How far [m] the capsules' union reaches beyond the mesh, at most (sampled).

        The largest distance to the mesh (coal) of points spread over the union's surface
        (248 per capsule, less those inside another); a distance to this obstacle is at most
        this much below the distance to the mesh.
        """
        mesh = coal.BVHModelOBBRSS()
        corners = self.triangles.reshape(-1, 3)
        mesh.beginModel(len(self.triangles), len(corners))
        mesh.addVertices(corners)
        mesh.addTriangles(np.arange(len(corners)).reshape(-1, 3))
        mesh.endModel()
        points = _union_surface(self.capsules)
        request, result, dot = coal.DistanceRequest(), coal.DistanceResult(), coal.Sphere(1e-9)
        worst = 0.0
        for p in points:
            result.clear()
            worst = max(worst, coal.distance(mesh, coal.Transform3s(), dot,
                                             coal.Transform3s(np.eye(3), p), request, result))
        return float(worst)


def rigid_transform(pose, where: str) -> np.ndarray:
    """`pose` as a (4, 4) rigid transform (an obstacle's placement), checked.

    Raises:
        InputError: not a finite (4, 4) array, or not a rotation and [0, 0, 0, 1].
    """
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


def _union_surface(capsules) -> np.ndarray:
    """Points (N, 3) spread over the surface of a union of capsules (none inside another).

    Per capsule, 8 × 16 on its cylinder and 60 on each end's outer half-sphere.
    """
    i = np.arange(120) + 0.5
    z = 1 - 2 * i / 120
    ring = np.sqrt(1 - z * z)
    sphere = np.c_[ring * np.cos(np.pi * (1 + 5**0.5) * i),
                   ring * np.sin(np.pi * (1 + 5**0.5) * i), z]
    angle = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    points = []
    for a, b, r in capsules:
        d = b - a
        length = float(np.linalg.norm(d))
        axis = d / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
        e1 = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        rim = r * (np.cos(angle)[:, None] * e1 + np.sin(angle)[:, None] * e2)
        t = np.linspace(0, 1, 8)[:, None, None]
        points += [(a + t * d + rim[None]).reshape(-1, 3),
                   a + r * sphere[sphere @ axis <= 0], b + r * sphere[sphere @ axis >= 0]]
    points = np.vstack(points)
    inside = np.zeros(len(points), dtype=bool)
    for a, b, r in capsules:
        d = b - a
        s = np.clip((points - a) @ d / max(d @ d, 1e-24), 0, 1)
        inside |= np.linalg.norm(a + s[:, None] * d - points, axis=1) < r * (1 - 1e-9)
    return points[~inside]


Obstacle = ObstacleKind
"""Any obstacle: a Sphere, Capsule, Plane, Box, Mesh or PointCloud (`ObstacleKind`'s)."""


def checked_obstacles(obstacles) -> tuple[Obstacle, ...]:
    """`obstacles` as a tuple, each checked to be an obstacle (an `ObstacleKind`)."""
    kinds = [k.__name__ for k in ObstacleKind.__subclasses__()]
    names = ", ".join(kinds[:-1]) + f" or {kinds[-1]}"
    try:
        out = tuple(obstacles)
    except TypeError:
        raise InputError("The 'obstacles' of collision.CollisionModel must be a list of "
                         f"collision.{names}. Got {obstacles!r}.") from None
    for i, o in enumerate(out):
        if not isinstance(o, ObstacleKind):
            raise InputError(f"Obstacle {i} of collision.CollisionModel must be a "
                             f"collision.{names}. Got {type(o).__name__}.")
    return out
