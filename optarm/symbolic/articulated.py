"""The composite rigid body algorithm (M) and the articulated body algorithm (forward dynamics).

Both are written once, in spatial algebra, on the same joint-frame model as the RNEA.

Spatial vectors are expressed in each joint's own frame, at its origin: motions (ω; v) and
forces (n; f). Joint k's frame sits at p (in its parent's frame) with axes R, so a motion goes
from the parent's frame to joint k's by X = [[Rᵀ, 0], [−Rᵀ[p]×, Rᵀ]] and a force back by Xᵀ.
X is kept as the product of the joint's own motion (a rotation about, or a translation along,
its axis: sparse in q) and the constant placement (a sparse DM), so that products with 6×6
inertias keep the zeros CasADi folds away. A rigid body of mass m, centre of mass c and
rotational inertia I_c (about c) has the spatial inertia [[I_c + m[c]×[c]×ᵀ, m[c]×],
[m[c]×ᵀ, m·1]]. The algorithms are Featherstone's (Rigid Body Dynamics Algorithms, 2008,
chapters 6 and 7): CRBA accumulates composite inertias from the leaves and projects them on the
joint axes, O(n²); ABA runs a velocity pass, a backward pass of articulated inertias and bias
forces and a forward pass of accelerations, O(n). Both are SX expressions, so CasADi's AD gives
their derivatives.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from optarm.symbolic.kinematics import SymbolicModel
from optarm.symbolic.maths import axis_rotation, skew
from optarm.symbolic.tree import Body

__all__ = ["spatial_inertia", "motion_transform", "crba_expression", "aba_expression"]

_ZERO = 1e-15  # placement entries below this are structural zeros


def spatial_inertia(body: Body) -> np.ndarray:
    """The (6, 6) spatial inertia of a body about its joint frame's origin."""
    m, c = body.mass, np.asarray(body.com, dtype=float)
    C = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    upper = np.hstack([np.asarray(body.inertia) + m * C @ C.T, m * C])
    lower = np.hstack([m * C.T, m * np.eye(3)])
    return np.vstack([upper, lower])


def motion_transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """X (6, 6): a motion from a parent's frame to a child's with axes R and origin p."""
    P = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
    return np.block([[R.T, np.zeros((3, 3))], [-R.T @ P, R.T]])


def _transforms(model: SymbolicModel) -> list[tuple[ca.SX, ca.DM]]:
    """Per joint, (own, placement) with X = own(q) · placement."""
    out = []
    zero = ca.SX.zeros(3, 3)
    for k, joint in enumerate(model.joints):
        placement = motion_transform(np.asarray(joint.rotation), np.asarray(joint.translation))
        placement = ca.sparsify(ca.DM(np.where(np.abs(placement) < _ZERO, 0.0, placement)))
        if joint.kind == "prismatic":
            eye = ca.SX.eye(3)
            own = ca.vertcat(ca.horzcat(eye, zero),
                             ca.horzcat(-skew(ca.DM(joint.axis) * model.angle(k)), eye))
        else:
            At = axis_rotation(np.asarray(joint.axis), model.angle(k)).T
            own = ca.vertcat(ca.horzcat(At, zero), ca.horzcat(zero, At))
        out.append((own, placement))
    return out


def _to_parent(inertia: ca.SX, own: ca.SX, placement: ca.DM) -> ca.SX:
    """Xᵀ I X: a child's (6, 6) inertia in its parent's frame."""
    return placement.T @ (own.T @ inertia @ own) @ placement


def _subspace(model: SymbolicModel, k: int) -> ca.DM:
    axis = np.asarray(model.joints[k].axis, dtype=float)
    zero = np.zeros(3)
    return ca.DM(np.r_[zero, axis] if model.joints[k].kind == "prismatic" else np.r_[axis, zero])


def _cross_motion(v: ca.SX) -> ca.SX:
    """[v]×: the (6, 6) cross product of a motion v with a motion."""
    w, lin = skew(v[0:3]), skew(v[3:6])
    return ca.vertcat(ca.horzcat(w, ca.SX.zeros(3, 3)), ca.horzcat(lin, w))


