"""Validation of public inputs (numbers, arrays, sample counts, output folders)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from optarm.errors import InputError


def _as_float_array(name: str, value: ArrayLike, where: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            f"The '{name}' argument of {where} must be an array of numbers. Got {value!r}."
        ) from None
    return array


_SMALL = 32  # below this many entries, a Python loop checks finiteness faster than NumPy


def all_finite(array: np.ndarray) -> bool:
    """Whether every entry of a float array is finite (fast for small arrays)."""
    if array.size <= _SMALL:
        return all(map(math.isfinite, array.ravel().tolist()))
    return bool(np.isfinite(array).all())


def as_vector(name: str, value: ArrayLike, size: int, where: str) -> np.ndarray:
    """Return `value` as a finite float (size,) array or raise `InputError` naming it."""
    array = _as_float_array(name, value, where)
    if array.shape != (size,):
        if array.size == size and array.ndim == 2 and 1 in array.shape:
            array = array.reshape(size)
        else:
            raise InputError(
                f"The '{name}' argument of {where} must have shape ({size},). "
                f"Got shape {array.shape}."
            )
    if not all_finite(array):
        raise InputError(
            f"The '{name}' argument of {where} must be finite. Got {array.tolist()}."
        )
    return array


def as_matrix(name: str, value: ArrayLike, shape: tuple[int, int], where: str) -> np.ndarray:
    """Return `value` as a finite float array of `shape` or raise `InputError` naming it."""
    array = _as_float_array(name, value, where)
    if array.shape != shape:
        raise InputError(
            f"The '{name}' argument of {where} must have shape {shape}. Got shape {array.shape}."
        )
    if not all_finite(array):
        raise InputError(f"The '{name}' argument of {where} must be finite.")
    return array


def as_array(name: str, value: ArrayLike, where: str) -> np.ndarray:
    """Return `value` as a finite float array of any shape or raise `InputError`."""
    array = _as_float_array(name, value, where)
    if not all_finite(array):
        raise InputError(f"The '{name}' argument of {where} must be finite.")
    return array


def as_batch(name: str, value: ArrayLike, size: int, where: str) -> np.ndarray:
    """Return `value` as a finite float (N, size) array or raise `InputError`."""
    array = _as_float_array(name, value, where)
    if array.ndim != 2 or array.shape[1] != size:
        raise InputError(
            f"The '{name}' argument of {where} must have shape (N, {size}). "
            f"Got shape {array.shape}."
        )
    if not all_finite(array):
        raise InputError(f"The '{name}' argument of {where} must be finite.")
    return array


def as_float(name: str, value: object, where: str, minimum: float | None = None,
             strict: bool = False) -> float:
    """Return `value` as a finite float (optionally >= or > `minimum`) or raise `InputError`."""
    bound = "" if minimum is None else (f" > {minimum:g}" if strict else f" >= {minimum:g}")
    message = f"The '{name}' option of {where} must be a float{bound}. Got {value!r}."
    if isinstance(value, bool | str | bytes | complex | np.complexfloating):   # (no "1", no 1j)
        raise InputError(message)
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(message) from None
    if not np.isfinite(number):
        raise InputError(message)
    if minimum is not None and (number < minimum or (strict and number == minimum)):
        raise InputError(message)
    return number


def as_int(name: str, value: object, where: str, minimum: int = 0,
           maximum: int | None = None) -> int:
    """Return `value` as an int >= `minimum` (and <= `maximum`) or raise `InputError`."""
    if (isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum
            or (maximum is not None and value > maximum)):
        bound = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise InputError(
            f"The '{name}' option of {where} must be an integer {bound}. Got {value!r}."
        )
    return int(value)


def per_joint(name: str, value: ArrayLike, n: int, where: str, *, positive: bool = False,
              infinite: bool = False) -> np.ndarray:
    """A (n,) vector from a scalar or (n,) numbers: >= 0 (> 0 if `positive`), never NaN.

    Args:
        name: the argument's name (for the message).
        value: a number or n numbers.
        n: the number of joints.
        where: who asks (for the message).
        positive: refuse 0 too.
        infinite: allow +inf (no limit).

    Raises:
        InputError: not numbers, the wrong shape, NaN, negative (or 0 when `positive`), or inf
            unless `infinite`; the message names the argument and what was expected.
    """
    bound = "> 0" if positive else ">= 0"
    expected = (f"a number {bound}" + ("" if n == 1 else f" or {n} numbers {bound}")
                + (" (inf allowed)" if infinite else ""))
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"The '{name}' argument of {where} must be {expected}. "
                         f"Got {value!r}.") from None
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise InputError(f"The '{name}' argument of {where} must be {expected}. "
                         f"Got shape {array.shape}.")
    bad = np.isnan(array) | (array <= 0 if positive else array < 0)
    if not infinite:
        bad |= np.isinf(array)
    if bad.any():
        raise InputError(f"The '{name}' argument of {where} must be {expected}. "
                         f"Got {array.tolist()}.")
    return array


MAX_SAMPLES = 10_000_000
"""The most samples (time steps) a duration and a sample time may ask for."""


def sample_count(duration: float, dt: float, where: str) -> int:
    """round(duration / dt) steps (at least 1), or `InputError` beyond `MAX_SAMPLES`.

    The message says how many samples were asked for, so that a dt that is too small for the
    duration is refused at once instead of exhausting the memory.
    """
    ratio = duration / dt
    if not np.isfinite(ratio) or ratio > MAX_SAMPLES:
        raise InputError(f"{where}: a duration of {duration:g} s at dt = {dt:g} s asks for "
                         f"{ratio:.3g} samples; at most {MAX_SAMPLES:,} are allowed (raise dt).")
    return max(1, int(round(ratio)))


def output_directory(directory: str | os.PathLike, where: str,
                     own: dict[str, str]) -> Path:
    """A folder to write into, created and checked; files of `own`'s names are ours to replace.

    Args:
        directory: the folder.
        where: who asks (for the messages).
        own: {file name: a text its first 400 characters hold when we wrote it}; a file of such
            a name without it is someone else's and is never overwritten.

    Raises:
        InputError: an empty name, a path that is a file or cannot be created, or a file of
            those names that we did not write.
    """
    if not str(directory).strip():
        raise InputError(f"The output directory of {where} must not be empty (use '.' for the "
                         "current one).")
    path = Path(directory)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"The output directory {path} of {where} is a file.") from None
    except OSError as error:
        raise InputError(f"Cannot create the output directory {path} of {where}: "
                         f"{error.strerror or error}.") from None
    for name, mark in own.items():
        target = path / name
        if target.exists():
            try:
                head = target.read_text(errors="replace")[:400]
            except OSError:
                head = ""
            if mark not in head:
                raise InputError(f"{where} will not overwrite {target}: optarm did not write "
                                 "it. Choose another directory or remove it.")
    return path


def output_file(path: str | os.PathLike, where: str) -> Path:
    """A file to write: not empty, not a folder, its folder created (`output_directory`).

    Raises:
        InputError: an empty name, a folder, or a folder that is a file or cannot be created.
    """
    if not str(path).strip():
        raise InputError(f"The output file of {where} must not be empty.")
    target = Path(path)
    if target.is_dir():
        raise InputError(f"The output file {target} of {where} is a folder; name a file in it.")
    output_directory(target.parent, where, own={})
    return target
