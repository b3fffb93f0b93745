"""The Paden–Kahan subproblems: rotations about known axes that move known points.

Each takes points relative to a point of its axes (the caller subtracts it) and unit axes, and
returns every solution angle [rad] with whether it is exact: a subproblem with no exact
solution returns its least-squares angle flagged inexact (the branch is then unreachable),
one whose angle is undetermined (the point on the axis) returns None, for the caller to sample.

- `rotate_onto` (1): θ with rot(k, θ) p = q;
- `two_axes` (2): (θ1, θ2) with rot(k1, θ1) rot(k2, θ2) p = q, the axes intersecting;
- `to_distance` (3): θ with ‖rot(k, θ) p − q‖ = δ;
- `to_plane` (4): θ with hᵀ rot(k, θ) p = d;
- `two_planes` (6, both equations along one direction h): (θ1, θ2) with
  hᵀ rot(k1, θ1) p1 + hᵀ rot(k2, θ2) p2 = d1 and hᵀ rot(k1, θ1) p3 + hᵀ rot(k2, θ2) p4 = d2;
- `unit_pairs`: (θ1, θ2) of two linear equations in their cosines and sines (what 5 and 6
  come to).

Tolerances are absolute, in the caller's units: `optarm.ik.analytic.decompose` scales them by
the robot's size.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rotation", "rotate_onto", "two_axes", "to_distance", "to_plane", "two_planes",
           "plane_terms", "unit_pairs", "TANGENT", "UNIT_EPS", "UNIT_TOL"]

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


def plane_terms(h: np.ndarray, k: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    """(a, b, c) with hᵀ rot(k, θ) p = a cos θ + b sin θ + c."""
    kp = float(k @ p)
    return float(h @ (p - kp * k)), float(h @ np.cross(k, p)), kp * float(h @ k)


def two_planes(h: np.ndarray, k1: np.ndarray, p1: np.ndarray, p3: np.ndarray, k2: np.ndarray,
               p2: np.ndarray, p4: np.ndarray, d1: float, d2: float,
               samples: int = 8) -> tuple[list[tuple[float, float]], bool]:
    """Subproblem 6 along one direction h: every (θ1, θ2) of two equations.

    hᵀ rot(k1, θ1) p1 + hᵀ rot(k2, θ2) p2 = d1 and hᵀ rot(k1, θ1) p3 + hᵀ rot(k2, θ2) p4 = d2:
    each term is a cos θ + b sin θ + c (`plane_terms`), two linear equations in the angles'
    cosines and sines (`unit_pairs`).
    """
    t1, t3 = plane_terms(h, k1, p1), plane_terms(h, k1, p3)
    t2, t4 = plane_terms(h, k2, p2), plane_terms(h, k2, p4)
    M = np.array([[t1[0], t1[1], t2[0], t2[1]], [t3[0], t3[1], t4[0], t4[1]]])
    return unit_pairs(M, np.array([d1 - t1[2] - t2[2], d2 - t3[2] - t4[2]]), samples)


UNIT_TOL = 1e-6
"""The subproblems of unit vectors (the wrist's rotation, q5 and q6 of the parallel axes) are
exact within this: near a singularity they lose digits (an angle from acos near 1, a
subproblem 2 whose two solutions are one), so a tighter test dropped true branches there with
status "ok"; the branch's residual (`solutions.RESIDUAL`, after the polish) decides."""

UNIT_EPS = 1e-9
"""The tolerance of `unit_pairs` on its (dimensionless) cosines and sines."""


def unit_pairs(M: np.ndarray, rhs: np.ndarray,
               samples: int = 8) -> tuple[list[tuple[float, float]], bool]:
    """Every (θ1, θ2) with M (cos θ1, sin θ1, cos θ2, sin θ2) = rhs, M (2, 4) of rank 2.

    (Subproblems 5 and 6 come to this.) The rows scaled to unit norm, the solutions
    x0 + N z (N an orthonormal basis of the null space, x0 ⊥ N) have ‖x‖² = 2 on the circle
    ‖z‖² = 2 − ‖x0‖², and ‖x[:2]‖ = 1 on that circle is a trigonometric polynomial of degree
    2 in its angle φ: a quartic in e^{iφ}, whose roots on the unit circle are the solutions
    (up to 4), polished by Newton on the polynomial itself.

    Returns:
        ([(θ1, θ2), ...], family): [] when none, or when M has rank < 2 (the caller's class
        excludes that); family True when every point of the circle solves them, `samples` of
        them returned.
    """
    norms = np.linalg.norm(M, axis=1)
    if not norms.min() > 1e-300:
        return [], False
    M, rhs = M / norms[:, None], rhs / norms
    U, S, Vt = np.linalg.svd(M)
    if not S[1] > 1e-12:
        return [], False
    x0 = Vt[:2].T @ ((U.T @ rhs) / S)
    N = Vt[2:].T
    rho2 = 2.0 - float(x0 @ x0)
    if rho2 < -UNIT_EPS:
        return [], False
    rho = math.sqrt(max(rho2, 0.0))
    u1, N1 = x0[:2], N[:2]
    A, g = N1.T @ N1, N1.T @ u1
    K0 = float(u1 @ u1) + rho * rho * (A[0, 0] + A[1, 1]) / 2 - 1.0
    K1 = 2 * rho * g                                  # (cos φ, sin φ)
    K2 = rho * rho * np.array([(A[0, 0] - A[1, 1]) / 2, A[0, 1]])   # (cos 2φ, sin 2φ)

    def f(phi: float) -> tuple[float, float]:
        c, s, c2, s2 = math.cos(phi), math.sin(phi), math.cos(2 * phi), math.sin(2 * phi)
        return (K0 + K1[0] * c + K1[1] * s + K2[0] * c2 + K2[1] * s2,
                -K1[0] * s + K1[1] * c - 2 * K2[0] * s2 + 2 * K2[1] * c2)

    family = rho > UNIT_EPS and abs(K0) + np.abs(K1).sum() + np.abs(K2).sum() <= 1e-12
    if rho <= UNIT_EPS:   # (the circle is a point)
        phis = [0.0] if abs(K0) <= UNIT_EPS else []
    elif family:   # (f = 0 on the whole circle)
        phis = list(np.linspace(-math.pi, math.pi, samples, endpoint=False))
    else:
        coefficients = [(K2[0] - 1j * K2[1]) / 2, (K1[0] - 1j * K1[1]) / 2, K0,
                        (K1[0] + 1j * K1[1]) / 2, (K2[0] + 1j * K2[1]) / 2]
        phis = []
        for w in np.roots(coefficients):
            if abs(abs(w) - 1.0) > 1e-5:
                continue
            phi = float(np.angle(w))
            for _ in range(3):
                value, slope = f(phi)
                if abs(slope) > 1e-300:
                    phi -= value / slope
            if all(abs(math.remainder(phi - other, 2 * math.pi)) > 1e-9 for other in phis):
                phis.append(phi)
    out = []
    for phi in phis:
        x = x0 + N @ (rho * np.array([math.cos(phi), math.sin(phi)]))
        out.append((math.atan2(x[1], x[0]), math.atan2(x[3], x[2])))
    return out, family
