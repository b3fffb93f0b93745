"""Simulation: energy behaviour, damping, end-stops, chunked vs stepwise, error paths."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cached_robot

import optarm
from optarm import simulate

Q0 = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0])
Q_MAX = np.array([2 * np.pi, 0.5, 2 * np.pi, 2 * np.pi])


def _drift(dt: float) -> float:
    log = simulate.run(cached_robot("ur4"), Q0, np.zeros(4), 2.0, dt=dt)
    return float(np.abs(log.energy - log.energy[0]).max())


def test_energy_nearly_constant_without_damping_to_first_order():
    d1, d2, d4 = _drift(1e-3), _drift(5e-4), _drift(2.5e-4)
    log = simulate.run(cached_robot("ur4"), Q0, np.zeros(4), 2.0)
    kinetic = max(cached_robot("ur4").energy(q, qd)[0] for q, qd in zip(log.q, log.qd, strict=True))
    assert kinetic > 10.0  # the arm really falls, exchanging potential for kinetic energy
    assert d1 < 0.05 * kinetic
    # explicit Euler: halving dt roughly halves the drift
    assert 1.5 < d1 / d2 < 2.6 and 1.5 < d2 / d4 < 2.6


def test_energy_decreases_with_damping_and_more_with_more():
    robot = cached_robot("ur4")
    finals = []
    for b in (0.5, 2.0, 8.0):
        log = simulate.run(robot, Q0, np.zeros(4), 3.0, damping=b)
        # damping only removes energy (up to the integrator's own small drift)
        assert (np.diff(log.energy) < 1e-3).all()
        finals.append(log.energy[-1])
    assert log.energy[-1] < log.energy[0] - 10
    assert finals[0] > finals[2]
    speeds = [np.abs(simulate.run(robot, Q0, np.zeros(4), 3.0, damping=b).qd[-1]).max()
              for b in (0.5, 8.0)]
    assert speeds[1] < speeds[0]


def test_damped_arm_comes_to_rest_hanging():
    robot = cached_robot("ur4")
    log = simulate.run(robot, Q0, np.zeros(4), 10.0, damping=5.0)
    assert np.abs(log.qd[-1]).max() < 1e-2
    assert np.abs(robot.gravity(log.q[-1])).max() < 0.5  # at rest where gravity torques vanish


def test_end_stops_hold_the_joint_near_its_limit():
    robot = cached_robot("ur4")
    free = simulate.run(robot, Q0, np.zeros(4), 3.0, damping=1.0)
    stopped = simulate.run(robot, Q0, np.zeros(4), 3.0, damping=1.0,
                           end_stops=simulate.EndStops(-Q_MAX, Q_MAX))
    assert free.q[:, 1].max() > 1.0  # without end-stops the shoulder swings past 0.5
    assert stopped.q[:, 1].max() < 0.5 + 0.05
    assert abs(stopped.q[-1, 1] - 0.5) < 0.01  # resting on the end-stop


def test_euler_step_is_the_labs_formula():
    robot = cached_robot("ur5")
    rng = np.random.default_rng(0)
    q, qd = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    dt, b = 1e-2, 0.7
    log = simulate.run(robot, q, qd, dt, dt=dt, damping=b)
    qdd = robot.forward_dynamics(q, qd, -b * qd)
    assert np.abs(log.qdd[0] - qdd).max() < 1e-10
    assert np.abs(log.qd[1] - (qd + qdd * dt)).max() < 1e-12
    assert np.abs(log.q[1] - (q + qd * dt + 0.5 * qdd * dt**2)).max() < 1e-12


def test_chunked_and_stepwise_runs_agree():
    robot = cached_robot("ur4")
    stops = simulate.EndStops(-Q_MAX, Q_MAX)
    chunked = simulate.run(robot, Q0, np.zeros(4), 0.537, damping=1.0, end_stops=stops)
    stepwise = simulate.run(robot, Q0, np.zeros(4), 0.537, damping=1.0, end_stops=stops,
                            torque=lambda t, q, qd: np.zeros(4))
    assert len(chunked.t) == 538
    assert np.abs(chunked.q - stepwise.q).max() < 1e-12
    assert np.abs(chunked.energy - stepwise.energy).max() < 1e-9


def test_torque_callback_holds_the_arm_against_gravity():
    robot = cached_robot("ur5")
    q = np.array([0.2, -1.0, 1.2, -0.4, 0.3, 0.1])
    log = simulate.run(robot, q, np.zeros(6), 1.0, torque=lambda t, q_, qd_: robot.gravity(q_))
    assert np.abs(log.q - q).max() < 1e-9


def test_log_shapes_and_energy_reference():
    robot = cached_robot("ur4")
    log = simulate.run(robot, Q0, np.zeros(4), 0.25, dt=1e-3)
    assert log.t.shape == (251,) and log.q.shape == (251, 4) and log.energy.shape == (251,)
    assert log.t[-1] == pytest.approx(0.25)
    kinetic, potential = robot.energy(log.q[-1], log.qd[-1])
    assert log.energy[-1] == pytest.approx(kinetic + potential, abs=1e-12)


def test_bad_simulation_inputs():
    robot = cached_robot("ur4")
    z = np.zeros(4)
    message = r"'q0' argument of simulate.run must have shape \(4,\)"
    with pytest.raises(optarm.InputError, match=message):
        simulate.run(robot, np.zeros(3), z, 1.0)
    with pytest.raises(optarm.InputError, match="'dt' option of simulate.run must be a float > 0"):
        simulate.run(robot, z, z, 1.0, dt=0)
    with pytest.raises(optarm.InputError, match="'duration' option of simulate.run"):
        simulate.run(robot, z, z, -1.0)
    message = "'damping' argument of simulate.run must be a number >= 0 or 4 numbers >= 0"
    for damping in ([1, -1, 0, 0], {"a": 1}, "abc", [1, 2], np.inf):
        with pytest.raises(optarm.InputError, match=message):
            simulate.run(robot, z, z, 1.0, damping=damping)
    with pytest.raises(optarm.InputError, match="'torque' option of simulate.run must be a call"):
        simulate.run(robot, z, z, 1.0, torque=5)
    with pytest.raises(optarm.InputError, match="'torque' callback of simulate.run must return 4 "
                                                "numbers. Got 'abc'"):
        simulate.run(robot, z, z, 0.01, torque=lambda t, q, qd: "abc")
    with pytest.raises(optarm.InputError, match="'robot' argument of simulate.run must be an "
                                                "optarm.Robot"):
        simulate.run(None, z, z, 1.0)
    with pytest.raises(optarm.InputError, match="lower <= upper"):
        simulate.run(robot, z, z, 1.0, end_stops=simulate.EndStops(Q_MAX, -Q_MAX))
    message = r"'torque' callback of simulate.run must return shape \(4,\)"
    with pytest.raises(optarm.InputError, match=message):
        simulate.run(robot, z, z, 0.01, torque=lambda t, q, qd: np.zeros(2))


def test_a_simulation_that_blows_up_stops_with_a_status_and_a_warning():
    robot = optarm.load_robot("ur4")
    q0 = np.zeros(robot.nq)
    with pytest.warns(optarm.SolveWarning, match="diverged at t = 7 s"):
        log = simulate.run(robot, q0, q0, 2000.0, dt=1.0, damping=1e6)   # explicit Euler blows up
    assert log.status == "diverged" and log.diverged_at == 7.0
    assert len(log.t) == 7 and np.isfinite(log.q).all() and np.isfinite(log.energy).all()

    def nan_after(t, q, qd):
        return np.full(robot.nq, np.nan) if t > 0.2 else np.zeros(robot.nq)

    with pytest.warns(optarm.SolveWarning, match="diverged"):
        log = simulate.run(robot, q0, q0, 0.5, torque=nan_after)
    assert log.status == "diverged" and log.diverged_at == pytest.approx(0.201)
    assert np.isfinite(log.qd).all() and len(log.t) == 201
    calm = simulate.run(robot, q0, q0, 0.5, damping=0.5)
    assert calm.status == "ok" and calm.diverged_at is None and len(calm.t) == 501
