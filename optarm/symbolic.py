"""The symbolic kinematic model: CasADi SX expressions of every joint and frame placement.

Built once per robot from its joint tree. Everything numeric in optarm derives from these
expressions: frame placements, the geometric Jacobian (the lab's formula), the analytic
Jacobian, J̇·q̇, and, in `optarm.dynamics`, the RNEA.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["Joint", "Body", "Frame", "SymbolicModel"]

# An axis closer than this to a coordinate axis is treated as that axis (exact sparsity).
_AXIS_TOLERANCE = 1e-12


@dataclass(frozen=True)
class Joint:
    """One moving joint of the tree.

    Attributes:
        name: URDF joint name.
        kind: "revolute", "continuous" or "prismatic".
        parent: index of the parent joint in the tree, -1 for the fixed base.
        rotation: (3, 3) rotation of the joint frame in the parent joint's frame (at q = 0).
        translation: (3,) origin of the joint frame in the parent joint's frame [m].
        axis: (3,) unit axis in the joint frame.
        lower, upper: position limits [rad or m] (infinite for continuous joints).
        velocity_limit: [rad/s or m/s]; effort_limit: [N·m or N].
    """

    name: str
    kind: str
    parent: int
    rotation: np.ndarray
    translation: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    velocity_limit: float
    effort_limit: float


@dataclass(frozen=True)
class Body:
    """The rigid body moved by a joint (fixed children lumped in).

    Attributes:
        mass: [kg].
        com: (3,) centre of mass in the joint frame [m].
        inertia: (3, 3) rotational inertia about the centre of mass, joint-frame axes [kg·m²].
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Frame:
    """A named frame attached to a joint (or to the base when `joint` is -1)."""

    name: str
    joint: int
    rotation: np.ndarray
    translation: np.ndarray


def c_name(name: str) -> str:
    """A C identifier made from `name` (used for CasADi function names)."""
    ident = re.sub(r"\W", "_", name)
    return ident if ident[:1].isalpha() or ident[:1] == "_" else "_" + ident


def skew(v: ca.SX) -> ca.SX:
    """The (3, 3) cross-product matrix of a 3-vector."""
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


