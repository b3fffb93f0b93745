"""`trajectory.Optimizer` re-solved warm and `receding_horizon` (issue 24, items 3, 4 and 6).

Iterations are compared, never wall times (the machine is shared).
"""

from __future__ import annotations

import numpy as np
import pytest

import optarm
from optarm import ik, trajectory
from optarm.errors import InputError
from optarm.trajectory.outcome import status_of
from optarm.trajectory.rows import group_bounds
from optarm.trajectory.transcription import transcription

Q_GOAL = np.array([0.5, -0.5, 0.5, 0.2, 0.3, 0.1])


@pytest.fixture(scope="module")
def ur5():
    return optarm.load_robot("ur5")


@pytest.fixture(scope="module")
def mpc(ur5):
    return trajectory.Optimizer(ur5, 20, "jerk", effort_limit=np.inf)


def test_optimize_is_one_solve_of_an_optimizer(ur5):
    q0 = np.zeros(6)
    once = trajectory.optimize(ur5, q0, Q_GOAL, duration=1.5, cost="jerk", knots=15)
    held = trajectory.Optimizer(ur5, 15, "jerk").solve(q0, Q_GOAL, 1.5)
    assert once.converged and held.converged
    np.testing.assert_allclose(held.q, once.q, rtol=0, atol=1e-9)
    assert held.multipliers is not None and len(held.multipliers[1]) > 0


