"""The robot's symbolic model as a task sees it: placements, Jacobians, the centre of mass."""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca

from optarm.errors import InputError
from optarm.robot import built_once
from optarm.symbolic import Frame

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["SymbolicRobot", "symbolic_robot"]


class SymbolicRobot:
    """The robot's symbolic model as a task sees it: CasADi SX of the joint positions q.

    Attributes:
        robot: the `optarm.Robot`.
        q: (nq,) SX symbols of the joint positions.
    """

    def __init__(self, robot: Robot):
        self.robot = robot
        self.q = robot.symbolic.q

    def frame(self, frame: str | None = None) -> Frame:
        """The `Frame` of a name (None: the ee frame); `FrameNotFound` lists the valid ones."""
        return self.robot.frame(frame)

    def placement(self, frame: str | None = None) -> tuple[ca.SX, ca.SX]:
        """World rotation (3, 3) and position (3,) [m] of a frame (None: the ee frame)."""
        return self.robot.symbolic.placement(self.robot.frame(frame))

    def relative_placement(self, frame: str | None,
                           reference: str | None) -> tuple[ca.SX, ca.SX]:
        """Rotation (3, 3) and position (3,) [m] of `frame` in `reference` (None: ee frame).

        It depends on the joints between the two frames only.
        """
        robot = self.robot
        return robot.symbolic.relative_placement(robot.frame(frame), robot.frame(reference))

    def pose(self, frame: str | None = None) -> ca.SX:
        """The (4, 4) homogeneous transform T_world_frame."""
        R, p = self.placement(frame)
        return ca.vertcat(ca.horzcat(R, p), ca.DM([[0, 0, 0, 1]]))

    def jacobian(self, frame: str | None = None) -> ca.SX:
        """Geometric Jacobian (6, nq) of a frame: [linear; angular], world axes, its origin."""
        return self.robot.symbolic.jacobian(self.robot.frame(frame))

    def com(self) -> ca.SX:
        """Centre of mass (3,) of the moving bodies in the world [m]."""
        model = self.robot.symbolic
        total, weighted = 0.0, ca.SX.zeros(3)
        for k, body in enumerate(self.robot.bodies):
            if body.mass > 0:
                weighted += body.mass * (model.positions[k] + model.rotations[k] @ ca.DM(body.com))
                total += body.mass
        if total <= 0:
            raise InputError(f"The robot '{self.robot.name}' has no mass: it has no centre of "
                             "mass (ik.Com).")
        return weighted / total


@built_once(key=lambda robot: ())
def symbolic_robot(robot: Robot) -> SymbolicRobot:
    """The robot's `SymbolicRobot` (one per robot)."""
    return SymbolicRobot(robot)
