"""IK tasks: error rows of the symbolic model with a target, weights and tolerances.

`base` holds the `Task` base class (how to write one), `model` the symbolic view tasks build
on; `frames` the placement tasks, `directions` the axis tasks, `joints` the joint-space ones and
`com` the centre of mass.
"""

from optarm.ik.tasks.base import Binding, Task, is_built_in
from optarm.ik.tasks.com import Com
from optarm.ik.tasks.directions import Axis, LookAt
from optarm.ik.tasks.frames import Orientation, Pose, Position, PositionRoll, RelativePose
from optarm.ik.tasks.joints import JointCentering, Posture
from optarm.ik.tasks.model import SymbolicRobot, symbolic_robot

__all__ = ["Task", "Binding", "is_built_in", "SymbolicRobot", "symbolic_robot", "Position",
           "Orientation", "Pose",
           "PositionRoll", "RelativePose", "Axis", "LookAt", "Com", "Posture",
           "JointCentering"]
