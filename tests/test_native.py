"""The compiled Python extension behind the Robot's numeric methods, and its fallback."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cached_robot, random_q

import optarm
from optarm.compile import extension, jit_enabled, wait_for_builds
from optarm.compile.background import HOT_CALLS


def test_numeric_methods_take_the_native_path_and_agree_with_the_evaluator():
    if not jit_enabled():
        pytest.fail("no C compiler: the native path cannot be tested here")
    robot = cached_robot("panda")
    q = random_q(robot, np.random.default_rng(0))
    calls = (("jacobian", "jacobian", (q,)), ("rnea", "rnea_default", (q, q, q)),
             ("mass_matrix", "mass_matrix", (q,)),
             ("forward_dynamics", "forward_dynamics", (q, q, q)))
    for _ in range(HOT_CALLS):   # compiled from the HOT_CALLS-th call on, in the background
        T = robot.fk(q)
        for method, _, args in calls:
            getattr(robot, method)(*args)
    wait_for_builds(matching=f"of {robot.name} (Python call)")   # (its own extensions)
    assert np.array_equal(T, robot.fk(q))
    call = robot.calls.call("fk", None)
    closed = [cell.cell_contents for cell in call.__closure__ or ()]
    assert any("built-in" in repr(c) for c in closed), closed   # the extension's call
    checked = robot.calls.checked("fk", None).fast(q)
    assert np.array_equal(T, checked)
    for method, kind, args in calls:
        ours = getattr(robot, method)(*args)
        assert robot.calls.call(kind, None) is not robot.calls.checked(kind, None).fast
        assert np.array_equal(ours, robot.calls.checked(kind, None).fast(*args)), method
    checked = robot.calls.checked("rnea_default", None)
    assert np.array_equal(robot.rnea(q, q, q), checked.fast(q, q, q))


def test_results_are_fresh_arrays_usable_as_any_numpy_array():
    robot = cached_robot("ur5")
    q1, q2 = np.zeros(6), np.full(6, 0.3)
    T1 = robot.fk(q1)
    T2 = robot.fk(q2)
    assert not np.array_equal(T1, T2) and np.array_equal(T1, robot.fk(q1))
    assert (T1 @ np.linalg.inv(T1)).round(12).tolist() == np.eye(4).tolist()
    assert T1[:3, 3].shape == (3,) and robot.gravity(q2).shape == (6,)


@pytest.mark.parametrize("value", [[0.0] * 6, np.zeros(6, dtype=np.float32), np.zeros((6, 1)),
                                   np.zeros(12)[::2], np.arange(6)])
def test_other_array_likes_fall_back_and_give_the_same_numbers(value):
    robot = cached_robot("ur5")
    ref = robot.calls.checked("fk", None).fast(np.asarray(value, dtype=float).reshape(6))
    assert np.array_equal(robot.fk(value), ref)


def test_bad_inputs_still_raise_the_named_errors():
    robot = cached_robot("ur5")
    with pytest.raises(optarm.InputError, match="'q' argument of Robot.fk must be finite"):
        robot.fk(np.array([0, 0, np.inf, 0, 0, 0.0]))
    with pytest.raises(optarm.InputError, match=r"must have shape \(6,\)"):
        robot.jacobian(np.zeros(5))
    with pytest.raises(optarm.InputError, match="'qd' argument of Robot.rnea must be finite"):
        robot.rnea(np.zeros(6), np.array([np.nan] * 6), np.zeros(6))


def test_unsupported_functions_have_no_extension():
    import casadi as ca

    x = ca.SX.sym("x", 2, 2)
    assert extension(ca.Function("matrix_input", [x], [x + 1])) is None
