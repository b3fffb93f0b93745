"""Inverse kinematics on the symbolic model: tasks, a posture, and `solve`.

>>> from optarm import ik
>>> res = ik.solve(robot, ik.PositionRoll([-0.5, -0.2, 0.5, np.pi / 3]), q_init, line_search=True)

`tasks` defines what to reach, `problem` the IK problem on the symbolic model (shared by every
method), `options` the validated options, `limits` and `restarts` what the constrained methods
share, `solvers` one module per method and the registry, `api` the `solve` entry point.
"""

from optarm.ik.api import solve, solve_batch, wrap_joints
from optarm.ik.restarts import RESTARTS
from optarm.ik.result import STATUSES, BatchResult, IKResult, IKWarning
from optarm.ik.solvers import METHODS
from optarm.ik.tasks import Pose, Position, PositionRoll, Posture, Task

__all__ = ["solve", "solve_batch", "BatchResult", "METHODS", "Task", "Position", "PositionRoll",
           "Pose", "Posture", "IKResult", "IKWarning", "STATUSES", "wrap_joints", "RESTARTS"]
