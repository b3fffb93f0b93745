"""The arguments of a solve, checked, and its q wrapped: guesses, seeds, workers, angles.

What `ik.solve`, `ik.solve_batch` and a held `ik.Solver` take from their callers, each checked
in one place (an `InputError` naming the argument), and the wrapping of revolute joints.
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import all_finite, as_array, as_int, as_vector
from optarm.errors import InputError
from optarm.ik.options import IKOptions
from optarm.robot import Robot
from optarm.rotations import wrap_angles

__all__ = ["wrap_joints", "wrapped", "checked_guess", "guesses", "seeds_of", "workers_of"]


def wrap_joints(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Wrap the angles of revolute and continuous joints into [−π, π) (prismatic untouched).

    Args:
        robot: the `optarm.Robot` (its ``joint_types``).
        q: (nq,) joint positions [rad, m].

    Returns:
        (nq,) q with every non-prismatic joint wrapped [rad, m].
    """
    angular = np.array([kind != "prismatic" for kind in robot.joint_types])
    return np.where(angular, wrap_angles(q), q)


def wrapped(robot: Robot, q: np.ndarray, options: IKOptions) -> np.ndarray:
    """The wrapped q (into [−π, π)), except joints that wrapping would move out of limits."""
    out = wrap_joints(robot, q)
    lower, upper = getattr(options, "lower", None), getattr(options, "upper", None)
    if lower is None:
        return out
    return np.where((out >= lower) & (out <= upper), out, q)


def checked_guess(q_init: ArrayLike, nq: int, where: str, finite: bool = True) -> np.ndarray:
    """`q_init` as (nq,) floats (the usual ndarray at once), or an `InputError`.

    `finite`: checked here too (else by the compiled program, whose refusal `solved` names).
    """
    if type(q_init) is np.ndarray and q_init.shape == (nq,) and q_init.dtype == float:
        if finite and not all_finite(q_init):
            raise InputError(f"The 'q_init' argument of {where} must be finite. "
                             f"Got {q_init.tolist()}.")
        return q_init
    return as_vector("q_init", q_init, nq, where)


def guesses(q_init: ArrayLike, nq: int, count: int, where: str) -> np.ndarray:
    """(count, nq) initial guesses from one (nq,) guess or (count, nq) ones (`InputError`)."""
    array = as_array("q_init", q_init, where)
    if array.shape == (nq,):
        return np.tile(array, (count, 1))
    if array.shape != (count, nq):
        raise InputError(f"The 'q_init' argument of {where} must have shape ({nq},) or "
                         f"({count}, {nq}). Got shape {array.shape}.")
    return array


def seeds_of(seeds: ArrayLike | None, count: int, where: str) -> np.ndarray | None:
    """(count,) restart seeds >= 0, or None (`InputError`)."""
    if seeds is None:
        return None
    array = np.asarray(seeds)
    if array.shape != (count,) or not np.issubdtype(array.dtype, np.integer) \
            or (array < 0).any():
        raise InputError(f"The 'seeds' option of {where} must be {count} integers >= 0.")
    return array


def workers_of(workers: int | None, where: str) -> int:
    """The threads of a batch: given (>= 1), else the cores this process may use."""
    if workers is None:
        return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                   else os.cpu_count() or 1)
    return as_int("workers", workers, where, minimum=1)
