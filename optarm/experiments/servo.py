"""The "servo" problem kind: differential IK in closed loop (`ik.VelocityController`).

::

    kind = "servo"

    [[tasks]]                    # as in ik problems (soft tasks only)
    type = "pose"
    target = [0.4, 0.2, 0.3]
    rpy = ["pi", 0, 0]

    [controller]
    q0 = [0, -1.57, 1.57, 0, 0, 0]
    duration = 5.0               # [s]
    dt = 0.001                   # [s] (default 1 ms)
    gains = [0.05]               # per task (default 1)
    damping = 1e-12
    configuration_gain = 0.5
    velocity = true              # true (the robot's), false, a number or one per joint
    acceleration = 10.0          # optional: a number or one per joint [rad/s²]

    [collision]                  # optional, as in ik problems (and margin, collision_gain)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from optarm import ik, plots, viz
from optarm.compile.constants import COLLISION_GAIN
from optarm.errors import ProblemError
from optarm.experiments.ik import COLLISION_KEYS, collision_options, draw_task
from optarm.experiments.schema import Kind, Outcome, Problem
from optarm.experiments.tasks import TASK_KEYS, problem_tasks
from optarm.robot import Robot
from optarm.status import Status

__all__ = ["KIND", "controller_of", "run", "CONTROLLER_KEYS"]

CONTROLLER_KEYS = ("q0", "duration", "dt", "gains", "damping", "configuration_gain",
                   "velocity", "acceleration", "margin", "collision_gain")
EXPECT_KEYS = ("max_final_error", "min_final_error", "max_limit_violation",
               "max_speed_ratio", "max_acceleration", "min_clearance", "max_clearance",
               "max_clamped_ticks")


def controller_of(problem: Problem, robot: Robot) -> ik.VelocityController:
    """The `ik.VelocityController` of a servo problem file (its tasks, [controller], collision).

    Raises:
        ProblemError: the file is not of kind "servo", or has constraints.
    """
    if problem.kind != "servo":
        raise ProblemError(f"{problem.path}: a controller comes from a problem of kind "
                           f"\"servo\" ([[tasks]], [controller]); this one is {problem.kind!r}.")
    tasks, constraints = problem_tasks(problem, robot)
    if constraints:
        raise ProblemError(f"{problem.path}: a servo problem takes [[tasks]] only; one tick is "
                           "one QP of soft tasks.")
    c = problem.reader("controller")
    n = robot.nq
    velocity = c.values.get("velocity", True)
    if isinstance(velocity, list):
        velocity = c.vector("velocity", n)
    elif not isinstance(velocity, bool):
        velocity = c.number("velocity")
    acceleration = None
    if c.has("acceleration"):
        acceleration = c.vector("acceleration", n) if isinstance(
            c.values["acceleration"], list) else c.number("acceleration")
    limits = ik.Limits(configuration_gain=c.number("configuration_gain", 0.5),
                       velocity=velocity, acceleration=acceleration)
    gains = c.vector("gains", len(tasks)) if c.has("gains") else 1.0
    options = collision_options(problem, robot)
    table = problem.reader("collision")
    extra = {}
    if options:
        extra = {"margin": table.number("margin", 0.0),
                 "collision_gain": table.number("collision_gain", COLLISION_GAIN)}
    return ik.VelocityController(robot, tasks, c.number("dt", 1e-3), limits=limits,
                                 damping=c.number("damping", 1e-12), gains=gains,
                                 **options, **extra)


def run(problem: Problem):
    """The closed loop and its summary: final error, limits, speeds, clearance."""
    robot = problem.robot()
    ctrl = controller_of(problem, robot)
    c = problem.reader("controller")
    log = ik.servo(ctrl, c.vector("q0", robot.nq), c.number("duration"))
    lim = ctrl.limits
    violation = float(np.max(np.maximum(log.q - lim.upper, 0) + np.maximum(lim.lower - log.q, 0)))
    speed = np.abs(log.qd) / lim.velocity
    acceleration = np.abs(np.diff(np.vstack([np.zeros(robot.nq), log.qd]), axis=0)) / ctrl.dt
    summary = {"method": "servo", "status": "reached" if log.final_error <= 1e-4 else "moving",
               "iterations": len(log.qd), "error": log.final_error,
               "final_error": log.final_error, "limit_violation": violation,
               "speed_ratio": float(np.max(speed)) if speed.size else 0.0,
               "acceleration": float(np.max(acceleration)) if acceleration.size else 0.0,
               "clamped_ticks": log.statuses().get(Status.CLAMPED, 0),
               "outside_ticks": log.statuses().get(Status.OUTSIDE_LIMITS, 0),
               "run_time": log.run_time,
               "q": log.q[-1].tolist()}
    if ctrl.collision is not None:
        step = max(1, len(log.q) // 2000)   # (the clearance on at most ~2000 states)
        summary["clearance"] = float(min(ctrl.collision.distances(q).min()
                                         for q in log.q[::step]))
    return (log, ctrl), summary


def plot(outcome: Outcome, path: Path) -> Path:
    """Task error and joint velocities against their limits."""
    log, ctrl = outcome.result
    return plots.servo(log, path, limits=ctrl.limits.velocity, names=ctrl.robot.joint_names,
                       title=f"{outcome.problem.name}: final error {log.final_error:.2e}")


def scene(outcome: Outcome) -> viz.Scene:
    """The motion, animated (at most 50 frames per second), with the tasks' targets."""
    log, ctrl = outcome.result
    s = viz.Scene()
    drawing = s.add_robot(ctrl.robot, log.q[0])
    step = max(1, int(round(0.02 / ctrl.dt)))
    s.animate(drawing, log.t[::step], log.q[::step])
    for k, task in enumerate(ctrl.tasks):
        draw_task(s, ctrl.robot, log.q[-1], task, f"task{k}")
    if ctrl.collision is not None:
        s.add_obstacles(ctrl.collision.obstacles)
    return s


KIND = Kind(
    tables={"task": TASK_KEYS, "tasks": TASK_KEYS, "controller": CONTROLLER_KEYS,
            "collision": (*COLLISION_KEYS, "margin", "collision_gain"), "expect": EXPECT_KEYS},
    run=run,
    plot=plot,
    scene=scene,
    arrays=("tasks",),
)
