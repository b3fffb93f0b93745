"""The symbolic model: CasADi SX expressions of a joint tree, written once.

The bottom layer of optarm: it imports nothing of optarm. `tree` holds the joint tree's data,
`maths` the robot-independent helpers, `kinematics` the placements and Jacobians of every
frame, `dynamics` the RNEA and what derives from it.
"""

from optarm.symbolic.dynamics import GRAVITY, dynamics_functions, rnea_expression
from optarm.symbolic.kinematics import SymbolicModel
from optarm.symbolic.maths import (
    axis_rotation,
    cholesky_solve,
    gram,
    log3,
    rpy_rates_from_omega,
    skew,
    wrap_angle,
)
from optarm.symbolic.tree import Body, Frame, Joint, Mimic

__all__ = ["Joint", "Mimic", "Body", "Frame", "SymbolicModel", "GRAVITY", "rnea_expression",
           "dynamics_functions", "skew", "axis_rotation", "cholesky_solve",
           "rpy_rates_from_omega", "log3", "wrap_angle", "gram"]
