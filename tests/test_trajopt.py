"""trajectory.optimize and trajectory.retime, checked against ruckig, Pinocchio and toppra."""

import numpy as np
import pinocchio as pin
import pytest
import ruckig

from optarm import InputError, SolveWarning, ik, load_robot, trajectory
from optarm.trajectory.limits import trajectory_limits
from optarm.trajectory.retime import path_constraints, path_spline, topp_passes
from optarm.trajectory.transcription import transcription


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def inner(robot, rng, margin=0.3):
    """A random configuration well inside the limits (finite ranges only)."""
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return lo + (hi - lo) * (margin + (1 - 2 * margin) * rng.random(robot.nq))


def ruckig_duration(q0, q1, v, a):
    n = len(q0)
    inp = ruckig.InputParameter(n)
    inp.current_position, inp.target_position = q0, q1
    inp.max_velocity, inp.max_acceleration = v, a
    inp.max_jerk = [float("inf")] * n
    out = ruckig.Trajectory(n)
    assert ruckig.Ruckig(n).calculate(inp, out) == ruckig.Result.Working
    return out.duration


def pin_rnea(robot, q, qd, qdd):
    model, data = robot.pinocchio_model, robot.pinocchio_model.createData()
    return np.array([pin.rnea(model, data, robot.pinocchio_configuration(a), b, c)
                     for a, b, c in zip(q, qd, qdd, strict=True)])


def dense(traj, per_interval=20):
    return traj.sample(np.linspace(0, traj.duration, per_interval * (len(traj.t) - 1) + 1))


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_minimum_time_with_kinematic_limits_matches_ruckig_and_is_never_shorter(name, request):
    robot = request.getfixturevalue(name)
    rng = np.random.default_rng(11)
    for _ in range(3):
        q0, q1 = inner(robot, rng), inner(robot, rng)
        a = rng.uniform(2.0, 8.0, robot.nq)
        traj = trajectory.optimize(robot, q0, q1, acceleration_limit=a, effort_limit=np.inf)
        assert traj.converged, traj.status
        reference = ruckig_duration(q0, q1, robot.velocity_limit, a)
        assert 0.999 <= traj.duration / reference <= 1.03, (traj.duration, reference)
        q, qd, qdd = dense(traj)
        assert (np.abs(qd) <= robot.velocity_limit + 1e-6).all()
        assert (np.abs(qdd) <= a + 1e-6).all()
        assert (q >= robot.lower - 1e-6).all() and (q <= robot.upper + 1e-6).all()
        np.testing.assert_allclose(traj.q[[0, -1]], [q0, q1], atol=1e-9)
        np.testing.assert_allclose(traj.qd[[0, -1]], 0, atol=1e-9)


def test_jerk_limits_hold_between_knots_and_the_motion_is_continuous(ur5):
    rng = np.random.default_rng(3)
    q0, q1 = inner(ur5, rng), inner(ur5, rng)
    traj = trajectory.optimize(ur5, q0, q1, acceleration_limit=6.0, jerk_limit=40.0,
                               effort_limit=np.inf)
    assert traj.converged and traj.model == "jerk"
    t = np.linspace(0, traj.duration, 2001)
    q, qd, qdd = traj.sample(t)
    assert (np.abs(qd) <= ur5.velocity_limit + 1e-6).all()
    assert (np.abs(qdd) <= 6.0 + 1e-6).all()
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
    assert (np.abs(jerk) <= 40.0 * (1 + 1e-3)).all()
    # the sampled motion is the integral of itself: q̇ and q̈ are q's derivatives
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[1:-1], qd[1:-1], atol=2e-3)
    np.testing.assert_allclose(traj.qdd[[0, -1]], 0, atol=1e-9)


@pytest.mark.parametrize("cost, kwargs", [("time", {"acceleration_limit": 6.0}),
                                          ("jerk", {"duration": 2.5})])
