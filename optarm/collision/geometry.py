"""Capsules fitted to a robot's URDF geometry (Pinocchio's geometry loading, meshes by coal).

`link_points` collects, per link, points whose convex hull contains its collision geometry
(else its visual geometry) in the frame of the joint that moves it; `fit_capsule` returns the
capsule along their principal axis that contains them all: its radius is the largest distance
of a point from the axis, its segment the shortest whose end balls still contain every point
beyond them. Cylinders are sampled on circumscribed polygons and spheres on circumscribed
cubes, so their hulls, and the shapes, are inside.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from optarm.errors import URDFWarning
from optarm.robot.console import parser_console
from optarm.robot.registry import mesh_dirs

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["fit_capsule", "link_points", "body_names"]

_CIRCLE = 32   # sides of the polygon circumscribing a cylinder's circles


def fit_capsule(points: np.ndarray, radii: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, float]:
    """The capsule (a, b, radius) along the principal axis that contains the given balls.

    Args:
        points: (N, 3) centers [m].
        radii: (N,) their radii [m] (default 0: points).

    Returns:
        (a (3,), b (3,), radius): the segment's ends [m] and the radius [m], in the frame of
        the points.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    radii = np.zeros(len(points)) if radii is None else np.asarray(radii, dtype=float)
    center = points.mean(axis=0)
    spread = points - center
    axis = np.linalg.svd(spread, full_matrices=False)[2][0] if len(points) > 1 else \
        np.array([0.0, 0.0, 1.0])
    t = spread @ axis
    perp = np.linalg.norm(spread - np.outer(t, axis), axis=1)
    radius = float((perp + radii).max())
    reach = np.sqrt(np.maximum((radius - radii) ** 2 - perp**2, 0.0))
    upper, lower = float((t - reach).max()), float((t + reach).min())
    if lower > upper:   # short and thick: the segment collapses to the point between
        middle = 0.5 * (lower + upper)
        lower = upper = middle
    return center + lower * axis, center + upper * axis, radius


def _shape_points(geometry) -> np.ndarray | None:
    """Points whose convex hull contains a coal geometry, in its own frame (None: unknown)."""
    kind = type(geometry).__name__
    if kind == "Box":
        h = np.asarray(geometry.halfSide)
        return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    if kind == "Sphere":
        r = geometry.radius
        return np.array([[x, y, z] for x in (-r, r) for y in (-r, r) for z in (-r, r)])
    if kind in ("Cylinder", "Capsule", "Cone"):
        r, h = geometry.radius, geometry.halfLength
        if kind == "Capsule":   # its end balls: a cylinder of length 2(h + r) contains it
            h = h + r
        angle = np.linspace(0, 2 * np.pi, _CIRCLE, endpoint=False)
        ring = r / np.cos(np.pi / _CIRCLE) * np.c_[np.cos(angle), np.sin(angle)]
        return np.vstack([np.c_[ring, np.full(_CIRCLE, z)] for z in (-h, h)])
    if hasattr(geometry, "vertices"):
        return np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
    return None


def link_points(robot: Robot) -> tuple[dict[int, np.ndarray], str]:
    """Geometry points per body (joint index, -1 the base) in that joint's frame, and the kind.

    The collision geometry, else the visual geometry (Pinocchio's URDF geometry loading);
    ({}, "none") when neither loads (no robot file, meshes that do not resolve). MJCF models
    through Pinocchio's MJCF geometry loading.

    Args:
        robot: the robot (its Pinocchio model and URDF or MJCF file).

    Returns:
        ({joint index: (N, 3) points [m]}, kind), kind "collision", "visual" or "none".
    """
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
        out: dict[int, list[np.ndarray]] = {}
        for g in geometry.geometryObjects:
            points = _shape_points(g.geometry)
            if points is None or not len(points):
                continue
            placed = points @ np.asarray(g.placement.rotation).T + np.asarray(
                g.placement.translation)
            out.setdefault(int(g.parentJoint) - 1, []).append(placed)
        if out:
            return {k: np.vstack(v) for k, v in out.items()}, kind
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
