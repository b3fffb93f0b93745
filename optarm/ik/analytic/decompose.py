"""Which closed-form class a chain falls in, from its joint screws.

The chain of a frame is the joints that move it, base first. At a reference configuration
q_ref (0 for the joints solved, the given value for the `free` ones) each joint's screw is its
world axis ω_i and a point p_i on it (from the symbolic model's placements), and

    T(q) = exp(ξ_1 q_1) ⋯ exp(ξ_6 q_6) · T(q_ref)

over the six solved joints (product of exponentials; a free joint is constant). The classes,
tested on the lines (ω_i, p_i) with tolerances relative to the chain's size:

- "spherical wrist": axes 4, 5, 6 meet in one point (Pieper), with axes 1 and 2 meeting, axes
  2 and 3 parallel, axes 2 and 3 meeting, axes 1 and 2 parallel, or none of these (q1 and q3
  together by subproblem 5) for the position: up to 8 solutions;
- "three parallel axes": axes 2, 3, 4 parallel and axes 5 and 6 meeting (UR), or not (the
  SO-100: q1 and q5 together by subproblem 6, when axes 1 and 5 are not parallel to them);
  or axes 1, 2, 3 parallel and axes 5 and 6 meeting: up to 8;
- the same read from the frame back (`reversed_chain`): "spherical shoulder", axes 1, 2, 3
  meeting with axes 5 and 6 meeting or axes 4 and 5 parallel (the Panda with joint 7 held),
  and three parallel axes 3, 4, 5 with axes 1 and 2 meeting.

Anything else is "not decomposable", with the first reason found (e.g. "axes 4 and 5 neither
intersect nor are parallel (0.012 m apart)").
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np

from optarm.ik.analytic.chains import ANGLE_TOL, Chain, Decomposition, reversed_chain

__all__ = ["decompose", "meeting_point", "line_distance", "line_distance_to_point", "FORMS"]


def _parallel(c: Chain, i: int, j: int) -> bool:
    return float(np.linalg.norm(np.cross(c.axes[i], c.axes[j]))) <= ANGLE_TOL


def line_distance(c: Chain, i: int, j: int) -> float:
    """The distance [m] between the lines of axes i and j (0-based)."""
    d = c.points[j] - c.points[i]
    n = np.cross(c.axes[i], c.axes[j])
    s = float(np.linalg.norm(n))
    if s <= ANGLE_TOL:
        return float(np.linalg.norm(d - (d @ c.axes[i]) * c.axes[i]))
    return abs(float(d @ n)) / s


def _meet(c: Chain, i: int, j: int) -> bool:
    return not _parallel(c, i, j) and line_distance(c, i, j) <= c.tol


def meeting_point(c: Chain, i: int, j: int) -> np.ndarray:
    """The point where the (meeting, not parallel) lines of axes i and j cross."""
    a, b = c.axes[i], c.axes[j]
    d = c.points[j] - c.points[i]
    ab = float(a @ b)
    t = (float(d @ a) - ab * float(d @ b)) / (1.0 - ab * ab)
    s = (ab * float(d @ a) - float(d @ b)) / (1.0 - ab * ab)
    return 0.5 * ((c.points[i] + t * a) + (c.points[j] + s * b))


def _why(c: Chain, i: int, j: int, wanted: str) -> str:
    if wanted == "parallel":
        angle = math.degrees(math.asin(min(1.0, float(np.linalg.norm(
            np.cross(c.axes[i], c.axes[j]))))))
        return f"axes {i + 1} and {j + 1} are not parallel ({angle:.3g}° apart)"
    if _parallel(c, i, j):
        return (f"axes {i + 1} and {j + 1} are parallel, not meeting "
                f"({line_distance(c, i, j):.3g} m apart)")
    return (f"axes {i + 1} and {j + 1} neither intersect nor are parallel "
            f"({line_distance(c, i, j):.3g} m apart)")


FORMS = ("spherical wrist, axes 1 and 2 meet", "spherical wrist, axes 2 and 3 parallel",
         "three parallel axes, axes 5 and 6 meet", "spherical wrist, axes 2 and 3 meet",
         "spherical wrist, axes 1 and 2 parallel", "three parallel axes, subproblem 6",
         "spherical wrist, subproblem 5", "three parallel axes 1, 2, 3, axes 5 and 6 meet")
"""The solvers, by `Decomposition.form` (the chain read in the order it is solved)."""


def _classify(c: Chain) -> tuple[Decomposition | None, list[str]]:
    """The class of the chain read base first, or the reasons it has none."""
    reasons = []
    pair = next(((i, j) for i, j in ((3, 4), (4, 5), (3, 5)) if _meet(c, i, j)), None)
    if pair is not None:
        center = meeting_point(c, *pair)
        if all(line_distance_to_point(c, k, center) <= c.tol for k in (3, 4, 5)):
            if _meet(c, 0, 1):
                return Decomposition("spherical wrist", (4, 5, 6), "axes 1 and 2 meet", 8,
                                     center=center, form=0), []
            if _parallel(c, 1, 2):
                return Decomposition("spherical wrist", (4, 5, 6), "axes 2 and 3 parallel", 8,
                                     center=center, form=1), []
            if _meet(c, 1, 2):
                return Decomposition("spherical wrist", (4, 5, 6), "axes 2 and 3 meet", 8,
                                     center=center, form=3), []
            if _parallel(c, 0, 1):
                return Decomposition("spherical wrist", (4, 5, 6), "axes 1 and 2 parallel", 8,
                                     center=center, form=4), []
            if _general_fixed(c, center):
                return Decomposition("spherical wrist", (4, 5, 6),
                                     "axes 1 to 3 by subproblem 5", 8, center=center,
                                     form=6), []
            reasons.append(f"a spherical wrist, but {_why(c, 0, 1, 'meet')} and "
                           f"{_why(c, 1, 2, 'meet')}, and subproblem 5 degenerates")
    if _parallel(c, 1, 2) and _parallel(c, 2, 3):
        if _meet(c, 4, 5):
            return Decomposition("three parallel axes", (2, 3, 4), "axes 5 and 6 meet", 8,
                                 form=2), []
        if _fifth_fixed(c):
            return Decomposition("three parallel axes", (2, 3, 4),
                                 "axes 1 and 5 by subproblem 6", 8, form=5), []
        reasons.append(f"axes 2, 3 and 4 are parallel, but {_why(c, 4, 5, 'meet')} and "
                       "axes 1 and 5 do not fix each other (subproblem 6 degenerates)")
    if _parallel(c, 0, 1) and _parallel(c, 1, 2) and not _parallel(c, 2, 3):
        if _meet(c, 4, 5) and line_distance_to_point(c, 3, meeting_point(c, 4, 5)) > c.tol:
            return Decomposition("three parallel axes", (1, 2, 3), "axes 5 and 6 meet", 8,
                                 form=7), []
        reasons.append(f"axes 1, 2 and 3 are parallel, but {_why(c, 4, 5, 'meet')}"
                       if not _meet(c, 4, 5) else "axes 1, 2 and 3 are parallel and axes 4, "
                       "5 and 6 meet (a planar arm with a wrist: not six degrees of freedom)")
    if not reasons:
        for i, j in ((3, 4), (4, 5), (3, 5)):
            if not _meet(c, i, j):
                reasons.append(_why(c, i, j, "meet") + " (no spherical wrist)")
                break
        for i, j in ((1, 2), (2, 3)):
            if not _parallel(c, i, j):
                reasons.append(_why(c, i, j, "parallel") + " (no three parallel axes)")
                break
    return None, reasons


def _fifth_fixed(c: Chain) -> bool:
    """Whether subproblem 6 fixes (q1, q5) of three parallel axes 2, 3, 4 at every pose.

    With h along the parallel axes, the two equations along h that give q1 and q5 fix them
    when axis 1 is not parallel to h and their q5 parts are independent.

    The q5 parts are hᵀ rot(ω5, q5) (p6 − p5) (the height of axis 6's point) and
    hᵀ rot(ω5, q5) ω6 (of its direction): their (cos, sin) coefficients, a 2 × 2 matrix whose
    determinant, over the chain's size, must exceed the tolerance (it does not depend on the
    points taken on the axes).
    """
    h, w5, w6 = c.axes[1], c.axes[4], c.axes[5]
    if _parallel(c, 0, 1):
        return False
    rows = []
    for v in (c.points[5] - c.points[4], w6):
        rows.append([float(h @ (v - (w5 @ v) * w5)), float(h @ np.cross(w5, v))])
    return abs(np.linalg.det(np.array(rows))) > 1e-6 * c.size


def _general_fixed(c: Chain, center: np.ndarray) -> bool:
    """Whether subproblem 5 fixes (q1, q3) of a spherical wrist at every pose.

    The wrist centre c moves with joints 1–3 only: e2 (e3 c) = e1⁻¹ G c, so e3 c and
    e1⁻¹ G c are as far from axis 2's point p2 and as high along ω2; both equations are
    linear in the cosines and sines of −q1 and q3 (`solutions`). Their q3 parts do not depend
    on the pose: they fix q3 when independent (the sine of the angle between their
    coefficient rows above the tolerance).
    """
    w2, w3, p2, p3 = c.axes[1], c.axes[2], c.points[1], c.points[2]
    C, E = center - p3, p3 - p2
    perp = C - (w3 @ C) * w3
    rows = np.array([[-2 * float(E @ perp), -2 * float(E @ np.cross(w3, C))],
                     [-float(w2 @ perp), -float(w2 @ np.cross(w3, C))]])
    norms = np.linalg.norm(rows, axis=1)
    return bool(norms.min() > 0 and abs(np.linalg.det(rows)) > 1e-6 * norms.prod())


def _renumbered(text: str) -> str:
    """The reversed chain's "axes i and j" ("axes i to j") as the chain's own (k -> 7 - k)."""
    text = re.sub(r"axes (\d) to (\d)", lambda m: "axes {} to {}".format(
        *sorted(7 - int(k) for k in m.groups())), text)
    return re.sub(r"axes (\d) and (\d)", lambda m: "axes {} and {}".format(
        *sorted(7 - int(k) for k in m.groups())), text)


def decompose(c: Chain) -> Decomposition:
    """The closed-form class of a chain, or why it has none (the module docstring).

    The chain is read base first, then from the frame back (`reversed_chain`): axes 1, 2, 3
    meeting (a spherical shoulder: the Panda with joint 7 held) is a spherical wrist of the
    reversed chain.
    """
    if c.reason:
        return Decomposition(None, reason=c.reason)
    found, reasons = _classify(c)
    if found is not None:
        return found
    back, _ = _classify(reversed_chain(c))
    if back is not None:
        axes = tuple(sorted(7 - k for k in back.axes))
        position = _renumbered(back.position)
        kind = "spherical shoulder" if back.kind == "spherical wrist" else back.kind
        return dataclasses.replace(back, kind=kind, axes=axes, position=position,
                                   reversed=True)
    return Decomposition(None, reason="; ".join(reasons))


def line_distance_to_point(c: Chain, i: int, x: np.ndarray) -> float:
    """The distance [m] of point x from the line of axis i."""
    d = x - c.points[i]
    return float(np.linalg.norm(d - (d @ c.axes[i]) * c.axes[i]))
