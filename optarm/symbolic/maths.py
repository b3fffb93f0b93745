"""Maths helpers written as CasADi SX expressions: rotations, a Cholesky solve, log3, wrapping.

Everything here is symbolic and robot-independent; the kinematics, the dynamics and the IK
tasks build on it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["skew", "axis_rotation", "cholesky_solve", "rpy_rates_from_omega", "log3",
           "wrap_angle", "gram", "AXIS_TOLERANCE"]

AXIS_TOLERANCE = 1e-12
"""An axis closer than this to a coordinate axis is treated as that axis (exact sparsity)."""

# Below this squared sine of the rotation angle, log3 uses its Taylor expansion.
_LOG3_SMALL = 1e-10


def skew(v: ca.SX) -> ca.SX:
    """The (3, 3) cross-product matrix of a 3-vector.

    Args:
        v: (3,) vector (SX or DM).

    Returns:
        (3, 3) SX [v]ₓ, with [v]ₓ·u = v × u.
    """
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


def axis_rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation by `angle` about a unit `axis`; exact elementary rotations for ±x, ±y, ±z.

    Args:
        axis: (3,) unit rotation axis (numbers, not symbols).
        angle: the rotation angle [rad] (symbol or expression).

    Returns:
        (3, 3) SX rotation matrix (Rodrigues' formula; an axis within `AXIS_TOLERANCE` of
        ±x, ±y or ±z gives the elementary rotation, with structural zeros and ones).
    """
    c, s = ca.cos(angle), ca.sin(angle)
    k = int(np.argmax(np.abs(axis)))
    # (by the other components: 1 − |a_k| is only ~ε²/2 for an axis ε off, so a test on a_k
    # would snap axes 1e-6 off, e.g. Romeo's thumb at 4.4e-8)
    if np.abs(np.delete(np.asarray(axis, dtype=float), k)).max() < AXIS_TOLERANCE:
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


def gram(J: ca.SX) -> ca.SX:
    """JᵀJ (n, n) for J (m, n), each entry computed once and mirrored.

    ``J.T @ J`` builds entry (i, j) and entry (j, i) as two expressions (CasADi does not see
    that a·b and b·a are the same), twice the work for the matrix of every Gauss-Newton step.

    Args:
        J: (m, n) SX matrix.

    Returns:
        (n, n) SX JᵀJ, symmetric.
    """
    n = J.shape[1]
    upper = ca.SX(n, n)
    for i in range(n):
        for j in range(i, n):
            upper[i, j] = ca.dot(J[:, i], J[:, j])
    return upper + ca.triu(upper, False).T


def cholesky_solve(M: ca.SX, b: ca.SX) -> ca.SX:
    """Solve M·X = B for a symmetric positive definite M by a symbolic Cholesky factorisation.

    Written column by column with one matrix product per column and per substitution row, so
    building it costs O(n) CasADi calls (not O(n³) scalar ones: a 60-joint chain's Gauss-Newton
    step is built in well under a second); structural zeros of M are kept.

    Args:
        M: (n, n) SX, symmetric positive definite.
        b: (n,) or (n, k) right-hand side(s).

    Returns:
        X, SX of the shape of `b`.
    """
    n = M.shape[0]
    M, b = ca.SX(M), ca.SX(b)
    columns: list[ca.SX] = []   # of L, each (n, 1) with structural zeros above the diagonal
    for j in range(n):
        column = M[j:, j]
        if j:
            done = ca.horzcat(*columns)
            column = column - done[j:, :] @ done[j, :].T
        d = ca.sqrt(column[0, 0])
        columns.append(ca.vertcat(ca.SX(j, 1), d, column[1:, :] / d))
    L = ca.horzcat(*columns)
    y = ca.SX(*b.shape)
    for i in range(n):
        row = b[i, :] - L[i, :i] @ y[:i, :] if i else b[i, :]
        y[i, :] = row / L[i, i]
    x = ca.SX(*b.shape)
    for i in reversed(range(n)):
        row = y[i, :] - L[i + 1:, i].T @ x[i + 1:, :] if i < n - 1 else y[i, :]
        x[i, :] = row / L[i, i]
    return x


