"""Differential IK per control tick: the QP against pink's, closed loops within every limit,
the C tick against the Python one and against its export, bad inputs."""

from __future__ import annotations

import ctypes

import numpy as np
import pinocchio as pin
import pytest
from conftest import PROBLEMS_DIR, cached_robot, writable_symbols

import optarm
from optarm import codegen, ik
from optarm.collision import CollisionModel, Sphere

pink = pytest.importorskip("pink")


def _pink_velocity(robot, q, tasks, dt):
    """pink.solve_ik with its configuration (gain 0.5) and velocity limits, daqp."""
    from pink.limits import ConfigurationLimit, VelocityLimit

    model = robot.pinocchio_model
    configuration = pink.Configuration(model, model.createData(), q)
    limits = [ConfigurationLimit(model, config_limit_gain=0.5), VelocityLimit(model)]
    return pink.solve_ik(configuration, tasks, dt, solver="daqp", damping=1e-12, limits=limits)


@pytest.mark.parametrize("name", ["ur5", "panda"])
@pytest.mark.parametrize("gain", [1.0, 0.002])
def test_a_tick_is_pinks_qp_on_com_and_posture_tasks(name, gain):
    """pink's ComTask and PostureTask (c − c_d with Pinocchio's CoM Jacobian, q − q_d) and
    optarm's Com and Posture are the same QP: the velocities agree (limits active at gain 1,
    mostly not at 0.002)."""
    from pink.tasks import ComTask, PostureTask

    robot = cached_robot(name)
    model, data = robot.pinocchio_model, robot.pinocchio_model.createData()
    rng = np.random.default_rng(21)
    dt = 1e-3
    limited = 0
    for _ in range(6):
        q = np.clip(robot.mid_limits + rng.uniform(-0.6, 0.6, robot.nq), robot.lower,
                    robot.upper)
        q_target = np.clip(robot.mid_limits + rng.uniform(-0.6, 0.6, robot.nq), robot.lower,
                           robot.upper)
        c_target = pin.centerOfMass(model, data, np.clip(
            robot.mid_limits + rng.uniform(-0.6, 0.6, robot.nq), robot.lower, robot.upper))
        com, posture = ComTask(cost=1.0, gain=gain), PostureTask(cost=0.1, gain=gain)
        com.set_target(c_target)
        posture.set_target(q_target)
        theirs = _pink_velocity(robot, q, [com, posture], dt)
        controller = ik.VelocityController(robot, [ik.Com(c_target), ik.Posture(q_target, 0.1)],
                                           dt, gains=gain)
        ours = controller.step(q)
        assert controller.info.status == "ok"
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-6)
        limited += np.isclose(np.abs(ours), controller.limits.velocity, rtol=0, atol=1e-9).any()
    if gain == 1.0:   # (the claim: a velocity limit was active, so the agreement covers it)
        assert limited >= 3, limited


def test_a_frame_task_reaches_the_static_target_pinks_frame_task_reaches():
    """pink's FrameTask differentiates the SE(3) logarithm (another QP than a Pose task), so
    the two are compared by their closed loops: both arrive at the same pose."""
    from pink.tasks import FrameTask

    robot = cached_robot("ur5")
    rng = np.random.default_rng(24)
    q_goal = np.clip(robot.mid_limits + rng.uniform(-0.5, 0.5, robot.nq), robot.lower,
                     robot.upper)
    T = robot.fk(q_goal)
    dt, q0 = 1e-3, robot.mid_limits.copy()
    frame = FrameTask(robot.ee_frame, position_cost=1.0, orientation_cost=1.0, gain=0.01)
    frame.set_target(pin.SE3(T[:3, :3], T[:3, 3]))
    q = q0.copy()
    for _ in range(3000):
        q = q + _pink_velocity(robot, q, [frame], dt) * dt
    log = ik.servo(ik.VelocityController(robot, ik.Pose(T), dt, gains=0.01), q0, 3.0)
    np.testing.assert_allclose(robot.fk(q), T, atol=1e-6)
    np.testing.assert_allclose(robot.fk(log.q[-1]), T, atol=1e-6)


