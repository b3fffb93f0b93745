"""Tasks on the direction of a frame axis: along a world direction, or pointing at a point."""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm.errors import InputError
from optarm.ik.tasks.base import Task, built_in, vector_target
from optarm.ik.tasks.numbers import isclose_unit

__all__ = ["Axis", "LookAt", "angle_between", "rotation_between", "ANGLE_EPSILON"]

ANGLE_EPSILON = 1e-12
"""The norm ‖u × v‖ is taken as sqrt(‖u × v‖² + ε²) − ε: differentiable where the vectors are
parallel (the angle is then off by at most ε [rad])."""


def angle_between(u: ca.SX, v: ca.SX) -> ca.SX:
    """The angle in [0, π] between two 3-vectors of any non-zero length, atan2(‖u×v‖, u·v).

    Differentiable everywhere but where u or v vanish (see `ANGLE_EPSILON`): its derivative is
    the exact one except within ε of alignment, where it goes to zero instead of being
    undefined.
    """
    c = ca.cross(u, v)
    sine = ca.sqrt(ca.dot(c, c) + ANGLE_EPSILON**2) - ANGLE_EPSILON
    return ca.atan2(sine, ca.dot(u, v))


_SMALL = 1e-10   # below this squared sine, θ/sin θ by its Taylor series (as log3)


def rotation_between(u: ca.SX, d: ca.SX) -> ca.SX:
    """The rotation vector θ·n̂ turning unit u onto unit d (its norm is the angle θ).

    Smooth at θ = 0 (there ≈ u × d), exact away from it: θ/sin θ · (u × d), also next to
    θ = π. At exactly θ = π its axis is undefined and it is zero: a stationary point of the
    least squares whose error (the angle, `angle_between`) is π, so a solve that stops there
    reports it unsolved.
    """
    w = ca.cross(u, d)
    s2 = ca.dot(w, w)
    aligned = (s2 < _SMALL) * (ca.dot(u, d) > 0)
    s = ca.sqrt(s2 + 1e-300)
    factor = ca.if_else(aligned, 1 + s2 / 6, ca.atan2(s, ca.dot(u, d)) / s)
    return factor * w


def _unit(task: Task, name: str, value: ArrayLike) -> np.ndarray:
    v = vector_target(task, value, 3, f"the {name}, a 3-vector", name)
    if not isclose_unit(v):
        raise InputError(f"The '{name}' argument of {task.where} must not be zero. "
                         f"Got {v.tolist()}.")
    return v / np.linalg.norm(v)


def _axis(task: Task, value: ArrayLike) -> tuple[float, float, float]:
    return tuple(float(x) for x in _unit(task, "axis", value))


@built_in("axis")
class Axis(Task):
    """Align an axis of a frame with a world direction: e = the angle between them [rad].

    One row, in [0, π]: ``Axis("tool0", axis=[0, 0, 1], direction=[0, 0, -1])`` points the
    tool's z axis down, leaving the rotation about it free; as a constraint with
    ``tolerance=0.05`` the axis stays within 0.05 rad of the direction.

    Args:
        frame: the frame (None: the ee frame).
        axis: (3,) the axis in the frame's coordinates (normalised; part of the structure).
        direction: (3,) the world direction (normalised; the target).
        weight, tolerance, name: as `Task` (one number each).
    """

    def __init__(self, frame: str | None, axis: ArrayLike = (0.0, 0.0, 1.0),
                 direction: ArrayLike = (0.0, 0.0, 1.0), *, weight: ArrayLike = 1.0,
                 tolerance: ArrayLike = 0.0, name: str | None = None):
        self.axis = _axis(self, axis)
        super().__init__(direction, frame=frame, weight=weight, tolerance=tolerance, name=name,
                         size=1)

    def check_target(self, value):
        return _unit(self, "direction", value)

    @property
    def direction(self) -> np.ndarray:
        """The world direction (3,), unit."""
        return self.target

    def error(self, model, target):
        R, _ = model.placement(self.frame)
        return angle_between(R @ ca.DM(self.axis), target)

    def residual(self, model, target, error):
        R, _ = model.placement(self.frame)
        return rotation_between(R @ ca.DM(self.axis), target / ca.norm_2(target))


@built_in("axis")
class LookAt(Task):
    """Point an axis of a frame at a point: e = the angle to the line of sight [rad].

    One row: the angle between the axis and the line from the frame's origin to the point.

    Args:
        frame: the frame (a camera, a tool; None: the ee frame).
        point: (3,) the world point to look at [m] (the target).
        axis: (3,) the viewing axis in the frame's coordinates (default z; normalised).
        weight, tolerance, name: as `Task` (one number each).
    """

    def __init__(self, frame: str | None, point: ArrayLike, axis: ArrayLike = (0.0, 0.0, 1.0),
                 *, weight: ArrayLike = 1.0, tolerance: ArrayLike = 0.0,
                 name: str | None = None):
        self.axis = _axis(self, axis)
        super().__init__(point, frame=frame, weight=weight, tolerance=tolerance, name=name,
                         size=1)

    def check_target(self, value):
        return vector_target(self, value, 3, "a point [m]", "point")

    @property
    def point(self) -> np.ndarray:
        """The world point (3,) [m]."""
        return self.target

    def error(self, model, target):
        R, p = model.placement(self.frame)
        return angle_between(R @ ca.DM(self.axis), target - p)

    def residual(self, model, target, error):
        R, p = model.placement(self.frame)
        sight = target - p
        return rotation_between(R @ ca.DM(self.axis), sight / ca.norm_2(sight))
