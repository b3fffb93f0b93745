"""Quintic trajectories, the ruckig check, and Cartesian line tracking."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cached_robot

import optarm
from optarm import ik, trajectory

Q0 = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0])
Q0_UR5 = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0, np.pi / 2, 0.0])


def test_rest_to_rest_coefficients_match_the_closed_form():
    T, h = 3.0, 1.7
    a = trajectory.quintic_coefficients(T, 0.3, 0.3 + h)
    expected = [0.3, 0, 0, 10 * h / T**3, -15 * h / T**4, 6 * h / T**5]
    assert np.abs(a - expected).max() < 1e-12


def test_general_boundary_conditions_are_met():
    rng = np.random.default_rng(0)
    for _ in range(20):
        T = rng.uniform(0.5, 5)
        bc = rng.uniform(-2, 2, (6, 3))
        traj = trajectory.Quintic(bc[0], bc[1], T, bc[2], bc[3], bc[4], bc[5])
        q, qd, qdd = traj.at_time(0.0)
        assert np.abs(np.concatenate([q - bc[0], qd - bc[2], qdd - bc[4]])).max() < 1e-9
        q, qd, qdd = traj.at_time(T)
        assert np.abs(np.concatenate([q - bc[1], qd - bc[3], qdd - bc[5]])).max() < 1e-9


def test_derivatives_are_consistent_and_time_is_clamped():
    traj = trajectory.Quintic([0.0, 1.0], [1.0, -1.0], 2.0)
    t = np.linspace(0.1, 1.9, 7)
    h = 1e-6
    q_plus, qd_plus, qdd_plus = traj.at_time(t + h)
    q_minus, qd_minus, qdd_minus = traj.at_time(t - h)
    _, qd, qdd = traj.at_time(t)
    assert np.abs((q_plus - q_minus) / (2 * h) - qd).max() < 1e-7
    assert np.abs((qd_plus - qd_minus) / (2 * h) - qdd).max() < 1e-6
    assert np.abs((qdd_plus - qdd_minus) / (2 * h) - traj.jerk(t)).max() < 1e-5
    for _, qd_, qdd_ in (traj.at_time(-1.0), traj.at_time(5.0)):
        assert np.abs(qd_).max() < 1e-12 and np.abs(qdd_).max() < 1e-12
    assert np.array_equal(traj.at_time(5.0)[0], traj.at_time(2.0)[0])
    t, q, _, _ = traj.sample(0.3)
    assert t[-1] == 2.0 and np.allclose(q[-1], [1.0, -1.0])


def test_closed_form_peaks_agree_with_sampled_ones():
    T, h = 1.5, np.array([0.8, -2.0])
    traj = trajectory.Quintic([0.0, 0.0], h, T)
    t = np.linspace(0, T, 200_001)
    _, qd, qdd = traj.at_time(t)
    jerk = traj.jerk(t)
    cv, ca, cj = trajectory.REST_TO_REST_PEAKS
    assert cv == 1.875 and abs(ca - 5.7735) < 1e-4 and cj == 60.0
    for sampled, c, p in ((qd, cv, 1), (qdd, ca, 2), (jerk, cj, 3)):
        assert np.abs(np.abs(sampled).max(axis=0) - c * np.abs(h) / T**p).max() < 1e-6 * c
    pv, pa, pj = traj.peaks()
    assert np.abs(pv - cv * np.abs(h) / T).max() < 1e-12
    assert np.abs(pa - ca * np.abs(h) / T**2).max() < 1e-9
    assert np.abs(pj - cj * np.abs(h) / T**3).max() < 1e-9


LIMITS = (np.array([1.0, 1.5, 2.0]), np.array([3.0, 4.0, 5.0]), np.array([20.0, 30.0, 40.0]))


def test_a_quintic_within_the_limits_is_never_shorter_than_ruckig():
    rng = np.random.default_rng(1)
    for _ in range(15):
        start, end = rng.uniform(-2, 2, (2, 3))
        T_min = trajectory.minimum_quintic_duration(start, end, *LIMITS)
        for T in (T_min, 1.3 * T_min, 3 * T_min):
            rep = trajectory.compare_with_ruckig(trajectory.Quintic(start, end, T), *LIMITS)
            assert rep.within_limits
            assert rep.quintic_duration >= rep.ruckig_duration - 1e-9
            assert rep.boundary_error < 1e-9
            assert rep.ruckig_q.shape == (len(rep.t), 3)
            assert np.abs(rep.ruckig_q[-1] - end).max() < 1e-6  # ruckig stretched to T


def test_a_quintic_shorter_than_ruckigs_optimum_breaks_a_limit():
    rng = np.random.default_rng(2)
    for _ in range(15):
        start, end = rng.uniform(-2, 2, (2, 3))
        optimum = trajectory.compare_with_ruckig(
            trajectory.Quintic(start, end, 10.0), *LIMITS).ruckig_duration
        rep = trajectory.compare_with_ruckig(trajectory.Quintic(start, end, 0.98 * optimum),
                                             *LIMITS)
        assert not rep.within_limits and rep.ruckig_q is None


def test_minimum_quintic_duration_is_tight_and_reported_against_ruckig():
    start, end = np.array([0.0, 0.5, -1.0]), np.array([1.2, -0.5, 0.3])
    T = trajectory.minimum_quintic_duration(start, end, *LIMITS)
    assert trajectory.compare_with_ruckig(trajectory.Quintic(start, end, T), *LIMITS).within_limits
    assert not trajectory.compare_with_ruckig(
        trajectory.Quintic(start, end, 0.999 * T), *LIMITS).within_limits
    rep = trajectory.compare_with_ruckig(trajectory.Quintic(start, end, T), *LIMITS)
    assert 1.0 < rep.duration_ratio < 2.5  # the quintic pays for its smoothness


def test_ruckig_with_non_zero_boundary_states():
    traj = trajectory.Quintic([0.0], [1.0], 2.0, start_vel=[0.3], end_vel=[-0.2],
                              start_acc=[0.1], end_acc=[0.4])
    rep = trajectory.compare_with_ruckig(traj, 2.0, 5.0, 50.0)
    assert rep.boundary_error < 1e-8 and rep.ruckig_duration < 2.0


@pytest.mark.parametrize("name, q0, end", [("ur4", Q0, [-0.5, -0.2, 0.5]),
                                           ("ur5", Q0_UR5, [0.5, -0.2, 0.5])])
@pytest.mark.parametrize("level, bound", [("position", 1e-6), ("velocity", 1e-3),
                                          ("acceleration", 1e-3)])
def test_line_tracking_stays_on_the_line(name, q0, end, level, bound):
    robot = cached_robot(name)
    start = robot.fk(q0)[:3, 3]
    line = trajectory.track_line(robot, start, end, 3.0, level=level, q_init=q0)
    assert line.status == "tracked"
    assert line.max_deviation < bound
    assert line.q.shape == (3001, robot.nq) and line.positions.shape == (3001, 3)
    assert np.abs(line.positions[-1] - end).max() < bound * 10
    # the recorded positions are those of the recorded joints
    assert np.abs(robot.fk(line.q[1500])[:3, 3] - line.positions[1500]).max() < 1e-12
    if level != "position":  # q̇ integrates to q
        assert np.abs(np.diff(line.q, axis=0) - line.qd[:-1] * 1e-3).max() < 1e-4


def test_line_task_holds_orientation_or_roll():
    robot = cached_robot("ur5")
    start = robot.fk(Q0_UR5)
    end = start[:3, 3] + [0.05, -0.1, 0.05]
    pose = trajectory.track_line(robot, start[:3, 3], end, 2.0, q_init=Q0_UR5, task="pose",
                                 level="acceleration")
    R_end = robot.fk(pose.q[-1])[:3, :3]
    assert pose.status == "tracked" and np.abs(R_end - start[:3, :3]).max() < 1e-4
    roll = trajectory.track_line(robot, start[:3, 3], end, 2.0, q_init=Q0_UR5,
                                 task="position_roll")
    rolls = [optarm.rpy_from_matrix(robot.fk(q)[:3, :3])[0] for q in roll.q[::200]]
    assert np.abs(np.diff(rolls)).max() < 1e-8


def test_joint_space_quintic_leaves_the_line_by_more_than_a_centimetre():
    robot = cached_robot("ur4")
    q_f = ik.solve(robot, ik.PositionRoll([-0.5, -0.2, 0.5, np.pi / 3]), Q0, line_search=True).q
    traj = trajectory.Quintic(Q0, q_f, 3.0)
    _, q, _, _ = traj.sample(0.01)
    path = np.array([robot.fk(qi)[:3, 3] for qi in q])
    assert trajectory.distance_to_segment(path, path[0], path[-1]).max() > 0.01


def test_a_line_out_of_reach_says_so():
    robot = cached_robot("ur5")
    line = trajectory.track_line(robot, [0.3, 0.0, 0.4], [1.5, 0.0, 0.4], 3.0)
    assert line.status == "unreachable" and 0.5 < line.failed_at < 3.0
    with pytest.raises(optarm.InputError, match="start point .* is out of reach"):
        trajectory.track_line(robot, [3.0, 0.0, 0.4], [0.3, 0.0, 0.4], 3.0)


def test_trajectory_error_paths():
    robot = cached_robot("ur4")
    message = "'duration' option of trajectory.quintic_coefficients must be a float > 0"
    with pytest.raises(optarm.InputError, match=message):
        trajectory.Quintic(0.0, 1.0, 0.0)
    with pytest.raises(optarm.InputError, match="scalars or vectors of one length"):
        trajectory.Quintic([0.0, 1.0], [1.0, 2.0, 3.0], 1.0)
    with pytest.raises(optarm.InputError, match="'max_velocity' argument of trajectory.compare"
                                                "_with_ruckig must be a number > 0. Got"):
        trajectory.compare_with_ruckig(trajectory.Quintic(0.0, 1.0, 1.0), 0.0, 1.0, 1.0)
    three = trajectory.Quintic(np.zeros(3), np.ones(3), 1.0)
    message = ("'max_jerk' argument of trajectory.compare_with_ruckig must be a number > 0 or 3 "
               "numbers > 0")
    for jerk in ([1.0, 2.0], np.ones((2, 3)), "abc", [1.0, np.nan, 1.0], np.inf):
        with pytest.raises(optarm.InputError, match=message):
            trajectory.compare_with_ruckig(three, 1.0, 1.0, jerk)
    for tiny_or_huge in (1e-300, 1e300):   # RuckigError, or a bad Result enum, before
        with pytest.raises(optarm.InputError, match="ruckig refused the trajectory"):
            trajectory.compare_with_ruckig(three, tiny_or_huge, tiny_or_huge, tiny_or_huge)
    with pytest.raises(optarm.InputError, match="needs a trajectory.Quintic"):
        trajectory.compare_with_ruckig("q", 1.0, 1.0, 1.0)
    message = ("'level' option of trajectory.track_line must be one of position, velocity, "
               "acceleration")
    with pytest.raises(optarm.InputError, match=message):
        trajectory.track_line(robot, [0, 0, 0.5], [0, 0, 0.6], 1.0, level="jerk")
    message = r"'end_point' argument of trajectory.track_line must have shape \(3,\)"
    with pytest.raises(optarm.InputError, match=message):
        trajectory.track_line(robot, [0, 0, 0.5], [0, 0], 1.0)
    with pytest.raises(optarm.InputError, match="Unknown gains"):
        trajectory.track_line(robot, [0, 0, 0.5], [0, 0, 0.6], 1.0, gains={"kx": 1})
