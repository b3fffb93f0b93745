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

    q holds one coordinate per independent joint (tree order); a mimic joint k moves by
    θ_k = m_k · q[c_k] + o_k, so every tree quantity is a function of q, and what is per joint
    of the tree (Jacobian columns, torques, the mass matrix) maps to q by the constant
    (n_joints, nq) matrix A of the multipliers: J = J_tree A, τ = Aᵀ τ_tree, M = Aᵀ M_tree A.

    Args:
        joints: the moving joints of the tree, parents before children; independent joints
            (``mimic`` None) are the coordinates of q in their order.
        frames: the named frames.

    Attributes:
        q, qd: (nq,) SX symbols of joint positions and velocities.
        coordinates: (nq,) tree index of each coordinate's joint.
        coordinate_of, multipliers, offsets: per tree joint, the coordinate that drives it,
            m_k and o_k.
        mimic_map: A (n_joints, nq), sparse: the tree's joint rates are A q̇.
        local_rotations, local_translations: joint k's frame in its parent's, as SX of θ_k.
        rotations, positions: joint k's frame in the world, as SX of q.
    """

    def __init__(self, joints: Sequence[Joint], frames: Sequence[Frame]):
        self.joints = tuple(joints)
        self.frames = tuple(frames)
        self.coordinates = [k for k, j in enumerate(self.joints) if j.mimic is None]
        self.nq = len(self.coordinates)
        self.q = ca.SX.sym("q", self.nq)
        self.qd = ca.SX.sym("qd", self.nq)
        self._map_mimics()
        self.local_rotations: list[ca.SX] = []
        self.local_translations: list[ca.SX] = []
        self.rotations: list[ca.SX] = []
        self.positions: list[ca.SX] = []
        for k, joint in enumerate(self.joints):
            R0 = ca.DM(joint.rotation)
            p = ca.SX(ca.DM(joint.translation))
            if joint.kind == "prismatic":
                R = ca.SX(R0)
                p = p + R0 @ ca.DM(joint.axis) * self.angle(k)
            else:
                R = R0 @ axis_rotation(joint.axis, self.angle(k))
            self.local_rotations.append(R)
            self.local_translations.append(p)
            if joint.parent < 0:
                self.rotations.append(R)
                self.positions.append(p)
            else:
                Rp, pp = self.rotations[joint.parent], self.positions[joint.parent]
                self.rotations.append(Rp @ R)
                self.positions.append(pp + Rp @ p)

    def _map_mimics(self) -> None:
        index = {self.joints[k].name: i for i, k in enumerate(self.coordinates)}
        self.coordinate_of, self.multipliers, self.offsets = [], [], []
        for joint in self.joints:
            m = joint.mimic
            if m is not None and m.joint not in index:
                raise ValueError(f"joint '{joint.name}' mimics '{m.joint}', which is not an "
                                 "independent joint of the tree")
            self.coordinate_of.append(index[joint.name if m is None else m.joint])
            self.multipliers.append(1.0 if m is None else float(m.multiplier))
            self.offsets.append(0.0 if m is None else float(m.offset))
        self.has_mimics = len(self.coordinates) < len(self.joints)
        A = ca.DM.zeros(len(self.joints), self.nq)
        for k, (c, m) in enumerate(zip(self.coordinate_of, self.multipliers, strict=True)):
            A[k, c] = m
        self.mimic_map = ca.sparsify(A)   # (n_joints, nq): tree rates = A q̇

    def angle(self, k: int) -> ca.SX:
        """θ_k: tree joint k's position [rad or m] as SX of q."""
        q = self.q[self.coordinate_of[k]]
        if self.multipliers[k] == 1.0 and self.offsets[k] == 0.0:
            return q
        return self.multipliers[k] * q + self.offsets[k]

    def expand(self, v: ca.SX) -> ca.SX:
        """A v: (nq,) joint rates to (n_joints,) rates of every tree joint."""
        if not self.has_mimics:
            return v
        return ca.vertcat(*[m * v[c] for c, m in zip(self.coordinate_of, self.multipliers,
                                                     strict=True)])

    def contract(self, tree: ca.SX) -> ca.SX:
        """Aᵀ t: (n_joints,) torques (or (n_joints, n_joints) Aᵀ M A) to the coordinates'."""
        if not self.has_mimics:
            return tree
        A = self.mimic_map
        return A.T @ tree if tree.size2() == 1 else A.T @ tree @ A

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

    def relative_placement(self, frame: Frame, reference: Frame) -> tuple[ca.SX, ca.SX]:
        """Rotation (3, 3) and position (3,) of `frame` in `reference`, as SX of q.

        Composed from their common ancestor down, so that it depends on the joints between
        the two frames only (the joints above both drop out, not just cancel numerically).
        """
        chains = [self.ancestors(f.joint) if f.joint >= 0 else [] for f in (frame, reference)]
        common = 0
        while common < min(map(len, chains)) and chains[0][common] == chains[1][common]:
            common += 1

        def below(f: Frame, chain: list[int]) -> tuple[ca.SX, ca.SX]:
            R, p = ca.SX.eye(3), ca.SX.zeros(3)
            for k in chain[common:]:
                R, p = R @ self.local_rotations[k], p + R @ self.local_translations[k]
            return R @ ca.DM(f.rotation), p + R @ ca.DM(f.translation)

        (R_a, p_a), (R_b, p_b) = below(frame, chains[0]), below(reference, chains[1])
        return R_b.T @ R_a, R_b.T @ (p_a - p_b)

    def world_axis(self, joint: int) -> ca.SX:
        """Joint axis z_k in world coordinates."""
        return self.rotations[joint] @ ca.DM(self.joints[joint].axis)

    def jacobian(self, frame: Frame) -> ca.SX:
        """Geometric Jacobian (6, nv) of a frame by the lab's column formula.

        Column k is ``[z_k × (p_e − p_k); z_k]`` for a revolute joint and ``[z_k; 0]`` for a
        prismatic one, for the joints above the frame; zero elsewhere. A mimic joint's column
        adds, times its multiplier, to the column of the coordinate that drives it.
        """
        _, p_e = self.placement(frame)
        J = ca.SX.zeros(6, self.nq)
        if frame.joint < 0:
            return J
        for k in self.ancestors(frame.joint):
            z = self.world_axis(k)
            if self.joints[k].kind == "prismatic":
                column = ca.vertcat(z, ca.SX.zeros(3))
            else:
                column = ca.vertcat(ca.cross(z, p_e - self.positions[k]), z)
            c, m = self.coordinate_of[k], self.multipliers[k]
            J[:, c] = J[:, c] + (column if m == 1.0 else m * column)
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
