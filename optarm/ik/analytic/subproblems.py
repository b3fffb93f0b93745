"""The Paden–Kahan subproblems: rotations about known axes that move known points.

Each takes points relative to a point of its axes (the caller subtracts it) and unit axes, and
returns every solution angle [rad] with whether it is exact: a subproblem with no exact
solution returns its least-squares angle flagged inexact (the branch is then unreachable),
one whose angle is undetermined (the point on the axis) returns None, for the caller to sample.

- `rotate_onto` (1): θ with rot(k, θ) p = q;
- `two_axes` (2): (θ1, θ2) with rot(k1, θ1) rot(k2, θ2) p = q, the axes intersecting;
- `to_distance` (3): θ with ‖rot(k, θ) p − q‖ = δ;
- `to_plane` (4): θ with hᵀ rot(k, θ) p = d.

Tolerances are absolute, in the caller's units: `optarm.ik.analytic.decompose` scales them by
the robot's size.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rotation", "rotate_onto", "two_axes", "to_distance", "to_plane", "TANGENT"]

TANGENT = 1e-12
"""Two roots θ0 ± acos(x) with 1 − abs(x) below this are one tangent root: acos is ill-conditioned
there (x = 1 − 1e-16 gives ±1.5e-8 from rounding alone); the caller polishes what it builds."""


def rotation(k: np.ndarray, theta: float) -> np.ndarray:
    """(3, 3) rotation by θ [rad] about the unit axis k (Rodrigues)."""
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * (K @ K)


def _planar(v: np.ndarray, k: np.ndarray) -> np.ndarray:
    return v - (k @ v) * k


def rotate_onto(p: np.ndarray, q: np.ndarray, k: np.ndarray,
                tol: float) -> tuple[float | None, bool]:
    """Subproblem 1: θ with rot(k, θ) p = q.

    Returns:
        (θ, exact): θ None when p lies on the axis (any θ); exact False when p and q differ in
        height along k or in distance from it by more than `tol` (θ then aligns their
        projections).
    """
    pp, qp = _planar(p, k), _planar(q, k)
    n_p, n_q = float(np.linalg.norm(pp)), float(np.linalg.norm(qp))
    exact = abs(k @ (p - q)) <= tol and abs(n_p - n_q) <= tol
    if n_p <= tol or n_q <= tol:
        return None, exact and n_p <= tol and n_q <= tol
    return math.atan2(float(k @ np.cross(pp, qp)), float(pp @ qp)), exact


def to_distance(p: np.ndarray, q: np.ndarray, k: np.ndarray, delta: float,
                tol: float) -> list[tuple[float | None, bool]]:
    """Subproblem 3: θ with ‖rot(k, θ) p − q‖ = δ (0, 1 or 2 solutions, or their LS one).

    Returns:
        [(θ, exact), ...]: two angles, one at a tangency, or one least-squares angle flagged
        inexact; [(None, exact)] when the distance does not depend on θ.
    """
    pp, qp = _planar(p, k), _planar(q, k)
    n_p, n_q = float(np.linalg.norm(pp)), float(np.linalg.norm(qp))
    height = float(k @ (p - q))
    planar2 = delta * delta - height * height
    if n_p <= tol or n_q <= tol:   # the distance is the same for every θ
        d = math.sqrt(max(n_p, n_q) ** 2 + height * height)
        return [(None, abs(d - delta) <= tol)]
    theta0 = math.atan2(float(k @ np.cross(pp, qp)), float(pp @ qp))
    c = (n_p * n_p + n_q * n_q - max(planar2, 0.0)) / (2.0 * n_p * n_q)
    scale = tol / min(n_p, n_q)   # (a tolerance on c: δ within tol)
    if planar2 < -2 * tol * max(delta, tol) or abs(c) > 1.0 + 2 * scale:
        return [(theta0 if c > 0 else theta0 + math.pi, False)]
    if abs(c) >= 1.0 - TANGENT:   # (a tangency, within the tolerance)
        return [(theta0 if c > 0 else theta0 + math.pi, True)]
    a = math.acos(c)
    return [(theta0 - a, True), (theta0 + a, True)]


def two_axes(p: np.ndarray, q: np.ndarray, k1: np.ndarray, k2: np.ndarray,
             tol: float) -> list[tuple[float | None, float | None, bool]]:
    """Subproblem 2: (θ1, θ2) with rot(k1, θ1) rot(k2, θ2) p = q.

    The axes intersect at the origin and are not parallel.

    Returns:
        [(θ1, θ2, exact), ...]: up to two, or one least-squares pair flagged inexact; an angle
        None where it is undetermined (p or q on an axis).
    """
    c12 = float(k1 @ k2)
    cross = np.cross(k1, k2)
    s2 = float(cross @ cross)
    alpha = (c12 * float(k2 @ p) - float(k1 @ q)) / (c12 * c12 - 1.0)
    beta = (c12 * float(k1 @ q) - float(k2 @ p)) / (c12 * c12 - 1.0)
    base = alpha * k1 + beta * k2
    gamma2 = (float(p @ p) - float(base @ base)) / s2
    size = max(float(np.linalg.norm(p)), tol)
    exact = abs(float(np.linalg.norm(p)) - float(np.linalg.norm(q))) <= tol
    if gamma2 < -2 * tol * size / max(math.sqrt(s2), 1e-12):
        exact = False
    gammas = [0.0] if gamma2 <= (tol * tol) else [-math.sqrt(gamma2), math.sqrt(gamma2)]
    out = []
    for g in gammas:
        c = base + g * cross
        t2, e2 = rotate_onto(p, c, k2, tol)
        t1, e1 = rotate_onto(c, q, k1, tol)
        out.append((t1, t2, exact and e1 and e2))
    return out


def to_plane(p: np.ndarray, k: np.ndarray, h: np.ndarray, d: float,
             tol: float) -> list[tuple[float | None, bool]]:
    """Subproblem 4: θ with hᵀ rot(k, θ) p = d (h a unit vector).

    Returns:
        [(θ, exact), ...]: two angles, one at a tangency or its LS one flagged inexact;
        [(None, exact)] when hᵀ rot(k, θ) p does not depend on θ.
    """
    kp = float(k @ p)
    a = float(h @ (p - kp * k))         # hᵀ rot p = a cos θ + b sin θ + c
    b = float(h @ np.cross(k, p))
    c = kp * float(h @ k)
    r = math.hypot(a, b)
    if r <= tol:
        return [(None, abs(c - d) <= tol)]
    phi = math.atan2(b, a)
    x = (d - c) / r
    if abs(x) > 1.0 + tol / r:
        return [(phi if x > 0 else phi + math.pi, False)]
    if abs(x) >= 1.0 - TANGENT:   # (a tangency, within the tolerance)
        return [(phi if x > 0 else phi + math.pi, True)]
    e = math.acos(x)
    return [(phi - e, True), (phi + e, True)]