def _check_limits(controller, log):
    lim, dt = controller.limits, controller.dt
    assert np.all(log.q >= lim.lower - 1e-9) and np.all(log.q <= lim.upper + 1e-9)
    assert np.all(np.abs(log.qd) <= lim.velocity + 1e-9)
    steps = np.abs(np.diff(np.vstack([np.zeros(controller.robot.nq), log.qd]), axis=0))
    assert np.all(steps <= lim.acceleration * dt + 1e-9)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_ten_seconds_at_one_kilohertz_reach_a_static_target_within_every_limit(name):
    robot = cached_robot(name)
    rng = np.random.default_rng(22)
    q_goal = np.clip(robot.mid_limits + rng.uniform(-0.7, 0.7, robot.nq), robot.lower,
                     robot.upper)
    controller = ik.VelocityController(robot, ik.Pose(robot.fk(q_goal)), 1e-3, gains=0.01,
                                       limits=ik.Limits(acceleration=15.0))
    log = ik.servo(controller, robot.mid_limits, 10.0)
    assert len(log.qd) == 10_000
    _check_limits(controller, log)
    assert log.final_error < 1e-5
    assert log.statuses() == {"ok": 10_000}


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_an_unreachable_moving_target_never_breaks_a_limit(name):
    robot = cached_robot(name)
    T = robot.fk(robot.mid_limits)
    controller = ik.VelocityController(robot, [ik.Pose(T), ik.Posture(robot.mid_limits, 1e-3)],
                                       1e-3, gains=[0.05, 0.05],
                                       limits=ik.Limits(acceleration=8.0))
    moving = T.copy()

    def targets(t):   # a point swinging 3 m out, far beyond reach, and back
        moving[:3, 3] = T[:3, 3] + [3.0 * np.sin(t), 1.0 * np.cos(2 * t), 0.0]
        return [moving, None]

    log = ik.servo(controller, robot.mid_limits, 3.0, targets=targets)
    _check_limits(controller, log)
    assert log.final_error > 0.5   # it never gets there


def test_a_start_outside_the_limits_is_clamped_and_heads_back():
    robot = cached_robot("ur5")
    lower = robot.mid_limits - 0.5
    controller = ik.VelocityController(robot, ik.Posture(robot.mid_limits - 0.4), 1e-3,
                                       limits=ik.Limits(lower=lower, upper=robot.upper))
    q = robot.mid_limits.copy()
    q[1] = lower[1] - 0.2   # 0.2 rad below its lower limit
    qd = controller.step(q)
    assert controller.info.status == "clamped"
    assert qd[1] == pytest.approx(robot.velocity_limit[1])   # back, as fast as allowed


@pytest.mark.parametrize("path", ["compiled", "python"])
def test_a_loop_moving_back_inside_its_limits_says_so_until_it_is_in(path, monkeypatch):
    """(Issue 32: 1 mrad outside, where the limits still intersect, the ticks said "ok".)"""
    if path == "python":
        monkeypatch.setenv("OPTARM_JIT", "0")
    robot = optarm.load_robot("ur5")
    lower = robot.mid_limits - 0.5
    controller = ik.VelocityController(robot, ik.Posture(robot.mid_limits - 0.4), 1e-3,
                                       limits=ik.Limits(lower=lower, upper=robot.upper))
    assert (controller._native is None) == (path == "python")
    q = robot.mid_limits.copy()
    q[1] = lower[1] - 1e-3
    statuses = []
    for _ in range(50):
        qd = controller.step(q)
        statuses.append(controller.info.status)
        if statuses[-1] == "outside_limits":
            assert qd[1] > 0   # back in
        q = q + qd * 1e-3
    inside = statuses.index("ok")
    assert inside > 0 and set(statuses[:inside]) == {"outside_limits"}
    assert q[1] >= lower[1] and set(statuses[inside:]) == {"ok"}


