"""IK tasks in problem files: a ``[task]`` table, ``[[tasks]]`` and ``[[constraints]]`` arrays.

Every entry has a ``type`` and the keys its task takes::

    [[tasks]]                       # soft: weighted least squares
    type = "pose"
    frame = "left_tool"
    target = [0.4, 0.2, 0.3]        # position [m]
    rpy = ["pi", 0, 0]              # orientation (R = Rz(yaw) Ry(pitch) Rx(roll))
    weight = [1, 1, 1, 0.5, 0.5, 0.5]
    tolerance = [0, 0, 0, 0, 0, inf]

    [[constraints]]                 # hard: each row within +-tolerance
    type = "axis"
    frame = "tool0"
    axis = [0, 0, 1]
    direction = [0, 0, -1]
    tolerance = 0.05

`weight` and `tolerance` are a number or one per error row (``inf`` frees a row); a posture
or a joint centring with ``secondary = true`` only breaks the other tasks' ties.
"""

from __future__ import annotations

import numpy as np

from optarm import ik
from optarm.errors import InputError, ProblemError
from optarm.experiments.schema import Problem, Reader
from optarm.robot import Robot
from optarm.rotations import matrix_from_rpy

__all__ = ["TASK_KEYS", "KINDS", "task_from", "problem_tasks"]

TASK_KEYS = ("type", "frame", "target", "rpy", "axis", "direction", "point", "relative_to",
             "q", "joints", "weight", "tolerance", "name", "secondary")
"""The keys of a task entry (each kind takes some of them)."""

KINDS = ("position", "orientation", "pose", "position_roll", "relative_pose", "axis",
         "look_at", "com", "posture", "joint_centering")
"""The task types of problem files."""

_TAKES = {
    "position": ("target",), "orientation": ("rpy",), "pose": ("target", "rpy"),
    "position_roll": ("target",), "relative_pose": ("target", "rpy", "relative_to"),
    "axis": ("axis", "direction"), "look_at": ("point", "axis"), "com": ("target",),
    "posture": ("q", "joints", "secondary"), "joint_centering": ("joints", "secondary"),
}
_COMMON = ("type", "frame", "weight", "tolerance", "name")


def _per_row(reader: Reader, key: str, default: float) -> float | np.ndarray:
    if not reader.has(key):
        return default
    if isinstance(reader.values[key], list):
        return reader.vector(key)
    return reader.number(key)


def _pose(reader: Reader) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = matrix_from_rpy(reader.vector("rpy", 3))
    T[:3, 3] = reader.vector("target", 3)
    return T


def _joints(reader: Reader) -> list[str] | None:
    if not reader.has("joints"):
        return None
    joints = reader.values["joints"]
    if not isinstance(joints, list) or not all(isinstance(j, str) for j in joints):
        raise ProblemError(f"{reader.path}: [{reader.table}] joints must be a list of joint "
                           f"names. Got {joints!r}.")
    return joints


def _build(kind: str, reader: Reader, robot: Robot, common: dict) -> ik.Task:
    frame = common.pop("frame")
    if kind == "position":
        return ik.Position(reader.vector("target", 3), frame, **common)
    if kind == "orientation":
        return ik.Orientation(matrix_from_rpy(reader.vector("rpy", 3)), frame, **common)
    if kind == "pose":
        return ik.Pose(_pose(reader), frame, **common)
    if kind == "position_roll":
        return ik.PositionRoll(reader.vector("target", 4), frame, **common)
    if kind == "relative_pose":
        return ik.RelativePose(_pose(reader), frame, reader.string("relative_to"), **common)
    if kind == "axis":
        return ik.Axis(frame, reader.vector("axis", 3, default=[0, 0, 1]),
                       reader.vector("direction", 3), **common)
    if kind == "look_at":
        return ik.LookAt(frame, reader.vector("point", 3),
                         reader.vector("axis", 3, default=[0, 0, 1]), **common)
    if kind == "com":
        return ik.Com(reader.vector("target", 3), **common)
    joints = _joints(reader)
    secondary = reader.boolean("secondary", False)
    if kind == "posture":
        q = reader.vector("q", None if joints is None else len(joints))
        return ik.Posture(q, common.pop("weight"), joints=joints, secondary=secondary, **common)
    return ik.JointCentering(common.pop("weight"), joints=joints, secondary=secondary,
                             **common)


def task_from(reader: Reader, robot: Robot) -> ik.Task:
    """The ik task of one task table (``[task]``, or an entry of ``[[tasks]]``).

    Raises:
        ProblemError: an unknown type, a key its type does not take, or a bad value (naming
            the table and why).
    """
    kind = reader.string("type", choices=KINDS)
    unknown = sorted(set(reader.values) - set(_COMMON) - set(_TAKES[kind]))
    if unknown:
        raise ProblemError(f"{reader.path}: [{reader.table}] a '{kind}' task takes "
                           f"{', '.join((*_COMMON, *_TAKES[kind]))}; not {unknown}.")
    frame = reader.values.get("frame")
    if frame is not None and not isinstance(frame, str):
        raise ProblemError(f"{reader.path}: [{reader.table}] frame must be a frame name. "
                           f"Got {frame!r}.")
    default_weight = 1e-2 if kind in ("posture", "joint_centering") else 1.0
    common = {"frame": frame, "weight": _per_row(reader, "weight", default_weight),
              "tolerance": _per_row(reader, "tolerance", 0.0),
              "name": reader.string("name") if reader.has("name") else None}
    if kind in ("com", "posture", "joint_centering") and frame is not None:
        raise ProblemError(f"{reader.path}: [{reader.table}] a '{kind}' task has no frame.")
    try:
        return _build(kind, reader, robot, common)
    except InputError as error:
        raise ProblemError(f"{reader.path}: [{reader.table}] {error}") from None


def problem_tasks(problem: Problem, robot: Robot) -> tuple[list[ik.Task], list[ik.Task]]:
    """(tasks, constraints) of a problem: its ``[task]``, ``[[tasks]]`` and ``[[constraints]]``.

    Raises:
        ProblemError: no task at all, or a bad entry.
    """
    tasks = []
    if problem.tables.get("task"):
        tasks.append(task_from(problem.reader("task"), robot))
    arrays = [name for name in ("tasks", "constraints") if name in problem.allowed]
    entries = {name: [task_from(r, robot) for r in problem.readers(name)] for name in arrays}
    tasks += entries.get("tasks", [])
    constraints = entries.get("constraints", [])
    if not tasks and not constraints:
        raise ProblemError(f"{problem.path}: an ik problem needs a [task] table, [[tasks]] or "
                           "[[constraints]].")
    return tasks, constraints
