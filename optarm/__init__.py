"""optarm: optimization-based inverse kinematics, trajectories and dynamics of serial arms.

One symbolic CasADi model per robot, written once from its URDF, gives forward kinematics,
Jacobians and the RNEA with everything derived from it; every solver works on that model.
"""

from optarm.errors import (
    FrameNotFound,
    InputError,
    MissingDependency,
    OptarmError,
    ProblemError,
    RobotNotFound,
    SolverNotFound,
    UnsupportedJointError,
    URDFError,
)
from optarm.model import Robot, load_robot, robot_names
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
]
