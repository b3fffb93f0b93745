"""Kinematics of the symbolic model against Pinocchio, CasADi AD and the lab's tables."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from conftest import TOL_KINEMATICS, TOL_TABLE, cached_robot, edge_q, pin_frame_id, random_q

import optarm

N_RANDOM = 50
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _states(robot, seed):
    rng = np.random.default_rng(seed)
    return [*random_q(robot, rng, N_RANDOM), *edge_q(robot)]


def test_fk_jacobian_jdot_against_pinocchio_at_the_ee(robot):
    model = robot.pinocchio_model
    data = model.createData()
    fid = pin_frame_id(robot, robot.ee_frame)
    rng = np.random.default_rng(1)
    worst = 0.0
    for q in _states(robot, 0):
        qd = rng.uniform(-2, 2, robot.nv)
        qp = robot.pinocchio_configuration(q)
        pin.forwardKinematics(model, data, qp, qd, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        T_ref = data.oMf[fid].homogeneous
        J_ref = pin.computeFrameJacobian(model, data, qp, fid, LWA)
        pin.forwardKinematics(model, data, qp, qd, np.zeros(model.nv))
        a_ref = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
        errors = (
            np.abs(robot.fk(q) - T_ref).max(),
            np.abs(robot.jacobian(q) - J_ref).max(),
            np.abs(robot.jdot_qdot(q, qd) - a_ref).max(),
        )
        worst = max(worst, *errors)
    assert worst < TOL_KINEMATICS, f"{robot.name}: worst error {worst:.3e}"


def test_every_frame_against_pinocchio(robot):
    model = robot.pinocchio_model
    data = model.createData()
    for q in _states(robot, 2)[:5]:
        qp = robot.pinocchio_configuration(q)
        pin.framesForwardKinematics(model, data, qp)
        pin.computeJointJacobians(model, data, qp)
        for frame in robot.frame_names:
            fid = pin_frame_id(robot, frame)
            T_ref = data.oMf[fid].homogeneous
            J_ref = pin.getFrameJacobian(model, data, fid, LWA)
            assert np.abs(robot.fk(q, frame) - T_ref).max() < TOL_KINEMATICS, frame
            assert np.abs(robot.jacobian(q, frame) - J_ref).max() < TOL_KINEMATICS, frame


def test_jacobian_formula_equals_casadi_ad_of_fk(robot):
    """The lab's column formula against CasADi's derivative of the symbolic FK."""
    q = ca.SX.sym("q", robot.nq)
    T = robot.functions["fk"](q)
    dp = ca.Function("dp", [q], [ca.jacobian(T[0:3, 3], q)])
    R = T[0:3, 0:3]
    dR = [ca.Function(f"dR{k}", [q], [ca.jacobian(ca.vec(R), q)[:, k]]) for k in range(robot.nq)]
    for q_num in _states(robot, 3)[:10]:
        J = robot.jacobian(q_num)
        assert np.abs(J[0:3] - np.array(dp(q_num))).max() < TOL_KINEMATICS
        R_num = robot.fk(q_num)[0:3, 0:3]
        for k in range(robot.nq):
            W = np.array(dR[k](q_num)).reshape(3, 3, order="F") @ R_num.T  # skew(ω_k)
            omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
            assert np.abs(J[3:6, k] - omega).max() < TOL_KINEMATICS


def test_jacobian_against_finite_differences(robot):
    q0 = _states(robot, 4)[0]
    h = 1e-6
    J = robot.jacobian(q0)
    for k in range(robot.nq):
        dq = np.zeros(robot.nq)
        dq[k] = h
        dp = (robot.fk(q0 + dq)[:3, 3] - robot.fk(q0 - dq)[:3, 3]) / (2 * h)
        assert np.abs(J[0:3, k] - dp).max() < 1e-8


def test_analytic_jacobian_maps_to_rpy_rates(robot):
    """Ja·q̇ equals the time derivative of (position, rpy) by finite differences."""
    rng = np.random.default_rng(5)
    h = 1e-6
    for q in random_q(robot, rng, 10):
        qd = rng.uniform(-1, 1, robot.nv)
        rpy = [optarm.rpy_from_matrix(robot.fk(q + s * h * qd)[:3, :3]) for s in (-1, 1)]
        rates = optarm.wrap_angles(rpy[1] - rpy[0]) / (2 * h)
        Ja = robot.analytic_jacobian(q)
        assert np.abs(Ja[3:6] @ qd - rates).max() < 1e-6
        assert np.abs(Ja[0:3] - robot.jacobian(q)[0:3]).max() == 0.0


# The lab's section 2.3 tables (printed with 5 decimals).
LAB_Q0 = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0])
LAB_TABLES = [
    (0.0,
     [[0.11015, -0.43244, -0.2698, 0.0414], [-0.68538, 0, 0, 0], [0, -0.68538, -0.29273, -0.05395],
      [0, 0, 0, 0], [0, -1, -1, -1], [1, 0, 0, 0]],
     [[0.11015, -0.43244, -0.2698, 0.0414], [-0.68538, 0, 0, 0], [0, -0.68538, -0.29273, -0.05395],
      [0, 1, 1, 1], [0, 0, 0, 0], [1, 0, 0, 0]]),
    (-np.pi / 2,
     [[-0.68538, 0, 0, 0], [-0.11015, 0.43244, 0.2698, -0.0414], [0, -0.68538, -0.29273, -0.05395],
      [0, -1, -1, -1], [0, 0, 0, 0], [1, 0, 0, 0]],
     [[-0.68538, 0, 0, 0], [-0.11015, 0.43244, 0.2698, -0.0414], [0, -0.68538, -0.29273, -0.05395],
      [0, 1, 1, 1], [0, 0, 0, 0], [1, 0, 0, 0]]),
    (-np.pi / 4,
     [[-0.40675, -0.30578, -0.19078, 0.02927], [-0.56253, 0.30578, 0.19078, -0.02927],
      [0, -0.68538, -0.29273, -0.05395], [0, -0.70711, -0.70711, -0.70711],
      [0, -0.70711, -0.70711, -0.70711], [1, 0, 0, 0]],
     [[-0.40675, -0.30578, -0.19078, 0.02927], [-0.56253, 0.30578, 0.19078, -0.02927],
      [0, -0.68538, -0.29273, -0.05395], [0, 1, 1, 1], [0, 0, 0, 0], [1, 0, 0, 0]]),
]


@pytest.mark.parametrize("pan_offset, geometric, analytic", LAB_TABLES)
def test_lab_jacobian_tables(pan_offset, geometric, analytic):
    robot = cached_robot("ur4")
    q = LAB_Q0 + np.array([pan_offset, 0, 0, 0])
    assert np.abs(robot.jacobian(q) - np.array(geometric)).max() < TOL_TABLE
    assert np.abs(robot.analytic_jacobian(q) - np.array(analytic)).max() < TOL_TABLE


def test_functions_have_named_inputs_and_outputs():
    robot = cached_robot("ur5")
    f = robot.functions
    assert f["fk"].name_in() == ["q"] and f["fk"].name_out() == ["T"]
    assert f["jacobian"].name_out() == ["J"]
    assert f["jdot_qdot"].name_in() == ["q", "qd"]
    other = robot.frame_functions("wrist_2_link")
    assert other["fk"].name() == "fk_wrist_2_link"
    assert robot.frame_functions("wrist_2_link") is other  # built once, cached


def test_cholesky_solve_vector_and_matrix_right_hand_sides():
    from optarm.symbolic import cholesky_solve

    rng = np.random.default_rng(7)
    A = rng.normal(size=(5, 5))
    M = A @ A.T + 5 * np.eye(5)
    for b in (rng.normal(size=5), rng.normal(size=(5, 3))):
        x = np.array(ca.evalf(cholesky_solve(ca.SX(M), ca.SX(b))))
        assert np.abs(x.reshape(b.shape) - np.linalg.solve(M, b)).max() < 1e-12


def _jlog3(phi: np.ndarray) -> np.ndarray:
    """The closed-form inverse right Jacobian of SO(3) at the rotation vector phi (θ in (0, π])."""
    theta = np.linalg.norm(phi)
    K = pin.skew(phi)
    coefficient = 1 / theta**2 - (1 + np.cos(theta)) / (2 * theta * np.sin(theta)) \
        if theta < np.pi else 1 / theta**2
    return np.eye(3) + 0.5 * K + coefficient * K @ K


@pytest.mark.parametrize("theta", [0.0, 1e-9, 1e-3, 1.0, np.pi / 2, 2.5, np.pi - 1e-3,
                                   np.pi - 1e-6, np.pi - 1e-9, np.pi])
def test_log3_is_the_rotation_vector_at_every_angle_up_to_pi(theta):
    """log3 against Pinocchio's, and its derivative (right perturbations) against Jlog3 and the
    closed form; at θ = π the axis's sign is a choice, so exp of the result is compared."""
    from optarm.symbolic import log3, skew

    R, w = ca.SX.sym("R", 3, 3), ca.SX.sym("w", 3)
    K = skew(w)
    exp = ca.SX.eye(3) + K + K @ K / 2 + K @ K @ K / 6   # exact to first order in w
    f = ca.Function("f", [R, w], [log3(R @ exp), ca.jacobian(log3(R @ exp), w)])
    rng = np.random.default_rng(5)
    axes = [*np.eye(3), -np.eye(3)[1], *rng.normal(size=(12, 3))]
    for axis in axes:
        axis = axis / np.linalg.norm(axis)
        rotation = pin.exp3(theta * axis)
        value, jacobian = (np.array(x) for x in f(rotation, np.zeros(3)))
        value = value.ravel()
        assert abs(np.linalg.norm(value) - theta) < 1e-12
        np.testing.assert_allclose(pin.exp3(value), rotation, atol=1e-12)
        if theta < np.pi - 1e-7:   # Pinocchio's sign; here the same vector
            np.testing.assert_allclose(value, pin.log3(rotation), atol=1e-12)
        if theta > 0:
            np.testing.assert_allclose(jacobian, _jlog3(value), atol=1e-9)
        if 0 < theta < np.pi - 1e-7:
            np.testing.assert_allclose(jacobian, pin.Jlog3(rotation), atol=1e-9)
        else:
            np.testing.assert_allclose(jacobian, np.eye(3) if theta == 0 else _jlog3(value),
                                       atol=1e-9)
        if 1e-3 <= theta < np.pi - 1e-6:   # and finite differences of the value itself
            h = 1e-6
            numeric = np.column_stack([
                (np.array(f(rotation, h * e)[0]) - np.array(f(rotation, -h * e)[0])).ravel()
                / (2 * h) for e in np.eye(3)])
            np.testing.assert_allclose(jacobian, numeric, atol=1e-8)
