"""Trajectories: quintics, Cartesian lines, optimized motions and time-optimal retiming.

Quintics are checked against ruckig; `optimize` solves rest-to-rest motions with hard limits
(fatrop or IPOPT), an `Optimizer` re-solves them warm (or by real-time iterations, one
condensed QP per step) and `receding_horizon` runs them as a model-predictive loop; `retime`
times a spline path in minimum time (TOPP-RA).
"""

from optarm.trajectory.cartesian import DEFAULT_GAINS, LineTracking, distance_to_segment, track_line
from optarm.trajectory.optimize import optimize
from optarm.trajectory.optimizer import FATROP_KNOTS, MAX_KNOTS, MODES, SOLVERS, Optimizer
from optarm.trajectory.quintic import (
    REST_TO_REST_PEAKS,
    Quintic,
    minimum_quintic_duration,
    quintic_coefficients,
)
from optarm.trajectory.receding import RecedingLog, receding_horizon
from optarm.trajectory.result import Trajectory
from optarm.trajectory.retime import TimedPath, retime
from optarm.trajectory.rti import RTI_PATIENCE, RTI_RESIDUAL
from optarm.trajectory.ruckig_check import RuckigComparison, compare_with_ruckig

__all__ = ["quintic_coefficients", "Quintic", "minimum_quintic_duration", "REST_TO_REST_PEAKS",
           "compare_with_ruckig", "RuckigComparison", "track_line", "LineTracking",
           "DEFAULT_GAINS", "distance_to_segment", "optimize", "Optimizer", "Trajectory",
           "receding_horizon", "RecedingLog", "retime",
           "TimedPath", "SOLVERS", "MODES", "MAX_KNOTS", "FATROP_KNOTS", "RTI_PATIENCE",
           "RTI_RESIDUAL"]
