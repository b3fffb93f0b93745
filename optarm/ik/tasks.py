"""IK tasks: what the end effector must reach, as symbolic error and Jacobian.

A task turns the robot's symbolic model into an error e(q, target) (zero when the task is met;
angle errors wrapped into (−π, π]) and its Jacobian ∂e/∂q. The target is a parameter of the
CasADi expressions, so one step function per task kind serves every target.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_matrix, as_vector
from optarm.errors import InputError
from optarm.symbolic import Frame, SymbolicModel, log3, rpy_rates_from_omega, wrap_angle

__all__ = ["Task", "Position", "PositionRoll", "Pose", "Posture"]

_ROTATION_TOLERANCE = 1e-6  # largest |R Rᵀ − I| entry of a pose target


class Task(ABC):
    """Abstract base: an end-effector task with a numeric target.

    Subclasses set `size` (rows of the error), `target_size` (length of the target
    parameter vector) and implement `expressions` and `parameters`.

    Args:
        frame: the frame that must meet the task; default the robot's ee frame.
    """

    kind: ClassVar[str] = "task"
    size: ClassVar[int] = 0
    target_size: ClassVar[int] = 0

    def __init__(self, frame: str | None = None):
        self.frame = frame

    @abstractmethod
    def expressions(self, model: SymbolicModel, frame: Frame,
                    target: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Error e (size,) and its Jacobian (size, nq) as SX of (model.q, target)."""

    @abstractmethod
    def parameters(self) -> np.ndarray:
        """The numeric target as the flat parameter vector of `expressions`."""

    def position(self) -> np.ndarray:
        """The target position (3,) [m]."""
        return self.parameters()[0:3]

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.parameters().round(6).tolist()})"


class Position(Task):
    """Reach a position: e = p(q) − p_d (3 rows, the linear rows of the Jacobian).

    Args:
        p: (3,) target position in the world [m].
        frame: the frame that must reach it; default the ee frame.
    """

    kind = "position"
    size = 3
    target_size = 3

    def __init__(self, p: ArrayLike, frame: str | None = None):
        super().__init__(frame)
        self.p = as_vector("p", p, 3, "ik.Position")

    def expressions(self, model, frame, target):
        _, p = model.placement(frame)
        J = model.jacobian(frame)
        return p - target, J[0:3, :]

    def parameters(self):
        return self.p


class PositionRoll(Task):
    """The lab's 4-DoF task: position and the roll angle of the frame.

    e = [p(q) − p_d; wrap(roll(q) − roll_d)] with the rows x, y, z and roll of the analytic
    Jacobian.

    Args:
        p_and_roll: (4,) ``[x, y, z, roll]`` [m, m, m, rad].
        frame: the frame that must reach it; default the ee frame.
    """

    kind = "position_roll"
    size = 4
    target_size = 4

    def __init__(self, p_and_roll: ArrayLike, frame: str | None = None):
        super().__init__(frame)
        self.p_and_roll = as_vector("p_and_roll", p_and_roll, 4, "ik.PositionRoll")

    def expressions(self, model, frame, target):
        R, p = model.placement(frame)
        J = model.jacobian(frame)
        roll = ca.atan2(R[2, 1], R[2, 2])
        roll_rate_row = (rpy_rates_from_omega(R) @ J[3:6, :])[0, :]
        e = ca.vertcat(p - target[0:3], wrap_angle(roll - target[3]))
        return e, ca.vertcat(J[0:3, :], roll_rate_row)

    def parameters(self):
        return self.p_and_roll


class Pose(Task):
    """Reach a full pose: e = [p(q) − p_d; log3(R(q) R_dᵀ)] (6 rows).

    The orientation error is the rotation vector taking the target orientation to the current
    one, in world axes (norm = the angle between them, in [0, π]); its Jacobian is the exact
    derivative (CasADi AD of the expression).

    Args:
        T_world_ee: (4, 4) target pose in the world.
        frame: the frame that must reach it; default the ee frame.
    """

    kind = "pose"
    size = 6
    target_size = 12

    def __init__(self, T_world_ee: ArrayLike, frame: str | None = None):
        super().__init__(frame)
        T = as_matrix("T_world_ee", T_world_ee, (4, 4), "ik.Pose")
        rows = T.tolist()
        (a, b, c, x), (d, e, f, y), (g, h, i, z) = rows[:3]
        det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
        gram = (a * a + b * b + c * c - 1, d * d + e * e + f * f - 1, g * g + h * h + i * i - 1,
                a * d + b * e + c * f, a * g + b * h + c * i, d * g + e * h + f * i)  # R Rᵀ − I
        if max(map(abs, gram)) > _ROTATION_TOLERANCE or det < 0:
            raise InputError("The 'T_world_ee' argument of ik.Pose must hold a rotation matrix "
                             "(orthonormal, determinant +1) in its upper-left 3x3 block.")
        self.T_world_ee = T
        self._parameters = np.array([x, y, z, a, d, g, b, e, h, c, f, i])

    def expressions(self, model, frame, target):
        R, p = model.placement(frame)
        R_d = ca.reshape(target[3:12], 3, 3)
        e = ca.vertcat(p - target[0:3], log3(R @ R_d.T))
        return e, ca.jacobian(e, model.q)

    def parameters(self):
        return self._parameters.copy()

    def __repr__(self) -> str:
        return f"Pose(p={self.T_world_ee[0:3, 3].round(6).tolist()})"


class Posture:
    """The lab's postural task: stay close to q_p, with weight w.

    Adds w·(q − q_p) to the error vector, so the Gauss-Newton step becomes
    Δq = −(JᵀJ + w²I)⁻¹(Jᵀe_x + w²e_q) (section 2.6).

    Args:
        q_posture: (nq,) postural configuration [rad, m].
        weight: w >= 0.
    """

    def __init__(self, q_posture: ArrayLike, weight: float = 1e-2):
        self.q_posture = as_vector("q_posture", q_posture, len(np.atleast_1d(q_posture)),
                                   "ik.Posture")
        self.weight = as_float("weight", weight, "ik.Posture", minimum=0.0)

    def __repr__(self) -> str:
        return f"Posture({self.q_posture.round(6).tolist()}, weight={self.weight:g})"
