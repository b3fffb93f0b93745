"""Regression tests of silent wrong answers found by mutating inputs (issue 16's examples)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import cached_robot

import optarm
from optarm import codegen, ik, trajectory
from optarm.study import load_study, run_study

STUDY = """\
[study]
name = "cache"
seed = 3
samples = 20
regime = "random"
tolerance = 1e-5
time_budget = 0.005
robots = ["ur4"]
task = "position_roll"
restarts = 0
methods = ["qp"]

[methods.qp]
max_iter = {max_iter}
"""


def test_non_native_arrays_give_the_same_pose_as_native_ones():
    robot = cached_robot("ur5")
    q = np.array([0.3, -0.7, 0.9, 0.1, -0.4, 0.2])
    reference = robot.fk(q)
    big_endian = q.astype(">f8")
    unaligned = np.frombuffer(b"\0" + q.tobytes(), dtype=float, offset=1)
    strided = np.repeat(q, 2)[::2]
    for value in (big_endian, unaligned, strided):
        assert np.array_equal(robot.fk(value), reference)
    assert np.array_equal(robot.rnea(big_endian, big_endian, big_endian), robot.rnea(q, q, q))


def test_compiled_library_refuses_arrays_of_another_shape(tmp_path):
    robot = cached_robot("ur4")
    lib = codegen.compile(robot, ("fk",), directory=tmp_path)
    with pytest.raises(optarm.InputError, match=r"must have shape \(4,\). Got shape \(2, 2\)"):
        lib.fk(np.zeros((2, 2)))
    assert np.array_equal(lib.fk(np.zeros((4, 1))), lib.fk(np.zeros(4)))


@pytest.mark.parametrize("method", ["qp", "nlp"])
def test_wrapping_never_moves_a_result_out_of_the_limits(method):
    robot = cached_robot("ur4")
    T = robot.fk(np.array([0.4, 0.1, -0.5, 0.3]))
    target = ik.PositionRoll(np.r_[T[:3, 3], optarm.rpy_from_matrix(T[:3, :3])[0]])
    lower = np.array([10.0, -0.5, -2 * np.pi, -2 * np.pi])
    upper = np.array([16.28, 0.5, 2 * np.pi, 2 * np.pi])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        res = ik.solve(robot, target, np.array([12.0, 0, 0, 0]), method=method,
                       limits=(lower, upper), wrap=True)
        one_sided = ik.solve(robot, target, np.zeros(4), method=method,
                             limits=(np.array([3.0, -0.5, -np.inf, -np.inf]),
                                     np.array([np.inf, 0.5, np.inf, np.inf])), wrap=True)
    assert ((res.q >= lower) & (res.q <= upper)).all()
    assert one_sided.q[0] >= 3.0
    assert np.all(np.abs(res.q[2:]) <= np.pi)  # the joints whose wrapped angle fits are wrapped


def test_a_second_study_in_the_process_does_not_reuse_another_solver(tmp_path):
    results = []
    for max_iter in (1, 200):
        path = tmp_path / f"s{max_iter}.toml"
        path.write_text(STUDY.format(max_iter=max_iter))
        rows = run_study(load_study(path), tmp_path / f"o{max_iter}", progress=False)
        results.append(sum(r["success"] for r in rows))
    assert results[0] < results[1]


def test_quintic_refuses_non_finite_times():
    traj = trajectory.Quintic(0.0, 1.0, 2.0)
    for call in (traj.at_time, traj.jerk):
        with pytest.raises(optarm.InputError, match="'t' argument of Quintic"):
            call(np.nan)
