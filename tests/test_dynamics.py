"""The symbolic RNEA and everything derived from it, against Pinocchio and by its properties."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import TOL_DYNAMICS, cached_robot, edge_q, random_q

import optarm

N_RANDOM = 30


def _states(robot, seed):
    rng = np.random.default_rng(seed)
    qs = [*random_q(robot, rng, N_RANDOM), *edge_q(robot)]
    return [(q, rng.uniform(-2, 2, robot.nv), rng.uniform(-5, 5, robot.nv)) for q in qs]


def test_rnea_g_m_c_aba_against_pinocchio(robot):
    model = robot.pinocchio_model
    data = model.createData()
    worst = {}
    for q, qd, qdd in _states(robot, 0):
        qp = robot.pinocchio_configuration(q)
        refs = {
            "rnea": (robot.rnea(q, qd, qdd), pin.rnea(model, data, qp, qd, qdd)),
            "gravity": (robot.gravity(q), pin.computeGeneralizedGravity(model, data, qp)),
            "mass_matrix": (robot.mass_matrix(q), pin.crba(model, data, qp)),
            "coriolis": (robot.coriolis(q, qd) + robot.gravity(q),
                         pin.nonLinearEffects(model, data, qp, qd)),
        }
        tau = robot.rnea(q, qd, qdd)
        refs["forward_dynamics"] = (robot.forward_dynamics(q, qd, tau),
                                    pin.aba(model, data, qp, qd, tau))
        for name, (ours, ref) in refs.items():
            if name == "mass_matrix":
                ref = np.triu(ref) + np.triu(ref, 1).T  # crba fills the upper triangle
            worst[name] = max(worst.get(name, 0.0), np.abs(ours - ref).max())
    for name, error in worst.items():
        assert error < TOL_DYNAMICS, f"{robot.name} {name}: {error:.3e}"


def test_aba_reproduces_the_accelerations(robot):
    for q, qd, qdd in _states(robot, 1)[:10]:
        tau = robot.rnea(q, qd, qdd)
        assert np.abs(robot.forward_dynamics(q, qd, tau) - qdd).max() < 1e-8


def test_mass_matrix_symmetric_positive_definite(robot):
    for q, _, _ in _states(robot, 2):
        M = robot.mass_matrix(q)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0


def test_gravity_is_rnea_at_rest_and_scales(robot):
    for q, qd, qdd in _states(robot, 3)[:10]:
        zero = np.zeros(robot.nv)
        g = robot.gravity(q)
        assert np.abs(robot.rnea(q, zero, zero) - g).max() < 1e-12
        assert np.abs(robot.rnea(q, zero, zero, gravity=[0, 0, -2 * 9.81]) - 2 * g).max() < 1e-9
        assert np.abs(robot.rnea(q, zero, zero, gravity=[0, 0, 0])).max() < 1e-12
        M = robot.mass_matrix(q)
        h = robot.coriolis(q, qd) + g
        assert np.abs(robot.rnea(q, qd, qdd) - (M @ qdd + h)).max() < 1e-9


def test_ee_wrench_adds_jacobian_transpose_times_wrench(robot):
    rng = np.random.default_rng(4)
    for q, qd, qdd in _states(robot, 4)[:10]:
        f = rng.uniform(-20, 20, 6)
        J = robot.jacobian(q)
        delta = robot.rnea(q, qd, qdd, f_ee=f) - robot.rnea(q, qd, qdd)
        assert np.abs(delta - J.T @ f).max() < 1e-9


def test_energy_kinetic_and_potential(robot):
    model = robot.pinocchio_model
    data = model.createData()
    for q, qd, _ in _states(robot, 5)[:10]:
        kinetic, potential = robot.energy(q, qd)
        qp = robot.pinocchio_configuration(q)
        assert abs(kinetic - pin.computeKineticEnergy(model, data, qp, qd)) < 1e-9
        # Pinocchio's potential counts the bodies it lumped into the fixed base; ours does not
        # (a constant offset): compare differences between configurations.
        q2 = random_q(robot, np.random.default_rng(6))
        _, potential2 = robot.energy(q2, qd)
        ref = (pin.computePotentialEnergy(model, data, robot.pinocchio_configuration(q2))
               - pin.computePotentialEnergy(model, data, qp))
        assert abs((potential2 - potential) - ref) < 1e-9


@pytest.mark.parametrize("bad", [{"gravity": [0, 0]}, {"f_ee": np.zeros(3)}])
def test_rnea_bad_optional_arguments(bad):
    robot = cached_robot("ur4")
    z = np.zeros(4)
    with pytest.raises(optarm.InputError, match=f"'{list(bad)[0]}' argument of Robot.rnea"):
        robot.rnea(z, z, z, **bad)
