"""See the robot: meshcat scenes, exported as one self-contained HTML page or served live.

A `Scene` records meshcat commands without any server, so a static page (animations
included) can be written anywhere, offline; `Scene.serve` starts a meshcat server bound to
127.0.0.1 only (meshcat's own listens on every interface) and replays the scene into it.

Robots are drawn from their URDF visual meshes when they resolve (``package://`` paths through
the robot's package_dirs and example-robot-data), else from simple shapes: a capsule per link
between joint origins and a frame triad at the end effector, so any URDF shows something.
"""

from __future__ import annotations

import base64
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_batch, as_vector
from optarm.errors import InputError, MissingDependency
from optarm.robot.registry import mesh_dirs
from optarm.rotations import matrix_from_rpy

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Scene", "RobotDrawing", "resolve_mesh", "LiveViewer"]

LINK_RADIUS = 0.03
"""Radius of the fallback capsules [m]."""
TRIAD_LENGTH = 0.1
DEFAULT_COLOR = 0xB0B0B8
CAMERA = (1.1, 1.1, 0.8)
"""Default camera position [m]: close enough for an arm of about a metre."""


def _meshcat():
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    except ImportError:
        raise MissingDependency("meshcat", "viz", "Visualization") from None
    return meshcat


def resolve_mesh(filename: str, search: list[Path]) -> Path | None:
    """The file a URDF mesh name points at (``package://pkg/...``, ``file://`` or relative)."""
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


def _cylinder_between(meshcat, a: np.ndarray, b: np.ndarray, radius: float):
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


class RobotDrawing:
    """A robot in a `Scene`: its visuals, attached to frames, posed by the robot's own FK."""

    def __init__(self, scene: Scene, robot: Robot, name: str, color: int | None = None):
        self.scene, self.robot, self.name = scene, robot, name
        self.visuals: list[_Visual] = []
        self.from_meshes = self._add_meshes(color)
        if not self.from_meshes:
            self._add_shapes(color)

    def _add_meshes(self, color: int | None) -> bool:
        mc = _meshcat()
        if not self.robot.urdf_path:
            return False
        root = ET.parse(self.robot.urdf_path).getroot()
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
                rgba = visual.find("material/color")
                c = color if color is not None else (
                    int(np.dot((np.array(rgba.get("rgba").split(), float)[:3] * 255).astype(int),
                               [65536, 256, 1])) if rgba is not None else DEFAULT_COLOR)
                visuals.append((name, i, geom, offset, c))
        if not visuals:
            return False
        for frame, i, geom, offset, c in visuals:
            path = f"{self.name}/{frame}/{i}"
            self.scene.vis[path].set_object(geom, mc.geometry.MeshLambertMaterial(color=c))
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
        mc = _meshcat()
        robot = self.robot
        material = mc.geometry.MeshLambertMaterial(color=color or DEFAULT_COLOR)
        for k, joint in enumerate(robot.joints):
            parent = robot.joints[joint.parent].name if joint.parent >= 0 else "universe"
            a, b = np.zeros(3), joint.translation
            if np.linalg.norm(b - a) > 1e-6:
                geom, offset = _cylinder_between(mc, a, b, LINK_RADIUS)
                self._attach(f"link_{k}", parent, geom, offset, material)
            self._attach(f"joint_{k}", joint.name, mc.geometry.Sphere(1.3 * LINK_RADIUS),
                         np.eye(4), material)
        ee = robot.frames[robot.frame_names.index(robot.ee_frame)]
        if ee.joint >= 0 and np.linalg.norm(ee.translation) > 1e-6:
            geom, offset = _cylinder_between(mc, np.zeros(3), ee.translation, LINK_RADIUS)
            self._attach("link_ee", robot.joints[ee.joint].name, geom, offset, material)
        for axis, c in zip(range(3), (0xFF0000, 0x00FF00, 0x0000FF), strict=True):
            tip = np.zeros(3)
            tip[axis] = TRIAD_LENGTH
            geom, offset = _cylinder_between(mc, np.zeros(3), tip, 0.25 * LINK_RADIUS)
            self._attach(f"triad_{axis}", robot.ee_frame, geom, offset,
                         mc.geometry.MeshLambertMaterial(color=c))

    def _attach(self, label, frame, geom, offset, material):
        path = f"{self.name}/{label}"
        self.scene.vis[path].set_object(geom, material)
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
            self.scene.vis[v.path].set_transform(T)


class _Recorder:
    """Stands for meshcat's ViewerWindow: keeps the packed commands instead of sending them."""

    def __init__(self):
        self.commands: list[bytes] = []
        self.live = None

    def send(self, command) -> None:
        import umsgpack

        data = command.lower()
        packed = umsgpack.packb(data)
        self.commands.append(packed)
        if self.live is not None:
            self.live.send_packed(data["type"], data["path"], packed)


