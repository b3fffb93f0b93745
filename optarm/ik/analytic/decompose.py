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
  SO-100: q1 and q5 together by subproblem 6, when axes 1 and 5 are not parallel to them):
  up to 8;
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
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.errors import InputError

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Chain", "Decomposition", "chain", "decompose", "reversed_chain", "solved_chain",
           "FORMS", "screws", "checked_free",
           "ANGLE_TOL", "SIZE_TOL"]

ANGLE_TOL = 1e-9
"""Two axes are parallel when the sine of their angle is below this."""

SIZE_TOL = 1e-9
"""Lines meet when their distance is below this times the chain's size (its reach at q_ref)."""


@dataclass(frozen=True)
class Chain:
    """The solved joints of a frame's chain and their screws at q_ref.

    Attributes:
        robot: the robot; frame: the frame solved for.
        coordinates: (6,) indices in q of the solved joints, base first.
        names: their joint names.
        axes, points: (6, 3) world axes (unit) and a point on each at q_ref [m].
        home: (4, 4) the frame's pose at q_ref.
        q_ref: (nq,) the reference configuration (0 but the free joints).
        size: the chain's size [m] (the largest distance of a joint point or the frame from
            the first axis point; ≥ 1 mm), the unit of the tolerances.
        reason: why the chain cannot be solved at all ("" if it can be classified).
        held: the free joints that move the frame, base first, as (tree joint index, where):
            where is "before" or "after" the solved joints (their screws then move the whole
            solved chain rigidly: its class holds at every value) or "between".
    """

    robot: Robot
    frame: str
    coordinates: tuple[int, ...]
    names: tuple[str, ...]
    axes: np.ndarray
    points: np.ndarray
    home: np.ndarray
    q_ref: np.ndarray
    size: float
    reason: str = ""
    held: tuple[tuple[int, str], ...] = ()

    @property
    def tol(self) -> float:
        """The length tolerance [m]."""
        return SIZE_TOL * self.size


@dataclass(frozen=True)
class Decomposition:
    """What `decompose` found.

    Attributes:
        kind: "spherical wrist", "spherical shoulder", "three parallel axes", or None (not
            decomposable).
        axes: the axes that define the class (1-based along the chain), e.g. (4, 5, 6).
        position: how the position part is solved ("axes 1 and 2 meet", "axes 2 and 3
            parallel", "axes 2 and 3 meet", "axes 1 and 2 parallel", "axes 5 and 6 meet",
            "axes 1 and 5 by subproblem 6", "axes 1 to 3 by subproblem 5";
            read from the tool back: "axes 5 and 6 meet", "axes 4 and 5 parallel", "axes 4
            and 5 meet", "axes 5 and 6 parallel", "axes 1 and 2 meet").
        max_solutions: the most branches of a pose (0 when not decomposable).
        reason: why not, when not decomposable ("" otherwise).
        center: the point where the defining axes meet at q_ref (spherical wrist or
            shoulder), else None.
        form: the solver (`FORMS`) of the chain in the order solved; -1 when not decomposable.
        reversed: the chain is solved read from the frame back (`reversed_chain`).
    """

    kind: str | None
    axes: tuple[int, ...] = ()
    position: str = ""
    max_solutions: int = 0
    reason: str = ""
    center: np.ndarray | None = None
    form: int = -1
    reversed: bool = False

    def __str__(self) -> str:
        if self.kind is None:
            return f"not decomposable: {self.reason}"
        axes = ", ".join(map(str, self.axes))
        return (f"analytic: {self.kind} ({axes}; {self.position}); up to {self.max_solutions} "
                "solutions")


