"""Trajectories: quintic joint polynomials (checked against ruckig) and Cartesian lines."""

from optarm.trajectory.cartesian import DEFAULT_GAINS, LineTracking, distance_to_segment, track_line
from optarm.trajectory.quintic import (
    REST_TO_REST_PEAKS,
    Quintic,
    minimum_quintic_duration,
    quintic_coefficients,
)
from optarm.trajectory.ruckig_check import RuckigComparison, compare_with_ruckig

__all__ = ["quintic_coefficients", "Quintic", "minimum_quintic_duration", "REST_TO_REST_PEAKS",
           "compare_with_ruckig", "RuckigComparison", "track_line", "LineTracking",
           "DEFAULT_GAINS", "distance_to_segment"]
