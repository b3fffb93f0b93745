"""Inverse kinematics on the symbolic model: tasks and constraints you compose, and `solve`.

>>> from optarm import ik
>>> res = ik.solve(robot, ik.PositionRoll([-0.5, -0.2, 0.5, np.pi / 3]), q_init, line_search=True)
>>> res = ik.solve(robot, [ik.Pose(T_l, frame="left_tool"), ik.Pose(T_r, frame="right_tool")],
...                q_init, method="qp",
...                constraints=[ik.Axis("tool0", [0, 0, 1], [0, 0, -1], tolerance=0.05)])

`tasks` defines what to reach (one module per family, and the `Task` base to write your own),
`problem` lowers tasks and constraints onto the symbolic model (shared by every method),
`layout` names its parameter vector, `kernels` are the CasADi functions the solvers evaluate,
`options` the options (each declared once), `limits` the joint limits the constrained methods
keep, `solvers` one module per method and the registry, `solver` the `Solver` you hold, `api`
the one-shot `solve` entry points.
"""

from optarm.ik.analytic import (
    AnalyticBatch,
    AnalyticSolutions,
    Decomposition,
    all_solutions,
    all_solutions_batch,
    decomposition,
)
from optarm.ik.api import solve, solve_batch, wrap_joints
from optarm.ik.options import (
    RESTARTS,
    ConstrainedOptions,
    GaussNewtonOptions,
    IKOptions,
    NLPOptions,
    QPOptions,
)
from optarm.ik.problem import CONSTRAINT_TOLERANCE, Problem
from optarm.ik.result import STATUSES, BatchResult, IKResult, IKWarning
from optarm.ik.solver import Solver
from optarm.ik.solvers import METHODS
from optarm.ik.tasks import (
    Axis,
    Com,
    JointCentering,
    LookAt,
    Orientation,
    Pose,
    Position,
    PositionRoll,
    Posture,
    RelativePose,
    SymbolicRobot,
    Task,
)
from optarm.ik.velocity import (
    TICK_STATUSES,
    Limits,
    ServoLog,
    TickInfo,
    VelocityController,
    servo,
    velocity,
)

__all__ = ["solve", "solve_batch", "Solver", "IKOptions", "ConstrainedOptions",
           "GaussNewtonOptions", "QPOptions", "NLPOptions", "BatchResult", "METHODS", "Task",
           "SymbolicRobot",
           "Position", "Orientation", "Pose", "PositionRoll", "RelativePose", "Axis", "LookAt",
           "Com", "Posture", "JointCentering", "Problem", "IKResult", "IKWarning", "STATUSES",
           "wrap_joints", "RESTARTS", "CONSTRAINT_TOLERANCE", "VelocityController", "Limits",
           "TickInfo", "velocity", "TICK_STATUSES", "servo", "ServoLog", "all_solutions",
           "all_solutions_batch", "AnalyticSolutions", "AnalyticBatch", "decomposition",
           "Decomposition"]
