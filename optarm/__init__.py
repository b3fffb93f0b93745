"""optarm: optimization-based inverse kinematics, trajectories and dynamics of serial arms.

One symbolic CasADi model per robot, written once from its URDF, gives forward kinematics,
Jacobians and the RNEA with everything derived from it; every solver works on that model.
The layers, from the bottom: `symbolic` (CasADi expressions), `compile` (C code, the cache),
`robot` (the `Robot`), the solvers (`ik`, `trajectory`, `simulate`) and `codegen`, then
`experiments` and `study`, and the tools (`cli`, `viz`, `plots`, `peers`, `benchmark`); see
docs/architecture.md.
"""

from optarm import codegen, ik, simulate, trajectory
from optarm.errors import (
    CacheWarning,
    CompilerError,
    FrameNotFound,
    InputError,
    MissingDependency,
    OptarmError,
    PeerError,
    ProblemError,
    RobotNotFound,
    SolverNotFound,
    SolveWarning,
    UnsupportedJointError,
    URDFError,
    URDFWarning,
)
from optarm.robot import Robot, load_robot, robot_names
from optarm.rotations import matrix_from_rpy, rpy_from_matrix, wrap_angles

__version__ = "0.1.0"

__all__ = [
    "Robot",
    "load_robot",
    "robot_names",
    "rpy_from_matrix",
    "matrix_from_rpy",
    "wrap_angles",
    "OptarmError",
    "URDFError",
    "UnsupportedJointError",
    "FrameNotFound",
    "RobotNotFound",
    "InputError",
    "MissingDependency",
    "ProblemError",
    "SolverNotFound",
    "CompilerError",
    "PeerError",
    "URDFWarning",
    "SolveWarning",
    "CacheWarning",
    "ik",
    "trajectory",
    "simulate",
    "codegen",
]
