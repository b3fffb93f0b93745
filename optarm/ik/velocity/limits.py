"""The limits of a differential-IK tick: configuration, velocity and acceleration.

`Limits` says what a tick must respect; `Limits.resolve` makes them (nq,) arrays for a robot.
Each joint's limits become one interval of the step Δq = v·dt, written as CasADi expressions
in the tick's kernel (`optarm.ik.velocity.kernel.step_bounds`, which the compiled tick and the
Python one share).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float
from optarm.errors import InputError
from optarm.ik.velocity.options import default

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Limits", "ResolvedLimits"]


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
    configuration_gain: float = default("configuration_gain")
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