def rpy_rates_from_omega(R: ca.SX) -> ca.SX:
    """T⁻¹ with ω = T·(roll_dot, pitch_dot, yaw_dot), at the RPY angles of R.

    The convention is the one of `optarm.rotations` (R = Rz(yaw)·Ry(pitch)·Rx(roll)), with
    T = [[cy·cp, −sy, 0], [sy·cp, cy, 0], [−sp, 0, 1]] (README, "Conventions").

    Args:
        R: (3, 3) rotation matrix (SX).

    Returns:
        (3, 3) SX T⁻¹, mapping ω [rad/s] to (roll_dot, pitch_dot, yaw_dot) [rad/s]; singular
        at pitch = ±π/2.
    """
    pitch = ca.atan2(-R[2, 0], ca.sqrt(R[2, 1] ** 2 + R[2, 2] ** 2))
    yaw = ca.atan2(R[1, 0], R[0, 0])
    cp, sp = ca.cos(pitch), ca.sin(pitch)
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    return ca.vertcat(
        ca.horzcat(cy / cp, sy / cp, 0),
        ca.horzcat(-sy, cy, 0),
        ca.horzcat(cy * sp / cp, sy * sp / cp, 1),
    )


def wrap_angle(angle: ca.SX) -> ca.SX:
    """An angle wrapped into (−π, π], smooth (derivative 1) away from ±π.

    Args:
        angle: angle(s) [rad] (SX).

    Returns:
        atan2(sin(angle), cos(angle)) [rad], of the shape of `angle`.
    """
    return ca.atan2(ca.sin(angle), ca.cos(angle))


def log3(R: ca.SX) -> ca.SX:
    """Rotation vector (axis · angle) of a rotation matrix, right at every angle in [0, π].

    Two forms of one function, each where it is accurate:

    - cos θ >= 0: θ/sin θ · v, with v = ½(R − Rᵀ)^∨ = sin θ · axis (a series expansion of
      θ/sin θ near the identity, so it is differentiable there);
    - cos θ < 0 (next to π, where v vanishes and carries no axis): the axis from the symmetric
      part, ½(R + Rᵀ) − cos θ·I = (1 − cos θ)·axis·axisᵀ (its column of the largest diagonal
      entry, normalised), signed so that axis · v >= 0, and θ = atan2(axis · v, cos θ).

    At θ = π exactly the axis's sign is a choice (+ along the chosen column); near π the result
    and its derivative are those of the exact logarithm (the derivative of the rotation angle
    stays finite, unlike that of ‖v‖).

    Args:
        R: (3, 3) rotation matrix (SX).

    Returns:
        (3,) SX rotation vector [rad], of norm θ in [0, π].
    """
    v = 0.5 * ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])  # sinθ·axis
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1)  # cosθ
    s2 = ca.dot(v, v)
    s = ca.sqrt(ca.fmax(s2, _LOG3_SMALL))
    factor = ca.if_else(s2 < _LOG3_SMALL, 1 + s2 / 6 + 3 * s2**2 / 40, ca.atan2(s, c) / s)
    near = 0.5 * (R + R.T) - c * ca.SX.eye(3)   # (1 − cosθ)·axis·axisᵀ
    d0, d1, d2 = near[0, 0], near[1, 1], near[2, 2]
    column = ca.if_else(ca.logic_and(d0 >= d1, d0 >= d2), near[:, 0],
                        ca.if_else(d1 >= d2, near[:, 1], near[:, 2]))
    axis = column / ca.norm_2(column)   # |column| >= (1 − cosθ)/√3 > 1/√3 where cosθ < 0
    axis = ca.if_else(ca.dot(axis, v) >= 0, axis, -axis)
    return ca.if_else(c >= 0, factor * v, ca.atan2(ca.dot(axis, v), c) * axis)
