"""A robot's link geometry as triangles (Pinocchio's geometry loading, meshes by coal).

`link_triangles` collects, per link, triangles whose union's convex pieces contain its collision
geometry (else its visual geometry) in the frame of the joint that moves it: a mesh's own
triangles, a box's faces, and for cylinders, capsules and cones the faces of a circumscribed
prism (32 sides), for spheres those of a circumscribed cube, so that whatever holds the
triangles holds the shapes (`optarm.collision.fit`).
"""

from __future__ import annotations

import hashlib
import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from optarm._validate import as_float, as_vector
from optarm.collision.fit import fit_capsule, fit_capsules
from optarm.compile import store
from optarm.errors import CompilerError, InputError, URDFWarning
from optarm.robot.cache import built_once
from optarm.robot.console import parser_console
from optarm.robot.registry import mesh_dirs

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["link_triangles", "link_points", "body_names", "robot_capsules", "stored_fit",
           "checked_capsules", "mesh_triangles", "FIT"]

FIT = 1
"""The default most capsules per link (`optarm.collision.fit`). One, for now: 6 fit the meshes
within 3 points of coal's verdict (`benchmarks/collision_fit.py`), but their distance functions
with box obstacles take minutes to compile (a UR5 with two boxes: gcc past 2 GB)."""
FIT_VERSION = 2   # (raise it when the fit changes: fits in the store are keyed by it)


_CIRCLE = 32   # sides of the polygon circumscribing a cylinder's circles


def _shape_triangles(geometry) -> tuple[np.ndarray, np.ndarray] | None:
    """Triangles (T, 3, 3) whose hulls contain a coal geometry, and their points (N, 3).

    The points are a mesh's vertices as the file has them; both in the geometry's frame; None
    for a geometry of unknown kind.
    """
    kind = type(geometry).__name__
    if kind in ("Box", "Sphere"):
        h = np.asarray(geometry.halfSide) if kind == "Box" else np.full(3, geometry.radius)
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
        return corners[_CUBE_FACES], corners
    if kind in ("Cylinder", "Capsule", "Cone"):
        r, h = geometry.radius, geometry.halfLength
        if kind == "Capsule":   # its end balls: a cylinder of length 2(h + r) contains it
            h = h + r
        angle = np.linspace(0, 2 * np.pi, _CIRCLE, endpoint=False)
        ring = r / np.cos(np.pi / _CIRCLE) * np.c_[np.cos(angle), np.sin(angle)]
        low, high = np.c_[ring, np.full(_CIRCLE, -h)], np.c_[ring, np.full(_CIRCLE, h)]
        turn = np.roll(np.arange(_CIRCLE), -1)
        sides = np.concatenate([np.stack([low, low[turn], high], axis=1),
                                np.stack([high, low[turn], high[turn]], axis=1)])
        caps = [np.stack([np.broadcast_to([0.0, 0.0, z], (_CIRCLE, 3)), rim, rim[turn]], axis=1)
                for z, rim in ((-h, low), (h, high))]
        return np.concatenate([sides, *caps]), np.vstack([low, high])
    if hasattr(geometry, "vertices"):
        vertices = np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
        faces = np.array([(t[0], t[1], t[2]) for t in map(geometry.tri_indices,
                                                           range(geometry.num_tris))],
                         dtype=int).reshape(-1, 3) if hasattr(geometry, "tri_indices") else \
            np.zeros((0, 3), dtype=int)
        return (vertices[faces] if len(faces) else np.repeat(vertices[:, None], 3, axis=1),
                vertices)   # (a point set without faces: each point a triangle)
    return None


# the 12 triangles of the cube whose corners are ordered x, y, z in (-1, 1)
_CUBE_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def link_points(robot: Robot) -> tuple[dict[int, np.ndarray], str]:
    """The points `link_triangles`' triangles are made of, per body (a mesh's vertices).

    Args:
        robot: the robot.

    Returns:
        ({joint index (-1: the base): (N, 3) points [m]}, kind), as `link_triangles`.
    """
    bodies, kind = _link_geometry(robot)
    return {k: points for k, (_, points) in bodies.items()}, kind


