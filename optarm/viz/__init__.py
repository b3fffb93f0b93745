"""See the robot: meshcat scenes, exported as one self-contained HTML page or served live.

A `Scene` records meshcat commands without any server, so a static page (animations
included) can be written anywhere, offline; `Scene.serve` starts a meshcat server bound to
127.0.0.1 only (meshcat's own listens on every interface) and replays the scene into it.

Robots are drawn from their URDF visual meshes when they resolve (``package://`` paths through
the robot's package_dirs and example-robot-data), else from simple shapes: a capsule per link
between joint origins and a frame triad at the end effector, so any URDF shows something.
"""

from optarm.viz.drawing import RobotDrawing, resolve_mesh
from optarm.viz.live import LiveViewer
from optarm.viz.scene import Scene

__all__ = ["Scene", "RobotDrawing", "resolve_mesh", "LiveViewer"]
