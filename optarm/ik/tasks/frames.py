"""Tasks on the placement of a frame: position, orientation, pose, the lab's position + roll.

And the placement of one frame in another (`RelativePose`).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm.errors import InputError
from optarm.ik.tasks.base import Task, built_in, vector_target
from optarm.ik.tasks.model import SymbolicRobot
from optarm.ik.tasks.numbers import is_rotation, rotation_entries
from optarm.symbolic import log3, rpy_rates_from_omega, wrap_angle

__all__ = ["Position", "Orientation", "Pose", "PositionRoll", "RelativePose", "pose_error"]


_FLOAT = np.dtype(float)
_BOTTOM = [0.0, 0.0, 0.0, 1.0]


def pose_error(R: ca.SX, p: ca.SX, T_target: ca.SX) -> ca.SX:
    """[R_dᵀ(p − p_d); log3(R_dᵀR)]: the error twist of a placement in the target's frame.

    The error TRAC-IK bounds (KDL's diffRelative): its rows are the target frame's x, y, z
    and the rotation vector about its axes (norm = the angle between them, in [0, π]).
    """
    R_d, p_d = T_target[0:3, 0:3], T_target[0:3, 3]
    return ca.vertcat(R_d.T @ (p - p_d), log3(R_d.T @ R))


def _pose_target(task: Task, value: ArrayLike, name: str) -> np.ndarray:
    if type(value) is np.ndarray and value.shape == (4, 4) and value.dtype == _FLOAT:
        (a, b, c, x), (d, e, f, y), (g, h, i, z), bottom = value.tolist()   # the usual case
        if bottom == _BOTTOM and math.isfinite(x + y + z) and rotation_entries(a, b, c, d, e, f,
                                                                               g, h, i):
            return value
    T = Task.check_target(task, value, name)
    if T.shape != (4, 4):
        raise InputError(f"The '{name}' argument of {task.where} must have shape (4, 4): a "
                         f"homogeneous transform. Got shape {T.shape}.")
    if not is_rotation(T[:3, :3]) or T[3].tolist() != [0.0, 0.0, 0.0, 1.0]:
        raise InputError(f"The '{name}' argument of {task.where} must be a homogeneous "
                         "transform: a "
                         "rotation matrix (orthonormal, determinant +1) in its upper-left "
                         f"3x3 block and a bottom row [0, 0, 0, 1]. Got {T.tolist()}.")
    return T


@built_in()
class Position(Task):
    """Reach a position: e = p(q) − p_d (3 rows, world axes; the linear rows of the Jacobian).

    Args:
        p: (3,) target position in the world [m].
        frame: the frame that must reach it; default the ee frame.
        weight, tolerance, name: as `Task` (one or 3 numbers).
    """

    def __init__(self, p: ArrayLike, frame: str | None = None, *, weight: ArrayLike = 1.0,
                 tolerance: ArrayLike = 0.0, name: str | None = None):
        super().__init__(p, frame=frame, weight=weight, tolerance=tolerance, name=name, size=3)

    def check_target(self, value):
        return vector_target(self, value, 3, "a position [m]", "p")

    @property
    def p(self) -> np.ndarray:
        """The target position (3,) [m]."""
        return self.target

    def error(self, model: SymbolicRobot, target: ca.SX) -> ca.SX:
        _, p = model.placement(self.frame)
        return p - target

    def jacobian(self, model, target, error):
        return model.jacobian(self.frame)[0:3, :]


@built_in()
class Orientation(Task):
    """Reach an orientation: e = log3(R_dᵀR(q)) (3 rows, about the target frame's axes).

    Args:
        R: (3, 3) target rotation of the frame in the world.
        frame: the frame; default the ee frame.
        weight, tolerance, name: as `Task` (one or 3 numbers, [rad]).
    """

    def __init__(self, R: ArrayLike, frame: str | None = None, *, weight: ArrayLike = 1.0,
                 tolerance: ArrayLike = 0.0, name: str | None = None):
        super().__init__(R, frame=frame, weight=weight, tolerance=tolerance, name=name, size=3)

    def check_target(self, value):
        R = Task.check_target(self, value, "R")
        if R.shape != (3, 3) or not is_rotation(R):
            raise InputError(f"The 'R' argument of {self.where} must be a (3, 3) rotation matrix "
                             f"(orthonormal, determinant +1). Got {R.tolist()}.")
        return R

    def error(self, model, target):
        R, _ = model.placement(self.frame)
        return log3(target.T @ R)


@built_in()
class Pose(Task):
    """Reach a full pose: e = [R_dᵀ(p − p_d); log3(R_dᵀR)] (6 rows, target-frame axes).

    The error TRAC-IK bounds: per-row tolerances are about the target frame's axes, e.g.
    ``tolerance=[0, 0, 0, 0, 0, np.inf]`` leaves the rotation about the target's z free. Its
    norm is that of [p − p_d; log3(R R_dᵀ)] (world axes); the Jacobian is exact (CasADi AD).

    Args:
        T_world_ee: (4, 4) target pose in the world.
        frame: the frame that must reach it; default the ee frame.
        weight, tolerance, name: as `Task` (one or 6 numbers: 3 [m], then 3 [rad]).
    """

    def __init__(self, T_world_ee: ArrayLike, frame: str | None = None, *,
                 weight: ArrayLike = 1.0, tolerance: ArrayLike = 0.0, name: str | None = None):
        super().__init__(T_world_ee, frame=frame, weight=weight, tolerance=tolerance, name=name,
                         size=6)

    def check_target(self, value):
        return _pose_target(self, value, "T_world_ee")

    @property
    def T_world_ee(self) -> np.ndarray:
        """The target pose (4, 4)."""
        return self.target

    def error(self, model, target):
        R, p = model.placement(self.frame)
        return pose_error(R, p, target)

    def __repr__(self) -> str:
        frame = "" if self.frame is None else f", frame={self.frame!r}"
        return f"Pose(p={self.target[0:3, 3].round(6).tolist()}{frame})"


@built_in()
class PositionRoll(Task):
    """The lab's 4-DoF task: position and the roll angle of the frame.

    e = [p(q) − p_d; wrap(roll(q) − roll_d)] with the rows x, y, z and roll of the analytic
    Jacobian.

    Args:
        p_and_roll: (4,) ``[x, y, z, roll]`` [m, m, m, rad].
        frame: the frame that must reach it; default the ee frame.
        weight, tolerance, name: as `Task` (one or 4 numbers).
    """

    def __init__(self, p_and_roll: ArrayLike, frame: str | None = None, *,
                 weight: ArrayLike = 1.0, tolerance: ArrayLike = 0.0, name: str | None = None):
        super().__init__(p_and_roll, frame=frame, weight=weight, tolerance=tolerance, name=name,
                         size=4)

    def check_target(self, value):
        return vector_target(self, value, 4, "[x, y, z, roll]", "p_and_roll")

    @property
    def p_and_roll(self) -> np.ndarray:
        """The target (4,) [m, m, m, rad]."""
        return self.target

    def error(self, model, target):
        R, p = model.placement(self.frame)
        roll = ca.atan2(R[2, 1], R[2, 2])
        return ca.vertcat(p - target[0:3], wrap_angle(roll - target[3]))

    def jacobian(self, model, target, error):
        R, _ = model.placement(self.frame)
        J = model.jacobian(self.frame)
        roll_rate_row = (rpy_rates_from_omega(R) @ J[3:6, :])[0, :]
        return ca.vertcat(J[0:3, :], roll_rate_row)


@built_in("relative_to")
class RelativePose(Task):
    """Place one frame in another: T_ref_frame(q) = T_world_refᵀ T_world_frame reaches T.

    e = [R_dᵀ(p_rel − p_d); log3(R_dᵀ R_rel)] (6 rows, as `Pose` in the reference frame),
    e.g. two hands holding a box keep their relative placement.

    Args:
        T: (4, 4) target placement of `frame` in `relative_to`.
        frame: the frame placed.
        relative_to: the reference frame.
        weight, tolerance, name: as `Task` (one or 6 numbers).
    """

    def __init__(self, T: ArrayLike, frame: str, relative_to: str, *, weight: ArrayLike = 1.0,
                 tolerance: ArrayLike = 0.0, name: str | None = None):
        if not isinstance(relative_to, str):
            raise InputError(f"The 'relative_to' frame of ik.RelativePose must be a frame "
                             f"name. Got {relative_to!r}.")
        self.relative_to = relative_to
        super().__init__(T, frame=frame, weight=weight, tolerance=tolerance, name=name, size=6)

    def check_target(self, value):
        return _pose_target(self, value, "T")

    def frames(self):
        return (self.frame, self.relative_to)

    def error(self, model, target):
        return pose_error(*model.relative_placement(self.frame, self.relative_to), target)

    def default_name(self, robot) -> str:
        if self.name is not None:
            return self.name
        return (f"{robot.frame(self.frame).name}_in_{robot.frame(self.relative_to).name}"
                "_pose")
