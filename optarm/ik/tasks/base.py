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

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import all_finite
from optarm.errors import InputError, brief
from optarm.ik.tasks.model import SymbolicRobot
from optarm.ik.tasks.numbers import (
    NUMBERS,
    ONE,
    ROTATION_TOLERANCE,
    ZERO,
    Binding,
    Structural,
    frozen,
    is_rotation,
    numbers_of,
    owned,
    real_numbers,
    rotation_entries,
)

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Task", "Binding", "frozen", "built_in", "is_built_in", "vector_target",
           "is_rotation", "rotation_entries",
           "ROTATION_TOLERANCE"]

_FLOAT = np.dtype(float)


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

    frame = Structural()
    name = Structural()
    size = Structural()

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
        numbers = vars(self)
        numbers.update(frame=frame, name=name, size=size, _bindings=[], _views=())   # (unheld)
        numbers["_target"] = owned(self.check_target(target), target)
        if type(weight) is float and weight == 1.0:   # the defaults, as they are
            numbers["_weight"] = ONE
        else:
            self.weight = weight
        if type(tolerance) is float and tolerance == 0.0:
            numbers["_tolerance"] = ZERO
        else:
            self.tolerance = tolerance

    # -- numbers ------------------------------------------------------------------------------

    def __getattr__(self, name: str):
        # (only reached for a missing attribute: a subclass whose __init__ skipped Task's)
        if name in NUMBERS or name in _BASE_STRUCTURE:
            raise InputError(f"The task {type(self).__name__} has no {name!r}: its __init__ must "
                             "call super().__init__(target, frame=..., weight=..., "
                             "tolerance=...), which every ik.Task needs.")
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def where(self) -> str:
        return f"ik.{type(self).__name__}"

    @property
    def target(self) -> np.ndarray:
        """The target (read-only array); assign a new one to change it."""
        return self._target

    @target.setter
    def target(self, value: ArrayLike) -> None:
        views = self._views   # (the held target's slices; their values checked by the program)
        if views and type(value) is np.ndarray and value.dtype is _FLOAT \
                and value.shape == self._target.shape:   # held: its numbers in place
            for view in views:
                view[...] = value
            return
        array = self.check_target(value)
        bindings = self._live_bindings() if self._bindings else ()
        if bindings:
            if array.shape != self._target.shape:
                raise InputError(f"The target of {self!r} is held by a solver or controller "
                                 f"with shape {self._target.shape}; got shape {array.shape} "
                                 "(its shape is structure: build a new one for another).")
            for binding in bindings:
                binding.target[...] = array
            return
        self._target = owned(array, value)

    @property
    def weight(self) -> np.ndarray:
        """W >= 0: one (shape ()) or one per error row."""
        return self._weight

    @weight.setter
    def weight(self, value: ArrayLike) -> None:
        weight = self._per_row("weight", value, infinite=False)
        for binding in self._live_bindings() if self._bindings else ():
            if binding.weight is not None:
                binding.weight[...] = self._rows_of(weight, binding.weight.size, "weight")
        self._weight = weight

    @property
    def tolerance(self) -> np.ndarray:
        """>= 0 per row (shape () for all rows); inf frees a row."""
        return self._tolerance

    @tolerance.setter
    def tolerance(self, value: ArrayLike) -> None:
        tolerance = self._per_row("tolerance", value, infinite=True)
        for binding in self._live_bindings() if self._bindings else ():
            binding.tolerance[...] = self._rows_of(tolerance, binding.tolerance.size,
                                                   "tolerance")
        self._tolerance = tolerance

    def bind(self, binding: Binding) -> None:
        """Hold the task's numbers in a program's buffer: assignments write there from now on.

        The buffer's slices get the current numbers; the task's `target` then reads the first
        holder's slice (read-only); its structure (frame, name, the attributes of its problem)
        is fixed from now on.
        """
        rows = binding.tolerance.size
        binding.target[...] = self._target
        if binding.weight is not None:
            binding.weight[...] = self.row_numbers("weight", rows)
        binding.tolerance[...] = self.row_numbers("tolerance", rows)
        live = self._live_bindings()
        if not live:
            view = binding.target.view()
            view.setflags(write=False)
            self._target = view
        live.append(binding)
        self._bindings = live
        self._views = tuple(b.target for b in live)

    def _live_bindings(self) -> list[Binding]:
        live = [b for b in self._bindings if b.owner() is not None]
        if len(live) != len(self._bindings):
            self._bindings[:] = live
            self._views = tuple(b.target for b in live)
        return self._bindings

    def _rows_of(self, value: np.ndarray, rows: int, name: str) -> np.ndarray:
        if value.ndim == 0:
            return np.full(rows, float(value))
        if value.size != rows:
            raise InputError(f"The '{name}' of {self!r} is held by a solver or controller with "
                             f"{rows} rows; got {value.size} numbers.")
        return value

    def _per_row(self, name: str, value: ArrayLike, infinite: bool) -> np.ndarray:
        array = numbers_of(name, value, self.where, infinite=infinite)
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
        if names is not None and len(attributes) == len(names) + len(NUMBERS):
            # (its numbers and declared attributes only: none was set on it from outside)
            return (type(self), tuple([attributes[a] for a in names]), self._target.shape)
        items = tuple(sorted((k, frozen(v)) for k, v in self.__dict__.items()
                             if k not in NUMBERS))
        return (type(self), items, self._target.shape)

    def check_target(self, value: ArrayLike, name: str = "target") -> np.ndarray:
        """The target as a finite float array (subclasses check its shape and meaning).

        Raises:
            InputError: not real numbers (complex ones, a masked array, dates and text are
                refused, not coerced), or not finite (naming the argument `name`).
        """
        if type(value) is np.ndarray and value.dtype == _FLOAT:   # the usual case
            array = value
        else:
            array = real_numbers(value, f"The '{name}' argument of {self.where}")
        if array.ndim > 2 or not all_finite(array):
            raise InputError(f"The '{name}' argument of {self.where} must be finite numbers "
                             f"(a number, a vector or a matrix). Got {brief(value, 200)}.")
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
        frame = "" if self.frame is None else f", frame={brief(self.frame)}"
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
        for name in structure:   # fixed once a program holds the task
            descriptor = Structural()
            descriptor.__set_name__(cls, name)
            setattr(cls, name, descriptor)
        return cls
    return mark


def is_built_in(task: Task) -> bool:
    """Whether a task is of one of optarm's own classes (its structure is declared)."""
    return type(task) in _STRUCTURE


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
