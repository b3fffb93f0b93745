"""Robots by name: the ones shipped with optarm and those of example-robot-data.

`load_robot(name)` resolves a name; `robot_from_spec(spec)` also takes a URDF path (what the
CLI, problem files and study files accept); `shared_robot(spec)` is the process-wide copy that
problems and studies share, so a robot is built once per process.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
from pathlib import Path

from optarm.compile import store
from optarm.errors import MissingDependency, RobotNotFound
from optarm.robot.generated import chain_size, chain_urdf
from optarm.robot.robot import Robot

__all__ = ["SHIPPED", "EXAMPLE_ROBOT_DATA", "URDF_DIR", "robot_names", "load_robot",
           "example_robot_data_share", "robot_from_spec", "shared_robot", "mesh_dirs"]

URDF_DIR = Path(__file__).parents[1] / "urdf"
"""The shipped URDF files."""

SHIPPED = {"ur4": ("ur4.urdf", "ee_link"), "ur5": ("ur5.urdf", "ee_link")}
"""Robots shipped with optarm: name -> (URDF file in `URDF_DIR`, end-effector frame)."""

EXAMPLE_ROBOT_DATA = {
    "panda": ("robots/panda_description/urdf/panda.urdf", "panda_hand",
              ("panda_finger_joint1", "panda_finger_joint2")),
    "ur3": ("robots/ur_description/urdf/ur3_robot.urdf", "tool0", ()),
    "ur5_erd": ("robots/ur_description/urdf/ur5_robot.urdf", "tool0", ()),
    "ur10": ("robots/ur_description/urdf/ur10_robot.urdf", "tool0", ()),
    "z1": ("robots/z1_description/urdf/z1.urdf", "link06", ()),
    "kinova": ("robots/kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", ()),
    "baxter": ("robots/baxter_description/urdf/baxter.urdf", "left_gripper", ()),
}
"""Robots resolved from example-robot-data: name -> (URDF path inside its share folder,
end-effector frame, joints locked at their neutral value (gripper fingers))."""


def robot_names() -> list[str]:
    """Names `load_robot` knows: the shipped ones, then those from example-robot-data.

    Returns:
        The robot names, shipped ones first.
    """
    return [*SHIPPED, *EXAMPLE_ROBOT_DATA]


def example_robot_data_share() -> Path:
    """The ``share`` folder of example-robot-data (its URDFs and meshes live below it).

    Raises:
        MissingDependency: example-robot-data is not installed.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise MissingDependency("example-robot-data", "robots", "This robot") from None
    return Path(str(dist.locate_file("cmeel.prefix/share")))


def mesh_dirs(robot: Robot) -> list[Path]:
    """Folders in which the robot's mesh paths resolve (``package://`` included).

    Its package_dirs, its URDF's folder and their parents, and example-robot-data's share
    folder when installed (the shipped URDFs point at its meshes).
    """
    dirs = [Path(d) for d in robot.package_dirs]
    if robot.urdf_path:   # the robot file's folder (URDF, xacro or MJCF)
        dirs += [Path(robot.urdf_path).parent, *Path(robot.urdf_path).parents]
    try:
        dirs.append(example_robot_data_share())
    except MissingDependency:
        pass
    return dirs


def load_robot(name: str) -> Robot:
    """Load a robot by name, or from a robot file.

    Args:
        name: "ur4" or "ur5" (shipped with optarm), one of the example-robot-data robots
            listed by `robot_names()` (needs ``pip install 'optarm[robots]'``),
            ``chain<N>``, a generated chain of N revolute joints (`optarm.robot.generated`),
            or a path ending in ``.urdf``, ``.xacro`` (`Robot.from_urdf`) or ``.xml`` /
            ``.mjcf`` (`Robot.from_mjcf`), with the file's default end-effector frame.

    Returns:
        The robot, with its default end-effector frame.

    Raises:
        RobotNotFound: the name is unknown (the message lists the known names).
        MissingDependency: the robot comes from example-robot-data, which is not installed.
    """
    if isinstance(name, (str, os.PathLike)) and str(name).endswith(ROBOT_FILES):
        return _from_file(str(name))
    if name in SHIPPED:
        file, ee = SHIPPED[name]
        return Robot.from_urdf(URDF_DIR / file, ee_frame=ee, name=name)
    if name in EXAMPLE_ROBOT_DATA:
        relative, ee, locked = EXAMPLE_ROBOT_DATA[name]
        share = example_robot_data_share()
        return Robot.from_urdf(
            share / "example-robot-data" / relative, ee_frame=ee, package_dirs=[share],
            locked_joints=locked, name=name,
        )
    n = chain_size(name)
    if n is not None:
        path = chain_urdf(n, store.root() / "robots")
        return Robot.from_urdf(path, ee_frame="ee_link", name=name)
    raise RobotNotFound(name, [*robot_names(), "chain<N>"],
                        " Or load any URDF with optarm.Robot.from_urdf(path).")


ROBOT_FILES = (".urdf", ".xacro", ".xml", ".mjcf")
"""Endings of the robot files `load_robot` reads: URDF, xacro, MJCF (.xml, .mjcf)."""


def _from_file(path: str) -> Robot:
    if path.endswith((".xml", ".mjcf")):
        return Robot.from_mjcf(path)
    return Robot.from_urdf(path)


def robot_from_spec(spec: str) -> Robot:
    """A robot from a name or a robot file (`load_robot`).

    Args:
        spec: a name of `robot_names` or the path of a robot file.

    Returns:
        The `Robot` that ``load_robot(spec)`` returns.
    """
    return load_robot(spec)


@functools.cache
def shared_robot(spec: str) -> Robot:
    """`robot_from_spec(spec)`, built once per process and shared by its callers."""
    return robot_from_spec(spec)
