"""Every IK branch of a pose by NumPy subproblems (the reference of the generated C).

The chain's screws at q_ref (`chains.chain`) give T(q) T(q_ref)⁻¹ = exp(ξ_1 q_1) ⋯
exp(ξ_6 q_6) =: G, whose branches each class's solver gives (`branches`); a class found on
the chain read from the frame back (`Decomposition.reversed`: a spherical shoulder) solves G⁻¹
on the reversed screws, and its angles negated are the chain's. Every branch is checked by
forward kinematics; only those within `RESIDUAL` of the pose are returned, those between
`POLISH_ABOVE` and `POLISH_FROM` polished first (an arm whose axes meet or are parallel only
within the class's tolerance: its branches are off by about that).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm.errors import InputError
from optarm.ik.analytic.branches import (
    Problem,
    first_three_parallel_branches,
    spherical_branches,
    three_parallel_branches,
)
from optarm.ik.analytic.chains import Chain, Decomposition, solved_chain
from optarm.ik.analytic.records import AnalyticSolutions, finish
from optarm.ik.tasks.numbers import ROTATION_TOLERANCE, rotation_entries
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["reference_solutions", "RESIDUAL", "pose_of", "POLISH_FROM", "POLISH_ABOVE",
           "POLISH_STEPS", "MAX_SAMPLES"]

RESIDUAL = 1e-8
"""A branch is returned when its FK is within this of the pose: position error over the
chain's size plus the rotation angle [rad] (relative to a 1 m arm: 10 nm, 10 nrad)."""

POLISH_ABOVE = 1e-11
"""Branches further than this from the pose are polished (the Puma 560 of rtbdata, whose
wrist axes meet within 1e-10 m: 2e-10 without)."""

POLISH_FROM = 1e-3
"""Branches within this residual are polished (`_polished`); those further are dropped."""

POLISH_STEPS = 6
"""Gauss–Newton steps of the polish at most."""

MAX_SAMPLES = 64
"""The most samples of an undetermined angle the compiled solver takes (more: NumPy's)."""

def _inverse(G: np.ndarray) -> np.ndarray:
    """The inverse of a rigid (4, 4) transform."""
    out = np.eye(4)
    out[:3, :3] = G[:3, :3].T
    out[:3, 3] = -G[:3, :3].T @ G[:3, 3]
    return out


def _wrapped(robot: Robot, q: np.ndarray, solved: tuple[int, ...]) -> np.ndarray:
    """The solved revolute angles into [−π, π) where that stays within the limits.

    The free joints keep their values exactly.
    """
    out = q.copy()
    for k in solved:
        kind = robot.joint_types[k]
        if kind == "prismatic":
            continue
        a = (q[k] + math.pi) % (2 * math.pi) - math.pi
        if kind == "continuous" or robot.lower[k] <= a <= robot.upper[k]:
            out[k] = a
    return out


def _error(robot: Robot, c: Chain, q: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(6,) [p_T − p(q); the rotation vector of R_T R(q)ᵀ] (world axes)."""
    F = robot.fk(q, c.frame)
    R = T[:3, :3] @ F[:3, :3].T
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    sine = float(np.linalg.norm(v))
    angle = math.atan2(sine, (np.trace(R) - 1) / 2)
    axis = v / sine if sine > 1e-300 else v
    if angle > 3.0:   # (near π the axis from the symmetric part)
        w, vecs = np.linalg.eigh((R + R.T) / 2)
        axis = vecs[:, -1] * (1.0 if axis @ vecs[:, -1] >= 0 else -1.0)
    return np.r_[T[:3, 3] - F[:3, 3], angle * axis if sine > 1e-300 or angle > 3.0 else v]


def _residual(robot: Robot, c: Chain, q: np.ndarray, T: np.ndarray) -> float:
    e = _error(robot, c, q, T)
    return float(np.linalg.norm(e[:3]) / c.size + np.linalg.norm(e[3:]))


def _polished(robot: Robot, c: Chain, q: np.ndarray, T: np.ndarray) -> np.ndarray:
    """A branch after Gauss–Newton steps on the solved joints.

    A branch built from an ill-conditioned subproblem near a singularity is within ~1e-6 of
    the pose; a few steps bring it to 1e-15.
    """
    cols = list(c.coordinates)
    for _ in range(POLISH_STEPS):
        if _residual(robot, c, q, T) <= POLISH_ABOVE:
            break
        J = robot.jacobian(q, c.frame)[:, cols]
        q = q.copy()
        q[cols] += np.linalg.lstsq(J, _error(robot, c, q, T), rcond=1e-10)[0]
    return q


def pose_of(T: ArrayLike, where: str) -> np.ndarray:
    """T as a (4, 4) array, checked: finite, a rotation, a last row [0, 0, 0, 1].

    Raises:
        InputError: anything else (named, with what was expected).
    """
    try:
        T = np.array(T, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"The pose 'T' of {where} must be a (4, 4) homogeneous transform. "
                         f"Got {type(T).__name__}.") from None
    rows = T.tolist() if T.shape == (4, 4) else None   # (plain Python: NumPy costs more)
    if rows is None or not math.isfinite(sum(rows[0] + rows[1] + rows[2] + rows[3])):
        raise InputError(f"The pose 'T' of {where} must be a finite (4, 4) homogeneous "
                         f"transform. Got shape {T.shape}.")
    (a, b, c, _), (d, e, f, _), (g, h, i, _), bottom = rows
    if bottom != [0.0, 0.0, 0.0, 1.0] or not rotation_entries(a, b, c, d, e, f, g, h, i):
        raise InputError(f"The pose 'T' of {where} must be a rigid transform: a rotation "
                         f"(orthonormal, det +1, within {ROTATION_TOLERANCE:g}) and a last row "
                         "[0, 0, 0, 1].")
    return T


def reference_solutions(robot: Robot, T: np.ndarray, c: Chain, d: Decomposition,
                        samples: int, start: float) -> AnalyticSolutions:
    """Every branch by the NumPy subproblems.

    What `all_solutions` runs without a compiler, or with a free joint: the pose T checked,
    the chain c of class d (decomposable).
    """
    G = T @ np.linalg.inv(c.home)
    solved = solved_chain(c, d)
    P = Problem(solved, _inverse(G) if d.reversed else G, samples)
    found = (three_parallel_branches(P, d.form) if d.form in (2, 5) else
             first_three_parallel_branches(P) if d.form == 7 else spherical_branches(P, d))
    rows, residuals = [], []
    for angles in found:
        q = c.q_ref.copy()
        q[list(solved.coordinates)] = -angles if d.reversed else angles
        r = _residual(robot, c, q, T)
        if POLISH_ABOVE < r <= POLISH_FROM:
            q = _polished(robot, c, q, T)
            r = _residual(robot, c, q, T)
        q = _wrapped(robot, q, c.coordinates)   # (whole turns: the same pose and residual)
        if r > RESIDUAL or any(np.abs(_angle_gap(q, o)).max() < 1e-9 for o in rows):
            continue
        rows.append(q)
        residuals.append(r)
    q = np.array(rows).reshape(-1, robot.nq)
    status = (Status.UNREACHABLE if not len(q) else
              Status.SINGULAR if P.singular else Status.OK)
    return finish(robot, q, np.array(residuals), status, d, start)


def _angle_gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    return (d + math.pi) % (2 * math.pi) - math.pi
