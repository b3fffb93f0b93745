"""Rotation helpers: roll-pitch-yaw angles and angle wrapping.

Convention (one everywhere in optarm): ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_array, as_matrix, as_vector

__all__ = ["rpy_from_matrix", "matrix_from_rpy", "wrap_angles"]


def rpy_from_matrix(R: ArrayLike) -> np.ndarray:
    """Roll, pitch and yaw of a rotation matrix.

    Args:
        R: (3, 3) rotation matrix.

    Returns:
        (3,) array ``(roll, pitch, yaw)`` [rad] with ``roll = atan2(R21, R22)``,
        ``pitch = atan2(-R20, hypot(R21, R22))`` and ``yaw = atan2(R10, R00)``.

    Raises:
        InputError: R is not a finite (3, 3) array.
    """
    R = as_matrix("R", R, (3, 3), "rpy_from_matrix")
    roll = np.arctan2(R[2, 1], R[2, 2])
    pitch = np.arctan2(-R[2, 0], np.hypot(R[2, 1], R[2, 2]))
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def matrix_from_rpy(rpy: ArrayLike) -> np.ndarray:
    """Rotation matrix ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

    Args:
        rpy: (3,) ``(roll, pitch, yaw)`` [rad].

    Returns:
        (3, 3) rotation matrix.

    Raises:
        InputError: rpy is not a finite (3,) array.
    """
    roll, pitch, yaw = as_vector("rpy", rpy, 3, "matrix_from_rpy")
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def wrap_angles(q: ArrayLike) -> np.ndarray:
    """Wrap angles into [-pi, pi).

    Args:
        q: angles [rad], any shape.

    Returns:
        Array of the same shape with every entry in [-pi, pi).
    """
    q = as_array("q", q, "wrap_angles")
    return (q + np.pi) % (2.0 * np.pi) - np.pi