def test_clear_of_an_obstacle_in_closed_loop():
    """The free loop would run through the ball; the guarded one keeps its clearance and still
    arrives. (min_distance stays below the UR5's wrist capsules' own 12.9 mm at rest.)"""
    robot = cached_robot("ur5")
    cm = CollisionModel(robot, obstacles=[Sphere([0.3, 0.3, 0.4], 0.12)])
    start = robot.mid_limits.copy()
    goal = start + np.array([0.9, -0.2, 0.3, 0.0, 0.0, 0.0])
    free = ik.servo(ik.VelocityController(robot, ik.Pose(robot.fk(goal)), 1e-3, gains=0.01),
                    start, 4.0)
    assert min(cm.distances(q).min() for q in free.q[::10]) < 0   # it would hit
    controller = ik.VelocityController(robot, ik.Pose(robot.fk(goal)), 1e-3, gains=0.01,
                                       collision=cm, min_distance=0.005)
    log = ik.servo(controller, start, 4.0)
    assert min(cm.distances(q).min() for q in log.q) >= 0.005 - 1e-6
    _check_limits(controller, log)
    assert log.final_error < 1e-6


def test_a_model_of_the_robots_own_pairs_only_gives_its_rows():
    """No obstacle: the robot's own pairs give the rows; a loop that folds the forearm onto the
    shoulder keeps their clearance, and moves (the wrist pair the capsules keep 8–13 mm apart
    in every configuration is left out of the model, so a 2 cm clearance does not freeze it)."""
    robot = cached_robot("ur5")
    cm = CollisionModel(robot)
    assert cm.parameters.size == 0 and cm.pairs
    assert cm.disabled[("wrist_1_link", "wrist_3_link")] == "fixed"
    start = robot.mid_limits.copy()
    goal = start + np.array([0.0, 0.0, 2.6, 0.0, 0.0, 0.0])   # the elbow folded shut
    assert cm.distances(goal).min() < 0 < cm.distances(start).min() - 0.02
    controller = ik.VelocityController(robot, ik.Posture(goal), 1e-3, gains=0.01, collision=cm,
                                       min_distance=0.02)
    log = ik.servo(controller, start, 3.0)
    clearances = np.array([cm.distances(q).min() for q in log.q])
    assert clearances.min() >= 0.02 - 1e-6
    assert np.linalg.norm(log.q[-1] - start) > 1.0   # it moved, and stopped at the clearance
    assert clearances[-1] < 0.03 and set(log.statuses()) == {"ok"}
    controller.step(log.q[-1])
    assert controller.info.rows >= 1


def test_rows_that_cannot_hold_keep_the_pairs_from_closing_and_say_so(monkeypatch):
    """Started inside the clearance of a ball with velocity limits too low to leave it at the
    rate asked (0.05 rad/s), the tick cannot hold its rows: "infeasible", and the pairs inside
    only do not close while the task moves on, in C and in Python alike."""
    robot = cached_robot("ur5")
    q = robot.mid_limits + np.array([0.3, -0.9, 1.2, -0.4, 0.6, 0.2])   # (not singular)
    tool = robot.fk(q)[:3, 3]
    cm = CollisionModel(robot, obstacles=[Sphere(tool + [-0.12, 0.0, 0.0], 0.05)],
                        self_collision=False)
    d0 = cm.distances(q).min()
    assert 0 < d0 < 0.05
    options = dict(gains=0.05, collision=cm, min_distance=0.05,
                   limits=ik.Limits(velocity=0.05))
    task = ik.Pose(robot.fk(q + 0.2))
    c = ik.VelocityController(robot, task, 1e-2, **options)
    qd = c.step(q)
    assert c.info.status == "infeasible" and c.info.rows >= 1
    d, J = cm.distances_and_jacobian(q)
    assert np.all(J[d < 0.05] @ qd >= -1e-9)          # no pair inside its clearance closes
    assert np.abs(qd).max() > 0                       # and it still moves where it may
    monkeypatch.setenv("OPTARM_JIT", "0")
    interpreted = optarm.load_robot("ur5")
    python = ik.VelocityController(interpreted, task, 1e-2, **{
        **options, "collision": CollisionModel(interpreted, obstacles=cm.obstacles,
                                               self_collision=False)})
    assert python._native is None
    np.testing.assert_allclose(python.step(q), qd, rtol=0, atol=1e-9)
    assert python.info.status == "infeasible"


