"""The branches of each closed-form class, by NumPy subproblems (`solutions` checks them).

The chain's screws at q_ref (`decompose.chain`) give T(q) T(q_ref)⁻¹ = exp(ξ_1 q_1) ⋯
exp(ξ_6 q_6) =: G, solved by the subproblems (`subproblems`):

- spherical wrist, centre c: the centre moves with joints 1–3 only, G c = e1 e2 e3 c.
  Axes 1 and 2 meeting at r: ‖e3 c − r‖ = ‖G c − r‖ gives q3 (subproblem 3), then (q1, q2)
  (subproblem 2). Axes 2 and 3 parallel (ω): ωᵀ(e1⁻¹ G c − p2) = ωᵀ(c − p2) gives q1
  (subproblem 4), the distance from axis 2 q3 (3), then q2 (1). Axes 2 and 3 meeting at r:
  ‖e1⁻¹ G c − r‖ = ‖c − r‖ gives q1 (3), then (q2, q3) (2). Axes 1 and 2 parallel (ω):
  ωᵀ(e3 c) = ωᵀ(G c) gives q3 (4), the distance from axis 1 q2 (3), then q1 (1). Then
  R4 R5 R6 = (R1 R2 R3)ᵀ G_R: (q4, q5) moving ω6 (2), q6 (1);
- three parallel axes 2, 3, 4 (ω), axes 5 and 6 meeting at w: ωᵀ(e1⁻¹ G w − p2) = ωᵀ(w − p2)
  gives q1 (4); ωᵀ R1ᵀ G_R ω6 = ωᵀ R5 ω6 gives q5 (4); axes 5 and 6 not meeting, the same two
  equations at a point of axis 6 give (q1, q5) together (6). R5ᵀ ω = R6 G_Rᵀ R1 ω gives q6
  (1); what is left, e2 e3 e4, is a planar 3R: q3 (3), q2 (1), q4 (1);
- a class found on the chain read from the frame back (`Decomposition.reversed`: a spherical
  shoulder) solves G⁻¹ on the reversed screws, and its angles negated are the chain's.

An angle a subproblem leaves undetermined (a wrist at a singularity, the centre on the first
axis) is sampled (`Problem.angles`), and the problem marked singular.
"""

from __future__ import annotations

import math

import numpy as np

from optarm.ik.analytic.chains import Chain, Decomposition
from optarm.ik.analytic.decompose import meeting_point
from optarm.ik.analytic.subproblems import (
    UNIT_TOL,
    rotate_onto,
    rotation,
    to_distance,
    to_plane,
    two_axes,
    two_planes,
    unit_pairs,
)

__all__ = ["Problem", "perpendicular", "spherical_branches", "three_parallel_branches",
           "first_and_fifth", "general_position", "first_three_parallel_branches"]