def chain(robot: Robot, frame: str | None = None,
          free: dict[str, float] | None = None) -> Chain:
    """The chain of `frame` with its screws at q_ref (see the module docstring).

    Args:
        robot: the robot.
        frame: the frame (None: the ee frame).
        free: {joint name: value [rad]} of joints held at a value (a 7-joint arm's redundant
            joint); the others of the chain are solved.

    Raises:
        FrameNotFound: no such frame.
        InputError: a free joint that is not a coordinate of the robot, or a value that is
            not a finite number.
    """
    target = robot.frame(frame)
    free = checked_free(robot, free, "ik.all_solutions")
    q_ref = np.zeros(robot.nq)
    for name, value in free.items():
        q_ref[robot.joint_names.index(name)] = value
    model = robot.symbolic
    tree = model.ancestors(target.joint) if target.joint >= 0 else []
    reason = ""
    solved, held = [], []
    for k in tree:
        joint = robot.joints[k]
        if joint.mimic is not None:
            reason = reason or (f"joint {joint.name!r} follows {joint.mimic.joint!r} (a mimic "
                                "joint): its axis is not an independent coordinate")
            continue
        if joint.name in free:
            held.append(k)
            continue
        if joint.kind == "prismatic":
            reason = reason or f"joint {joint.name!r} is prismatic (revolute joints only)"
        solved.append(k)
    home = robot.fk(q_ref, target.name)
    axes, points = screws(robot, tuple(solved), q_ref)
    order = {k: i for i, k in enumerate(tree)}
    where = tuple((k, "before" if solved and order[k] < order[solved[0]] else
                   "after" if solved and order[k] > order[solved[-1]] else "between")
                  for k in held)
    if not reason and len(solved) != 6:
        reason = (f"{len(solved)} joints move {target.name!r}"
                  + (f" besides the free ones {sorted(free)}" if free else "")
                  + "; the closed forms take 6 (hold the others with free={name: value})")
    axes_arr = np.array(axes).reshape(-1, 3)
    points_arr = np.array(points).reshape(-1, 3)
    origin = points_arr[0] if len(points_arr) else home[:3, 3]
    reach = [np.linalg.norm(p - origin) for p in points_arr] + [np.linalg.norm(home[:3, 3]
                                                                               - origin)]
    return Chain(robot=robot, frame=target.name,
                 coordinates=tuple(model.coordinate_of[k] for k in solved),
                 names=tuple(robot.joints[k].name for k in solved), axes=axes_arr,
                 points=points_arr, home=home, q_ref=q_ref, size=max(max(reach), 1e-3),
                 reason=reason, held=where)


def checked_free(robot: Robot, free: dict[str, float] | None, where: str) -> dict[str, float]:
    """The held joints {name: value [rad]}, checked.

    Raises:
        InputError: not a mapping, a name that is not a joint with a coordinate, or a value
            that is not a finite number.
    """
    if free is None:
        return {}
    if not isinstance(free, dict):
        raise InputError(f"The 'free' of {where} must be a dict {{joint name: value [rad]}}. "
                         f"Got {type(free).__name__}.")
    out = {}
    for name, value in free.items():
        if name not in robot.joint_names:
            raise InputError(f"The free joint {name!r} of {where} is not a joint of "
                             f"{robot.name!r} with a coordinate; its joints are "
                             f"{robot.joint_names}.")
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or \
                not math.isfinite(value):
            raise InputError(f"The value of free joint {name!r} of {where} must be a finite "
                             f"number [rad]. Got {value!r}.")
        out[name] = float(value)
    return out


def screws(robot: Robot, joints: tuple[int, ...], q_ref: np.ndarray) -> tuple[list, list]:
    """The world axes and origins [m] of tree joints at q_ref, as two lists of (3,) arrays.

    From the symbolic model's joint placements, not from frames by name: a link may share a
    joint's name (the SO-100's do).
    """
    model = robot.symbolic
    outputs = [model.rotations[k] @ ca.DM(robot.joints[k].axis) for k in joints] + [
        model.positions[k] for k in joints]
    values = ca.Function("screws", [model.q], outputs)(q_ref) if joints else []
    values = [values] if len(outputs) == 1 else list(values)
    axes = [np.array(v).ravel() for v in values[:len(joints)]]
    points = [np.array(v).ravel() for v in values[len(joints):]]
    return axes, points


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
         "spherical wrist, subproblem 5")
"""The solvers, by `Decomposition.form` (the chain read in the order it is solved)."""


def reversed_chain(c: Chain) -> Chain:
    """The chain read from the frame to the base (axes and points in reverse order).

    With G = exp(ξ_1 q_1) ⋯ exp(ξ_6 q_6), G⁻¹ = exp(ξ_6 (−q_6)) ⋯ exp(ξ_1 (−q_1)): the same
    screws backwards, the angles negated.
    """
    return dataclasses.replace(c, axes=c.axes[::-1].copy(), points=c.points[::-1].copy(),
                               coordinates=c.coordinates[::-1], names=c.names[::-1])


def solved_chain(c: Chain, d: Decomposition) -> Chain:
    """The chain in the order its class solves it (reversed for a spherical shoulder)."""
    return reversed_chain(c) if d.reversed else c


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