def test_controllers_of_one_structure_keep_their_own_state():
    """Two controllers share one compiled tick, not its record: each its status, its warm
    start, its reset."""
    robot = cached_robot("ur5")
    q = robot.mid_limits.copy()
    free = ik.VelocityController(robot, ik.Posture(q + 1.0), 1e-3)
    tight = ik.VelocityController(robot, ik.Posture(q + 1.0), 1e-3,
                                  limits=ik.Limits(lower=q + 0.05))   # q below its lower limit
    assert free._native is tight._native
    free.step(q)
    tight.step(q)
    assert free.info.status == "ok" and tight.info.status == "clamped"
    tight.reset()
    assert free.info.status == "ok"
    again = ik.VelocityController(robot, ik.Posture(q + 1.0), 1e-3)
    np.testing.assert_array_equal(free.step(q), again.step(q))


def test_options_are_fixed_at_construction():
    robot = cached_robot("ur5")
    controller = ik.VelocityController(robot, ik.Posture(robot.mid_limits), 1e-3)
    for name, value in (("dt", 4e-3), ("damping", 1.0), ("gains", [0.5]), ("min_distance", 1.0),
                        ("limits", ik.Limits())):
        with pytest.raises(optarm.InputError, match=f"'{name}' of an ik.VelocityController is "
                                                    "fixed at construction"):
            setattr(controller, name, value)
    assert controller.dt == 1e-3


