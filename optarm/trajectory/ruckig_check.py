"""A quintic checked against ruckig's time-optimal, jerk-limited trajectory.

ruckig computes, for the same start and target states (position, velocity, acceleration of
every joint) and the same velocity, acceleration and jerk limits, the shortest trajectory that
respects them. A quintic that respects the limits can never be shorter; one that is shorter
must break a limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import per_joint
from optarm.errors import InputError, MissingDependency
from optarm.trajectory.quintic import Quintic

__all__ = ["RuckigComparison", "compare_with_ruckig", "ruckig_trajectory"]

# A peak may exceed its limit by this relative margin and still count as within it.
_LIMIT_MARGIN = 1e-9


def _ruckig():
    try:
        import ruckig
    except ImportError:
        raise MissingDependency("ruckig", "trajectory", "Comparing with ruckig") from None
    return ruckig


@dataclass(frozen=True)
class RuckigComparison:
    """The quintic against ruckig.

    Attributes:
        ruckig_duration: ruckig's time-optimal duration under the limits [s].
        quintic_duration: the quintic's duration [s].
        within_limits: the quintic's peaks are all within the limits.
        peak_velocity, peak_acceleration, peak_jerk: (n,) the quintic's peaks.
        boundary_error: largest difference between the two trajectories' end states
            (position, velocity, acceleration).
        t: (N,) sample times of the quintic.
        ruckig_q, ruckig_qd, ruckig_qdd: (N, n) ruckig's trajectory computed with
            minimum_duration = the quintic's duration, sampled at t (None when the quintic is
            shorter than ruckig's optimum, so that ruckig cannot match its duration).
    """

    ruckig_duration: float
    quintic_duration: float
    within_limits: bool
    peak_velocity: np.ndarray
    peak_acceleration: np.ndarray
    peak_jerk: np.ndarray
    boundary_error: float
    t: np.ndarray = field(repr=False)
    ruckig_q: np.ndarray | None = field(repr=False, default=None)
    ruckig_qd: np.ndarray | None = field(repr=False, default=None)
    ruckig_qdd: np.ndarray | None = field(repr=False, default=None)

    @property
    def duration_ratio(self) -> float:
        """quintic_duration / ruckig_duration (>= 1 for a quintic within the limits)."""
        return self.quintic_duration / self.ruckig_duration


def ruckig_trajectory(start: tuple, target: tuple, max_velocity: np.ndarray,
                      max_acceleration: np.ndarray, max_jerk: np.ndarray,
                      minimum_duration: float | None = None):
    """Ruckig's trajectory between two (position, velocity, acceleration) states."""
    ruckig = _ruckig()
    n = len(start[0])
    inp = ruckig.InputParameter(n)
    inp.current_position, inp.current_velocity, inp.current_acceleration = (
        list(map(float, s)) for s in start)
    inp.target_position, inp.target_velocity, inp.target_acceleration = (
        list(map(float, s)) for s in target)
    inp.max_velocity = list(map(float, max_velocity))
    inp.max_acceleration = list(map(float, max_acceleration))
    inp.max_jerk = list(map(float, max_jerk))
    if minimum_duration is not None:
        inp.minimum_duration = float(minimum_duration)
    trajectory = ruckig.Trajectory(n)
    try:
        result = ruckig.Ruckig(n).calculate(inp, trajectory)
    except ruckig.RuckigError as error:  # limits ruckig's numerics cannot handle
        lines = [line.strip() for line in str(error).replace("[ruckig]", "").splitlines()]
        first = next((line for line in lines if line), "no message")
        raise InputError(f"ruckig refused the trajectory ({first}); are the limits too small or "
                         "too large for its numerics?") from None
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise InputError(f"ruckig could not compute a trajectory ({result}); check that the "
                         "boundary states are within the limits.")
    return trajectory


def compare_with_ruckig(traj: Quintic, max_velocity: ArrayLike, max_acceleration: ArrayLike,
                        max_jerk: ArrayLike, dt: float = 1e-3) -> RuckigComparison:
    """Compare a quintic with ruckig's optimum on the same boundary states and limits.

    Args:
        traj: the `Quintic`.
        max_velocity: (n,) or scalar velocity limits (> 0).
        max_acceleration: (n,) or scalar acceleration limits (> 0).
        max_jerk: (n,) or scalar jerk limits (> 0).
        dt: sampling step of the resampled ruckig trajectory [s].

    Returns:
        A `RuckigComparison`: both durations, the quintic's peaks and whether they are within
        the limits, and ruckig's trajectory of the quintic's duration sampled at the quintic's
        sample times (None when the quintic is shorter than ruckig's optimum).
    """
    if not isinstance(traj, Quintic):
        raise InputError(f"compare_with_ruckig needs a trajectory.Quintic. Got {traj!r}.")
    n = traj.dofs
    where = "trajectory.compare_with_ruckig"
    limits = [per_joint(name, v, n, where, positive=True)
              for name, v in (("max_velocity", max_velocity),
                              ("max_acceleration", max_acceleration), ("max_jerk", max_jerk))]
    start, end = traj.start_state, traj.end_state
    optimum = ruckig_trajectory(start, end, *limits)
    pv, pa, pj = traj.peaks()
    within = all((p <= lim * (1 + _LIMIT_MARGIN)).all() for p, lim in zip((pv, pa, pj), limits,
                                                                         strict=True))
    t, *_ = traj.sample(dt)
    samples = (None, None, None)
    if traj.duration >= optimum.duration:
        matched = ruckig_trajectory(start, end, *limits, minimum_duration=traj.duration)
        states = [matched.at_time(float(ti)) for ti in t]
        samples = tuple(np.array([s[k] for s in states]) for k in range(3))
    final = optimum.at_time(optimum.duration)
    boundary = max(float(np.abs(np.asarray(final[k]) - end[k]).max()) for k in range(3))
    return RuckigComparison(
        ruckig_duration=float(optimum.duration), quintic_duration=traj.duration,
        within_limits=bool(within), peak_velocity=pv, peak_acceleration=pa, peak_jerk=pj,
        boundary_error=boundary, t=t, ruckig_q=samples[0], ruckig_qd=samples[1],
        ruckig_qdd=samples[2])