def test_torques_are_pinocchios_and_within_the_limits(ur5, cost, kwargs):
    rng = np.random.default_rng(5)
    q0, q1 = inner(ur5, rng), inner(ur5, rng)
    free = trajectory.optimize(ur5, q0, q1, cost=cost, effort_limit=np.inf, **kwargs)
    holding = np.maximum(np.abs(ur5.gravity(q0)), np.abs(ur5.gravity(q1)))
    share = 0.7 if cost == "time" else 0.9   # a fixed duration leaves less room
    effort = np.maximum(share * np.abs(free.tau).max(axis=0), 1.1 * holding + 0.05)
    traj = trajectory.optimize(ur5, q0, q1, cost=cost, effort_limit=effort, **kwargs)
    assert traj.converged, traj.status
    reference = pin_rnea(ur5, traj.q, traj.qd, traj.qdd)
    np.testing.assert_allclose(traj.tau, reference, atol=1e-8)
    assert (np.abs(reference) <= effort + 1e-6).all()
    q, qd, qdd = dense(traj)
    assert (np.abs(pin_rnea(ur5, q, qd, qdd)) <= 1.01 * effort).all()
    if cost == "time":   # a binding torque limit lengthens the motion
        assert (np.abs(free.tau).max(axis=0) > effort).any()
        assert traj.duration > free.duration * 1.01
        assert np.isclose(np.abs(traj.tau) / effort, 1.0, atol=1e-4).any()


def test_a_pose_goal_is_met_at_rest_in_the_fixed_duration_within_the_limits(ur5):
    rng = np.random.default_rng(8)
    q0 = inner(ur5, rng)
    target = ur5.fk(inner(ur5, rng))
    traj = trajectory.optimize(ur5, q0, ik.Pose(target), duration=3.0, cost="jerk")
    assert traj.converged, traj.status
    np.testing.assert_allclose(ur5.fk(traj.q[-1]), target, atol=1e-6)
    assert traj.duration == pytest.approx(3.0)
    np.testing.assert_allclose(traj.qd[-1], 0, atol=1e-9)
    q, _, _ = dense(traj)
    assert (q >= ur5.lower - 1e-9).all() and (q <= ur5.upper + 1e-9).all()


def test_fatrop_and_ipopt_agree_and_the_nlp_is_built_once(ur5):
    rng = np.random.default_rng(9)
    for _ in range(2):
        q0, q1 = inner(ur5, rng), inner(ur5, rng)
        costs = {}
        for solver in ("fatrop", "ipopt"):
            traj = trajectory.optimize(ur5, q0, q1, duration=2.0, cost="acceleration",
                                       effort_limit=np.inf, solver=solver)
            assert traj.converged and [a[0] for a in traj.attempts] == [solver]
            costs[solver] = traj.cost
        assert costs["fatrop"] == pytest.approx(costs["ipopt"], rel=1e-6)
    built = transcription(ur5, 50, "acceleration", False, None, None, False)   # (fixed time)
    assert transcription(ur5, 50, "acceleration", False, None, None, False) is built
    assert {key[0] for key in built.solvers} == {"fatrop", "ipopt"}


def test_torque_limits_below_gravity_fail_with_a_status_not_an_exception(ur5):
    q = np.zeros(6)
    q[1] = -0.3
    weak = 0.1 * np.abs(ur5.gravity(q)).max() * np.ones(6)
    with pytest.warns(SolveWarning):
        traj = trajectory.optimize(ur5, q, q + 0.2, effort_limit=weak, acceleration_limit=5.0)
    assert not traj.converged and traj.status == "infeasible"


def test_bad_arguments_name_themselves(ur5):
    q = np.zeros(6)
    cases = [dict(knots=2), dict(solver="snopt"), dict(cost="speed"), dict(cost="time",
             duration=1.0), dict(cost="jerk"), dict(velocity_limit=-1.0),
             dict(acceleration_limit=[1.0, 2.0]), dict(effort_limit=np.nan),
             dict(duration=-1.0, cost="jerk"), dict(cost={"time": -1})]
    for kwargs in cases:
        with pytest.raises(InputError):
            trajectory.optimize(ur5, q, q + 0.1, **kwargs)
    with pytest.raises(InputError, match="goal"):
        trajectory.optimize(ur5, q, np.full(6, 10.0))
    with pytest.raises(InputError, match="q_start"):
        trajectory.optimize(ur5, np.full(6, 10.0), q)


# -- retime ---------------------------------------------------------------------------------

