"""Inverse kinematics on the symbolic model: tasks, a posture, and `solve`.

>>> from optarm import ik
>>> res = ik.solve(robot, ik.PositionRoll([-0.5, -0.2, 0.5, np.pi / 3]), q_init, line_search=True)
"""

from optarm.ik.result import STATUSES, IKResult, IKWarning
from optarm.ik.solve import METHODS, solve, wrap_joints
from optarm.ik.tasks import Pose, Position, PositionRoll, Posture, Task

__all__ = ["solve", "METHODS", "Task", "Position", "PositionRoll", "Pose", "Posture", "IKResult",
           "IKWarning", "STATUSES", "wrap_joints"]