def axis_rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation by `angle` about a unit `axis`; exact elementary rotations for ±x, ±y, ±z."""
    c, s = ca.cos(angle), ca.sin(angle)
    k = int(np.argmax(np.abs(axis)))
    if abs(abs(axis[k]) - 1.0) < _AXIS_TOLERANCE:
        s = s if axis[k] > 0 else -s
        i, j = (k + 1) % 3, (k + 2) % 3
        R = ca.SX.eye(3)
        R[i, i] = c
        R[j, j] = c
        R[i, j] = -s
        R[j, i] = s
        return R
    K = skew(ca.DM(axis))
    return ca.SX.eye(3) + s * K + (1 - c) * (K @ K)


def cholesky_solve(M: ca.SX, b: ca.SX) -> ca.SX:
    """Solve M·X = B for a symmetric positive definite M by a symbolic Cholesky factorisation.

    Args:
        M: (n, n) SX, symmetric positive definite.
        b: (n,) or (n, k) right-hand side(s).
    """
    n = M.shape[0]
    b = ca.SX(b)
    L = ca.SX.zeros(n, n)
    for j in range(n):
        d = M[j, j] - sum((L[j, k] ** 2 for k in range(j)), ca.SX(0))
        L[j, j] = ca.sqrt(d)
        for i in range(j + 1, n):
            s = M[i, j] - sum((L[i, k] * L[j, k] for k in range(j)), ca.SX(0))
            L[i, j] = s / L[j, j]
    y = ca.SX.zeros(b.shape)
    for i in range(n):
        acc = b[i, :]
        for k in range(i):
            acc = acc - L[i, k] * y[k, :]
        y[i, :] = acc / L[i, i]
    x = ca.SX.zeros(b.shape)
    for i in reversed(range(n)):
        acc = y[i, :]
        for k in range(i + 1, n):
            acc = acc - L[k, i] * x[k, :]
        x[i, :] = acc / L[i, i]
    return x


def rpy_rates_from_omega(R: ca.SX) -> ca.SX:
    """T⁻¹ with ω = T·(roll_dot, pitch_dot, yaw_dot), at the RPY angles of R (DESIGN.md)."""
    pitch = ca.atan2(-R[2, 0], ca.sqrt(R[2, 1] ** 2 + R[2, 2] ** 2))
    yaw = ca.atan2(R[1, 0], R[0, 0])
    cp, sp = ca.cos(pitch), ca.sin(pitch)
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    return ca.vertcat(
        ca.horzcat(cy / cp, sy / cp, 0),
        ca.horzcat(-sy, cy, 0),
        ca.horzcat(cy * sp / cp, sy * sp / cp, 1),
    )


class SymbolicModel:
    """CasADi SX placements of every joint of a tree, built once.

    Args:
        joints: the moving joints, parents before children; joint k is driven by q[k].
        frames: the named frames.

    Attributes:
        q, qd: (nq,) SX symbols of joint positions and velocities.
        local_rotations, local_translations: joint k's frame in its parent's, as SX of q[k].
        rotations, positions: joint k's frame in the world, as SX of q.
    """

    def __init__(self, joints: Sequence[Joint], frames: Sequence[Frame]):
        self.joints = tuple(joints)
        self.frames = tuple(frames)
        self.nq = len(self.joints)
        self.q = ca.SX.sym("q", self.nq)
        self.qd = ca.SX.sym("qd", self.nq)
        self.local_rotations: list[ca.SX] = []
        self.local_translations: list[ca.SX] = []
        self.rotations: list[ca.SX] = []
        self.positions: list[ca.SX] = []
        for k, joint in enumerate(self.joints):
            R0 = ca.DM(joint.rotation)
            p = ca.SX(ca.DM(joint.translation))
            if joint.kind == "prismatic":
                R = ca.SX(R0)
                p = p + R0 @ ca.DM(joint.axis) * self.q[k]
            else:
                R = R0 @ axis_rotation(joint.axis, self.q[k])
            self.local_rotations.append(R)
            self.local_translations.append(p)
            if joint.parent < 0:
                self.rotations.append(R)
                self.positions.append(p)
            else:
                Rp, pp = self.rotations[joint.parent], self.positions[joint.parent]
                self.rotations.append(Rp @ R)
                self.positions.append(pp + Rp @ p)

    def ancestors(self, joint: int) -> list[int]:
        """Indices of `joint` and every joint above it, base first."""
        chain = []
        while joint >= 0:
            chain.append(joint)
            joint = self.joints[joint].parent
        return chain[::-1]

    def placement(self, frame: Frame) -> tuple[ca.SX, ca.SX]:
        """World rotation (3, 3) and position (3,) of a frame as SX of q."""
        R_f, p_f = ca.DM(frame.rotation), ca.DM(frame.translation)
        if frame.joint < 0:
            return ca.SX(R_f), ca.SX(p_f)
        R, p = self.rotations[frame.joint], self.positions[frame.joint]
        return R @ R_f, p + R @ p_f

    def world_axis(self, joint: int) -> ca.SX:
        """Joint axis z_k in world coordinates."""
        return self.rotations[joint] @ ca.DM(self.joints[joint].axis)

    def jacobian(self, frame: Frame) -> ca.SX:
        """Geometric Jacobian (6, nv) of a frame by the lab's column formula.

        Column k is ``[z_k × (p_e − p_k); z_k]`` for a revolute joint and ``[z_k; 0]`` for a
        prismatic one, for the joints above the frame; zero elsewhere.
        """
        _, p_e = self.placement(frame)
        J = ca.SX.zeros(6, self.nq)
        if frame.joint < 0:
            return J
        for k in self.ancestors(frame.joint):
            z = self.world_axis(k)
            if self.joints[k].kind == "prismatic":
                J[0:3, k] = z
            else:
                J[0:3, k] = ca.cross(z, p_e - self.positions[k])
                J[3:6, k] = z
        return J

    def frame_functions(self, frame: Frame, suffix: str = "") -> dict[str, ca.Function]:
        """The kinematic functions of one frame.

        Returns:
            {"fk": q → T (4, 4), "jacobian": q → J (6, nv), "analytic_jacobian": q → Ja (6, nv),
            "jdot_qdot": (q, qd) → (6,)}, with function names carrying `suffix`.
        """
        q, qd = self.q, self.qd
        R, p = self.placement(frame)
        T = ca.vertcat(ca.horzcat(R, p), ca.DM([[0, 0, 0, 1]]))
        J = self.jacobian(frame)
        Ja = ca.vertcat(J[0:3, :], rpy_rates_from_omega(R) @ J[3:6, :])
        jdot_qdot = ca.jtimes(J @ qd, q, qd)
        dense = ca.densify
        return {
            "fk": ca.Function("fk" + suffix, [q], [dense(T)], ["q"], ["T"]),
            "jacobian": ca.Function("jacobian" + suffix, [q], [dense(J)], ["q"], ["J"]),
            "analytic_jacobian": ca.Function(
                "analytic_jacobian" + suffix, [q], [dense(Ja)], ["q"], ["Ja"]
            ),
            "jdot_qdot": ca.Function(
                "jdot_qdot" + suffix, [q, qd], [dense(jdot_qdot)], ["q", "qd"], ["jdot_qdot"]
            ),
        }