def link_triangles(robot: Robot) -> tuple[dict[int, np.ndarray], str]:
    """Geometry triangles per body (joint index, -1 the base) in that joint's frame, and kind.

    The collision geometry, else the visual geometry (Pinocchio's URDF geometry loading);
    ({}, "none") when neither loads (no robot file, meshes that do not resolve). MJCF models
    through Pinocchio's MJCF geometry loading.

    Args:
        robot: the robot (its Pinocchio model and URDF or MJCF file).

    Returns:
        ({joint index: (T, 3, 3) triangles' corners [m]}, kind), kind "collision", "visual"
        or "none".
    """
    bodies, kind = _link_geometry(robot)
    return {k: triangles for k, (triangles, _) in bodies.items()}, kind


@built_once()
def _link_geometry(robot: Robot) -> tuple[dict[int, tuple[np.ndarray, np.ndarray]], str]:
    """({joint index: (triangles (T, 3, 3), points (N, 3))}, kind), loaded once per robot."""
    if robot.pinocchio_model is None or (robot.urdf is None and robot.mjcf_path is None):
        return {}, "none"
    failures: list[str] = []
    for kind, flag in (("collision", pin.GeometryType.COLLISION),
                       ("visual", pin.GeometryType.VISUAL)):
        try:
            with parser_console():
                if robot.urdf is not None:
                    geometry = pin.buildGeomFromUrdfString(
                        robot.pinocchio_model, robot.urdf, flag,
                        package_dirs=[str(d) for d in mesh_dirs(robot)])
                else:
                    geometry = pin.buildGeomFromMJCF(robot.pinocchio_model, robot.mjcf_path,
                                                     flag)
        except (RuntimeError, ValueError, OSError) as error:
            text = str(error).strip()
            failures.append(f"{kind}: {text.splitlines()[-1] if text else repr(error)}")
            continue
        out: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        for g in geometry.geometryObjects:
            shape = _shape_triangles(g.geometry)
            if shape is None or not len(shape[1]):
                continue
            R, p = np.asarray(g.placement.rotation), np.asarray(g.placement.translation)
            out.setdefault(int(g.parentJoint) - 1, []).append(
                (shape[0] @ R.T + p, shape[1] @ R.T + p))
        if out:
            return {k: (np.concatenate([t for t, _ in v]), np.vstack([x for _, x in v]))
                    for k, v in out.items()}, kind
    if failures:   # (a robot without geometry tags loads none silently: nothing failed)
        warnings.warn(URDFWarning(f"{robot.name}: its geometry did not load "
                                  f"({'; '.join(failures)}): no capsule is fitted; give "
                                  "capsules= or fix the robot file."), stacklevel=3)
    return {}, "none"


def body_names(robot: Robot) -> dict[int, str]:
    """{tree joint index (-1: the base): the name of the link it moves} (its first body frame).

    Every moving joint of the tree, mimic joints too (`robot.joints`' order).
    """
    names: dict[int, str] = {}
    model = robot.pinocchio_model
    for f in model.frames:
        if f.type == pin.FrameType.BODY and int(f.parentJoint) - 1 not in names:
            names[int(f.parentJoint) - 1] = f.name
    for k in range(-1, len(robot.joints)):   # a joint whose link has no frame: its name
        names.setdefault(k, "universe" if k < 0 else robot.joints[k].name)
    return dict(sorted(names.items()))



