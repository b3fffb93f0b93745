"""The robot layer: a `Robot` read from a URDF, with its symbolic model and numeric methods.

`urdf` reads the joint tree (Pinocchio's parser), `robot` is the `Robot` facade, `functions`
its function table and fast calls, `cache` what solvers build from a robot, `registry` the
robots known by name, `sampling` random configurations within limits.
"""

from optarm.robot.cache import BuildCache, built_once
from optarm.robot.registry import (
    load_robot,
    robot_from_spec,
    robot_names,
    shared_robot,
)
from optarm.robot.robot import Robot, as_robot
from optarm.robot.sampling import random_configuration

__all__ = ["Robot", "as_robot", "load_robot", "robot_names", "robot_from_spec", "shared_robot",
           "random_configuration", "BuildCache", "built_once"]