def toppra_duration(robot, waypoints, v, a, effort, grid, scheme="Collocation"):
    import toppra as ta  # the test extra
    constraint, algorithm = ta.constraint, ta.algorithm
    ta.setup_logging("ERROR")
    path = ta.SplineInterpolator(np.linspace(0, 1, len(waypoints)), waypoints)
    scheme = getattr(constraint.DiscretizationType, scheme)
    rows = [constraint.JointVelocityConstraint(np.vstack([-v, v]).T),
            constraint.JointAccelerationConstraint(np.vstack([-a, a]).T, scheme)]
    if effort is not None:
        model, data = robot.pinocchio_model, robot.pinocchio_model.createData()
        rows.append(constraint.JointTorqueConstraint(
            lambda q, qd, qdd: pin.rnea(model, data, q, qd, qdd), np.vstack([-effort, effort]).T,
            np.zeros(robot.nq), scheme))
    instance = algorithm.TOPPRA(rows, path, gridpoints=np.linspace(0, 1, grid + 1),
                                parametrizer="ParametrizeConstAccel")
    return instance.compute_trajectory().duration


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_retime_matches_toppra_and_stays_on_the_path(name, request):
    robot = request.getfixturevalue(name)
    rng = np.random.default_rng(21)
    waypoints = np.array([inner(robot, rng) for _ in range(5)])
    a = np.full(robot.nq, 6.0)
    loose = trajectory.retime(robot, waypoints, acceleration_limit=a, discretization="collocation")
    assert loose.converged
    assert loose.duration == pytest.approx(
        toppra_duration(robot, waypoints, robot.velocity_limit, a, None, 200), rel=0.01)
    # torque limits that bind: the motion gets longer, toppra agrees
    holding = np.abs(robot.batch("gravity", loose.q)).max(axis=0)  # moving slowly needs this
    effort = np.maximum(0.8 * np.abs(loose.tau).max(axis=0), 1.05 * holding + 0.01)
    tight = trajectory.retime(robot, waypoints, acceleration_limit=a, effort_limit=effort,
                              discretization="collocation")
    assert tight.converged and tight.duration > loose.duration
    assert tight.duration == pytest.approx(
        toppra_duration(robot, waypoints, robot.velocity_limit, a, effort, 200), rel=0.01)
    assert (np.abs(tight.tau) <= effort * (1 + 1e-9)).all()
    np.testing.assert_allclose(tight.tau, pin_rnea(robot, tight.q, tight.qd, tight.qdd),
                               atol=1e-8)
    t = np.linspace(0, tight.duration, 1000)
    q, qd, _ = tight.sample(t)
    on_path = path_spline(waypoints)(np.linspace(0, 1, 20001))
    spacing = np.linalg.norm(np.diff(on_path, axis=0), axis=1).max()
    gaps = np.sqrt(((q[:, None, :] - on_path[None, :, :]) ** 2).sum(-1)).min(axis=1)
    assert gaps.max() <= spacing  # every sample is on the path, within the points' spacing
    assert (np.diff(tight.s) > 0).all() and (tight.sd >= 0).all()
    np.testing.assert_allclose(tight.sample([0.0, tight.duration])[0], waypoints[[0, -1]],
                               atol=1e-12)
    # limits are imposed at the grid points (collocation, as toppra's default for torques)
    assert (np.abs(tight.qd) <= robot.velocity_limit * (1 + 1e-9)).all()
    assert (np.abs(tight.qdd) <= a * (1 + 1e-9)).all()
    assert (np.abs(qd) <= robot.velocity_limit * 1.02).all()


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_retime_holds_every_limit_on_the_represented_motion(name, request):
    """Dense resampling of `timed.sample` within 1e-3 of every velocity, acceleration and
    torque limit on seeded random paths of 3–8 waypoints, some doubling back on themselves
    (collocation: 1.3–3.8x on such paths); the duration within 1 % of toppra's own
    interpolation scheme on the same limits and first grid."""
    robot = request.getfixturevalue(name)
    rng = np.random.default_rng(8)
    for case in range(5):
        waypoints = np.array([inner(robot, rng) for _ in range(int(rng.integers(3, 9)))])
        if case >= 3:   # there and back again
            waypoints = np.array([waypoints[0], waypoints[1], waypoints[0], waypoints[1]])
        a = rng.uniform(3.0, 8.0, robot.nq)
        holding = np.abs(robot.batch("gravity", path_spline(waypoints)(
            np.linspace(0, 1, 201)))).max(axis=0)
        effort = np.minimum(robot.effort_limit, np.maximum(1.05 * holding + 0.5,
                                                           0.6 * robot.effort_limit))
        timed = trajectory.retime(robot, waypoints, acceleration_limit=a, effort_limit=effort)
        assert timed.converged, case
        t = np.linspace(0, timed.duration, 20001)
        q, qd, qdd = timed.sample(t)
        tau = robot.batch("rnea", q, qd, qdd)
        assert (np.abs(qd) <= robot.velocity_limit * (1 + 1e-3)).all(), case
        assert (np.abs(qdd) <= a * (1 + 1e-3)).all(), case
        assert (np.abs(tau) <= effort * (1 + 1e-3)).all(), case
        if case < 3:
            assert timed.duration == pytest.approx(toppra_duration(
                robot, waypoints, robot.velocity_limit, a, effort, 200, "Interpolation"),
                rel=0.01)


