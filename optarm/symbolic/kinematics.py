"""The symbolic kinematic model: CasADi SX expressions of every joint and frame placement.

Built once per robot from its joint tree. Everything numeric in optarm derives from these
expressions: frame placements, the geometric Jacobian (the lab's formula), the analytic
Jacobian, J̇·q̇, and, in `optarm.symbolic.dynamics`, the RNEA.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from optarm.symbolic.maths import axis_rotation, rpy_rates_from_omega
from optarm.symbolic.tree import Frame, Joint

__all__ = ["SymbolicModel"]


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
