"""Roll-pitch-yaw conversions and angle wrapping."""

from __future__ import annotations

import numpy as np
import pytest

import optarm


def _rx(a):
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def _rz(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def test_matrix_from_rpy_is_rz_ry_rx():
    rng = np.random.default_rng(0)
    for roll, pitch, yaw in rng.uniform(-3, 3, (20, 3)):
        expected = _rz(yaw) @ _ry(pitch) @ _rx(roll)
        assert np.abs(optarm.matrix_from_rpy([roll, pitch, yaw]) - expected).max() < 1e-14


def test_rpy_round_trip():
    rng = np.random.default_rng(1)
    rpy = np.column_stack([rng.uniform(-np.pi, np.pi, 50), rng.uniform(-1.5, 1.5, 50),
                           rng.uniform(-np.pi, np.pi, 50)])
    for angles in rpy:
        assert np.abs(optarm.rpy_from_matrix(optarm.matrix_from_rpy(angles)) - angles).max() < 1e-12


def test_wrap_angles_range_and_equivalence():
    q = np.linspace(-20, 20, 1001)
    w = optarm.wrap_angles(q)
    assert (w >= -np.pi).all() and (w < np.pi).all()
    assert np.abs(np.sin(w) - np.sin(q)).max() < 1e-12
    assert np.abs(np.cos(w) - np.cos(q)).max() < 1e-12
    assert optarm.wrap_angles(np.pi) == -np.pi


def test_bad_rotation_inputs():
    message = r"'R' argument of rpy_from_matrix must have shape \(3, 3\)"
    with pytest.raises(optarm.OptarmError, match=message):
        optarm.rpy_from_matrix(np.eye(4))
    with pytest.raises(optarm.OptarmError, match="'rpy' argument of matrix_from_rpy"):
        optarm.matrix_from_rpy([1, 2])
    with pytest.raises(optarm.OptarmError, match="must be finite"):
        optarm.wrap_angles([0.0, np.nan])