@built_once()
def robot_capsules(robot: Robot, count: int = FIT) -> tuple[dict[int, tuple], str]:
    """The capsules fitted to each body's triangles (`optarm.collision.fit.fit_capsules`).

    Fitted once per robot, and kept in the store under a digest of the triangles (a fit of a
    large mesh takes seconds).

    Args:
        robot: the robot.
        count: the most capsules per body.

    Returns:
        ({joint index (-1: the base): ((a (3,), b (3,), radius), ...) [m]}, kind), kind as
        `link_triangles` gives it.
    """
    bodies, kind = _link_geometry(robot)
    if count == 1:   # the principal-axis capsule of the points: immediate
        return {k: (fit_capsule(points),) for k, (_, points) in sorted(bodies.items())}, kind
    fitted = stored_fit({str(k): t for k, (t, _) in bodies.items()}, count,
                        f"the capsules of {robot.name}")
    return {int(k): c for k, c in sorted(fitted.items(), key=lambda kc: int(kc[0]))}, kind


def stored_fit(triangles: dict[str, np.ndarray], count: int, what: str, thin: bool = False
               ) -> dict[str, tuple[tuple[np.ndarray, np.ndarray, float], ...]]:
    """`fit_capsules` of each set of triangles, kept in the store under a digest of them all.

    Args:
        triangles: {name: (T, 3, 3) corners [m]}.
        count: the most capsules per set.
        what: what the fit is of, for the store's messages.
        thin: `fit_capsules`' option (all `count` capsules, thinnest first).

    Returns:
        {name: ((a (3,), b (3,), radius), ...)} [m], in the triangles' frame.
    """
    digest = hashlib.sha256(f"{FIT_VERSION} {count}{' thin' if thin else ''}".encode())
    for k in sorted(triangles):
        digest.update(f"{k}:".encode() + np.ascontiguousarray(triangles[k]).tobytes())
    path = store.entry("capsules", digest.hexdigest()[:20]) / "capsules.npz"

    def fit() -> dict[str, np.ndarray]:
        return {k: np.array([np.r_[a, b, r] for a, b, r in fit_capsules(t, count, thin=thin)])
                for k, t in triangles.items()}

    def build() -> None:
        partial = path.with_suffix(".partial.npz")
        np.savez(partial, **fit())
        partial.replace(path)

    try:
        with np.load(store.ensure(path, build, function=what)) as f:
            rows = {k: f[k] for k in f.files}
    except (OSError, ValueError, CompilerError):   # an unusable store: fit without it
        rows = fit()
    return {k: tuple((c[:3], c[3:6], float(c[6])) for c in rows[k]) for k in rows}


def mesh_triangles(path: str | os.PathLike, scale: float = 1.0) -> np.ndarray:
    """The triangles (T, 3, 3) [m] of a mesh file (STL, OBJ, DAE, ...: coal's loader).

    Raises:
        InputError: the file does not exist, does not load, or has no triangles.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"The mesh file '{path}' does not exist.")
    try:
        with parser_console():
            bvh = coal.MeshLoader().load(str(path), np.full(3, float(scale)))
    except (RuntimeError, ValueError) as error:
        raise InputError(f"The mesh file '{path}' does not load: "
                         f"{str(error).strip().splitlines()[-1:] or error!r}") from None
    shape = _shape_triangles(bvh)
    if shape is None or not len(shape[0]) or shape[0].shape[1] != 3:
        raise InputError(f"The mesh file '{path}' has no triangles.")
    return shape[0]


def checked_capsules(link: str, given) -> tuple[tuple[np.ndarray, np.ndarray, float], ...]:
    """A link's capsules given as (a, b, r) or a list of them, checked."""
    where = f"collision.CollisionModel capsule of '{link}'"
    single = isinstance(given, tuple | list) and len(given) == 3 and \
        isinstance(given[2], int | float | np.number) and not isinstance(given[2], bool)
    try:
        items = [given] if single else list(given)
        out = []
        for capsule in items:
            a, b, r = capsule
            out.append((as_vector("a", a, 3, where), as_vector("b", b, 3, where),
                        as_float("radius", r, where, 0)))
    except (TypeError, ValueError):
        raise InputError(f"The {where} must be (a (3,), b (3,), radius) or a list of them. "
                         f"Got {given!r}.") from None
    if not out:
        raise InputError(f"The {where} must be (a (3,), b (3,), radius) or a non-empty list "
                         "of them.")
    return tuple(out)