def test_a_servo_loop_leaves_the_controller_as_its_last_applied_tick():
    """The loop in Python measures the end error without keeping that tick: the next step is
    the same after either loop."""
    robot = cached_robot("ur5")
    q0 = robot.mid_limits.copy()
    after = []
    for targets in (None, lambda t: None):
        c = ik.VelocityController(robot, ik.Pose(robot.fk(q0 + 0.3)), 1e-3, gains=0.02,
                                  limits=ik.Limits(acceleration=5.0))
        log = ik.servo(c, q0, 0.2, targets=targets)
        after.append((log.q[-1], c.step(log.q[-1])))
    np.testing.assert_allclose(after[0][0], after[1][0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(after[0][1], after[1][1], rtol=0, atol=1e-12)


def test_the_python_tick_equals_the_c_tick(monkeypatch):
    compiled = cached_robot("panda")
    monkeypatch.setenv("OPTARM_JIT", "0")
    interpreted = optarm.load_robot("panda")
    rng = np.random.default_rng(23)
    T = compiled.fk(np.clip(compiled.mid_limits + rng.uniform(-0.5, 0.5, 7), compiled.lower,
                            compiled.upper))

    def controller(robot, **collision):
        return ik.VelocityController(robot, [ik.Pose(T, weight=[1, 1, 1, 0.3, 0.3, 0.3]),
                                             ik.Posture(robot.mid_limits, 1e-2)],
                                     1e-3, gains=[0.02, 0.9], limits=ik.Limits(acceleration=5.0),
                                     **collision)
    ball = [Sphere(compiled.fk(compiled.mid_limits)[:3, 3] + [0.1, 0.0, -0.05], 0.06)]
    pythons = [controller(interpreted), controller(interpreted, min_distance=0.02, collision=(
        CollisionModel(interpreted, obstacles=ball)))]
    monkeypatch.delenv("OPTARM_JIT")
    cs = [controller(compiled), controller(compiled, min_distance=0.02,
                                           collision=CollisionModel(compiled, obstacles=ball))]
    for python, c in zip(pythons, cs, strict=True):
        assert python._native is None and c._native is not None   # (the two paths under test)
        q = compiled.mid_limits.copy()
        limited = rows = 0
        previous = np.zeros(compiled.nq)
        for _ in range(300):
            a, b = python.step(q), c.step(q)
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
            assert python.info.status == c.info.status and python.info.rows == c.info.rows
            limited += np.any(np.isclose(np.abs(b - previous), 5.0 * 1e-3, rtol=0, atol=1e-12))
            rows += c.info.rows
            q, previous = q + b * 1e-3, b
        assert rows > 0 if c.collision is not None else limited > 0   # (limits were active)


def test_the_exported_tick_equals_the_controller_over_a_loop_and_builds_standalone(tmp_path):
    import subprocess

    from optarm.compile import compiler

    robot = cached_robot("ur5")
    cm = CollisionModel(robot, obstacles=[Sphere([0.45, 0.0, 0.45], 0.12)])
    controller = ik.VelocityController(
        robot, [ik.Pose(robot.fk(robot.mid_limits + 0.4)), ik.Posture(robot.mid_limits, 1e-2)],
        1e-3, gains=[0.02, 0.02], limits=ik.Limits(acceleration=12.0), collision=cm,
        min_distance=0.01)
    code = codegen.generate(robot, controller, tmp_path / "src", prefix="tick")
    subprocess.run([compiler(), "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-c",
                    str(code.source), "-o", str(tmp_path / "tick.o")], check=True)
    assert not writable_symbols(tmp_path / "tick.o")   # no global state: re-entrant
    lib = codegen.compile(robot, controller, directory=tmp_path / "lib", prefix="tick")
    q, previous = robot.mid_limits.copy(), np.zeros(robot.nq)
    for k in range(1000):
        ours = controller.step(q)
        exported, info = lib.step(q, previous if k % 2 else None)   # (None: the last one)
        assert np.abs(exported - ours).max() <= 1e-12 and info.status == controller.info.status
        previous = exported
        q = q + ours * 1e-3
    # bad input: a negative status and the output untouched
    step = ctypes.CDLL(str(lib.path)).tick_step_vector
    step.restype = ctypes.c_int
    out = np.full(robot.nq, 7.0)
    bad = np.full(robot.nq, np.nan)
    p = np.ascontiguousarray(controller.lowered.parameters(controller.tasks, ()))
    code = step(ctypes.c_void_p(p.ctypes.data), ctypes.c_void_p(bad.ctypes.data), None, None,
                ctypes.c_void_p(cm.parameters.ctypes.data), ctypes.c_void_p(out.ctypes.data),
                None)
    assert code == -1 and np.all(out == 7.0)


def test_bad_inputs_are_named_errors():
    robot = cached_robot("ur5")
    task = ik.Pose(robot.fk(robot.mid_limits))
    controller = ik.VelocityController(robot, task, 1e-3)
    with pytest.raises(optarm.InputError, match="'q'"):
        controller.step(np.full(robot.nq, np.nan))
    with pytest.raises(optarm.InputError, match="'q'"):
        controller.step(np.zeros(3))
    with pytest.raises(optarm.InputError, match="dt"):
        ik.VelocityController(robot, task, -1e-3)
    with pytest.raises(optarm.InputError, match="gains"):
        ik.VelocityController(robot, task, 1e-3, gains=1.5)
    with pytest.raises(optarm.InputError, match="configuration_gain"):
        ik.VelocityController(robot, task, 1e-3, limits=ik.Limits(configuration_gain=0))
    with pytest.raises(optarm.InputError, match="acceleration"):
        ik.VelocityController(robot, task, 1e-3, limits=ik.Limits(acceleration=-1.0))
    with pytest.raises(optarm.InputError, match="secondary"):
        ik.VelocityController(robot, [task, ik.Posture(robot.mid_limits, secondary=True)],
                              1e-3)
    with pytest.raises(optarm.InputError, match="rotation"):   # checked at once
        task.target = np.diag([2.0, 1.0, 1.0, 1.0]).tolist()
    task.target = np.diag([2.0, 1.0, 1.0, 1.0])   # held: written in place, checked by the tick
    with pytest.raises(optarm.InputError, match="rotation"):
        controller.step(robot.mid_limits)
    with pytest.raises(optarm.InputError, match=r"must have shape \(4, 4\)"):
        task.target = np.eye(3)
    with pytest.raises(optarm.InputError, match="'frame' of Pose"):
        task.frame = "wrist_2_link"   # structure, fixed once held
    task.target = robot.fk(robot.mid_limits)
    with pytest.raises(optarm.InputError, match="targets"):
        ik.servo(controller, robot.mid_limits, 0.01, targets=lambda t: [1, 2, 3])
    with pytest.raises(optarm.InputError, match="must return a list of one target per task"):
        ik.servo(controller, robot.mid_limits, 0.01, targets=lambda t: 5)
    with pytest.raises(optarm.InputError, match="ik.velocity has no option 'foo'"):
        ik.velocity(robot, robot.mid_limits, task, 1e-3, foo=1)
    with pytest.raises(optarm.InputError, match="lower limit of joint 'shoulder_pan_joint' is "
                                                "inf"):
        ik.VelocityController(robot, task, 1e-3, limits=ik.Limits(lower=np.inf))
    with pytest.raises(optarm.InputError, match="'velocity' of ik.Limits must be numbers"):
        ik.VelocityController(robot, task, 1e-3, limits=ik.Limits(velocity="1"))


def test_the_python_tick_names_bad_inputs_too(monkeypatch):
    monkeypatch.setenv("OPTARM_JIT", "0")
    robot = optarm.load_robot("ur5")
    controller = ik.VelocityController(robot, ik.Pose(robot.fk(robot.mid_limits)), 1e-3)
    assert controller._native is None
    with pytest.raises(optarm.InputError, match="'q' argument of ik.VelocityController.step "
                                                "must be finite"):
        controller.step(np.full(robot.nq, np.nan))
    with pytest.raises(optarm.InputError, match="'qd_prev' argument"):
        controller.step(robot.mid_limits, np.full(robot.nq, np.inf))


def test_the_servo_problem_file_runs_and_exports_as_c(tmp_path, capsys):
    import subprocess

    from optarm.cli import main
    from optarm.compile import compiler
    from optarm.experiments import load_problem, plot_outcome, run_problem, scene_of

    path = PROBLEMS_DIR / "servo_ur5_pose.toml"
    outcome = run_problem(load_problem(path))
    assert outcome.passed and outcome.summary["final_error"] < 1e-4
    picture = plot_outcome(outcome, tmp_path / "plots")
    assert picture.exists() and picture.stat().st_size > 10_000
    packed = b"".join(scene_of(outcome).commands)
    assert b"animation" in packed.lower() and b"/task0" in packed
    assert main(["codegen", "ur5", "--controller", str(path), "--out", str(tmp_path)]) == 0
    assert "servo_ur5_pose_step" in capsys.readouterr().out
    subprocess.run([compiler(), "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-c",
                    str(tmp_path / "servo_ur5_pose.c"), "-o", str(tmp_path / "s.o")],
                   check=True)


def test_a_clearance_beyond_the_models_near_distance_warns():
    robot = cached_robot("panda")
    cm = CollisionModel(robot)
    assert "never" in cm.disabled.values() and cm.near == 0.1
    with pytest.warns(ik.IKWarning, match="beyond the collision model's near"):
        ik.VelocityController(robot, ik.Posture(robot.mid_limits), 1e-3, collision=cm,
                              min_distance=0.15)


def _bounds_reference(lower, upper, gain, velocity, acceleration, q, v_prev, dt):
    """The step bounds of pink's and mink's formulation, with braking, in NumPy (this test's
    own): velocity and acceleration first, then the configuration limits."""
    step = velocity * dt
    lo = np.maximum(-step, (v_prev - acceleration * dt) * dt)
    hi = np.minimum(step, (v_prev + acceleration * dt) * dt)
    crossed = lo > hi
    nearest = np.clip(v_prev * dt, -step, step)
    lo, hi = np.where(crossed, nearest, lo), np.where(crossed, nearest, hi)
    c_lo, c_hi = gain * (lower - q), gain * (upper - q)
    a = acceleration
    with np.errstate(invalid="ignore"):
        brake_hi = -a * dt + np.sqrt((a * dt) ** 2 + 2 * a * np.maximum(upper - q, 0))
        brake_lo = -a * dt + np.sqrt((a * dt) ** 2 + 2 * a * np.maximum(q - lower, 0))
    finite = np.isfinite(a)
    c_hi = np.where(finite, np.minimum(c_hi, brake_hi * dt), c_hi)
    c_lo = np.where(finite, np.maximum(c_lo, -brake_lo * dt), c_lo)
    out_lo, out_hi = np.maximum(lo, c_lo), np.minimum(hi, c_hi)
    empty = out_lo > out_hi
    toward = np.where(c_lo > hi, hi, lo)
    return (np.where(empty, toward, out_lo), np.where(empty, toward, out_hi),
            bool(crossed.any() or empty.any()))


def test_the_step_bounds_are_pinks_and_minks_with_braking():
    """The kernel's bounds (CasADi, the C tick's and the Python one's) against the closed form
    at 5 000 seeded random states: limits or none, starts outside the range, velocities beyond
    their limit, ticks from 0.1 ms to 0.1 s."""
    import casadi as ca

    from optarm.ik.velocity.kernel import step_bounds

    n = 7
    s = {k: ca.SX.sym(k, n) for k in ("q", "v", "lower", "upper", "velocity", "acceleration")}
    dt, gain = ca.SX.sym("dt"), ca.SX.sym("gain")
    f = ca.Function("bounds", [*s.values(), dt, gain], list(step_bounds(
        s["q"], s["v"], dt, gain, s["lower"], s["upper"], s["velocity"], s["acceleration"])))
    rng = np.random.default_rng(41)
    clamped = 0
    for _ in range(5000):
        lower = rng.uniform(-3, 0, n)
        upper = lower + rng.uniform(0, 4, n)
        lower[rng.random(n) < 0.2], upper[rng.random(n) < 0.2] = -np.inf, np.inf
        velocity, acceleration = rng.uniform(0.1, 3, n), rng.uniform(0.5, 30, n)
        velocity[rng.random(n) < 0.2], acceleration[rng.random(n) < 0.4] = np.inf, np.inf
        inside = rng.uniform(np.maximum(lower, -4), np.minimum(upper, 4))
        q = np.where(rng.random(n) < 0.97, inside, rng.uniform(-4, 4, n))   # some outside
        v, tick, g = rng.normal(0, 0.3, n), 10 ** rng.uniform(-4, -1), rng.uniform(0.05, 1)
        lo, hi, flag = (np.array(x).ravel() for x in f(q, v, lower, upper, velocity,
                                                       acceleration, tick, g))
        ref_lo, ref_hi, ref_flag = _bounds_reference(lower, upper, g, velocity, acceleration, q,
                                                     v, tick)
        np.testing.assert_allclose(lo, ref_lo, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(hi, ref_hi, rtol=1e-13, atol=1e-15)
        assert bool(flag[0]) == ref_flag
        clamped += ref_flag
    assert 500 < clamped < 4500   # both branches were exercised


def test_a_build_of_many_tasks_names_a_few_of_them(tmp_path, monkeypatch):
    """(Issue 32: the progress line of a 400-task servo listed every task name.) The label
    a build is announced and recorded under names four."""
    from optarm.compile.store import entries

    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))   # (a cold cache: it is built)
    robot = optarm.load_robot("ur4")
    rng = np.random.default_rng(8)
    tasks = [ik.Position(robot.fk(q)[:3, 3], weight=0.1, name=f"p{k}")
             for k, q in enumerate(rng.uniform(robot.lower, robot.upper, (10, robot.nq)))]
    controller = ik.VelocityController(robot, tasks, 1e-3)
    assert controller.lowered.named() == "p0, p1, p2, p3 and 6 more"
    assert controller._native is not None, "no C compiler: the build under test cannot run"
    labels = [e.get("function", "") for e in entries()]
    assert "the differential-IK tick of p0, p1, p2, p3 and 6 more for ur4" in labels, labels