def test_the_compiled_passes_equal_the_python_transcription(ur5):
    rng = np.random.default_rng(4)
    waypoints = np.array([inner(ur5, rng) for _ in range(4)])
    s = np.linspace(0, 1, 81)
    spline = path_spline(waypoints)
    limits = trajectory_limits(ur5, "test", acceleration_limit=5.0,
                               effort_limit=0.5 * ur5.effort_limit)
    rows = path_constraints(ur5, spline(s), spline(s, 1), spline(s, 2), limits)
    native = topp_passes(np.diff(s), *rows, native=True)
    python = topp_passes(np.diff(s), *rows, native=False)
    for a, b in zip(native, python, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_retime_reports_a_path_it_cannot_time(ur5):
    q = np.zeros(6)
    q[1] = -0.5
    waypoints = np.array([q, q + 0.3])
    with pytest.warns(SolveWarning):
        timed = trajectory.retime(ur5, waypoints, acceleration_limit=5.0, effort_limit=1.0)
    assert timed.status == "infeasible" and not timed.converged
    for bad in (dict(grid=0), dict(grid=1), dict(velocity_limit=np.inf),
                dict(acceleration_limit="x")):
        with pytest.raises(InputError):
            trajectory.retime(ur5, waypoints, **bad)
    with pytest.raises(InputError, match="waypoints"):
        trajectory.retime(ur5, waypoints[:1])
    with pytest.raises(InputError, match="do not move"):
        trajectory.retime(ur5, np.array([q, q, q]))
    # a point where the path stands still (q' = q'' = 0) still needs its holding torque
    rows = path_constraints(ur5, q[None], 0 * q[None], 0 * q[None],
                            trajectory_limits(ur5, "test", effort_limit=1.0))
    two_points = [np.repeat(r, 2, axis=0) for r in rows]
    for native in (True, False):
        assert topp_passes(np.ones(1), *two_points, native=native) == 0   # infeasible at 0


# -- problem kinds ----------------------------------------------------------------------------

def test_trajopt_and_retime_problems_run_plot_and_animate(tmp_path):
    from pathlib import Path

    from optarm.errors import ProblemError
    from optarm.experiments import load_problem, plot_outcome, run_problem, scene_of

    folder = Path(__file__).parents[1] / "problems"
    problems = sorted(folder.glob("trajopt_*.toml")) + sorted(folder.glob("retime_*.toml"))
    kinds = set()
    for path in problems:
        problem = load_problem(path)
        if problem.kind not in ("trajopt", "retime"):
            continue
        kinds.add(problem.kind)
        outcome = run_problem(problem)
        assert outcome.passed, (path.name, outcome.checks)
        assert plot_outcome(outcome, tmp_path / f"{path.stem}.png").stat().st_size > 10_000
        scene = scene_of(outcome)
        assert len(scene.commands) > 2   # the robot, the path and the animation
    assert kinds == {"trajopt", "retime"}
    bad = tmp_path / "bad.toml"
    bad.write_text('[problem]\nrobot = "ur5"\nkind = "retime"\n[retime]\nwaypoints = [[0, 1]]\n')
    with pytest.raises(ProblemError, match="waypoints"):
        run_problem(load_problem(bad))
    bad.write_text('[problem]\nrobot = "ur5"\nkind = "trajopt"\n[trajopt]\n'
                   'q_start = [0, 0, 0, 0, 0, 0]\ngoal = [0, 0, 0, 0, 0, 0.5]\ncost = "speed"\n')
    with pytest.raises(ProblemError, match="cost"):
        run_problem(load_problem(bad))


@pytest.mark.parametrize("cost", ["effort", "jerk", "acceleration"])
def test_a_pose_goal_on_a_four_joint_arm_ends_at_its_ik_and_converges_on_fatrop(cost):
    """6 goal rows, 4 joints: the pose's solutions are isolated, the IK's is the end state (a
    joint goal). As 6 equalities of the last knot they were linearly dependent: IPOPT stopped
    with "search direction too small" (issue 34's case, effort cost, below) and fatrop did not
    take them."""
    robot = load_robot("ur4")
    T = robot.fk(robot.mid_limits - 0.3)
    traj = trajectory.optimize(robot, robot.mid_limits + 0.2, ik.Pose(T), duration=2.0,
                               cost=cost, knots=30)
    assert traj.converged and traj.solver == "fatrop", traj.attempts
    np.testing.assert_allclose(robot.fk(traj.q[-1]), T, rtol=0, atol=1e-8)
    np.testing.assert_allclose(traj.qd[-1], 0, atol=1e-9)
    q0 = np.array([0.1, -0.5, 0.8, 0.2])
    T = robot.fk(np.array([0.6, -0.3, 0.5, 0.4]))
    traj = trajectory.optimize(robot, q0, ik.Pose(T), duration=2.0, cost=cost)
    assert traj.converged and traj.solver == "fatrop", traj.attempts
    np.testing.assert_allclose(robot.fk(traj.q[-1]), T, rtol=0, atol=1e-8)


def test_an_unreachable_pose_goal_on_a_four_joint_arm_goes_to_ipopt_and_fails_honestly():
    """The IK finds no end state: the 6 rows stay equalities of the last knot, which fatrop does
    not take (IPOPT by design, said in the attempts); the motion does not converge."""
    robot = load_robot("ur4")
    T = robot.fk(np.array([0.6, -0.3, 0.5, 0.4]))
    T[:3, 3] = [3.0, 0.0, 0.5]   # out of reach
    with pytest.warns(SolveWarning, match="did not converge"):
        traj = trajectory.optimize(robot, np.array([0.1, -0.5, 0.8, 0.2]), ik.Pose(T),
                                   duration=2.0, cost="jerk")
    assert not traj.converged and traj.solver == "ipopt"
    assert traj.attempts[0][:2] == ("fatrop", "not_applicable")


def test_a_solver_that_raises_is_a_status_and_the_fallback_runs(ur5, monkeypatch):
    from optarm.trajectory.transcription import Transcription

    original = Transcription.solver

    def solver(self, name, options):
        if name != "fatrop":
            return original(self, name, options)

        def raising(**_):
            raise RuntimeError("Assertion failed: a solver's own failure")
        raising.stats = dict
        return raising
    monkeypatch.setattr(Transcription, "solver", solver)
    rng = np.random.default_rng(5)
    q0, q1 = inner(ur5, rng), inner(ur5, rng)
    traj = trajectory.optimize(ur5, q0, q1, duration=2.0, cost="jerk", effort_limit=np.inf)
    assert [a[:2] for a in traj.attempts] == [("fatrop", "solver_error"),
                                              ("ipopt", "converged")]
    assert traj.converged
    with pytest.warns(SolveWarning, match="fatrop: solver_error"):
        failed = trajectory.optimize(ur5, q0, q1, duration=2.0, cost="jerk",
                                     effort_limit=np.inf, fallback=False)
    assert failed.status == "solver_error" and not failed.converged


def test_the_limited_profiles_plot_shows_every_panel_against_its_limits(ur5, tmp_path,
                                                                       monkeypatch):
    """Torque limits of 28 and 150 N·m on one panel: each joint over its own limit, so every
    line spans its panel (before: the small ones were flat next to the large)."""
    from optarm import plots

    traj = trajectory.optimize(ur5, ur5.mid_limits, ur5.mid_limits + 0.5, duration=2.0,
                               cost="jerk")
    figures = []
    monkeypatch.setattr(plots, "save", lambda fig, path: figures.append(fig) or path)
    plots.limited_profiles(traj.t, traj.q, traj.qd, traj.qdd, traj.tau, traj.limits,
                           tmp_path / "p.png")
    (fig,) = figures
    axes = fig.axes
    assert [ax.get_ylabel() for ax in axes] == ["q [rad]", "q̇ / its limit", "q̈ [rad/s²]",
                                                "τ / its limit"]
    torque = axes[3]
    assert torque.get_ylim()[0] >= -1.2 and torque.get_ylim()[1] <= 1.2   # the limits frame it
    ratios = np.array([line.get_ydata() for line in torque.get_lines()[::3]])   # (joint lines)
    assert np.abs(ratios).max() <= 1 + 1e-6
    assert (np.abs(traj.tau) / traj.limits.effort).max() == pytest.approx(
        np.abs(ratios).max(), rel=1e-9)


def _overlapping_labels(fig) -> list[str]:
    """Pairs of visible tick labels (on one axis, or on stacked panels) whose boxes overlap."""
    from itertools import combinations

    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    found, everything = [], []
    for i, ax in enumerate(fig.axes):
        for which, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            lo, hi = sorted(axis.get_view_interval())
            span = 1e-9 * max(1.0, hi - lo)
            boxes = [(tick.label1.get_text(), tick.label1.get_window_extent(renderer))
                     for tick in axis.get_major_ticks()
                     if lo - span <= tick.get_loc() <= hi + span and tick.label1.get_visible()
                     and tick.label1.get_text()]   # (the ones drawn: inside the view)
            found += [f"panel {i} {which}: {a!r} and {b!r}"
                      for (a, box_a), (b, box_b) in combinations(boxes, 2) if box_a.overlaps(box_b)]
            everything += [(i, text, box) for text, box in boxes]
    found += [f"panels {i} and {j}: {a!r} and {b!r}"
              for (i, a, box_a), (j, b, box_b) in combinations(everything, 2)
              if i != j and box_a.overlaps(box_b)]
    return found


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_trajectory_plots_have_no_overlapping_tick_labels(name, request, tmp_path, monkeypatch):
    """Issue 24, item 7: the limited profiles (torque panel normalised by the limits) and the
    joint trajectories, drawn, with no two tick labels on top of each other."""
    from optarm import plots

    robot = request.getfixturevalue(name)
    traj = trajectory.optimize(robot, robot.mid_limits, robot.mid_limits + 0.4, duration=2.0,
                               cost="jerk")
    figures = []   # as saved (laid out and written), kept open
    monkeypatch.setattr(plots.pyplot(), "close", figures.append)
    plots.limited_profiles(traj.t, traj.q, traj.qd, traj.qdd, traj.tau, traj.limits,
                           tmp_path / "p.png", names=robot.joint_names)
    plots.joint_trajectories(traj.t, traj.q, traj.qd, traj.qdd, tmp_path / "j.png",
                             names=robot.joint_names)
    assert len(figures) == 2
    for fig in figures:
        assert _overlapping_labels(fig) == []
    # the check finds overlaps where there are: 40 ticks on a 2-inch axis
    cramped, ax = plots.pyplot().subplots(figsize=(2, 2))
    ax.plot(np.arange(40.0) * 1000.0)
    ax.set_xticks(np.arange(40.0))
    assert _overlapping_labels(cramped)


def test_auto_gives_fatrop_up_to_its_knot_limit_and_ipopt_above_which_solves_a_long_plan():
    # CasADi's fatrop interface prepares in time quadratic in the knots (FATROP_KNOTS): above
    # it "auto" is IPOPT, whose preparation is linear; an explicit "fatrop" is kept
    from optarm.trajectory import FATROP_KNOTS
    ur4 = load_robot("ur4")
    assert trajectory.Optimizer(ur4, knots=FATROP_KNOTS).solver == "fatrop"
    assert trajectory.Optimizer(ur4, knots=FATROP_KNOTS + 1).solver == "ipopt"
    assert trajectory.Optimizer(ur4, knots=FATROP_KNOTS + 1, solver="fatrop").solver == "fatrop"
    q0, q1 = ur4.mid_limits - 0.4, ur4.mid_limits + 0.4
    traj = trajectory.optimize(ur4, q0, q1, duration=6.0, cost="acceleration",
                               knots=FATROP_KNOTS + 100, effort_limit=np.inf)
    assert traj.converged and traj.solver == "ipopt", traj.attempts
    assert [a[0] for a in traj.attempts] == ["ipopt"]
    q, qd, _ = dense(traj, per_interval=4)
    assert (np.abs(qd) <= ur4.velocity_limit + 1e-6).all()
    assert (q >= ur4.lower - 1e-6).all() and (q <= ur4.upper + 1e-6).all()
    np.testing.assert_allclose(traj.q[[0, -1]], [q0, q1], atol=1e-9)


def test_the_stage_librarys_names_are_its_derivations():
    """`derivative_names` (what a warm store loads without deriving) names exactly what
    `derivative_functions` builds, in its order."""
    import casadi as ca

    from optarm.trajectory.derivatives import derivative_functions, derivative_names

    z, p = ca.SX.sym("z", 3), ca.SX.sym("p", 2)
    stage = ca.Function("tiny_stage", [z, p], [ca.vertcat(z[0] * p[0], ca.sin(z[1])),
                                               ca.sumsqr(z) * p[1]])
    assert [f.name() for f in derivative_functions(stage)] == derivative_names("tiny_stage")


@pytest.mark.parametrize("free_time", [False, True])
def test_a_stage_with_distances_is_differentiated_through_them_as_written_out(ur5, free_time):
    """`Composed.derive` (the chain rule through the collision model's derivatives, in the
    joints' dimensions) gives what differentiating the whole stage written out gives, with the
    same sparsity, when every obstacle keeps its curvature (a sphere and self pairs); and
    the names a warm store loads."""

    from optarm.collision import CollisionModel, Sphere
    from optarm.trajectory.derivatives import derivative_functions, derivative_names
    from optarm.trajectory.layout import KnotLayout
    from optarm.trajectory.transcription import _stage

    robot = ur5
    cm = CollisionModel(robot, obstacles=[Sphere([0.4, 0.1, 0.3], 0.08)])
    layout = KnotLayout(robot.nq, 12, "jerk", free_time)
    stage, _, composed = _stage(robot, layout, True, cm)
    ours = composed.derive(stage)
    assert [f.name() for f in ours] == derivative_names(stage.name())
    whole = derivative_functions(stage.expand())
    rng = np.random.default_rng(5)
    for _ in range(5):
        z = rng.normal(size=stage.size1_in(0)) * 0.5
        p = rng.uniform(0.05, 0.2, stage.size1_in(1))
        p[-cm.function.size1_in(1):] = [0.4, 0.1, 0.3, 0.08]
        if free_time:
            z[layout.nx - 1] = 0.15
        lam = rng.normal(size=stage.size1_out(0))
        for a, b in zip(whole[1:3], ours[1:3], strict=True):
            args = [z, p] if a.n_in() == 2 else [z, p, lam, 0.7]
            for k, (x, y) in enumerate(zip(a.call(args), b.call(args), strict=True)):
                assert a.sparsity_out(k) == b.sparsity_out(k), (a.name(), k)
                np.testing.assert_allclose(np.array(y), np.array(x), atol=1e-12, rtol=1e-12)


def test_the_gauss_newton_curvature_of_a_box_keeps_the_kinematics(ur5):
    """`CollisionModel.curvature` of a box: the gradient is exact, and the Hessian equals the
    exact one where the box's distance is flat in the capsules' ends (each capsule nearest
    the box's top face: the geometry's curvature is zero there, the kinematics' is not)."""
    import casadi as ca

    from optarm.collision import Box, CollisionModel

    robot = ur5
    floor = np.eye(4)
    floor[:3, 3] = [0.0, 0.0, -0.6]
    cm = CollisionModel(robot, obstacles=[Box([4.0, 4.0, 0.2], floor)], self_collision=False)
    q, x, w = ca.SX.sym("q", robot.nq), ca.SX.sym("x", 15), ca.SX.sym("w", len(cm.pairs))
    d = cm.function(q, x)
    exact = ca.Function("exact", [q, x, w], [ca.gradient(ca.dot(w, d), q),
                                             ca.hessian(ca.dot(w, d), q)[0]])
    rng = np.random.default_rng(2)
    tried = 0
    for _ in range(20):
        qv = rng.uniform(-1.0, 1.0, robot.nq) + np.array([0, -1.57, 0, -1.57, 0, 0])
        if not (cm.distances(qv) > 0.05).all():
            continue
        wv = rng.uniform(-1, 1, len(cm.pairs))
        (g, H), (g0, H0) = cm.curvature(qv, cm.parameters, wv), exact(qv, cm.parameters, wv)
        np.testing.assert_allclose(np.array(g), np.array(g0), atol=1e-12)
        np.testing.assert_allclose(np.array(H), np.array(H0), atol=1e-10)
        tried += 1
    assert tried >= 8, tried