def crba_expression(model: SymbolicModel, bodies: list[Body]) -> ca.SX:
    """The joint-space inertia matrix M(q) (nv, nv) by the composite rigid body algorithm.

    Composite inertias stay rigid-body inertias, so they travel as their ten parameters —
    mass m, first moment h = m·c and rotational inertia Ī about the frame's origin — which is
    cheaper than 6×6 products: to the parent, h' = R h + m p and
    Ī' = R Ī Rᵀ − [p]×[R h]× − [R h]×[p]× − m[p]×².

    Over every joint of the tree; with mimic joints, M = Aᵀ M_tree A (`SymbolicModel.contract`).
    """
    n = len(model.joints)
    mass = [ca.SX(b.mass) for b in bodies]
    moment = [ca.SX(ca.DM(b.mass * np.asarray(b.com, dtype=float))) for b in bodies]
    rotational = [ca.SX(ca.DM(spatial_inertia(b)[0:3, 0:3])) for b in bodies]
    rotations = [_joint_rotation(model, k) for k in range(n)]
    for k in reversed(range(n)):
        parent = model.joints[k].parent
        if parent >= 0:
            A, R0 = rotations[k]
            p = model.local_translations[k]
            h = R0 @ (A @ moment[k])
            P, H = skew(p), skew(h)
            rotational[parent] = rotational[parent] + R0 @ (A @ rotational[k] @ A.T) @ R0.T \
                - P @ H - H @ P - mass[k] * (P @ P)
            moment[parent] = moment[parent] + h + mass[k] * p
            mass[parent] = mass[parent] + mass[k]
    M = ca.SX.zeros(n, n)
    for k in range(n):
        axis = ca.DM(model.joints[k].axis)
        if model.joints[k].kind == "prismatic":
            f, torque = mass[k] * axis, ca.cross(moment[k], axis)
        else:
            f, torque = ca.cross(axis, moment[k]), rotational[k] @ axis
        M[k, k] = ca.dot(axis, f if model.joints[k].kind == "prismatic" else torque)
        j = k
        while model.joints[j].parent >= 0:
            A, R0 = rotations[j]
            f = R0 @ (A @ f)
            torque = R0 @ (A @ torque) + ca.cross(model.local_translations[j], f)
            j = model.joints[j].parent
            axis = ca.DM(model.joints[j].axis)
            M[j, k] = M[k, j] = ca.dot(axis, f if model.joints[j].kind == "prismatic"
                                       else torque)
    return model.contract(M)


def _joint_rotation(model: SymbolicModel, k: int) -> tuple[ca.SX, ca.DM]:
    """(A(q_k), R0): joint k's frame axes in its parent's are R0 · A (A = 1 for prismatic)."""
    joint = model.joints[k]
    R0 = ca.sparsify(ca.DM(np.where(np.abs(joint.rotation) < _ZERO, 0.0, joint.rotation)))
    if joint.kind == "prismatic":
        return ca.SX.eye(3), R0
    return axis_rotation(np.asarray(joint.axis), model.angle(k)), R0


def aba_expression(model: SymbolicModel, bodies: list[Body], qd: ca.SX, tau: ca.SX,
                   gravity: ca.SX | ca.DM) -> ca.SX:
    """Joint accelerations q̈ (nv,) = M⁻¹(τ − c − g) by the articulated body algorithm.

    Args:
        model: the symbolic model (its q).
        bodies: the body of each joint.
        qd: (nv,) joint velocities.
        tau: (nv,) joint torques.
        gravity: (3,) gravity in the world frame [m/s²].

    Raises:
        ValueError: the tree has mimic joints (its motion is constrained; use the Cholesky
            expression of `optarm.symbolic.dynamics`).
    """
    if model.has_mimics:
        raise ValueError("the articulated body algorithm does not apply to mimic joints")
    n = model.nq
    X = _transforms(model)
    S = [_subspace(model, k) for k in range(n)]
    inertia = [ca.DM(spatial_inertia(b)) for b in bodies]
    velocity, bias_acc, articulated, bias = [], [], [], []
    for k in range(n):  # velocities, velocity-product accelerations, rigid-body bias forces
        parent = model.joints[k].parent
        own, placement = X[k]
        joint_velocity = S[k] * qd[k]
        v = joint_velocity if parent < 0 else own @ (placement @ velocity[parent]) + joint_velocity
        velocity.append(v)
        bias_acc.append(_cross_motion(v) @ joint_velocity)
        articulated.append(ca.SX(inertia[k]))
        bias.append(-_cross_motion(v).T @ (inertia[k] @ v))
    U, D, u = [None] * n, [None] * n, [None] * n
    for k in reversed(range(n)):  # articulated inertias and bias forces, leaves first
        U[k] = articulated[k] @ S[k]
        D[k] = ca.dot(S[k], U[k])
        u[k] = tau[k] - ca.dot(S[k], bias[k])
        parent = model.joints[k].parent
        if parent >= 0:
            own, placement = X[k]
            Ia = articulated[k] - (U[k] @ U[k].T) / D[k]
            pa = bias[k] + Ia @ bias_acc[k] + U[k] * (u[k] / D[k])
            articulated[parent] = articulated[parent] + _to_parent(Ia, own, placement)
            bias[parent] = bias[parent] + placement.T @ (own.T @ pa)
    qdd = ca.SX.zeros(n)
    base = ca.vertcat(ca.SX.zeros(3), -gravity)  # the base accelerates against gravity
    acceleration = [None] * n
    for k in range(n):
        parent = model.joints[k].parent
        own, placement = X[k]
        a = own @ (placement @ (base if parent < 0 else acceleration[parent])) + bias_acc[k]
        qdd[k] = (u[k] - ca.dot(U[k], a)) / D[k]
        acceleration[k] = a + S[k] * qdd[k]
    return qdd
