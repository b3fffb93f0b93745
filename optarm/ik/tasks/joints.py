"""Tasks on the joints themselves: a posture to stay near, the middle of the limits."""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm.errors import InputError
from optarm.ik.tasks.base import Task, built_in
from optarm.ik.tasks.model import SymbolicRobot

__all__ = ["Posture", "JointCentering", "joint_indices"]


def joint_indices(model: SymbolicRobot, joints: Sequence[str] | None, where: str,
                  finite_only: bool = False) -> list[int]:
    """Indices of named joints (None: every joint, or every joint with finite limits)."""
    robot = model.robot
    if joints is None:
        if not finite_only:
            return list(range(robot.nq))
        return [k for k in range(robot.nq)
                if np.isfinite(robot.lower[k]) and np.isfinite(robot.upper[k])]
    out = []
    for name in joints:
        if name in robot.mimic_joints:
            raise InputError(f"{where}: '{name}' mimics '{robot.mimic_joints[name].joint}': name "
                             "that joint (a mimic joint has no coordinate of its own).")
        if name not in robot.joint_names:
            raise InputError(f"{where}: '{name}' is not a joint of {robot.name}; its joints are "
                             f"{', '.join(robot.joint_names)}.")
        k = robot.joint_names.index(name)
        if finite_only and not (np.isfinite(robot.lower[k]) and np.isfinite(robot.upper[k])):
            raise InputError(f"{where}: joint '{name}' has no finite limits; it has no middle.")
        out.append(k)
    return out


def _joint_names(joints: Sequence[str] | None, where: str) -> tuple[str, ...] | None:
    if joints is None:
        return None
    if isinstance(joints, str) or not all(isinstance(j, str) for j in joints) or not joints:
        raise InputError(f"The 'joints' of {where} must be a non-empty list of joint names. "
                         f"Got {joints!r}.")
    return tuple(joints)


def _flag(value: object, where: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"The 'secondary' option of {where} must be True or False. "
                         f"Got {value!r}.")
    return bool(value)


@built_in("joints", "secondary")
class Posture(Task):
    """Stay close to a posture: e = q_J − q_p over joints J (the lab's postural task).

    As the ``posture=`` option of `ik.solve` (a task appended to the others) it resolves
    redundancy (weight w: the Gauss-Newton step becomes Δq = −(JᵀJ + w²I)⁻¹(Jᵀe_x + w²e_q),
    section 2.6). Like any task it is an objective on the joints it names (all by default),
    which then take part in the solve: a posture over every joint of a tree joins its parts
    into one problem (name `joints` to keep them apart).

    Args:
        q_posture: the postural configuration, one entry per joint of `joints` [rad, m].
        weight: w >= 0, one or one per joint.
        joints: names of the joints (None: all, in q order).
        secondary: only break the other tasks' ties (dropped for the last stage of each
            attempt, `Task.secondary`) instead of weighing against them (the lab's weighted
            posture, which pulls them off their targets by about w²‖e_q‖/σ).
        tolerance, name: as `Task` (default name "posture").
    """

    goal = False

    def __init__(self, q_posture: ArrayLike, weight: ArrayLike = 1e-2, *,
                 joints: Sequence[str] | None = None, tolerance: ArrayLike = 0.0,
                 secondary: bool = False, name: str | None = None):
        self.joints = _joint_names(joints, "ik.Posture")
        self.secondary = _flag(secondary, "ik.Posture")
        super().__init__(q_posture, weight=weight, tolerance=tolerance, name=name,
                         size=None if joints is None else len(self.joints))

    def check_target(self, value):
        q = Task.check_target(self, value, "q_posture")
        if q.ndim != 1 or (self.joints is not None and q.size != len(self.joints)):
            count = "one per joint" if self.joints is None else f"{len(self.joints)} numbers"
            raise InputError(f"The 'q_posture' argument of ik.Posture must be {count} (a "
                             f"vector). Got shape {q.shape}.")
        return q

    @property
    def q_posture(self) -> np.ndarray:
        """The postural configuration."""
        return self.target

    def frames(self):
        return ()

    def error(self, model, target):
        k = joint_indices(model, self.joints, "ik.Posture")
        if len(k) != target.shape[0]:
            raise InputError(f"The 'q_posture' argument of ik.Posture must have shape "
                             f"({len(k)},) for {model.robot.name}. Got shape "
                             f"({target.shape[0]},).")
        return ca.vertcat(*[model.q[i] for i in k]) - target

    def default_name(self, robot) -> str:
        return self.name or "posture"

    def __repr__(self) -> str:
        w = self.weight
        weight = f"{float(w):g}" if w.ndim == 0 else str(w.round(6).tolist())
        return f"Posture({self.target.round(6).tolist()}, weight={weight})"


@built_in("joints", "secondary")
class JointCentering(Task):
    """Stay near the middle of the joint limits: e_k = (q_k − mid_k) / half_range_k.

    Dimensionless rows (a joint at a limit has error ±1), over the joints with finite limits by
    default; the limits are the robot's (its URDF's). A regularising task: it does not count
    towards convergence.

    Args:
        weight: w >= 0, one or one per joint.
        joints: names of the joints (None: every joint with finite limits).
        secondary: only break the other tasks' ties (`Task.secondary`).
        tolerance, name: as `Task` (default name "joint_centering").
    """

    goal = False

    def __init__(self, weight: ArrayLike = 1e-2, *, joints: Sequence[str] | None = None,
                 tolerance: ArrayLike = 0.0, secondary: bool = False, name: str | None = None):
        self.joints = _joint_names(joints, "ik.JointCentering")
        self.secondary = _flag(secondary, "ik.JointCentering")
        super().__init__(np.zeros(0), weight=weight, tolerance=tolerance, name=name,
                         size=None if joints is None else len(self.joints))

    def frames(self):
        return ()

    def error(self, model, target):
        robot = model.robot
        k = joint_indices(model, self.joints, "ik.JointCentering", finite_only=True)
        mid = 0.5 * (robot.lower[k] + robot.upper[k])
        half = np.maximum(0.5 * (robot.upper[k] - robot.lower[k]), 1e-9)
        q = ca.vertcat(*[model.q[i] for i in k])
        return (q - ca.DM(mid)) / ca.DM(half)

    def default_name(self, robot) -> str:
        return self.name or "joint_centering"

    def __repr__(self) -> str:
        return f"JointCentering(weight={self.weight.round(6).tolist()})"
