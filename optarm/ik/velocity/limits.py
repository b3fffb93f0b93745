"""The limits of a differential-IK tick: configuration, velocity and acceleration.

A tick chooses Δq = v·dt. Each joint's limits become one interval of Δq (pink's and mink's
formulation):

- configuration: g_c(q_min − q) ≤ Δq ≤ g_c(q_max − q), g_c in (0, 1] the gain: at most that
  fraction of the distance to a limit is covered in one tick, so q nears it geometrically and
  never crosses it;
- velocity: −v_max·dt ≤ Δq ≤ v_max·dt;
- acceleration: (v_prev − a_max·dt)·dt ≤ Δq ≤ (v_prev + a_max·dt)·dt, v_prev the last tick's;
  and with an acceleration limit, braking before a joint limit: |v| ≤ −a_max·dt +
  √((a_max·dt)² + 2·a_max·d), d the distance left to the limit (moving at v for one tick, then
  braking at a_max, it stops before it).

When they do not intersect (a start outside the limits, a previous velocity beyond the
velocity limit), the tick takes the closest feasible interval instead and says so (status
"clamped"): velocity and acceleration first (what the motors can do), then the configuration
limits — a joint outside its range moves back towards it as fast as those allow.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float
from optarm.errors import InputError

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Limits", "ResolvedLimits", "tick_bounds"]


@dataclass(frozen=True)
class Limits:
    """What a differential-IK tick must respect, joint by joint.

    Attributes:
        configuration: keep q within `lower` and `upper` (default: the robot's limits).
        configuration_gain: g_c in (0, 1]: the fraction of the distance to a limit one tick may
            cover (pink's default 0.5).
        velocity: True (the robot file's velocity limits; a joint with none, or 0, is free),
            False (none), or a limit [rad/s or m/s] for every joint, or (nq,).
        acceleration: None (none), or a limit [rad/s² or m/s²] for every joint, or (nq,):
            |v − v_prev| ≤ a_max·dt.
        lower, upper: None (the robot's limits) or (nq,) [rad or m].
    """

    configuration: bool = True
    configuration_gain: float = 0.5
    velocity: bool | float | ArrayLike = True
    acceleration: float | ArrayLike | None = None
    lower: ArrayLike | None = None
    upper: ArrayLike | None = None

    def resolve(self, robot: Robot) -> ResolvedLimits:
        """The limits as (nq,) arrays for `robot` (±inf for none), checked.

        Raises:
            InputError: a gain outside (0, 1], a limit that is NaN or not positive, lower >
                upper, a vector of the wrong length.
        """
        where = "ik.Limits"
        n = robot.nq
        if not isinstance(self.configuration, (bool, np.bool_)):
            raise InputError(f"The 'configuration' of {where} must be True or False. "
                             f"Got {self.configuration!r}.")
        gain = as_float("configuration_gain", self.configuration_gain, where, 0.0, strict=True)
        if gain > 1:
            raise InputError(f"The 'configuration_gain' of {where} must be in (0, 1]. "
                             f"Got {gain}.")
        lower = robot.lower if self.lower is None else _vector("lower", self.lower, n, True)
        upper = robot.upper if self.upper is None else _vector("upper", self.upper, n, True)
        for name, values, wrong in (("lower", lower, np.inf), ("upper", upper, -np.inf)):
            if np.any(values == wrong):
                k = int(np.argmax(values == wrong))
                raise InputError(f"{where}: the {name} limit of joint '{robot.joint_names[k]}' "
                                 f"is {wrong}; no q is within it (use {-wrong} for none).")
        if np.any(lower > upper):
            k = int(np.argmax(lower > upper))
            raise InputError(f"{where}: the lower limit of joint '{robot.joint_names[k]}' "
                             f"({lower[k]}) is above its upper limit ({upper[k]}).")
        if not self.configuration:
            lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
        if self.velocity is True or (isinstance(self.velocity, np.bool_) and self.velocity):
            given = np.asarray(robot.velocity_limit, dtype=float)
            velocity = np.where(given > 0, given, np.inf)
        elif self.velocity is False or self.velocity is None:
            velocity = np.full(n, np.inf)
        else:
            velocity = _positive("velocity", self.velocity, n)
        acceleration = np.full(n, np.inf) if self.acceleration is None else _positive(
            "acceleration", self.acceleration, n)
        return ResolvedLimits(np.array(lower, dtype=float), np.array(upper, dtype=float), gain,
                              velocity, acceleration)


def _vector(name: str, value: ArrayLike, n: int, infinite: bool) -> np.ndarray:
    try:
        if np.asarray(value).dtype.kind not in "iuf":   # (no text, no booleans)
            raise TypeError
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"The '{name}' of ik.Limits must be numbers. Got {value!r}.") from None
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise InputError(f"The '{name}' of ik.Limits must be one number or {n} (one per "
                         f"joint). Got shape {array.shape}.")
    if np.isnan(array).any() or (not infinite and not np.isfinite(array).all()):
        raise InputError(f"The '{name}' of ik.Limits must be {'non-NaN' if infinite else 'finite'}"
                         f" numbers. Got {array.tolist()}.")
    return array


def _positive(name: str, value: ArrayLike, n: int) -> np.ndarray:
    array = _vector(name, value, n, True)
    if np.any(~(array > 0)):
        raise InputError(f"The '{name}' limits of ik.Limits must be > 0 (inf for none). "
                         f"Got {array.tolist()}.")
    return array


@dataclass(frozen=True)
class ResolvedLimits:
    """`Limits` for one robot: (nq,) arrays, ±inf where a joint has none."""

    lower: np.ndarray
    upper: np.ndarray
    configuration_gain: float
    velocity: np.ndarray
    acceleration: np.ndarray


def tick_bounds(limits: ResolvedLimits, q: np.ndarray, v_prev: np.ndarray,
                dt: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """The interval [lo, hi] of Δq = v·dt of every joint, and whether one was clamped.

    The formulation of the module docstring, in NumPy (the C tick computes the same).
    """
    step = limits.velocity * dt
    lo = np.maximum(-step, (v_prev - limits.acceleration * dt) * dt)
    hi = np.minimum(step, (v_prev + limits.acceleration * dt) * dt)
    clamped = bool(np.any(lo > hi))
    # motors first: the velocity window's point nearest the acceleration window
    nearest = np.clip(v_prev * dt, -step, step)
    lo, hi = np.where(lo > hi, nearest, lo), np.where(lo > hi, nearest, hi)
    g = limits.configuration_gain
    c_lo, c_hi = g * (limits.lower - q), g * (limits.upper - q)   # (±inf without limits)
    a = limits.acceleration
    with np.errstate(invalid="ignore"):   # (inf − inf where a joint has neither limit)
        brake_hi = (-a * dt + np.sqrt((a * dt) ** 2 + 2 * a * np.maximum(limits.upper - q, 0)))
        brake_lo = (-a * dt + np.sqrt((a * dt) ** 2 + 2 * a * np.maximum(q - limits.lower, 0)))
    finite = np.isfinite(a)
    c_hi = np.where(finite, np.minimum(c_hi, brake_hi * dt), c_hi)
    c_lo = np.where(finite, np.maximum(c_lo, -brake_lo * dt), c_lo)
    out_lo, out_hi = np.maximum(lo, c_lo), np.minimum(hi, c_hi)
    empty = out_lo > out_hi
    clamped = clamped or bool(np.any(empty))
    # outside its range: towards it, as fast as the motors allow
    toward = np.where(c_lo > hi, hi, lo)
    return np.where(empty, toward, out_lo), np.where(empty, toward, out_hi), clamped
