"""Real-time iterations of `trajectory.Optimizer(mode="rti")` (issue 34, item 1).

The condensed QP is checked against the sparse QP built independently (CasADi's own
derivatives of the NLP, solved by OSQP), the loop against full re-solves on the same moving
goal. Iterations and errors are compared, never wall times (the machine is shared).
"""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest

import optarm
from optarm import ik, trajectory
from optarm.errors import InputError, SolveWarning
from optarm.ik.problem import lower
from optarm.trajectory.guess import bounds, resampled
from optarm.trajectory.transcription import transcription

pytest.importorskip("daqp")

Q_START = np.array([0.5, -1.0, 1.0, 0.2, 0.3, 0.1])


@pytest.fixture(scope="module")
def ur5():
    return optarm.load_robot("ur5")


def circle(robot, radius=0.1):
    centre = robot.fk(Q_START)[:3, 3]
    return lambda k: ik.Position(centre + radius * np.array([np.cos(0.1 * k) - 1,
                                                             np.sin(0.1 * k), 0.0]))


def sparse_step(optimizer, goal, w, start, duration, monkeypatch):
    """The QP of one SQP step at `w`, built from CasADi's derivatives of the NLP itself (its
    stages in CasADi's virtual machine: not the compiled blocks, not the condensing) and solved
    by OSQP: the new point."""
    monkeypatch.setenv("OPTARM_JIT", "0")
    robot = optarm.load_robot("ur5")   # (a new robot: its own transcriptions, not compiled)
    problem = lower(robot, (goal,), ())
    tr = transcription(robot, optimizer.knots, optimizer.model, optimizer.torque, problem,
                       None, False, False)
    x, p = tr.nlp["x"], tr.nlp["p"]
    f = ca.Function("f", [x, p], [tr.nlp["f"], ca.gradient(tr.nlp["f"], x),
                                  ca.hessian(tr.nlp["f"], x)[0]])
    g = ca.Function("g", [x, p], [tr.nlp["g"], ca.jacobian(tr.nlp["g"], x)])
    pv = tr.parameters.vector(weights=optimizer.weights.vector(), obstacles=np.zeros(0),
                              target=problem.parameters((goal,), ()),
                              step=[duration / tr.layout.intervals])
    _, grad, H = (np.array(v) for v in f(w, pv))
    gw, J = (np.array(v) for v in g(w, pv))
    lbg, ubg = tr.row_bounds(optimizer.limits)
    lbx, ubx = bounds(tr.layout, optimizer.limits, start, None, duration)
    qp = ca.conic("reference", "osqp", {"h": ca.Sparsity.dense(*H.shape),
                                        "a": ca.Sparsity.dense(*J.shape)},
                  {"osqp": {"verbose": False, "eps_abs": 1e-12, "eps_rel": 1e-12,
                            "max_iter": 200000, "polish": True}, "error_on_fail": False})
    out = qp(h=H, g=grad, a=J, lba=lbg - gw.ravel(), uba=ubg - gw.ravel(), lbx=lbx - w,
             ubx=ubx - w)
    assert qp.stats()["success"]
    return w + np.array(out["x"]).ravel()


