"""Joint-limit-constrained IK (NLP and QP): within the limits whatever happens."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import cached_robot

import optarm
from optarm import ik
from optarm.ik.limits import LIMIT_TOLERANCE, Box
from optarm.ik.options import QP_RESTARTS
from optarm.ik.solvers.nlp import SOLVERS as NLP_SOLVERS
from optarm.ik.solvers.qp import available_solvers
from optarm.robot import random_configuration

TARGET = [-0.5, -0.2, 0.5, np.pi / 3]
OUTSIDE = [-1.0, -0.2, 0.5, np.pi / 3]
Q0 = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0])
Q_MAX = np.array([2 * np.pi, 0.5, 2 * np.pi, 2 * np.pi])  # the lab's end-stops (section 3.7)
LAB_LIMITS = (-Q_MAX, Q_MAX)
METHODS = [("nlp", s) for s in sorted(NLP_SOLVERS)] + [("qp", s) for s in available_solvers()]


def _solve(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        return ik.solve(*args, **kwargs)


def _violation(q, lower, upper):
    return float(np.max(np.maximum(lower - q, 0) + np.maximum(q - upper, 0)))


def _random_within(rng, lower, upper, n):
    return random_configuration(rng, lower, upper, size=n)


def test_every_solver_is_one_of_the_qpsolvers_shipped_in_the_extra():
    assert {"proxqp", "daqp", "osqp", "quadprog"} <= set(available_solvers())


@pytest.mark.parametrize("method, solver", METHODS)
def test_each_solver_solves_the_lab_target_within_the_end_stops(method, solver):
    robot = cached_robot("ur4")
    res = _solve(robot, ik.PositionRoll(TARGET), Q0, method=method, solver=solver,
                 limits=LAB_LIMITS)
    assert res.converged, (res.status, res.error)
    assert _violation(res.q, *LAB_LIMITS) <= LIMIT_TOLERANCE
    T = robot.fk(res.q)
    assert np.abs(T[:3, 3] - TARGET[:3]).max() < 1e-5


def test_unconstrained_solution_violates_the_end_stop_and_constrained_ones_do_not():
    """From the elbow-down guess Gauss-Newton (even wrapped) puts the shoulder beyond 0.5 rad;
    NLP and QP find the feasible solution."""
    robot = cached_robot("ur4")
    task = ik.PositionRoll(TARGET)
    guess = [-0.5, 1.0, -0.8, -np.pi]
    gn = ik.solve(robot, task, guess, line_search=True, wrap=True)
    assert gn.converged and _violation(gn.q, *LAB_LIMITS) > 0.1
    for method in ("nlp", "qp"):
        res = _solve(robot, task, np.clip(guess, *LAB_LIMITS), method=method, limits=LAB_LIMITS)
        assert res.converged and _violation(res.q, *LAB_LIMITS) <= LIMIT_TOLERANCE


@pytest.mark.parametrize("name, limits", [("ur4", LAB_LIMITS), ("ur5", None), ("panda", None)])
def test_random_reachable_targets_solved_within_limits(name, limits):
    robot = cached_robot(name)
    lower, upper = LAB_LIMITS if limits else (robot.lower, robot.upper)
    rng = np.random.default_rng(21)
    n = 20
    gn_violations = 0
    for method in ("nlp", "qp"):
        solved = 0
        for q_true in _random_within(rng, lower, upper, n):
            T = robot.fk(q_true)
            task = (ik.PositionRoll(np.r_[T[:3, 3], optarm.rpy_from_matrix(T[:3, :3])[0]])
                    if robot.nq == 4 else ik.Pose(T))
            res = _solve(robot, task, robot.mid_limits, method=method, limits=limits,
                         restarts=20)
            assert _violation(res.q, lower, upper) <= LIMIT_TOLERANCE  # whatever happens
            solved += res.converged
            if method == "nlp":
                gn = _solve(robot, task, robot.mid_limits, line_search=True, wrap=True)
                gn_violations += _violation(gn.q, lower, upper) > LIMIT_TOLERANCE
        assert solved >= n - 1, (method, solved)
    if name in ("ur4", "panda"):  # tight limits: the unconstrained solver leaves them
        assert gn_violations > 0


def test_nlp_and_qp_agree_where_the_solution_is_unique():
    robot = cached_robot("ur5")
    q_p = np.array([0.0, -np.pi / 2, np.pi / 2, 0.0, 0.0, 0.0])
    posture = ik.Posture(q_p, weight=0.1)  # strictly convex near the solution: unique
    task = ik.Position([0.4, -0.2, 0.5])
    a = _solve(robot, task, q_p, method="nlp", posture=posture, error_tol=0.05, tol=1e-9)
    b = _solve(robot, task, q_p, method="qp", posture=posture, error_tol=0.05, tol=1e-9)
    c = _solve(robot, task, q_p, posture=posture, error_tol=0.05, tol=1e-9)
    assert a.converged and b.converged
    assert np.abs(a.q - b.q).max() < 1e-5 and np.abs(a.q - c.q).max() < 1e-5


@pytest.mark.parametrize("method", ["nlp", "qp"])
def test_unreachable_target_returns_closest_point_inside_limits(method):
    robot = cached_robot("ur4")
    with pytest.warns(ik.IKWarning, match="did not converge"):
        res = ik.solve(robot, ik.PositionRoll(OUTSIDE), Q0, method=method, limits=LAB_LIMITS)
    assert not res.converged and res.status in ("local_minimum", "max_iter")
    assert _violation(res.q, *LAB_LIMITS) <= LIMIT_TOLERANCE
    assert 0.2 < res.error < 0.25  # the least error, as the damped Gauss-Newton finds it
    assert res.restarts == {"nlp": ik.RESTARTS, "qp": QP_RESTARTS}[method]  # all of them


def test_restarts_are_used_and_reported():
    robot = cached_robot("panda")
    rng = np.random.default_rng(5)
    used = []
    for q_true in _random_within(rng, robot.lower, robot.upper, 15):
        res = _solve(robot, ik.Pose(robot.fk(q_true)), robot.mid_limits, method="qp",
                     restarts=30, seed=1)
        used.append(res.restarts)
        assert res.converged
    assert max(used) > 0 and min(used) == 0
    again = _solve(robot, ik.Pose(robot.fk(q_true)), robot.mid_limits, method="qp",
                   restarts=30, seed=1)
    assert np.array_equal(again.q, res.q)  # seeded: reproducible


def test_time_budget_stops_restarting():
    robot = cached_robot("ur4")
    res = _solve(robot, ik.PositionRoll(OUTSIDE), Q0, method="nlp", limits=LAB_LIMITS,
                 restarts=10_000, time_budget=0.05)
    # stopped by the budget, not by the restart count: it spent at least the budget (no bound
    # on wall time is asserted: the machine may be saturated)
    assert res.restarts < 10_000 and res.solve_time >= 0.05 and not res.converged


def test_guess_outside_the_limits_is_clipped_with_a_warning():
    robot = cached_robot("ur4")
    message = r"'shoulder_lift_joint' \(1 not in \[-0.5, 0.5\]\); it was clipped"
    with pytest.warns(ik.IKWarning, match=message):
        res = ik.solve(robot, ik.PositionRoll(TARGET), [0.0, 1.0, 0.0, 0.0], method="qp",
                       limits=LAB_LIMITS)
    assert _violation(res.q, *LAB_LIMITS) <= LIMIT_TOLERANCE


def test_periodic_joints_are_moved_by_whole_turns_into_range():
    robot = cached_robot("ur4")
    box = Box.of(robot, *LAB_LIMITS)
    assert box.periodic.tolist() == [True, False, True, True]
    q = np.array([7.0, 0.2, -13.0, 0.3])
    out = box.into_range(q)
    assert out[1] == 0.2 and out[3] == 0.3
    assert out[2] == pytest.approx(-13.0 + 4 * np.pi)  # two turns to reach [-2π, 2π]
    assert out[0] == pytest.approx(7.0 - 2 * np.pi)
    ur5 = cached_robot("ur5")
    tight = Box.of(ur5, ur5.lower, ur5.upper)  # ±3.14159265: a full turn but for 7e-9
    assert tight.periodic.all()
    edge = tight.into_range(np.full(6, np.pi))
    assert (edge <= ur5.upper).all() and (edge >= ur5.lower).all()
    assert np.abs(optarm.wrap_angles(edge - np.pi)).max() < 1e-8  # the same angle, in range


def test_constrained_error_paths():
    robot = cached_robot("ur4")
    task = ik.PositionRoll(TARGET)
    with pytest.raises(optarm.InputError, match=r"needs lower of shape \(4,\). Got shape \(3,\)"):
        ik.solve(robot, task, Q0, method="nlp", limits=(np.zeros(3), np.ones(4)))
    message = "lower > upper for joint 'elbow_joint': lower 1, upper -1"
    with pytest.raises(optarm.InputError, match=message):
        ik.solve(robot, task, Q0, method="qp", limits=([-1, -1, 1, -1], [1, 1, -1, 1]))
    with pytest.raises(optarm.InputError, match="must be a pair"):
        ik.solve(robot, task, Q0, method="qp", limits=3)
    message = "Unknown NLP solver 'snopt'. Available: 'fatrop', 'ipopt', 'sqpmethod'"
    with pytest.raises(optarm.SolverNotFound, match=message):
        ik.solve(robot, task, Q0, method="nlp", solver="snopt", limits=LAB_LIMITS)
    message = "Unknown QP solver 'gurobi'. Available: 'box', "   # then what qpsolvers has here
    with pytest.raises(optarm.SolverNotFound, match=message) as caught:
        ik.solve(robot, task, Q0, method="qp", solver="gurobi", limits=LAB_LIMITS)
    assert "'daqp'" in str(caught.value)
    message = r"'restarts' option of ik.solve must be an integer in \[0, "
    with pytest.raises(optarm.InputError, match=message):
        ik.solve(robot, task, Q0, method="qp", restarts=-1)
    with pytest.raises(optarm.InputError, match="do not apply to method 'gauss-newton'"):
        ik.solve(robot, task, Q0, restarts=3)


@pytest.mark.parametrize("method", ["qp", "nlp"])
def test_the_budget_is_the_solves_not_the_first_calls_preparation(method, monkeypatch):
    # a first solve of a new problem prepares its evaluators (here in Python: OPTARM_JIT=0,
    # or CasADi's NLP), which can take longer than a small budget; the budget starts after
    # that, so the first attempt is made (it used to stop at iteration 0, "max_iter")
    monkeypatch.setenv("OPTARM_JIT", "0")
    robot = optarm.load_robot("ur5")   # (a fresh one: nothing of it prepared yet)
    q_true = robot.mid_limits + 0.3
    tasks = [ik.Position(robot.fk(q_true)[:3, 3]), ik.Posture(robot.mid_limits, 1e-3)]
    res = _solve(robot, tasks, robot.mid_limits, method=method, time_budget=1e-3, restarts=0,
                 constraints=[ik.Axis(None, [0, 0, 1], robot.fk(q_true)[:3, 2],
                                      tolerance=0.2)])
    assert res.iterations >= 1, res   # (then the budget may stop it: "budget plus one step")


def test_a_solver_that_refuses_the_problem_gives_a_status():
    """fatrop takes no more equality rows than the joints that move: a pose constraint on the
    4-joint ur4 under solver='fatrop' ends 'solver_failed', never an exception (a longer
    fuzzing run found the raw RuntimeError)."""
    robot = cached_robot("ur4")
    T = robot.fk(np.full(4, 0.2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = ik.solve(robot, ik.Position(T[:3, 3]), np.zeros(4), method="nlp",
                          constraints=[ik.Pose(T)], solver="fatrop")
    assert result.status == "solver_failed" and not result.converged