def test_each_re_solve_starts_at_the_measured_state_and_ends_at_rest(mpc):
    rng = np.random.default_rng(0)
    plan = mpc.solve(np.zeros(6), Q_GOAL, 1.0)
    for k in range(5):
        q, qd, qdd = (x[0] for x in plan.sample([0.05 + 0.01 * k]))
        qd += rng.uniform(-0.01, 0.01, 6)          # a measured state off the plan
        goal = Q_GOAL + 0.01 * (k + 1)
        plan = mpc.solve(q, goal, 1.0, start_velocity=qd, start_acceleration=qdd,
                         warm_start=plan, shift=0.05 + 0.01 * k)
        assert plan.converged, plan.attempts
        # (bounds lb = ub: fatrop holds them to its rounding, ~1e-13)
        np.testing.assert_allclose(plan.q[0], q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(plan.qd[0], qd, rtol=0, atol=1e-12)
        np.testing.assert_allclose(plan.qdd[0], qdd, rtol=0, atol=1e-12)
        np.testing.assert_allclose(plan.q[-1], goal, rtol=0, atol=1e-9)
        np.testing.assert_allclose(plan.qd[-1], 0, atol=1e-9)


def test_warm_re_solves_take_fewer_iterations_than_cold_ones(ur5, mpc):
    """A goal moving 1 cm per re-solve in Cartesian space: every warm re-solve (the last plan
    shifted, with its multipliers) takes fewer iterations than the same re-solve from the
    quintic guess."""
    target = ur5.fk(Q_GOAL)[:3, 3]
    plan = mpc.solve(np.zeros(6), ik.Position(target), 1.0)
    warm, cold = [], []
    for k in range(1, 9):
        q, qd, qdd = (x[0] for x in plan.sample([plan.t[1]]))
        goal = ik.Position(target + [0.0, 0.01 * k, 0.0])
        again = mpc.solve(q, goal, 1.0, start_velocity=qd, start_acceleration=qdd)
        plan = mpc.solve(q, goal, 1.0, start_velocity=qd, start_acceleration=qdd,
                         warm_start=plan)
        assert plan.converged and again.converged
        np.testing.assert_allclose(ur5.fk(plan.q[-1])[:3, 3], goal.target, atol=1e-6)
        warm.append(plan.iterations)
        cold.append(again.iterations)
    # each re-solve, not only their sum (measured: 4 warm against 6-7 cold, every one)
    assert all(w < c for w, c in zip(warm, cold, strict=True)), (warm, cold)


def test_the_loop_reaches_a_static_goal_and_holds_its_limits(ur5):
    optimizer = trajectory.Optimizer(ur5, 20, "jerk", acceleration_limit=4.0)
    log = trajectory.receding_horizon(optimizer, np.zeros(6), Q_GOAL, steps=60, duration=1.0)
    assert log.statuses == ["converged"] * 60
    assert len(log.q) == 61 and log.t[1] == pytest.approx(1.0 / 19)
    np.testing.assert_allclose(log.q[-1], Q_GOAL, atol=1e-4)
    np.testing.assert_allclose(log.qd[-1], 0, atol=1e-3)
    assert (np.abs(log.qd) <= optimizer.limits.velocity + 1e-9).all()
    assert (np.abs(log.qdd) <= 4.0 + 1e-9).all()
    assert (log.iterations[1:] <= log.iterations[0]).all()


def test_bad_arguments_are_named(ur5, mpc):
    plan = mpc.solve(np.zeros(6), Q_GOAL, 1.0)
    other = trajectory.Optimizer(ur5, 12, "jerk", effort_limit=np.inf)
    with pytest.raises(InputError, match="'warm_start' of trajectory.Optimizer.solve is a "
                                         "20-knot jerk motion; this optimizer solves 12-knot"):
        other.solve(np.zeros(6), Q_GOAL, 1.0, warm_start=plan)
    with pytest.raises(InputError, match="'warm_start' of .* must be a Trajectory"):
        mpc.solve(np.zeros(6), Q_GOAL, 1.0, warm_start="previous")
    with pytest.raises(InputError, match="'start_velocity' of .* exceeds the velocity limit"):
        mpc.solve(np.zeros(6), Q_GOAL, 1.0, start_velocity=np.full(6, 100.0))
    accel = trajectory.Optimizer(ur5, 12, "acceleration", effort_limit=np.inf)
    with pytest.raises(InputError, match="'start_acceleration' .* needs the jerk model"):
        accel.solve(np.zeros(6), Q_GOAL, 1.0, start_acceleration=np.zeros(6))
    with pytest.raises(InputError, match="needs a 'duration' unless the cost includes 'time'"):
        mpc.solve(np.zeros(6), Q_GOAL)
    with pytest.raises(InputError, match=r"'duration' of trajectory.Optimizer.solve must be in "
                                         r"\[0.00019, 10000\] s \(20 knots"):
        mpc.solve(np.zeros(6), Q_GOAL, 1e-12)   # (issue 32: it spoke of "a quintic")
    with pytest.raises(InputError, match="The 'shift' option of trajectory.Optimizer.solve "
                                         "must be a float >= 0"):
        mpc.solve(np.zeros(6), Q_GOAL, 1.0, warm_start=plan, shift=-1.0)
    with pytest.raises(InputError, match="'optimizer' of trajectory.receding_horizon"):
        trajectory.receding_horizon(None, np.zeros(6), Q_GOAL, steps=3, duration=1.0)
    with pytest.raises(InputError, match="'steps'"):
        trajectory.receding_horizon(mpc, np.zeros(6), Q_GOAL, steps=0, duration=1.0)


def test_statuses_come_from_the_solvers_return_status():
    assert status_of("ipopt", {"return_status": "Solve_Succeeded", "success": True}) == \
        "converged"
    assert status_of("ipopt", {"return_status": "Infeasible_Problem_Detected"}) == "infeasible"
    assert status_of("ipopt", {"return_status": "Maximum_Iterations_Exceeded"}) == "max_iter"
    assert status_of("ipopt", {"return_status": "Restoration_Failed"}) == "solver_failed"
    assert status_of("fatrop", {"return_status": 0, "success": True}) == "converged"
    assert status_of("fatrop", {"return_status": 1}) == "max_iter"
    assert status_of("fatrop", {"return_status": -1}) == "solver_failed"
    # a message that merely mentions infeasibility is not a status
    assert status_of("ipopt", {"return_status": "Infeasible? no: Internal_Error"}) == \
        "solver_failed"


def test_each_constraint_group_owns_its_rows_and_bounds(ur5):
    """The row groups of the NLP add up to its rows, equalities are the groups of zeros, and a
    jerk-model stage's bounds are its position hull, velocity hull and torque limits."""
    tr = transcription(ur5, 10, "jerk", True, None, None, False)
    limits = trajectory.Optimizer(ur5, 10, "jerk").limits
    lbg, ubg = tr.row_bounds(limits)
    assert len(lbg) == tr.nlp["g"].size1() == len(tr.equality)
    np.testing.assert_array_equal(np.array(tr.equality), (lbg == 0) & (ubg == 0))
    assert [kind for kind, _ in tr.stage_groups] == ["dynamics", "position", "velocity",
                                                     "effort"]
    assert [kind for kind, _ in tr.end_groups] == ["effort"]
    lo, hi = group_bounds("position", 12, limits)
    np.testing.assert_array_equal(lo, np.tile(ur5.lower, 2))
    np.testing.assert_array_equal(hi, np.tile(ur5.upper, 2))
    lo, hi = group_bounds("clearance", 3, limits, 0.02)
    np.testing.assert_array_equal(lo, [0.02] * 3)
    assert np.isinf(hi).all()


def test_a_first_solve_on_a_cold_cache_runs_in_the_vm_while_the_stages_compile(tmp_path,
                                                                              monkeypatch):
    """Issue 24, item 3: the first optimize on an empty cache does not wait for the compiler
    (its NLP is expanded in CasADi's virtual machine, the compiled stages build in the
    background); the next solve after the build uses them and finds the same motion."""
    from optarm.compile import wait_for_builds
    from optarm.robot.registry import URDF_DIR

    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("OPTARM_JIT", "1")
    robot = optarm.Robot.from_urdf(URDF_DIR / "ur4.urdf")   # (its own build cache)
    q0, q1 = np.array([0.1, -0.5, 0.8, 0.2]), np.array([0.6, -0.3, 0.5, 0.4])
    first = trajectory.optimize(robot, q0, q1, duration=2.0, cost="jerk", knots=12)
    tr = transcription(robot, 12, "jerk", True, None, None, False, False)
    assert first.converged
    assert tr.compiled is None and tr.expand and tr.pending is not None
    assert wait_for_builds(timeout=600, matching=tr.pending.label)   # (its own build only)
    second = trajectory.optimize(robot, q0, q1, duration=2.0, cost="jerk", knots=12)
    assert tr.compiled is not None and not tr.expand and tr.pending is None
    assert second.converged
    np.testing.assert_allclose(second.q, first.q, rtol=0, atol=1e-7)
    assert list(tmp_path.glob("trajopt_ur4_jerk_tau_*/trajopt_ur4_jerk_tau.so"))


GOALS = ("configuration", "position", "position_roll", "pose")
COSTS = {"time": {"acceleration_limit": 5.0}, "effort": {"duration": 2.0},
         "acceleration": {"duration": 2.0}, "jerk": {"duration": 2.0}}
STATUSES = {"converged", "infeasible", "max_iter", "solver_failed", "solver_error",
            "constraint_violation"}


KNOWN_FAILURES = {"ur5": [("position_roll", "jerk", "max_iter")]}


@pytest.mark.parametrize("name", ["ur4", "ur5", "panda"])
def test_every_goal_kind_and_cost_gives_a_status_never_an_exception(name):
    """Issue 24's item 2 over the matrix: ur4, ur5 and Panda, each goal kind and each cost,
    seeded random starts and goals (reachable: the fk of a random configuration): a status,
    never an exception; a converged motion meets its goal at rest within its limits."""
    import warnings

    robot = optarm.load_robot(name)
    rng = np.random.default_rng(17)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    failed = []
    for goal_kind in GOALS:
        for cost, kwargs in COSTS.items():
            q0, q1 = (lo + (hi - lo) * (0.3 + 0.4 * rng.random(robot.nq)) for _ in range(2))
            T = robot.fk(q1)
            goal = {"configuration": q1, "position": ik.Position(T[:3, 3]),
                    "position_roll": ik.PositionRoll(np.r_[T[:3, 3],
                                                           np.arctan2(T[2, 1], T[2, 2])]),
                    "pose": ik.Pose(T)}[goal_kind]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optarm.SolveWarning)
                traj = trajectory.optimize(robot, q0, goal, cost=cost, knots=8, **kwargs)
            assert traj.status in STATUSES, (goal_kind, cost, traj.status)
            if not traj.converged:
                failed.append((goal_kind, cost, traj.status))
                continue
            q, qd, _ = traj.sample(np.linspace(0, traj.duration, 141))
            assert (q >= robot.lower - 1e-6).all() and (q <= robot.upper + 1e-6).all()
            assert (np.abs(qd) <= traj.limits.velocity * (1 + 1e-6)).all()
            np.testing.assert_allclose(traj.qd[-1], 0, atol=1e-7)
            if goal_kind == "configuration":
                np.testing.assert_allclose(traj.q[-1], q1, atol=1e-7)
            else:
                reached = robot.fk(traj.q[-1])
                np.testing.assert_allclose(reached[:3, 3], T[:3, 3], atol=1e-6)
                if goal_kind == "pose":
                    np.testing.assert_allclose(reached[:3, :3], T[:3, :3], atol=1e-6)
    # the one case of the 48 that does not converge, by name (was "at least 14 of 16"): the
    # UR5's roll goal under the jerk cost at 8 knots runs out of iterations from this start
    assert failed == KNOWN_FAILURES.get(name, []), failed


