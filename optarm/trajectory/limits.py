"""Kinematic and torque limits of trajectories: defaults from the URDF, checked once."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_vector, per_joint
from optarm.errors import InputError

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["TrajectoryLimits", "limit_vector", "trajectory_limits"]


def limit_vector(name: str, value: ArrayLike | None, default: np.ndarray, where: str) -> np.ndarray:
    """A (nq,) limit > 0 from a scalar, a (nq,) vector or None (`default`); inf allowed.

    Raises:
        InputError: not numbers, the wrong length, NaN, or not > 0 (names the argument).
    """
    if value is None:
        return np.array(default, dtype=float)
    return per_joint(name, value, len(default), where, positive=True, infinite=True)


@dataclass(frozen=True)
class TrajectoryLimits:
    """Resolved (nq,) limits: joint range [rad, m], velocity, acceleration, jerk, effort."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    effort: np.ndarray

    def start_state(self, q: ArrayLike, qd: ArrayLike | None, qdd: ArrayLike | None,
                    jerk_model: bool, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A motion's start state (q, q̇, q̈) checked against the limits (None: zero).

        Raises:
            InputError: outside the limits, the wrong size, or q̈ given to the acceleration
                model (whose q̈ jumps at knots).
        """
        nq = len(self.lower)
        q0 = as_vector("q_start", q, nq, where)
        if (q0 < self.lower).any() or (q0 > self.upper).any():
            raise InputError(f"The 'q_start' of {where} is outside the joint limits.")
        qd0 = np.zeros(nq) if qd is None else as_vector("start_velocity", qd, nq, where)
        if (np.abs(qd0) > self.velocity).any():
            raise InputError(f"The 'start_velocity' of {where} exceeds the velocity limit.")
        if qdd is not None and not jerk_model:
            raise InputError(f"The 'start_acceleration' of {where} needs the jerk model (a jerk "
                             "cost or a jerk limit); the acceleration model's q̈ jumps at knots.")
        qdd0 = np.zeros(nq) if qdd is None else as_vector("start_acceleration", qdd, nq, where)
        if (np.abs(qdd0) > self.acceleration).any():
            raise InputError(f"The 'start_acceleration' of {where} exceeds the acceleration "
                             "limit.")
        return q0, qd0, qdd0

    def as_dict(self) -> dict[str, list[float]]:
        """The limits as lists (for reports; inf kept as float inf)."""
        return {k: getattr(self, k).tolist() for k in
                ("lower", "upper", "velocity", "acceleration", "jerk", "effort")}


def trajectory_limits(robot: Robot, where: str, velocity_limit: ArrayLike | None = None,
                      acceleration_limit: ArrayLike | None = None,
                      jerk_limit: ArrayLike | None = None,
                      effort_limit: ArrayLike | None = None) -> TrajectoryLimits:
    """The limits of a trajectory, each checked (`limit_vector`).

    None means the URDF's velocity and effort limits, and no acceleration or jerk limit; URDF
    limits of 0 (unset) count as unlimited.
    """
    nq = robot.nq
    unlimited = np.full(nq, np.inf)

    def urdf(values: np.ndarray) -> np.ndarray:
        return np.where(values > 0, values, np.inf)

    return TrajectoryLimits(
        lower=np.array(robot.lower, dtype=float), upper=np.array(robot.upper, dtype=float),
        velocity=limit_vector("velocity_limit", velocity_limit, urdf(robot.velocity_limit), where),
        acceleration=limit_vector("acceleration_limit", acceleration_limit, unlimited, where),
        jerk=limit_vector("jerk_limit", jerk_limit, unlimited, where),
        effort=limit_vector("effort_limit", effort_limit, urdf(robot.effort_limit), where))