def test_one_step_is_the_sparse_qp_condensed(ur5, monkeypatch):
    """A moved goal, a period of 0.7 intervals and a measured state off the plan: the RTI
    plan equals the sparse QP's solution at the same guess (the plan sampled 0.7 intervals
    on), torque rows included."""
    optimizer = trajectory.Optimizer(ur5, 12, "jerk", mode="rti")
    goal = circle(ur5)
    plan = optimizer.solve(Q_START, goal(0), 1.0)
    assert plan.converged
    shift = 0.7 * plan.t[1]
    q, qd, qdd = (x[0] for x in plan.sample([shift]))
    qd = qd + 0.01
    optimizer.prepare(goal(1), 1.0, plan, shift)
    step = optimizer.feedback(q, qd, qdd)
    assert step.status == "ok" and step.attempts[0][0] == "rti", step.attempts
    layout = transcription(ur5, 12, "jerk", True, lower(ur5, (goal(1),), ()), None, False,
                           False).layout
    w = resampled(layout, plan, shift, 1.0 / 11)
    expected = sparse_step(optimizer, goal(1), w, (q, qd, qdd), 1.0, monkeypatch)
    X, U = layout.split(expected)
    np.testing.assert_allclose(step.q, X[:, :6], rtol=0, atol=1e-6)
    np.testing.assert_allclose(step.qd, X[:, 6:12], rtol=0, atol=1e-6)
    np.testing.assert_allclose(step.controls, U, rtol=0, atol=1e-4)   # (rad/s³)
    np.testing.assert_allclose(step.q[0], q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(step.qd[0], qd, rtol=0, atol=1e-12)


def test_an_optimum_is_a_fixed_point(ur5):
    """At a converged plan, its own start state and goal, and no shift, the step is zero."""
    optimizer = trajectory.Optimizer(ur5, 15, "jerk", mode="rti")
    goal = circle(ur5)(3)
    plan = optimizer.solve(Q_START, goal, 1.0)
    optimizer.prepare(goal, 1.0, plan, 0.0)
    again = optimizer.feedback(plan.q[0], plan.qd[0], plan.qdd[0])
    assert again.status == "ok"
    np.testing.assert_allclose(again.q, plan.q, rtol=0, atol=1e-7)
    np.testing.assert_allclose(again.controls, plan.controls, rtol=0, atol=1e-5)


def test_the_loop_tracks_as_full_re_solves_do_and_keeps_every_limit(ur5):
    """Example 10's loop (a goal circling 1 cm per step), with torque limits: every RTI plan
    is accepted or replaced by a full solve, the executed states keep the limits on a dense
    resampling, and the tool trails the goal by at most 1.2x the full re-solves' error."""
    goal = circle(ur5)
    logs = {}
    for mode in ("full", "rti"):
        optimizer = trajectory.Optimizer(ur5, 20, "jerk", mode=mode)
        with warnings.catch_warnings():
            warnings.simplefilter("error", SolveWarning)
            logs[mode] = trajectory.receding_horizon(optimizer, Q_START, goal, steps=40,
                                                     duration=1.0)
    rti, full = logs["rti"], logs["full"]
    assert set(full.statuses) == {"converged"}
    assert rti.statuses[0] == "converged" and set(rti.statuses[1:]) <= {"ok", "converged"}
    assert rti.statuses.count("ok") >= 35, rti.statuses
    errors = {}
    for mode, log in logs.items():
        tool = np.array([ur5.fk(q)[:3, 3] for q in log.q[1:]])
        targets = np.array([goal(k).target for k in range(40)])
        errors[mode] = np.linalg.norm(tool - targets, axis=1).mean()
    assert errors["rti"] <= 1.2 * errors["full"], errors
    limits = optimizer.limits
    assert (rti.q >= limits.lower).all() and (rti.q <= limits.upper).all()
    assert (np.abs(rti.qd) <= limits.velocity).all()
    plan = rti.plan
    q, qd, qdd = plan.sample(np.linspace(0.0, plan.duration, 400))
    tau = ur5.batch("rnea", q, qd, qdd)
    assert (np.abs(qd) <= limits.velocity + 1e-6).all()
    assert (np.abs(tau) <= limits.effort + 1e-6).all()


def test_a_period_of_any_length_and_the_acceleration_model(ur5):
    """A control period of 0.6 intervals, the acceleration model and a joint goal."""
    optimizer = trajectory.Optimizer(ur5, 15, "acceleration", mode="rti", effort_limit=np.inf)
    goal = Q_START + 0.3
    log = trajectory.receding_horizon(optimizer, Q_START, goal, steps=25, duration=1.0,
                                      period=0.6 / 14)
    assert log.statuses[0] == "converged" and set(log.statuses[1:]) == {"ok"}
    np.testing.assert_allclose(np.diff(log.t), 0.6 / 14)
    np.testing.assert_allclose(log.plan.q[-1], goal, atol=1e-9)
    moved = np.linalg.norm(log.q[-1] - Q_START)
    assert moved > 0.1   # (the executed state moves toward the goal)


def test_a_step_that_fails_hands_over_to_a_full_solve(ur5):
    """An unreachable goal: the linearized goal rows cannot be met, the QP fails, a full
    solve runs from the same guess, and the result carries both statuses, no exception."""
    optimizer = trajectory.Optimizer(ur5, 12, "jerk", mode="rti")
    goal = circle(ur5)
    plan = optimizer.solve(Q_START, goal(0), 1.0)
    far = ik.Position(ur5.fk(Q_START)[:3, 3] + [3.0, 0.0, 0.0])
    q, qd, qdd = (x[0] for x in plan.sample([plan.t[1]]))
    optimizer.prepare(far, 1.0, plan)
    with pytest.warns(SolveWarning):
        result = optimizer.feedback(q, qd, qdd)
    assert result.attempts[0][0] == "rti" and result.attempts[0][1] != "ok"
    assert len(result.attempts) >= 2 and not result.usable


def test_rti_arguments_are_named(ur5):
    with pytest.raises(InputError, match="'mode' of trajectory.Optimizer must be one of"):
        trajectory.Optimizer(ur5, 10, "jerk", mode="fast")
    with pytest.raises(InputError, match="mode='rti' of trajectory.Optimizer needs a fixed "
                                         "duration"):
        trajectory.Optimizer(ur5, 10, "time", mode="rti")
    full = trajectory.Optimizer(ur5, 10, "jerk")
    plan = full.solve(Q_START, Q_START + 0.1, 1.0)
    with pytest.raises(InputError, match="prepare needs mode='rti'"):
        full.prepare(Q_START, 1.0, plan)
    rti = trajectory.Optimizer(ur5, 10, "jerk", mode="rti")
    with pytest.raises(InputError, match="feedback needs a prepare first"):
        rti.feedback(Q_START)
    with pytest.raises(InputError, match="prepare needs a plan: solve once first"):
        rti.prepare(Q_START)
    with pytest.raises(InputError, match="'duration' option of trajectory.Optimizer.prepare"):
        rti.prepare(Q_START, -1.0, plan)
    rti.prepare(Q_START + 0.1, 1.0, plan)
    with pytest.raises(InputError, match="'q_start' of trajectory.Optimizer.feedback"):
        rti.feedback(np.full(6, 9.0))


def test_an_effort_cost(ur5):
    """The effort term's Hessian (second derivatives of the RNEA, convexified per step): the
    RTI loop stays usable and within every limit (the goal matrix's structure: no new build)."""
    optimizer = trajectory.Optimizer(ur5, 12, "effort", mode="rti")
    log = trajectory.receding_horizon(optimizer, Q_START, circle(ur5), steps=12, duration=1.0)
    assert log.statuses[0] == "converged" and log.statuses.count("ok") >= 9, log.statuses
    assert log.largest_violation(ur5) <= 1e-6


def test_a_collision_model(ur5):
    """Clearance rows (nonlinear path rows, condensed per step): every RTI plan stays clear of
    the sphere at every sampled instant (the obstacle test's structure: no new build)."""
    from optarm.collision import CollisionModel, Sphere

    centre = ur5.fk(Q_START)[:3, 3]
    model = CollisionModel(ur5, [Sphere(centre + [0.0, 0.0, 0.25], 0.05)])
    optimizer = trajectory.Optimizer(ur5, 12, "jerk", mode="rti", collision=model,
                                     min_distance=0.02)
    log = trajectory.receding_horizon(optimizer, Q_START, circle(ur5), steps=12, duration=1.0)
    assert log.statuses[0] == "converged" and log.statuses.count("ok") >= 9, log.statuses
    assert log.largest_violation(ur5) <= 1e-6
    for plan in log.plans:
        q = plan.sample(np.linspace(0.0, plan.duration, 60))[0]
        assert min(model.distances(x).min() for x in q) >= 0.02 - 1e-6


def test_two_optimizers_interleaved_and_a_horizon_that_shrinks(ur5):
    """Each optimizer owns its QP (two on one robot, interleaved, give the plans each gives
    alone), and a horizon that changes between steps re-steps the guess (a shrinking horizon
    still lands each plan at the goal, from the measured state)."""
    goal = circle(ur5)

    def loop(*optimizers):
        plans = [o.solve(Q_START, goal(0), 1.0) for o in optimizers]
        for k in range(1, 4):
            for o in optimizers:
                o.prepare(goal(k), 1.0)
            for i, o in enumerate(optimizers):
                q, qd, qdd = (x[0] for x in plans[i].sample([plans[i].t[1]]))
                plans[i] = o.feedback(q, qd, qdd)
        return plans

    alone = loop(trajectory.Optimizer(ur5, 12, "jerk", mode="rti"))[0]
    both = loop(trajectory.Optimizer(ur5, 12, "jerk", mode="rti"),
                trajectory.Optimizer(ur5, 12, "jerk", mode="rti", effort_limit=np.inf))
    assert alone.status == both[0].status == "ok", (alone.attempts, both[0].attempts)
    np.testing.assert_allclose(both[0].q, alone.q, rtol=0, atol=1e-9)
    shrinking = trajectory.Optimizer(ur5, 12, "jerk", mode="rti")
    plan = shrinking.solve(Q_START, goal(0), 1.0)
    for duration in (0.95, 0.9, 0.85):
        q, qd, qdd = (x[0] for x in plan.sample([0.05]))
        shrinking.prepare(goal(0), duration, shift=0.05)
        plan = shrinking.feedback(q, qd, qdd)
        assert plan.usable and plan.duration == pytest.approx(duration), plan.attempts
        np.testing.assert_allclose(plan.q[0], q, atol=1e-12)
        np.testing.assert_allclose(ur5.fk(plan.q[-1])[:3, 3], goal(0).target, atol=1e-3)
