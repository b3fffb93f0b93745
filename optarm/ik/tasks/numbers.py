"""A task's numbers and structure, apart from the task.

Checks of targets (real numbers, rotations), weights and tolerances, where a held task's
numbers live (`Binding`), the attributes that are structure (`Structural`), and hashable
stand-ins of attribute values for a task's fingerprint (`frozen`).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from optarm.compile.constants import ROTATION_TOLERANCE
from optarm.errors import InputError

__all__ = ["NUMBERS", "Binding", "Structural", "frozen", "numbers_of", "real_numbers", "owned",
           "is_rotation", "rotation_entries", "isclose_unit", "ROTATION_TOLERANCE", "ZERO", "ONE"]

NUMBERS = frozenset({"_target", "_weight", "_tolerance", "_bindings", "_views"})
"""What a task owns as numbers (parameters of the compiled code), not structure."""

ZERO, ONE = np.array(0.0), np.array(1.0)
"""The default tolerance and weight (read-only constants, shared by the tasks that take them)."""
ZERO.setflags(write=False)
ONE.setflags(write=False)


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


def numbers_of(name: str, value: ArrayLike, where: str, *, infinite: bool) -> np.ndarray:
    """A scalar or a vector of numbers >= 0 (inf allowed when `infinite`), never NaN."""
    if type(value) in (float, int):   # the usual case, without NumPy's checks
        number = float(value)
        if number == 0.0 or number == 1.0:   # the defaults
            return ZERO if number == 0.0 else ONE
        if number >= 0 and (infinite or number < math.inf):
            array = np.array(number)
            array.setflags(write=False)
            return array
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


@dataclass(frozen=True, eq=False)
class Binding:
    """A task's numbers in the parameter buffer of a program that holds it.

    Attributes:
        owner: a weak reference to the holder (a solver, a controller).
        target: the writable view of the target's slice (the target's shape, column-major).
        weight: the (rows,) view of its weights (None for a constraint).
        tolerance: the (rows,) view of its tolerances.
    """

    owner: weakref.ref
    target: np.ndarray
    weight: np.ndarray | None
    tolerance: np.ndarray


class Structural:
    """A structural attribute of a task: fixed once a program holds the task."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, task: Any, owner: type | None = None) -> Any:
        if task is None:
            return self
        try:
            return task.__dict__[self.name]
        except KeyError:
            raise AttributeError(self.name) from None

    def __set__(self, task: Any, value: Any) -> None:
        if task.__dict__.get("_bindings"):
            raise InputError(f"The '{self.name}' of {task!r} is structure of the problem of a "
                             "solver or controller that holds the task: it cannot change there. "
                             "Build a new solver (or controller) with a new task for another.")
        task.__dict__[self.name] = value


def real_numbers(value: ArrayLike, what: str) -> np.ndarray:
    """`value` as a float array of real numbers, or an `InputError` beginning with `what`."""
    if isinstance(value, np.ma.MaskedArray):
        raise InputError(f"{what} must be numbers, not a masked array (its mask would be "
                         "ignored).")
    try:
        array = np.asarray(value)
        if array.dtype.kind == "O":   # (numbers of mixed types)
            array = array.astype(float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be numbers. Got {value!r}.") from None
    if array.dtype.kind not in "iuf":
        raise InputError(f"{what} must be real numbers. Got {array.dtype} values "
                         f"({np.ravel(array)[:8].tolist()}).")
    return array.astype(float, copy=False)


def owned(array: np.ndarray, given: object) -> np.ndarray:
    """A checked target as the task's own read-only float array (a copy unless it is one)."""
    if array is given or not array.flags.owndata or array.dtype != float:
        array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def is_rotation(R: np.ndarray) -> bool:
    """Whether a (3, 3) array is a rotation to `ROTATION_TOLERANCE` (R Rᵀ = I, det R = 1).

    In plain Python on the nine numbers: NumPy's per-call cost is larger than the work.
    """
    return rotation_entries(*R.ravel().tolist())


def rotation_entries(a: float, b: float, c: float, d: float, e: float, f: float, g: float,
                     h: float, i: float) -> bool:
    """`is_rotation` of the rows (a, b, c), (d, e, f), (g, h, i) (NaN or inf: False)."""
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    gram = (a * a + b * b + c * c - 1, d * d + e * e + f * f - 1, g * g + h * h + i * i - 1,
            a * d + b * e + c * f, a * g + b * h + c * i, d * g + e * h + f * i)
    return max(map(abs, gram)) <= ROTATION_TOLERANCE and abs(det - 1) <= ROTATION_TOLERANCE


def isclose_unit(v: np.ndarray) -> bool:
    """Whether a vector has a usable length (not ~0) for a direction."""
    return bool(math.isfinite(float(np.linalg.norm(v))) and np.linalg.norm(v) > 1e-12)
