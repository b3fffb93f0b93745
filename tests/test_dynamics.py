"""The symbolic RNEA and everything derived from it, against Pinocchio and by its properties."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from conftest import TOL_DYNAMICS, cached_robot, edge_q, random_q

import optarm
from optarm.symbolic import GRAVITY, cholesky_solve, rnea_expression
from optarm.symbolic.articulated import crba_expression
from optarm.symbolic.dynamics import forward_dynamics_expressions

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


# -- CRBA and ABA against Pinocchio and the references they replace --------------------------

def _articulated_functions(robot):
    model, bodies, ee = robot.symbolic, list(robot.bodies), robot.frame(None)
    q, qd = model.q, model.qd
    qdd, tau = ca.SX.sym("qdd", robot.nv), ca.SX.sym("tau", robot.nv)
    M = crba_expression(model, bodies)
    reference_M = ca.jacobian(rnea_expression(model, bodies, ee, ca.SX.zeros(robot.nv), qdd,
                                              ca.SX.zeros(3), ca.SX.zeros(6)), qdd)
    gravity = ca.DM(GRAVITY)
    exprs = forward_dynamics_expressions(model, bodies, ee, M, tau, gravity)
    bias = rnea_expression(model, bodies, ee, qd, ca.SX.zeros(robot.nv), gravity, ca.SX.zeros(6))
    reference_fd = cholesky_solve(reference_M, tau - bias)
    out = {"crba": ca.Function("crba", [q], [M]),
           "rnea_jacobian": ca.Function("reference", [q], [reference_M]),
           "reference_fd": ca.Function("reference_fd", [q, qd, tau], [reference_fd])}
    for name, e in exprs.items():
        out[name] = ca.Function(name, [q, qd, tau], [e])
        out[f"d_{name}"] = ca.Function(f"d_{name}", [q, qd, tau],
                                       [ca.jacobian(e, q), ca.jacobian(e, qd)])
    return out


def test_crba_and_both_forward_dynamics_against_pinocchio_and_the_references(robot):
    f = _articulated_functions(robot)
    model = robot.pinocchio_model
    data = model.createData()
    worst = {}
    for q, qd, qdd in _states(robot, 5):
        qp = robot.pinocchio_configuration(q)
        tau = robot.rnea(q, qd, qdd)
        crba = pin.crba(model, data, qp)
        crba = np.triu(crba) + np.triu(crba, 1).T
        aba = pin.aba(model, data, qp, qd, tau)
        checks = {"crba": (np.array(f["crba"](q)), crba),
                  "crba_vs_rnea_jacobian": (np.array(f["crba"](q)),
                                            np.array(f["rnea_jacobian"](q))),
                  "cholesky": (np.array(f["cholesky"](q, qd, tau)).ravel(), aba),
                  "aba": (np.array(f["aba"](q, qd, tau)).ravel(), aba),
                  "aba_vs_reference": (np.array(f["aba"](q, qd, tau)).ravel(),
                                       np.array(f["reference_fd"](q, qd, tau)).ravel())}
        for name, (ours, ref) in checks.items():
            worst[name] = max(worst.get(name, 0.0), float(np.abs(ours - ref).max()))
    for name, error in worst.items():
        assert error < TOL_DYNAMICS, f"{robot.name} {name}: {error:.3e}"


def test_forward_dynamics_derivatives_by_ad_match_finite_differences(robot):
    f = _articulated_functions(robot)
    rng = np.random.default_rng(6)
    h = 1e-6
    for _ in range(4):
        q, qd = random_q(robot, rng), rng.uniform(-1, 1, robot.nv)
        tau = rng.uniform(-3, 3, robot.nv)
        for name in ("cholesky", "aba"):
            dq, dqd = (np.array(m) for m in f[f"d_{name}"](q, qd, tau))
            for k in range(robot.nv):
                e = np.zeros(robot.nv)
                e[k] = h
                fd_q = (np.array(f[name](q + e, qd, tau)) - np.array(f[name](q - e, qd, tau)))
                fd_qd = (np.array(f[name](q, qd + e, tau)) - np.array(f[name](q, qd - e, tau)))
                scale = 1 + np.abs(dq[:, k]).max()
                assert np.abs(fd_q.ravel() / (2 * h) - dq[:, k]).max() < 1e-5 * scale
                assert np.abs(fd_qd.ravel() / (2 * h) - dqd[:, k]).max() < 1e-5 * scale


def test_the_robot_uses_the_expression_with_fewer_operations():
    robot = cached_robot("panda")
    f = _articulated_functions(robot)
    counts = {name: f[name].n_instructions() for name in ("cholesky", "aba")}
    assert robot.functions["mass_matrix"].n_instructions() <= f["crba"].n_instructions() + 1
    assert robot.functions["forward_dynamics"].n_instructions() <= min(counts.values()) + 1
