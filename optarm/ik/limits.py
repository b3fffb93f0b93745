"""Joint limits as the constrained IK methods see them: validation, periodic joints, the guess."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm.compile.constants import PERIODIC_SLACK
from optarm.errors import InputError, caller_level
from optarm.ik.result import IKWarning

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["resolve_limits", "clip_guess", "LIMIT_TOLERANCE", "Box", "PERIODIC_SLACK"]

LIMIT_TOLERANCE = 1e-9
"""Largest violation of a limit a constrained method may return (it returns none)."""


def resolve_limits(robot: Robot, limits: tuple[ArrayLike, ArrayLike] | None,
                   where: str) -> tuple[np.ndarray, np.ndarray]:
    """Validated (lower, upper) joint limits; default the robot's (±inf for continuous joints).

    Raises:
        InputError: not a pair, wrong lengths, NaN, lower > upper, lower = +inf or
            upper = -inf (naming the joint).
    """
    if limits is None:
        return robot.lower.copy(), robot.upper.copy()
    try:
        lower, upper = limits
        lower = np.asarray(lower, dtype=float)
        upper = np.asarray(upper, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"The 'limits' option of {where} must be a pair (lower, upper) of "
                         f"({robot.nq},) arrays. Got {limits!r}.") from None
    for name, value in (("lower", lower), ("upper", upper)):
        if value.shape != (robot.nq,):
            raise InputError(f"The 'limits' option of {where} needs {name} of shape "
                             f"({robot.nq},). Got shape {value.shape}.")
        if np.isnan(value).any():
            raise InputError(f"The 'limits' option of {where} has NaN in {name}.")
    bad = np.flatnonzero((lower == np.inf) | (upper == -np.inf))
    if bad.size:
        k = int(bad[0])
        raise InputError(f"The 'limits' option of {where} has an empty range for joint "
                         f"'{robot.joint_names[k]}': lower {lower[k]:g}, upper {upper[k]:g} "
                         "(lower must be below +inf and upper above -inf).")
    bad = np.flatnonzero(lower > upper)
    if bad.size:
        k = int(bad[0])
        raise InputError(f"The 'limits' option of {where} has lower > upper for joint "
                         f"'{robot.joint_names[k]}': lower {lower[k]:g}, upper {upper[k]:g}.")
    return lower, upper




@dataclass(frozen=True)
class Box:
    """The joint limits as the constrained solvers see them.

    A revolute joint whose range spans a full turn (upper − lower >= 2π − `PERIODIC_SLACK`,
    e.g. ±π or ±2π) is periodic: every angle has an equivalent within its range, so its bound
    is an artificial cut, not an end-stop, and cutting the circle there only creates spurious
    local minima. The solvers leave periodic joints unbounded and `into_range` returns the
    equivalent angle within the limits (moved by at most the range's shortfall from a full
    turn, ~4e-9 rad for ±3.14159265). Every other joint keeps its bounds.

    Attributes:
        lower, upper: (nq,) the limits every returned q satisfies.
        solver_lower, solver_upper: the bounds given to the solver (±inf where periodic).
        periodic: (nq,) mask of the periodic joints.
    """

    lower: np.ndarray
    upper: np.ndarray
    solver_lower: np.ndarray
    solver_upper: np.ndarray
    periodic: np.ndarray

    @classmethod
    def of(cls, robot: Robot, lower: np.ndarray, upper: np.ndarray) -> Box:
        """The box of limits (lower, upper), its periodic joints found from the robot's."""
        angular = np.array([kind != "prismatic" for kind in robot.joint_types])
        periodic = angular & (upper - lower >= 2 * np.pi - PERIODIC_SLACK)
        return cls(lower, upper, np.where(periodic, -np.inf, lower),
                   np.where(periodic, np.inf, upper), periodic)

    def subset(self, joints: list[int]) -> Box:
        """The box of some joints (e.g. a problem's active joints), in their order."""
        return Box(self.lower[joints], self.upper[joints], self.solver_lower[joints],
                   self.solver_upper[joints], self.periodic[joints])

    def into_range(self, q: np.ndarray) -> np.ndarray:
        """Q with periodic joints moved by the fewest whole turns into their range."""
        turn = 2 * np.pi
        out = q.copy()
        k = self.periodic & np.isfinite(q)
        low = k & (out < self.lower)
        out[low] += turn * np.ceil((self.lower[low] - out[low]) / turn)
        high = k & (out > self.upper)
        out[high] -= turn * np.ceil((out[high] - self.upper[high]) / turn)
        return np.clip(out, self.lower, self.upper)  # the sliver short of a full turn


def clip_guess(robot: Robot, q0: np.ndarray, lower: np.ndarray, upper: np.ndarray,
               where: str) -> np.ndarray:
    """The guess clipped into the limits; an `IKWarning` names the joints that were outside."""
    if all(lo <= x <= hi for lo, x, hi in zip(lower.tolist(), q0.tolist(), upper.tolist(),
                                               strict=True)):
        return q0
    clipped = np.clip(q0, lower, upper)
    outside = np.flatnonzero(clipped != q0)
    if outside.size:
        names = ", ".join(f"'{robot.joint_names[k]}' ({q0[k]:.4g} not in [{lower[k]:.4g}, "
                          f"{upper[k]:.4g}])" for k in outside)
        warnings.warn(IKWarning(f"{where}: the initial guess is outside the limits for {names}; "
                                "it was clipped into them."), stacklevel=caller_level())
    return clipped