class Problem:
    """The screws of one chain and the target G = T T(q_ref)⁻¹, with the subproblems' moves."""

    def __init__(self, c: Chain, G: np.ndarray, samples: int):
        self.c, self.G, self.tol = c, G, c.tol
        self.w, self.p = c.axes, c.points
        self.samples = samples
        self.singular = False

    def rot(self, i: int, theta: float) -> np.ndarray:
        """(3, 3) the rotation of joint i by θ [rad]."""
        return rotation(self.w[i], theta)

    def move(self, i: int, theta: float, x: np.ndarray) -> np.ndarray:
        """exp(ξ_i θ) applied to the point x."""
        return self.rot(i, theta) @ (x - self.p[i]) + self.p[i]

    def screw(self, i: int, theta: float) -> np.ndarray:
        """(4, 4) exp(ξ_i θ)."""
        R = self.rot(i, theta)
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = R, self.p[i] - R @ self.p[i]
        return out

    def angles(self, found: list) -> list[float]:
        """The exact angles of a subproblem's answer; an undetermined one sampled."""
        out = []
        for theta, exact in found:
            if not exact:
                continue
            if theta is None:
                self.singular = True
                out.extend(np.linspace(-math.pi, math.pi, self.samples, endpoint=False))
            else:
                out.append(theta)
        return out

    def pairs(self, found: list) -> list[tuple[float, float]]:
        """The angle pairs of subproblem 2's exact answers; an undetermined angle sampled."""
        return [(a, b) for ta, tb, exact in found if exact
                for a in self.angles([(ta, True)]) for b in self.angles([(tb, True)])]

    def wrist(self, R123: np.ndarray, i: int = 3) -> list[tuple[float, float, float]]:
        """(q4, q5, q6) with R4 R5 R6 = R123ᵀ G_R, the axes i, i+1, i+2 meeting."""
        rest = R123.T @ self.G[:3, :3]
        w4, w5, w6 = self.w[i], self.w[i + 1], self.w[i + 2]
        out = []
        for a4, a5 in self.pairs(two_axes(w6, rest @ w6, w4, w5, UNIT_TOL)):
            R45 = rotation(w4, a4) @ rotation(w5, a5)
            v = perpendicular(w6)
            for a6 in self.angles([rotate_onto(v, R45.T @ rest @ v, w6, UNIT_TOL)]):
                out.append((a4, a5, a6))
        return out

    def with_wrist(self, q1: float, q2: float, q3: float) -> list[np.ndarray]:
        """Every branch (q1 … q6) of a spherical wrist's position angles."""
        R123 = self.rot(0, q1) @ self.rot(1, q2) @ self.rot(2, q3)
        return [np.array([q1, q2, q3, *t]) for t in self.wrist(R123)]


def perpendicular(k: np.ndarray) -> np.ndarray:
    """(3,) a unit vector perpendicular to the unit vector k."""
    v = np.cross(k, [1.0, 0.0, 0.0])
    if np.linalg.norm(v) < 0.5:
        v = np.cross(k, [0.0, 1.0, 0.0])
    return v / np.linalg.norm(v)


def spherical_branches(P: Problem, d: Decomposition) -> list[np.ndarray]:
    """The six angles of every branch of a spherical wrist (forms 0, 1, 3, 4, 6)."""
    w, p, G, tol = P.w, P.p, P.G, P.tol
    center = d.center
    ct = G[:3, :3] @ center + G[:3, 3]
    branches = []
    if d.form == 0:   # axes 1 and 2 meet
        r = meeting_point(P.c, 0, 1)
        delta = float(np.linalg.norm(ct - r))
        for q3 in P.angles(to_distance(center - p[2], r - p[2], w[2], delta, tol)):
            c3 = P.move(2, q3, center)
            for q1, q2 in P.pairs(two_axes(c3 - r, ct - r, w[0], w[1], tol)):
                branches += P.with_wrist(q1, q2, q3)
    elif d.form == 3:   # axes 2 and 3 meet
        r = meeting_point(P.c, 1, 2)
        delta = float(np.linalg.norm(center - r))
        for minus in P.angles(to_distance(ct - p[0], r - p[0], w[0], delta, tol)):
            q1 = -minus
            c1 = P.move(0, -q1, ct)
            for q2, q3 in P.pairs(two_axes(center - r, c1 - r, w[1], w[2], tol)):
                branches += P.with_wrist(q1, q2, q3)
    elif d.form == 4:   # axes 1 and 2 parallel
        axis = w[0]
        foot = p[0] + float(axis @ (ct - p[0])) * axis   # (on axis 1, level with G c)
        for q3 in P.angles(to_plane(center - p[2], w[2], axis, float(axis @ (ct - p[2])),
                                    tol)):
            c3 = P.move(2, q3, center)
            for q2 in P.angles(to_distance(c3 - p[1], foot - p[1], w[1],
                                           float(np.linalg.norm(ct - foot)), tol)):
                c2 = P.move(1, q2, c3)
                for q1 in P.angles([rotate_onto(c2 - p[0], ct - p[0], w[0], tol)]):
                    branches += P.with_wrist(q1, q2, q3)
    elif d.form == 6:   # axes 1 to 3 general (subproblem 5)
        for q1, q3 in general_position(P, ct, center):
            c1, c3 = P.move(0, -q1, ct), P.move(2, q3, center)
            for q2 in P.angles([rotate_onto(c3 - p[1], c1 - p[1], w[1], tol)]):
                branches += P.with_wrist(q1, q2, q3)
    else:   # axes 2 and 3 parallel
        axis = w[1]
        for minus in P.angles(to_plane(ct - p[0], w[0], axis, float(axis @ (center - p[0])),
                                       tol)):
            q1 = -minus
            c1 = P.move(0, -q1, ct)
            for q3 in P.angles(to_distance(center - p[2], p[1] - p[2], w[2],
                                           float(np.linalg.norm(c1 - p[1])), tol)):
                c3 = P.move(2, q3, center)
                for q2 in P.angles([rotate_onto(c3 - p[1], c1 - p[1], w[1], tol)]):
                    branches += P.with_wrist(q1, q2, q3)
    return branches


