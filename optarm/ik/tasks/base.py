"""The base of every IK task: error rows of the symbolic model, a target, weights, tolerances.

A task is what an IK problem is made of. It owns numbers — its `target`, one `weight` and one
`tolerance` per error row — and builds, on demand, symbolic rows e(q; target) (CasADi SX of the
joint positions and of a symbolic target) with their Jacobian ∂e/∂q. It never compiles
anything: `optarm.ik.problem` lowers a list of tasks into the kernels every solver uses, keyed
by the expressions themselves.

Writing a task: subclass `Task` and define `error` (and, optionally, `jacobian`; the default
differentiates the error)::

    class Height(ik.Task):
        '''Keep a frame at a height: e = z(q) - target [m].'''

        def error(self, model, target):
            _, p = model.placement(self.frame)
            return p[2] - target

    ik.solve(robot, [ik.Position(p), Height(0.3, frame="wrist_3_link")], q0, method="qp")

Its target is any array (a number, a vector, a matrix); `error` receives it as an SX of the
same shape. Numbers that change from solve to solve belong in the target (a parameter of the
compiled code); anything else the error reads from the task (an axis, a joint list) is part
of the problem's structure, and a change to it builds new kernels.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import all_finite
from optarm.errors import InputError
from optarm.ik.tasks.model import SymbolicRobot

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Task", "frozen", "built_in", "vector_target", "is_rotation", "ROTATION_TOLERANCE"]

# What a task owns as numbers (parameters of the compiled code), not structure.
_NUMBERS = frozenset({"_target", "_weight", "_tolerance", "_cache"})
_TAILS: dict[tuple, np.ndarray] = {}   # scalar weights and tolerances as rows (shared, read-only)


def frozen(value: Any) -> Any:
    """A hashable stand-in for an attribute value (arrays by shape, type and bytes)."""
    if isinstance(value, np.ndarray):
        return ("array", value.shape, value.dtype.str, value.tobytes())
    if isinstance(value, (list, tuple)):
        return (type(value).__name__, *map(frozen, value))
    if isinstance(value, dict):
        return ("dict", *sorted((str(k), frozen(v)) for k, v in value.items()))
    if value is None or isinstance(value, (bool, int, float, str, complex, np.generic)):
        return value
    try:   # the key holds the object (an id alone could be another object's later)
        hash(value)
    except TypeError:
        raise InputError(f"An attribute of an IK task holds {type(value).__name__!r}, which "
                         "is neither a number, an array, a list, a tuple, a dict nor hashable: "
                         "a task's attributes are the structure of its problem and must be "
                         "comparable.") from None
    return ("object", type(value).__qualname__, value)


_SCALARS = {}   # 0-d read-only arrays of the usual scalar weights and tolerances (shared)
_SHARED_MAX = 1024   # entries of _SCALARS and _TAILS kept at most


def _numbers(name: str, value: ArrayLike, where: str, *, infinite: bool) -> np.ndarray:
    """A scalar or a vector of numbers >= 0 (inf allowed when `infinite`), never NaN."""
    if type(value) in (float, int):   # the usual case, without NumPy's checks
        number = float(value)
        if number >= 0 and (infinite or number < math.inf):
            shared = _SCALARS.get(number)
            if shared is None:
                if len(_SCALARS) >= _SHARED_MAX:   # (weights that change every call)
                    _SCALARS.clear()
                shared = _SCALARS[number] = np.array(number)
                shared.setflags(write=False)
            return shared
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"The '{name}' argument of {where} must be a number >= 0 or one per "
                         f"error row. Got {value!r}.") from None
    ok = array.ndim <= 1 and not np.isnan(array).any() and (array >= 0).all() and (
        infinite or np.isfinite(array).all())
    if not ok:
        kind = "numbers >= 0 (inf: the row is free)" if infinite else "finite numbers >= 0"
        raise InputError(f"The '{name}' argument of {where} must be one or one per error row "
                         f"of {kind}. Got {array.tolist()}.")
    array.setflags(write=False)
    return array


class Task(ABC):
    """An IK task: error rows e(q; target) of the robot's symbolic model.

    As a task of `ik.solve` (soft), it adds ½‖w ⊙ dz(e)‖² to the cost, where dz is the dead
    zone of the tolerance: a row within ±tolerance counts as zero, an infinite tolerance frees
    the row. As a constraint (`ik.solve(..., constraints=[...])`, hard) each row must stay
    within ±tolerance (0: an equality). The target, weights and tolerances are numbers of the
    compiled problem: changing them never rebuilds anything.

    Args:
        target: the task's target (a number, vector or matrix; see the subclass).
        frame: the frame the task is about (None: the robot's ee frame).
        weight: w >= 0, one or one per error row (soft tasks).
        tolerance: >= 0, one or one per error row (inf: that row is free).
        name: its name in the parameter layout and exported C (default from the class and the
            frame, e.g. "tool0_pose").
        size: the number of error rows, when known (then weight and tolerance are checked at
            once; otherwise when the problem is built).

    Subclasses define `error` (and may define `jacobian` and `check_target`).
    """

    goal = True
    """Whether the task's error counts towards convergence (False for regularising tasks)."""

    assignments = 0
    """How many times any task's target, weight or tolerance was assigned (a counter of the
    class): what a caller built from tasks' numbers stays valid while it has not changed."""

    secondary = False
    """Whether the task only breaks the others' ties. Every attempt then has two stages: the
    weighted problem with it, then, from where that stopped, the problem without it (its
    weight at zero, `Lowered.polish`), so the other tasks are met as if it were not there and
    it picks, among their solutions, one near its own optimum (the weighted optimum's nearest:
    a task priority by a vanishing weight). Its weight ranks it among the secondary tasks."""

    def __init__(self, target: ArrayLike, *, frame: str | None = None,
                 weight: ArrayLike = 1.0, tolerance: ArrayLike = 0.0, name: str | None = None,
                 size: int | None = None):
        if frame is not None and not isinstance(frame, str):
            raise InputError(f"The 'frame' of {self.where} must be a frame name or None. "
                             f"Got {frame!r}.")
        if name is not None and (not isinstance(name, str) or not name.strip()):
            raise InputError(f"The 'name' of {self.where} must be a non-empty string. "
                             f"Got {name!r}.")
        self.frame = frame
        self.name = name
        self.size = size
        self.target = target
        self.weight = weight
        self.tolerance = tolerance

    # -- numbers ------------------------------------------------------------------------------

    @property
    def where(self) -> str:
        return f"ik.{type(self).__name__}"

    @property
    def target(self) -> np.ndarray:
        """The target (read-only array); assign a new one to change it."""
        return self._target

    @target.setter
    def target(self, value: ArrayLike) -> None:
        array = self.check_target(value)
        if array is value or not array.flags.owndata or array.dtype != float:
            array = np.array(array, dtype=float)   # our own copy
        array.setflags(write=False)
        self._target = array
        self._cache = {}
        Task.assignments += 1

    @property
    def weight(self) -> np.ndarray:
        """W >= 0: one (shape ()) or one per error row."""
        return self._weight

    @weight.setter
    def weight(self, value: ArrayLike) -> None:
        self._weight = self._per_row("weight", value, infinite=False)
        self._cache = {}
        Task.assignments += 1

    @property
    def tolerance(self) -> np.ndarray:
        """>= 0 per row (shape () for all rows); inf frees a row."""
        return self._tolerance

    @tolerance.setter
    def tolerance(self, value: ArrayLike) -> None:
        self._tolerance = self._per_row("tolerance", value, infinite=True)
        self._cache = {}
        Task.assignments += 1

    def _per_row(self, name: str, value: ArrayLike, infinite: bool) -> np.ndarray:
        array = _numbers(name, value, self.where, infinite=infinite)
        if self.size is not None and array.ndim == 1 and array.size != self.size:
            raise InputError(f"The '{name}' argument of {self.where} must be one number or "
                             f"{self.size} (one per error row). Got {array.size}.")
        return array

    def row_numbers(self, name: str, rows: int) -> np.ndarray:
        """The weight or tolerance as (rows,) numbers.

        Raises:
            InputError: it has another number of entries than the error has rows.
        """
        value = self.weight if name == "weight" else self.tolerance
        if value.ndim == 0:
            return np.full(rows, float(value))
        if value.size != rows:
            raise InputError(f"The '{name}' of {self!r} has {value.size} entries; its error has "
                             f"{rows} rows.")
        return value

    def parameters(self) -> np.ndarray:
        """The target as a flat vector (column-major), as the compiled problem holds it."""
        return self._target.ravel(order="F")

    def numbers(self, rows: int, hard: bool) -> np.ndarray:
        """The task's numbers in the problem's parameter vector.

        [target (column-major), weight (rows), tolerance (rows)]; a constraint (`hard`) has no
        weight. Cached until one of them is assigned again.
        """
        key = (rows, hard)
        out = self._cache.get(key)
        if out is None:
            w, t = self._weight, self._tolerance
            if w.ndim == 0 and t.ndim == 0:   # the usual case: one number each
                tail_key = (rows, hard, float(w), float(t))
                tail = _TAILS.get(tail_key)
                if tail is None:
                    tail = np.array(([] if hard else [float(w)] * rows) + [float(t)] * rows)
                    if len(_TAILS) >= _SHARED_MAX:
                        _TAILS.clear()
                    _TAILS[tail_key] = tail
            else:
                tail = np.concatenate(([] if hard else [self.row_numbers("weight", rows)])
                                      + [self.row_numbers("tolerance", rows)])
            out = np.concatenate((self._target.ravel(order="F"), tail))
            out.setflags(write=False)
            self._cache[key] = out
        return out

    @property
    def has_tolerance(self) -> bool:
        """Whether any row has a tolerance (a dead zone, or a free row)."""
        return bool((self._tolerance != 0).any())

    # -- structure ----------------------------------------------------------------------------

    def fingerprint(self) -> tuple:
        """What fixes this task's expressions apart from its numbers.

        Its class, its attributes and the shape of its target: two tasks with the same
        fingerprint on one robot build the same expressions. A task of optarm's own classes
        reads the attributes its class declares structural (`built_in`) unless more were set on
        it; any other reads every attribute but its numbers, each call (an attribute may have
        changed).
        """
        names = _STRUCTURE.get(type(self))
        attributes = self.__dict__
        if names is not None and len(attributes) == len(names) + len(_NUMBERS):
            # (its numbers and declared attributes only: none was set on it from outside)
            return (type(self), tuple([attributes[a] for a in names]), self._target.shape)
        items = tuple(sorted((k, frozen(v)) for k, v in self.__dict__.items()
                             if k not in _NUMBERS))
        return (type(self), items, self._target.shape)

    def check_target(self, value: ArrayLike, name: str = "target") -> np.ndarray:
        """The target as a finite float array (subclasses check its shape and meaning).

        Raises:
            InputError: not numbers, or not finite (naming the argument `name`).
        """
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"The '{name}' argument of {self.where} must be numbers. "
                             f"Got {value!r}.") from None
        if array.ndim > 2 or not all_finite(array):
            raise InputError(f"The '{name}' argument of {self.where} must be finite numbers "
                             f"(a number, a vector or a matrix). Got {array.tolist()}.")
        return array

    def frames(self) -> tuple[str | None, ...]:
        """The frames the task is about (drawn by `optarm view`; checked before lowering)."""
        return (self.frame,)

    @abstractmethod
    def error(self, model: SymbolicRobot, target: ca.SX) -> ca.SX:
        """The error rows e (m,) as SX of model.q and the symbolic target (its shape)."""

    def jacobian(self, model: SymbolicRobot, target: ca.SX, error: ca.SX) -> ca.SX:
        """∂e/∂q (m, nq) of the error built by `error`; default: its exact derivative."""
        return ca.jacobian(error, model.q)

    def residual(self, model: SymbolicRobot, target: ca.SX, error: ca.SX) -> ca.SX | None:
        """A vector whose norm is the (one-row, >= 0) error, for the least squares of a task.

        None (the default): the least squares use the error rows themselves. A task whose
        error is a distance or an angle — zero at a kink, like abs(x) — returns the vector whose
        length it is (the rotation vector of an angle): least squares on a kinked residual
        zig-zag around the kink as soon as another task pulls, on the vector they converge.
        The dead zone of a tolerance t then shrinks the vector's length to max(abs(e) − t, 0).
        """
        return None

    def kind(self) -> str:
        """The task's kind in names: its class name in snake case ("position_roll")."""
        name = type(self).__name__
        return "".join(f"_{c.lower()}" if c.isupper() and i else c.lower()
                       for i, c in enumerate(name))

    def default_name(self, robot: Robot) -> str:
        """`name` if given, else "<frame>_<kind>" (the kind alone without a frame)."""
        if self.name is not None:
            return self.name
        frames = [f for f in self.frames() if f is not None or self.frame is None]
        if not frames:
            return self.kind()
        return f"{robot.frame(frames[0]).name}_{self.kind()}"

    def __repr__(self) -> str:
        frame = "" if self.frame is None else f", frame={self.frame!r}"
        return f"{type(self).__name__}({_short(self._target)}{frame})"


