"""Rigid-body dynamics written once: the RNEA as CasADi SX, and what derives from it.

The recursive Newton-Euler algorithm of the lab (section 3.1): a forward pass of angular
velocity ω, angular acceleration ω̇, linear acceleration a of each joint origin and a_c of each
centre of mass, starting from the fixed base with a_0 = −g; a backward pass of the force f and
moment m each body transmits to its parent, starting from the end-effector wrench. Quantities
are expressed in each joint's own frame (the same equations as the lab's world-frame ones,
rotated), where the joint axes and inertias are constant and sparse.

Then gravity g(q) = RNEA(q, 0, 0), the Coriolis and centrifugal vector c(q, q̇) = RNEA(q, q̇, 0)
without gravity, the mass matrix M(q) by the composite rigid body algorithm and forward dynamics
q̈ = M⁻¹(τ − c − g) (`optarm.symbolic.articulated`), and the mechanical energy. Forward dynamics
is whichever of two exact expressions has fewer operations for the robot: a Cholesky solve of
the CRBA's M against τ minus one RNEA pass (c + g), the fewest for arms of up to a dozen
joints, or the articulated body algorithm, O(n), for long chains.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from optarm.symbolic.articulated import aba_expression, crba_expression
from optarm.symbolic.kinematics import SymbolicModel
from optarm.symbolic.maths import cholesky_solve
from optarm.symbolic.tree import Body, Frame

__all__ = ["GRAVITY", "rnea_expression", "dynamics_functions", "forward_dynamics_expressions"]

GRAVITY = np.array([0.0, 0.0, -9.81])
"""Default gravity vector [m/s²] in the world frame."""

_CSE = {"cse": True}  # common subexpressions of the CRBA/ABA/Cholesky expressions computed once


def rnea_expression(
    model: SymbolicModel,
    bodies: list[Body],
    ee: Frame,
    qd: ca.SX,
    qdd: ca.SX,
    gravity: ca.SX,
    f_ee: ca.SX,
) -> ca.SX:
    """Joint torques τ (nv,) as SX of (model.q, qd, qdd, gravity, f_ee).

    Args:
        model: the symbolic kinematic model.
        bodies: the body moved by each joint.
        ee: the frame at which the end-effector wrench acts.
        qd: (nv,) joint velocities (symbols or constants).
        qdd: (nv,) joint accelerations (symbols or constants).
        gravity: (3,) gravity in the world frame [m/s²].
        f_ee: (6,) force [N]; moment [N·m] that the end effector exerts on the environment, at
            the ee frame's origin, world-aligned axes. It adds Jᵀ·f_ee to τ.

    Returns:
        (nv,) SX joint torques τ [N·m, N] (recursive Newton-Euler over every joint of the tree;
        a mimic joint's torque adds, times its multiplier, to its coordinate's: τ = Aᵀ τ_tree).
    """
    n = len(model.joints)
    qd, qdd = model.expand(qd), model.expand(qdd)
    omega, omega_dot, acc = [], [], []
    force, moment = [None] * n, [None] * n
    for k, joint in enumerate(model.joints):
        R = model.local_rotations[k]
        p = model.local_translations[k]
        axis = ca.DM(joint.axis)
        if joint.parent < 0:
            w_p, wd_p, a_p = ca.SX.zeros(3), ca.SX.zeros(3), -gravity
        else:
            w_p, wd_p, a_p = omega[joint.parent], omega_dot[joint.parent], acc[joint.parent]
        # Parent quantities moved to this joint's origin, then rotated into its frame.
        a = R.T @ (a_p + ca.cross(wd_p, p) + ca.cross(w_p, ca.cross(w_p, p)))
        w_in = R.T @ w_p
        wd_in = R.T @ wd_p
        if joint.kind == "prismatic":
            w, wd = w_in, wd_in
            a = a + qdd[k] * axis + 2 * qd[k] * ca.cross(w_in, axis)
        else:
            w = w_in + qd[k] * axis
            wd = wd_in + qdd[k] * axis + qd[k] * ca.cross(w_in, axis)
        omega.append(w)
        omega_dot.append(wd)
        acc.append(a)
        body = bodies[k]
        c, inertia = ca.DM(body.com), ca.DM(body.inertia)
        a_c = a + ca.cross(wd, c) + ca.cross(w, ca.cross(w, c))
        F = body.mass * a_c
        force[k] = F
        moment[k] = inertia @ wd + ca.cross(w, inertia @ w) + ca.cross(c, F)

    if ee.joint >= 0:
        # The ee wrench, moved into the frame of the joint carrying the ee frame.
        R_world = model.rotations[ee.joint]
        f_local = R_world.T @ f_ee[0:3]
        m_local = R_world.T @ f_ee[3:6] + ca.cross(ca.DM(ee.translation), f_local)
        force[ee.joint] = force[ee.joint] + f_local
        moment[ee.joint] = moment[ee.joint] + m_local

    tau = ca.SX.zeros(n)
    for k in reversed(range(n)):
        joint = model.joints[k]
        axis = ca.DM(joint.axis)
        tau[k] = ca.dot(force[k] if joint.kind == "prismatic" else moment[k], axis)
        if joint.parent >= 0:
            R, p = model.local_rotations[k], model.local_translations[k]
            f_parent = R @ force[k]
            force[joint.parent] = force[joint.parent] + f_parent
            moment[joint.parent] = moment[joint.parent] + R @ moment[k] + ca.cross(p, f_parent)
    return model.contract(tau)


def forward_dynamics_expressions(model: SymbolicModel, bodies: list[Body], ee: Frame,
                                 M: ca.SX, tau: ca.SX, gravity: ca.DM) -> dict[str, ca.SX]:
    """Two exact expressions of q̈ = M⁻¹(τ − c − g) as SX of (model.q, model.qd, tau).

    Returns:
        {"cholesky": a Cholesky solve of M against τ minus one RNEA pass (c + g at q̈ = 0),
        "aba": the articulated body algorithm (not for trees with mimic joints, whose motion
        is constrained: there only "cholesky")}.
    """
    n = model.nq
    bias = rnea_expression(model, bodies, ee, model.qd, ca.SX.zeros(n), gravity, ca.SX.zeros(6))
    out = {"cholesky": cholesky_solve(M, tau - bias)}
    if not model.has_mimics:
        out["aba"] = aba_expression(model, bodies, model.qd, tau, gravity)
    return out


def dynamics_functions(
    model: SymbolicModel, bodies: list[Body], ee: Frame
) -> dict[str, ca.Function]:
    """The dynamics functions of a robot, all derived from one RNEA expression.

    Args:
        model: the symbolic kinematic model.
        bodies: the body (mass, centre of mass, inertia) moved by each joint.
        ee: the frame at which the end-effector wrench f_ee acts.

    Returns:
        {"rnea": (q, qd, qdd, gravity, f_ee) → tau, "gravity": q → g, "mass_matrix": q → M,
        "coriolis": (q, qd) → c, "forward_dynamics": (q, qd, tau) → qdd,
        "energy": (q, qd) → (kinetic, potential)}; gravity is the default (0, 0, −9.81) in
        all but "rnea".
    """
    n = model.nq
    q, qd = model.q, model.qd
    qdd = ca.SX.sym("qdd", n)
    tau_in = ca.SX.sym("tau", n)
    g_in = ca.SX.sym("gravity", 3)
    f_in = ca.SX.sym("f_ee", 6)
    tau = rnea_expression(model, bodies, ee, qd, qdd, g_in, f_in)
    rnea = ca.Function(
        "rnea", [q, qd, qdd, g_in, f_in], [ca.densify(tau)],
        ["q", "qd", "qdd", "gravity", "f_ee"], ["tau"],
    )
    zero, g0, f0 = ca.SX.zeros(n), ca.DM(GRAVITY), ca.SX.zeros(6)
    g = rnea(q, zero, zero, g0, f0)
    M = crba_expression(model, bodies)  # symmetric: both triangles are one expression
    c = rnea(q, qd, zero, ca.SX.zeros(3), f0)
    candidates = forward_dynamics_expressions(model, bodies, ee, M, tau_in, g0)
    qdd_fd = min(candidates.values(), key=lambda e: ca.Function(
        "count", [q, qd, tau_in], [e]).n_instructions())
    kinetic = 0.5 * ca.dot(qd, M @ qd)
    potential = ca.SX(0)
    for k, body in enumerate(bodies):
        p_com = model.positions[k] + model.rotations[k] @ ca.DM(body.com)
        potential = potential - body.mass * ca.dot(g0, p_com)
    return {
        "rnea": rnea,
        "gravity": ca.Function("gravity", [q], [ca.densify(g)], ["q"], ["g"]),
        "mass_matrix": ca.Function("mass_matrix", [q], [ca.densify(M)], ["q"], ["M"], _CSE),
        "coriolis": ca.Function("coriolis", [q, qd], [ca.densify(c)], ["q", "qd"], ["c"]),
        "forward_dynamics": ca.Function(
            "forward_dynamics", [q, qd, tau_in], [ca.densify(qdd_fd)], ["q", "qd", "tau"], ["qdd"],
            _CSE),
        "energy": ca.Function(
            "energy", [q, qd], [kinetic, potential], ["q", "qd"], ["kinetic", "potential"]
        ),
    }