def first_and_fifth(P: Problem, form: int) -> list[tuple[float, float]]:
    """The (q1, q5) pairs of the three parallel axes 2, 3, 4 (ω).

    The joints 2–4 keep heights along ω and turn ω onto itself, so ωᵀ(e1⁻¹ G x) = ωᵀ(e5 x)
    for a point x of axis 6 and ωᵀ R1ᵀ G_R ω6 = ωᵀ R5 ω6. Axes 5 and 6 meeting at x, the
    first gives q1 alone (4), the second then q5 (4); else both together (subproblem 6).
    """
    w, p, G, tol = P.w, P.p, P.G, P.tol
    axis = w[1]
    if form == 5:
        pairs, family = two_planes(axis, w[0], G[:3, :3] @ p[5] + G[:3, 3] - p[0],
                                   G[:3, :3] @ w[5], w[4], p[4] - p[5], -w[5],
                                   float(axis @ (p[4] - p[0])), 0.0, P.samples)
        P.singular |= family
        return [(-t1, t5) for t1, t5 in pairs]
    wp = meeting_point(P.c, 4, 5)
    gw = G[:3, :3] @ wp + G[:3, 3]
    pairs = []
    for minus in P.angles(to_plane(gw - p[0], w[0], axis, float(axis @ (wp - p[0])), tol)):
        R1 = P.rot(0, -minus)
        target = float(axis @ (R1.T @ G[:3, :3] @ w[5]))
        pairs += [(-minus, q5) for q5 in P.angles(to_plane(w[5], w[4], axis, target, UNIT_TOL))]
    return pairs


def general_position(P: Problem, ct: np.ndarray,
                      center: np.ndarray) -> list[tuple[float, float]]:
    """The (q1, q3) of a spherical wrist's centre c, G c = ct, axes 1–3 general (5).

    e2 (e3 c) = e1⁻¹ ct: a(θ1) = rot(ω1, θ1) A + D and b(θ3) = rot(ω3, θ3) C + E (A = ct − p1,
    D = p1 − p2, C = c − p3, E = p3 − p2; θ1 = −q1) have equal norms and heights along ω2,
    two equations linear in (cos θ1, sin θ1, cos θ3, sin θ3) (`unit_pairs`).
    """
    w, p = P.w, P.p
    A, D, C, E = ct - p[0], p[0] - p[1], center - p[2], p[2] - p[1]
    A_par, C_par = (w[0] @ A) * w[0], (w[2] @ C) * w[2]
    A_perp, C_perp, A_x, C_x = A - A_par, C - C_par, np.cross(w[0], A), np.cross(w[2], C)
    M = np.array([[2 * D @ A_perp, 2 * D @ A_x, -2 * E @ C_perp, -2 * E @ C_x],
                  [w[1] @ A_perp, w[1] @ A_x, -(w[1] @ C_perp), -(w[1] @ C_x)]])
    rhs = np.array([C @ C + E @ E + 2 * E @ C_par - A @ A - D @ D - 2 * D @ A_par,
                    w[1] @ (E + C_par) - w[1] @ (D + A_par)])
    pairs, family = unit_pairs(M, rhs, P.samples)
    P.singular |= family
    return [(-t1, t3) for t1, t3 in pairs]


