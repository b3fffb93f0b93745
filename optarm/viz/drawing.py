"""Robots in meshcat: URDF visual meshes attached to frames, else simple shapes.

Robots are drawn from their URDF visual meshes when they resolve (``package://`` paths through
the robot's package_dirs and example-robot-data), else from simple shapes: a capsule per link
between joint origins and a frame triad at the end effector, so any URDF shows something.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_vector
from optarm.errors import MissingDependency
from optarm.robot.registry import mesh_dirs
from optarm.rotations import matrix_from_rpy

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["RobotDrawing", "resolve_mesh", "meshcat_module", "cylinder_between", "LINK_RADIUS",
           "CAMERA"]

LINK_RADIUS = 0.03
"""Radius of the fallback capsules [m]."""
TRIAD_LENGTH = 0.1
DEFAULT_COLOR = 0xB0B0B8
CAMERA = (1.1, 1.1, 0.8)
"""Default camera position [m]: close enough for an arm of about a metre."""


def meshcat_module():
    """The meshcat package (or `MissingDependency` naming the extra to install)."""
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    except ImportError:
        raise MissingDependency("meshcat", "viz", "Visualization") from None
    return meshcat


def resolve_mesh(filename: str, search: list[Path]) -> Path | None:
    """The file a URDF mesh name points at (``package://pkg/...``, ``file://`` or relative).

    Args:
        filename: the mesh's ``filename`` attribute in the URDF.
        search: folders to look in: ``package://`` paths are taken relative to each, relative
            paths as given, then relative to each.

    Returns:
        The first candidate that is a file, or None when none is.
    """
    if filename.startswith("package://"):
        relative = filename.removeprefix("package://")
        candidates = [d / relative for d in search]
    elif filename.startswith("file://"):
        candidates = [Path(filename.removeprefix("file://"))]
    else:
        candidates = [Path(filename)] + [d / filename for d in search]
    return next((c for c in candidates if c.is_file()), None)


def _origin(element) -> np.ndarray:
    T = np.eye(4)
    if element is not None:
        T[:3, 3] = [float(v) for v in element.get("xyz", "0 0 0").split()]
        T[:3, :3] = matrix_from_rpy([float(v) for v in element.get("rpy", "0 0 0").split()])
    return T


def cylinder_between(meshcat, a: np.ndarray, b: np.ndarray, radius: float):
    """A meshcat cylinder (axis y) from a to b, and its pose in the frame of a and b."""
    d = b - a
    length = float(np.linalg.norm(d))
    T = np.eye(4)
    T[:3, 3] = 0.5 * (a + b)
    y = d / length
    helper = np.array([1.0, 0, 0]) if abs(y[0]) < 0.9 else np.array([0, 0, 1.0])
    x = np.cross(y, helper)
    x /= np.linalg.norm(x)
    T[:3, :3] = np.column_stack([x, y, np.cross(x, y)])
    return meshcat.geometry.Cylinder(length, radius), T


@dataclass
class _Visual:
    frame: str                # the robot frame it is attached to
    path: str                 # meshcat path
    offset: np.ndarray        # (4, 4) pose in that frame (scale included)


def _urdf_color(element) -> int:
    """The 0xRRGGBB of a URDF ``<color rgba="r g b a"/>`` (channels clipped to [0, 1]).

    `DEFAULT_COLOR` when it is missing or not three numbers: urdfdom accepts a ``<color/>``
    without rgba.
    """
    try:
        rgb = np.array((element.get("rgba") or "").split()[:3], dtype=float)
    except (AttributeError, ValueError):
        return DEFAULT_COLOR
    if rgb.shape != (3,) or not np.isfinite(rgb).all():
        return DEFAULT_COLOR
    channels = np.round(np.clip(rgb, 0.0, 1.0) * 255).astype(int)
    return int(channels @ [65536, 256, 1])


class RobotDrawing:
    """A robot in a scene: its visuals, attached to frames, posed by the robot's own FK.

    Args:
        vis: the scene's ``meshcat.Visualizer`` (`Scene.vis`).
        robot: the robot drawn; name: its path in the scene; color: 0xRRGGBB (None: the
            description's colors).
    """

    def __init__(self, vis, robot: Robot, name: str, color: int | None = None):
        self.vis, self.robot, self.name = vis, robot, name
        self.visuals: list[_Visual] = []
        self.from_meshes = self._add_meshes(color)
        if not self.from_meshes:
            self._add_shapes(color)

    def _add_meshes(self, color: int | None) -> bool:
        mc = meshcat_module()
        if self.robot.urdf is None:
            return False
        root = ET.fromstring(self.robot.urdf)
        search = mesh_dirs(self.robot)
        frames = set(self.robot.frame_names)
        visuals = []
        for link in root.findall("link"):
            name = link.get("name")
            for i, visual in enumerate(link.findall("visual")):
                geometry = visual.find("geometry")
                if geometry is None or name not in frames:
                    continue
                offset = _origin(visual.find("origin"))
                shape = self._geometry(mc, geometry, search)
                if shape is None:
                    return False  # one mesh missing: draw simple shapes instead
                geom, scale = shape
                offset = offset @ np.diag([*scale, 1.0])
                c = color if color is not None else _urdf_color(visual.find("material/color"))
                visuals.append((name, i, geom, offset, c))
        if not visuals:
            return False
        for frame, i, geom, offset, c in visuals:
            path = f"{self.name}/{frame}/{i}"
            self.vis[path].set_object(geom, mc.geometry.MeshLambertMaterial(color=c))
            self.visuals.append(_Visual(frame, path, offset))
        return True

    @staticmethod
    def _geometry(mc, geometry, search):
        g = mc.geometry
        mesh = geometry.find("mesh")
        if mesh is not None:
            path = resolve_mesh(mesh.get("filename", ""), search)
            if path is None:
                return None
            scale = [float(v) for v in mesh.get("scale", "1 1 1").split()]
            loaders = {".dae": g.DaeMeshGeometry, ".stl": g.StlMeshGeometry,
                       ".obj": g.ObjMeshGeometry}
            loader = loaders.get(path.suffix.lower())
            return None if loader is None else (loader.from_file(str(path)), scale)
        if (box := geometry.find("box")) is not None:
            return g.Box([float(v) for v in box.get("size").split()]), [1, 1, 1]
        if (sphere := geometry.find("sphere")) is not None:
            return g.Sphere(float(sphere.get("radius"))), [1, 1, 1]
        if (cyl := geometry.find("cylinder")) is not None:
            # URDF cylinders are along z, meshcat's along y
            return g.Cylinder(float(cyl.get("length")), float(cyl.get("radius"))), [1, 1, 1]
        return None

    def _add_shapes(self, color: int | None) -> None:
        mc = meshcat_module()
        robot = self.robot
        material = mc.geometry.MeshLambertMaterial(color=color or DEFAULT_COLOR)
        for k, joint in enumerate(robot.joints):
            parent = robot.joints[joint.parent].name if joint.parent >= 0 else "universe"
            a, b = np.zeros(3), joint.translation
            if np.linalg.norm(b - a) > 1e-6:
                geom, offset = cylinder_between(mc, a, b, LINK_RADIUS)
                self._attach(f"link_{k}", parent, geom, offset, material)
            self._attach(f"joint_{k}", joint.name, mc.geometry.Sphere(1.3 * LINK_RADIUS),
                         np.eye(4), material)
        ee = robot.frames[robot.frame_names.index(robot.ee_frame)]
        if ee.joint >= 0 and np.linalg.norm(ee.translation) > 1e-6:
            geom, offset = cylinder_between(mc, np.zeros(3), ee.translation, LINK_RADIUS)
            self._attach("link_ee", robot.joints[ee.joint].name, geom, offset, material)
        for axis, c in zip(range(3), (0xFF0000, 0x00FF00, 0x0000FF), strict=True):
            tip = np.zeros(3)
            tip[axis] = TRIAD_LENGTH
            geom, offset = cylinder_between(mc, np.zeros(3), tip, 0.25 * LINK_RADIUS)
            self._attach(f"triad_{axis}", robot.ee_frame, geom, offset,
                         mc.geometry.MeshLambertMaterial(color=c))

    def _attach(self, label, frame, geom, offset, material):
        path = f"{self.name}/{label}"
        self.vis[path].set_object(geom, material)
        self.visuals.append(_Visual(frame, path, offset))

    def poses(self, q: np.ndarray) -> list[np.ndarray]:
        """World pose of every visual at q."""
        cache = {}
        out = []
        for v in self.visuals:
            if v.frame not in cache:
                cache[v.frame] = self.robot.fk(q, v.frame)
            out.append(cache[v.frame] @ v.offset)
        return out

    def set_q(self, q: ArrayLike) -> None:
        """Pose the drawing at q."""
        q = as_vector("q", q, self.robot.nq, "RobotDrawing.set_q")
        for v, T in zip(self.visuals, self.poses(q), strict=True):
            self.vis[v.path].set_transform(T)
