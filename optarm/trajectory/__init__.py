"""Trajectories: quintics, Cartesian lines, optimized motions and time-optimal retiming.

Quintics are checked against ruckig; `optimize` solves rest-to-rest motions with hard limits
(fatrop or IPOPT); `retime` times a spline path in minimum time (TOPP-RA).
"""

from optarm.trajectory.cartesian import DEFAULT_GAINS, LineTracking, distance_to_segment, track_line
from optarm.trajectory.optimize import Trajectory, optimize
from optarm.trajectory.quintic import (
    REST_TO_REST_PEAKS,
    Quintic,
    minimum_quintic_duration,
    quintic_coefficients,
)
from optarm.trajectory.retime import TimedPath, retime
from optarm.trajectory.ruckig_check import RuckigComparison, compare_with_ruckig

__all__ = ["quintic_coefficients", "Quintic", "minimum_quintic_duration", "REST_TO_REST_PEAKS",
           "compare_with_ruckig", "RuckigComparison", "track_line", "LineTracking",
           "DEFAULT_GAINS", "distance_to_segment", "optimize", "Trajectory", "retime",
           "TimedPath"]