def three_parallel_branches(P: Problem, form: int) -> list[np.ndarray]:
    """The six angles of every branch of three parallel axes 2, 3, 4 (forms 2 and 5)."""
    w, p, G, tol = P.w, P.p, P.G, P.tol
    axis = w[1]
    branches = []
    for q1, q5 in first_and_fifth(P, form):
        R1, R5 = P.rot(0, q1), P.rot(4, q5)
        u = G[:3, :3].T @ R1 @ axis
        for q6 in P.angles([rotate_onto(u, R5.T @ axis, w[5], UNIT_TOL)]):
            H = (np.linalg.inv(P.screw(0, q1)) @ G @ np.linalg.inv(P.screw(5, q6))
                 @ np.linalg.inv(P.screw(4, q5)))
            h4 = H[:3, :3] @ p[3] + H[:3, 3]
            for q3 in P.angles(to_distance(p[3] - p[2], p[1] - p[2], w[2],
                                           float(np.linalg.norm(h4 - p[1])), tol)):
                e3 = P.move(2, q3, p[3])
                for q2 in P.angles([rotate_onto(e3 - p[1], h4 - p[1], w[1], tol)]):
                    R23 = P.rot(1, q2) @ P.rot(2, q3)
                    v = perpendicular(w[3])
                    for q4 in P.angles([rotate_onto(v, R23.T @ H[:3, :3] @ v, w[3], UNIT_TOL)]):
                        branches.append(np.array([q1, q2, q3, q4, q5, q6]))
    return branches


def first_three_parallel_branches(P: Problem) -> list[np.ndarray]:
    """The six angles of every branch of three parallel axes 1, 2, 3 (form 7).

    Axes 1, 2, 3 parallel (ω), axes 5 and 6 meeting at x: joints 1–3 keep heights along ω
    and turn ω onto itself, so ωᵀ(G x) = ωᵀ(e4 x) gives q4 (4), ωᵀ R4 R5 ω6 = ωᵀ G_R ω6 q5 (4),
    R6 G_Rᵀ ω = R5ᵀ R4ᵀ ω q6 (1); e1 e2 e3 = G e6⁻¹ e5⁻¹ e4⁻¹ is a planar 3R: the distance of
    its point of axis 3 from axis 1 gives q2 (3), then q1 (1), q3 (1).
    """
    w, p, G, tol = P.w, P.p, P.G, P.tol
    axis = w[0]
    x = meeting_point(P.c, 4, 5)
    gx = G[:3, :3] @ x + G[:3, 3]
    branches = []
    for q4 in P.angles(to_plane(x - p[3], w[3], axis, float(axis @ (gx - p[3])), tol)):
        R4 = P.rot(3, q4)
        for q5 in P.angles(to_plane(w[5], w[4], R4.T @ axis, float(axis @ (G[:3, :3] @ w[5])),
                                    UNIT_TOL)):
            R5 = P.rot(4, q5)
            for q6 in P.angles([rotate_onto(G[:3, :3].T @ axis, R5.T @ R4.T @ axis, w[5],
                                            UNIT_TOL)]):
                M = (G @ np.linalg.inv(P.screw(5, q6)) @ np.linalg.inv(P.screw(4, q5))
                     @ np.linalg.inv(P.screw(3, q4)))
                m3 = M[:3, :3] @ p[2] + M[:3, 3]
                foot = p[0] + float(axis @ (m3 - p[0])) * axis   # (on axis 1, level with it)
                for q2 in P.angles(to_distance(p[2] - p[1], foot - p[1], w[1],
                                               float(np.linalg.norm(m3 - foot)), tol)):
                    e2 = P.move(1, q2, p[2])
                    for q1 in P.angles([rotate_onto(e2 - p[0], m3 - p[0], w[0], tol)]):
                        R12 = P.rot(0, q1) @ P.rot(1, q2)
                        v = perpendicular(w[2])
                        for q3 in P.angles([rotate_onto(v, R12.T @ M[:3, :3] @ v, w[2],
                                                        UNIT_TOL)]):
                            branches.append(np.array([q1, q2, q3, q4, q5, q6]))
    return branches
