"""Differential IK per control tick: the QP against pink's, closed loops within every limit,
the C tick against the Python one and against its export, bad inputs."""

from __future__ import annotations

import ctypes

import numpy as np
import pinocchio as pin
import pytest
from conftest import PROBLEMS_DIR, cached_robot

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
    robot = cached_robot("ur5")
    cm = CollisionModel(robot)   # no obstacle: self pairs (the wrist's 12.9 mm apart at rest)
    assert cm.parameters.size == 0 and cm.pairs
    controller = ik.VelocityController(robot, ik.Pose(robot.fk(robot.mid_limits + 0.3)), 1e-3,
                                       collision=cm, min_distance=0.005)
    controller.step(robot.mid_limits)
    assert controller.info.rows >= 1


def test_the_python_tick_equals_the_c_tick(monkeypatch):
    compiled = cached_robot("panda")
    monkeypatch.setenv("OPTARM_JIT", "0")
    interpreted = optarm.load_robot("panda")
    rng = np.random.default_rng(23)
    T = compiled.fk(np.clip(compiled.mid_limits + rng.uniform(-0.5, 0.5, 7), compiled.lower,
                            compiled.upper))

    def controller(robot):
        return ik.VelocityController(robot, [ik.Pose(T, weight=[1, 1, 1, 0.3, 0.3, 0.3]),
                                             ik.Posture(robot.mid_limits, 1e-2)],
                                     1e-3, gains=[0.05, 0.05], limits=ik.Limits(acceleration=9.0))
    python = controller(interpreted)
    monkeypatch.delenv("OPTARM_JIT")
    c = controller(compiled)
    assert python._native is None and c._native is not None   # (the two paths under test)
    q = compiled.mid_limits.copy()
    for _ in range(150):
        a, b = python.step(q), c.step(q)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        assert python.info.status == c.info.status
        q = q + b * 1e-3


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
    lib = codegen.compile(robot, controller, directory=tmp_path / "lib", prefix="tick")
    q, previous = robot.mid_limits.copy(), np.zeros(robot.nq)
    for _ in range(1000):
        ours = controller.step(q)
        exported, info = lib.step(q, previous)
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
    with pytest.raises(optarm.InputError, match="rotation"):
        task.target = np.diag([2.0, 1.0, 1.0, 1.0])
    with pytest.raises(optarm.InputError, match="targets"):
        ik.servo(controller, robot.mid_limits, 0.01, targets=lambda t: [1, 2, 3])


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