def _short(array: np.ndarray) -> str:
    values = array.ravel().round(6).tolist()
    return str(values if len(values) <= 8 else values[:8] + ["..."])


_STRUCTURE: dict[type, tuple[str, ...]] = {}
"""optarm's own task classes and their structural attributes (`Task.fingerprint`)."""

_BASE_STRUCTURE = ("frame", "name", "size")


def built_in(*structure: str):
    """Mark one of optarm's task classes, naming its structural attributes beyond the base's.

    Their values must be immutable (strings, numbers, tuples): `Task.fingerprint` reads them
    as they are. `tests/test_ik_tasks.py` checks that no other attribute is set.
    """
    def mark(cls: type) -> type:
        _STRUCTURE[cls] = (*_BASE_STRUCTURE, *structure)
        return cls
    return mark


def vector_target(task: Task, value: ArrayLike, size: int, what: str,
                  name: str = "target") -> np.ndarray:
    """A target that must be `size` finite numbers.

    `what` says what they are and `name` is the argument's name, in the message.
    """
    array = Task.check_target(task, value, name)
    if array.shape not in ((size,), (size, 1)):
        raise InputError(f"The '{name}' argument of {task.where} must have shape ({size},): "
                         f"{what}. Got shape {array.shape}.")
    return array.reshape(size)


ROTATION_TOLERANCE = 1e-6
"""Largest entry of abs(R Rᵀ − I) (and abs(det R − 1)) of a rotation target."""


def is_rotation(R: np.ndarray) -> bool:
    """Whether a (3, 3) array is a rotation to `ROTATION_TOLERANCE` (R Rᵀ = I, det R = 1).

    In plain Python on the nine numbers: NumPy's per-call cost is larger than the work.
    """
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    gram = (a * a + b * b + c * c - 1, d * d + e * e + f * f - 1, g * g + h * h + i * i - 1,
            a * d + b * e + c * f, a * g + b * h + c * i, d * g + e * h + f * i)
    return max(map(abs, gram)) <= ROTATION_TOLERANCE and abs(det - 1) <= ROTATION_TOLERANCE


def check_frame_names(robot: Robot, names: Sequence[str | None]) -> None:
    """Every name is a frame of the robot (`FrameNotFound` lists the valid ones)."""
    for name in names:
        robot.frame(name)


def isclose_unit(v: np.ndarray) -> bool:
    """Whether a vector has a usable length (not ~0) for a direction."""
    return bool(math.isfinite(float(np.linalg.norm(v))) and np.linalg.norm(v) > 1e-12)