class Scene:
    """A meshcat scene: robots, markers, paths, animations; saved as HTML or served live."""

    def __init__(self):
        mc = _meshcat()
        self._recorder = _Recorder()
        self.vis = mc.Visualizer(window=self._recorder)
        self.drawings: list[RobotDrawing] = []
        self.set_camera(CAMERA)

    def set_camera(self, position: ArrayLike) -> None:
        """Place the camera at a world position [m] (z up), looking at the origin."""
        x, y, z = as_vector("position", position, 3, "Scene.set_camera")
        # meshcat's camera frame is y-up: (x, y, z) in the world is (x, z, -y) there
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])

    def add_robot(self, robot: Robot, q: ArrayLike | None = None, name: str = "robot",
                  color: int | None = None) -> RobotDrawing:
        """Draw a robot (at q, default zeros)."""
        drawing = RobotDrawing(self, robot, name, color)
        drawing.set_q(np.zeros(robot.nq) if q is None else q)
        self.drawings.append(drawing)
        return drawing

    def add_marker(self, position: ArrayLike, name: str = "target", radius: float = 0.02,
                   color: int = 0xFF3030) -> None:
        """A sphere at a position (a target)."""
        mc = _meshcat()
        p = as_vector("position", position, 3, "Scene.add_marker")
        self.vis[f"markers/{name}"].set_object(mc.geometry.Sphere(radius),
                                               mc.geometry.MeshLambertMaterial(color=color))
        T = np.eye(4)
        T[:3, 3] = p
        self.vis[f"markers/{name}"].set_transform(T)

    def add_path(self, points: ArrayLike, name: str = "path", color: int = 0x2060FF,
                 width: float = 2.0) -> None:
        """A polyline through (N, 3) points (an end-effector path, or a desired line)."""
        mc = _meshcat()
        pts = as_batch("points", points, 3, "Scene.add_path")
        self.vis[f"paths/{name}"].set_object(mc.geometry.Line(
            mc.geometry.PointsGeometry(pts.T.astype(np.float32)),
            mc.geometry.LineBasicMaterial(color=color, linewidth=width)))

    def add_line(self, start: ArrayLike, end: ArrayLike, name: str = "line",
                 color: int = 0x20A020) -> None:
        """The straight segment of a Cartesian task."""
        self.add_path(np.vstack([as_vector("start", start, 3, "Scene.add_line"),
                                 as_vector("end", end, 3, "Scene.add_line")]), name, color)

    def animate(self, drawing: RobotDrawing, t: ArrayLike, qs: ArrayLike, fps: float = 30.0
                ) -> None:
        """Play a joint trajectory (qs (N, nq) at times t [s]) as a meshcat animation."""
        mc = _meshcat()
        t = np.asarray(t, dtype=float)
        qs = as_batch("qs", qs, drawing.robot.nq, "Scene.animate")
        if t.shape != (len(qs),):
            raise InputError(f"Scene.animate needs one time per configuration: t {t.shape}, "
                             f"qs {qs.shape}.")
        frames = np.arange(0, t[-1] - t[0] + 1e-12, 1.0 / fps)
        animation = mc.animation.Animation(default_framerate=fps)
        for i, ti in enumerate(frames):
            k = min(int(np.searchsorted(t, t[0] + ti)), len(qs) - 1)
            with animation.at_frame(self.vis, i) as frame:
                for v, T in zip(drawing.visuals, drawing.poses(qs[k]), strict=True):
                    frame[v.path].set_transform(T)
        self.vis.set_animation(animation, play=True, repetitions=1)

    @property
    def commands(self) -> list[bytes]:
        """The recorded meshcat commands (msgpack), in order."""
        return list(self._recorder.commands)

    def static_html(self, title: str = "optarm") -> str:
        """One self-contained HTML page (meshcat's viewer inlined) that opens offline."""
        viewer_js = _viewer_js()
        calls = "\n".join(f'v.handle_command_bytearray(b64("{base64.b64encode(c).decode()}"));'
                          for c in self._recorder.commands)
        return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body {{margin: 0}} #meshcat-pane {{width: 100vw; height: 100vh; overflow: hidden}}</style>
</head><body><div id="meshcat-pane"></div>
<script>{viewer_js}</script>
<script>
function b64(s) {{ const b = atob(s); const a = new Uint8Array(b.length);
  for (let i = 0; i < b.length; i++) a[i] = b.charCodeAt(i); return a; }}
var v = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{calls}
</script></body></html>
"""

    def save_html(self, path: str | Path, title: str = "optarm") -> Path:
        """Write `static_html` to a file; returns its path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.static_html(title))
        return path

    def serve(self, port: int | None = None) -> LiveViewer:
        """Start a meshcat server on 127.0.0.1 only, replay the scene into it, stay connected.

        Later changes to the scene are sent live. Returns the `LiveViewer` (its ``url``).
        """
        live = LiveViewer(port)
        for packed in self._recorder.commands:
            import umsgpack

            data = umsgpack.unpackb(packed)
            live.send_packed(data["type"], data["path"], packed)
        self._recorder.live = live
        return live


def _viewer_js() -> str:
    import meshcat

    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()


class LiveViewer:
    """A meshcat server process bound to 127.0.0.1, and a ZeroMQ connection to it."""

    def __init__(self, port: int | None = None):
        import zmq

        args = [sys.executable, "-m", "optarm._meshcat_server"]
        if port is not None:
            args += ["--port", str(port)]
        self.process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True)
        line = self.process.stdout.readline().split()
        if len(line) != 2:
            self.process.kill()
            raise InputError("The meshcat server did not start: "
                             + self.process.stderr.read().strip()[-500:])
        self.zmq_url, self.url = line
        self.socket = zmq.Context.instance().socket(zmq.REQ)
        self.socket.connect(self.zmq_url)

    def send_packed(self, kind: str, path: str, packed: bytes) -> None:
        """Send one msgpack-packed meshcat command and wait for the server's answer."""
        self.socket.send_multipart([kind.encode(), path.encode(), packed])
        self.socket.recv()

    def close(self) -> None:
        """Disconnect and stop the server."""
        self.socket.close(linger=0)
        self.process.terminate()
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.process.kill()

    def wait_forever(self) -> None:
        """Serve until Ctrl-C (or the server exits), then close."""
        try:
            while self.process.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            self.close()
