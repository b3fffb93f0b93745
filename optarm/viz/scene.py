"""Meshcat scenes recorded without a server: robots, markers, paths, obstacles, animations.

A `Scene` records meshcat commands, so a static page (animations included) can be written
anywhere, offline; `Scene.serve` starts a meshcat server bound to 127.0.0.1 only and replays
the scene into it (`optarm.viz.live`).
"""

from __future__ import annotations

import base64
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_batch, as_matrix, as_vector, output_file
from optarm.errors import InputError
from optarm.viz.drawing import CAMERA, RobotDrawing, cylinder_between, meshcat_module
from optarm.viz.live import LiveViewer, viewer_js

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Scene"]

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
        mc = meshcat_module()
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
        drawing = RobotDrawing(self.vis, robot, name, color)
        drawing.set_q(np.zeros(robot.nq) if q is None else q)
        self.drawings.append(drawing)
        return drawing

    def add_marker(self, position: ArrayLike, name: str = "target", radius: float = 0.02,
                   color: int = 0xFF3030) -> None:
        """A sphere at a position (a target)."""
        mc = meshcat_module()
        p = as_vector("position", position, 3, "Scene.add_marker")
        self.vis[f"markers/{name}"].set_object(mc.geometry.Sphere(radius),
                                               mc.geometry.MeshLambertMaterial(color=color))
        T = np.eye(4)
        T[:3, 3] = p
        self.vis[f"markers/{name}"].set_transform(T)

    def add_frame(self, T_world_frame: ArrayLike, name: str = "frame",
                  length: float = 0.1) -> None:
        """The axes of a frame (x red, y green, z blue) of `length` [m] at a (4, 4) pose."""
        T = as_matrix("T_world_frame", T_world_frame, (4, 4), "Scene.add_frame")
        for k, (axis, color) in enumerate(zip("xyz", (0xE02020, 0x20B020, 0x2040E0),
                                              strict=True)):
            self.add_path(np.vstack([T[:3, 3], T[:3, 3] + length * T[:3, k]]),
                          f"{name}/{axis}", color, width=3.0)

    def add_obstacles(self, obstacles, color: int = 0xE08020, opacity: float = 0.6) -> None:
        """Collision obstacles (`optarm.collision` spheres, capsules, planes, boxes, ...).

        Meshes are drawn with their capsules, point clouds with their balls.

        A plane is drawn as a 2 m square, 1 mm thick, on its free side's boundary.
        """
        mc = meshcat_module()
        material = mc.geometry.MeshLambertMaterial(color=color, opacity=opacity,
                                                   transparent=True)
        for i, o in enumerate(obstacles):
            path = f"obstacles/{i}"
            kind = type(o).__name__
            if kind == "Sphere":
                self._ball(mc, f"{path}/ball", o.center, o.radius, material)
            elif kind == "Capsule":
                self._capsule(mc, path, o.a, o.b, o.radius, material)
            elif kind == "Plane":
                z = o.normal
                x = np.cross(z, [1.0, 0, 0]) if abs(z[0]) < 0.9 else np.cross(z, [0, 1.0, 0])
                x /= np.linalg.norm(x)
                T = np.eye(4)
                T[:3, :3] = np.c_[x, np.cross(z, x), z]
                T[:3, 3] = o.offset * z - 0.0005 * z
                self.vis[path].set_object(mc.geometry.Box([2.0, 2.0, 0.001]), material)
                self.vis[path].set_transform(T)
            elif kind == "Box":
                self.vis[path].set_object(mc.geometry.Box(list(o.size)), material)
                self.vis[path].set_transform(o.pose)
            elif kind == "Mesh":   # its triangles, and the capsules that stand for it
                corners = o.triangles.reshape(-1, 3)
                self.vis[f"{path}/mesh"].set_object(mc.geometry.TriangularMeshGeometry(
                    corners, np.arange(len(corners)).reshape(-1, 3)), material)
                self.vis[f"{path}/mesh"].set_transform(o.pose)
                for k, (a, b, r) in enumerate(o.capsules):
                    R, p = o.pose[:3, :3], o.pose[:3, 3]
                    self._capsule(mc, f"{path}/capsules/{k}", R @ a + p, R @ b + p, r,
                                  mc.geometry.MeshLambertMaterial(color=color, opacity=0.2,
                                                                  transparent=True))
            elif kind == "PointCloud":   # its points, and the balls that stand for them
                if len(o.points):
                    self.vis[f"{path}/points"].set_object(mc.geometry.PointCloud(
                        o.points.T, np.tile([[0.9], [0.5], [0.1]], len(o.points)), size=0.005))
                for k, (c, r) in enumerate(zip(o.centres, o.radii, strict=True)):
                    self._ball(mc, f"{path}/balls/{k}", c, r,
                               mc.geometry.MeshLambertMaterial(color=color, opacity=0.15,
                                                               transparent=True))
            else:
                raise InputError(f"Scene.add_obstacles draws collision.Sphere, Capsule, Plane, "
                                 f"Box, Mesh and PointCloud obstacles. Got {kind}.")

    def add_capsules(self, model, q: ArrayLike, color: int = 0x30A0E0,
                     opacity: float = 0.35) -> None:
        """The capsules of a `CollisionModel` at configuration q, see-through."""
        mc = meshcat_module()
        material = mc.geometry.MeshLambertMaterial(color=color, opacity=opacity,
                                                   transparent=True)
        q = as_vector("q", q, model.robot.nq, "Scene.add_capsules")
        for link, capsules in model.capsules.items():
            T = model.robot.fk(q, frame=link)
            for i, (a, b, radius) in enumerate(capsules):
                self._capsule(mc, f"capsules/{link}/{i}", T[:3, :3] @ a + T[:3, 3],
                              T[:3, :3] @ b + T[:3, 3], radius, material)

    def _ball(self, mc, path: str, center: np.ndarray, radius: float, material) -> None:
        T = np.eye(4)
        T[:3, 3] = center
        self.vis[path].set_object(mc.geometry.Sphere(radius), material)
        self.vis[path].set_transform(T)

    def _capsule(self, mc, path: str, a: np.ndarray, b: np.ndarray, radius: float,
                 material) -> None:
        self._ball(mc, f"{path}/a", a, radius, material)
        self._ball(mc, f"{path}/b", b, radius, material)
        if np.linalg.norm(b - a) > 1e-9:
            cylinder, T = cylinder_between(mc, a, b, radius)
            self.vis[f"{path}/body"].set_object(cylinder, material)
            self.vis[f"{path}/body"].set_transform(T)

    def add_path(self, points: ArrayLike, name: str = "path", color: int = 0x2060FF,
                 width: float = 2.0) -> None:
        """A polyline through (N, 3) points (an end-effector path, or a desired line)."""
        mc = meshcat_module()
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
        mc = meshcat_module()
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
        script = viewer_js()
        calls = "\n".join(f'v.handle_command_bytearray(b64("{base64.b64encode(c).decode()}"));'
                          for c in self._recorder.commands)
        return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body {{margin: 0}} #meshcat-pane {{width: 100vw; height: 100vh; overflow: hidden}}</style>
</head><body><div id="meshcat-pane"></div>
<script>{script}</script>
<script>
function b64(s) {{ const b = atob(s); const a = new Uint8Array(b.length);
  for (let i = 0; i < b.length; i++) a[i] = b.charCodeAt(i); return a; }}
var v = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{calls}
</script></body></html>
"""

    def save_html(self, path: str | Path, title: str = "optarm") -> Path:
        """Write `static_html` to a file; returns its path."""
        path = output_file(path, "Scene.save_html")
        try:
            path.write_text(self.static_html(title))
        except OSError as error:
            raise InputError(f"Cannot write {path} (Scene.save_html): "
                             f"{error.strerror or error}.") from None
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