def test_warm_starts_of_another_shape_and_odd_shifts_are_named(ur5, mpc):
    """(Review findings: a warm start of another robot raised NumPy's ValueError, a huge shift
    an OverflowError, and a shift without a warm start was ignored.)"""
    plan = mpc.solve(np.zeros(6), Q_GOAL, 1.0)
    ur4 = optarm.load_robot("ur4")
    other = trajectory.Optimizer(ur4, 20, "jerk", effort_limit=np.inf)
    with pytest.raises(InputError, match="'warm_start' of .* is a motion of 6 joints; this "
                                         "optimizer moves 4"):
        other.solve(np.zeros(4), np.full(4, 0.3), 1.0, warm_start=plan)
    with pytest.raises(InputError, match="moves 4 \\(ur4's\\): another robot's plan"):
        other.solve(np.zeros(4), ik.Position([0.3, 0.1, 0.4]), 1.0, warm_start=plan)
    far = mpc.solve(np.zeros(6), Q_GOAL, 1.0, warm_start=plan, shift=1e300)
    assert far.converged   # (the last knot held: a guess at rest at the goal)
    with pytest.raises(InputError, match="'shift' of .* applies to a warm_start"):
        mpc.solve(np.zeros(6), Q_GOAL, 1.0, shift=0.1)
