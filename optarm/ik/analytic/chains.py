"""A frame's chain of joints and its screws, and what the closed forms found in it.

The chain of a frame is the joints that move it, base first (`chain`), with each joint's
screw at a reference configuration q_ref (0 for the joints solved, the given value for the
`free` ones): its world axis ω_i and a point p_i on it. Which class it falls in is
`optarm.ik.analytic.decompose`'s (a `Decomposition`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.errors import InputError

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Chain", "Decomposition", "chain", "reversed_chain", "solved_chain", "screws",
           "checked_free", "ANGLE_TOL", "SIZE_TOL"]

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
