"""The "trajopt" and "retime" problem kinds: optimized motions and time-optimal retiming.

``kind = "trajopt"``: [trajopt] q_start, and goal (a configuration) or a [task] table (an IK
goal); duration (absent: free), cost ("time", "effort", "acceleration", "jerk"), knots,
velocity/acceleration/jerk/effort limits, solver; an optional [collision] table as in ik
problems (a scene file, obstacles, the clearance kept at and between the knots).
``kind = "retime"``: [retime] waypoints (a
list of configurations) or the joint path of a Cartesian line (line_q_init, line_end_point,
line_waypoints: `track_line` from the ee position at line_q_init, sampled at that many
waypoints), velocity/acceleration/effort limits, grid. A limit is a number or a
vector; "urdf" takes the URDF's (the default for velocity and, in trajopt, effort), "inf" none.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from optarm import plots, trajectory, viz
from optarm.errors import ProblemError
from optarm.experiments.ik import COLLISION_KEYS, collision_options, make_task
from optarm.experiments.ik import KIND as IK
from optarm.experiments.schema import Kind, Outcome, Problem, Reader
from optarm.trajectory.layout import COSTS
from optarm.trajectory.optimize import SOLVERS

EXPECT_KEYS = ("status", "converged", "max_duration", "min_duration", "max_torque_ratio",
               "max_solve_time", "max_goal_error", "max_line_deviation", "min_clearance")
TRAJOPT_KEYS = ("q_start", "goal", "duration", "cost", "knots", "velocity_limit",
                "acceleration_limit", "jerk_limit", "effort_limit", "solver")
RETIME_KEYS = ("waypoints", "line_q_init", "line_end_point", "line_waypoints",
               "velocity_limit", "acceleration_limit", "effort_limit", "grid")


def _limit(table: Reader, key: str, nq: int, urdf: np.ndarray | None):
    if not table.has(key):
        return None
    if table.values[key] == "inf":
        return np.inf
    if table.values[key] == "urdf":
        if urdf is None:
            raise ProblemError(f"{table.path}: [{table.table}] {key} has no URDF value.")
        return urdf
    if isinstance(table.values[key], list):
        return table.vector(key, nq)
    return table.number(key)


def _summary(result) -> dict:
    effort = result.limits.effort
    ratio = np.abs(result.tau) / effort if np.isfinite(effort).any() else None
    return {"status": result.status, "converged": result.converged,
            "duration": result.duration, "solve_time": result.solve_time,
            "torque_ratio": float(np.nanmax(ratio)) if ratio is not None else 0.0}


def run_trajopt(problem: Problem):
    """Solve the [trajopt] motion and summarise it."""
    robot = problem.robot()
    table = problem.reader("trajopt")
    nq = robot.nq
    if ("task" in problem.tables) == table.has("goal"):
        raise ProblemError(f"{problem.path}: give either [trajopt] goal or a [task] table.")
    task = make_task(problem, robot) if "task" in problem.tables else None
    goal = task if task is not None else table.vector("goal", nq)
    clear = collision_options(problem, robot)
    result = trajectory.optimize(
        robot, table.vector("q_start", nq), goal,
        duration=table.number("duration") if table.has("duration") else None,
        cost=table.string("cost", "time", choices=COSTS),
        knots=table.integer("knots", 50),
        velocity_limit=_limit(table, "velocity_limit", nq, robot.velocity_limit),
        acceleration_limit=_limit(table, "acceleration_limit", nq, None),
        jerk_limit=_limit(table, "jerk_limit", nq, None),
        effort_limit=_limit(table, "effort_limit", nq, robot.effort_limit),
        solver=table.string("solver", "auto", choices=SOLVERS), **clear)
    summary = _summary(result)
    summary.update(method=f"trajopt/{result.solver}", iterations=result.iterations,
                   q=result.q[-1].tolist())
    if clear and result.converged:   # the least distance over a dense resampling [m]
        q = result.sample(np.linspace(0.0, result.duration, 20 * len(result.t)))[0]
        summary["clearance"] = float(min(clear["collision"].distances(x).min(initial=np.inf)
                                         for x in q))
    if task is not None:
        target = task.target[:3, 3] if task.target.ndim == 2 else task.target[:3]
        summary["goal_error"] = float(np.linalg.norm(robot.fk(result.q[-1])[:3, 3] - target))
    return result, summary


def run_retime(problem: Problem):
    """Time the [retime] path and summarise it."""
    robot = problem.robot()
    table = problem.reader("retime")
    nq = robot.nq
    line = None
    if table.has("line_end_point"):   # the joint path of a tracked Cartesian line
        q_init = table.vector("line_q_init", nq)
        start, end = robot.fk(q_init)[:3, 3], table.vector("line_end_point", 3)
        line = trajectory.track_line(robot, start, end, 1.0, q_init=q_init, dt=1e-2)
        count = table.integer("line_waypoints", 10)
        waypoints = line.q[np.linspace(0, len(line.q) - 1, max(count, 2)).round().astype(int)]
    else:
        waypoints = table.matrix("waypoints", nq, min_rows=2)
    result = trajectory.retime(
        robot, waypoints, velocity_limit=_limit(table, "velocity_limit", nq, robot.velocity_limit),
        acceleration_limit=_limit(table, "acceleration_limit", nq, None),
        effort_limit=_limit(table, "effort_limit", nq, robot.effort_limit),
        grid=table.integer("grid", 200))
    summary = _summary(result)
    summary.update(method="retime/topp-ra", iterations=len(result.s) - 1,
                   q=result.q[-1].tolist())
    if line is not None and result.converged:
        positions = robot.batch("fk", result.sample(np.linspace(0, result.duration, 200))[0])
        summary["line_deviation"] = float(trajectory.distance_to_segment(
            positions[:, :3, 3], start, end).max())
    return result, summary


def plot(outcome: Outcome, path: Path) -> Path:
    """q, q̇, q̈ and τ against time, limits dashed."""
    result = outcome.result
    robot = outcome.problem.robot()
    if result.converged:
        t = np.linspace(0.0, result.duration, 400)
        q, qd, qdd = result.sample(t)
        tau = robot.batch("rnea", q, qd, qdd)
    else:
        t, q, qd, qdd, tau = result.t, result.q, result.qd, result.qdd, result.tau
    return plots.limited_profiles(t, q, qd, qdd, tau, result.limits, path, robot.joint_names,
                                  title=f"{outcome.problem.name}: {result.status}, "
                                        f"{result.duration:.3f} s")


def scene(outcome: Outcome) -> viz.Scene:
    """The motion animated, with the end-effector path."""
    robot = outcome.problem.robot()
    result = outcome.result
    t = np.linspace(0.0, result.duration, 200) if result.converged else result.t
    q = result.sample(t)[0] if result.converged else result.q
    s = viz.Scene()
    s.add_path(robot.batch("fk", q)[:, :3, 3], name="end_effector")
    s.animate(s.add_robot(robot, q[0]), t, q)
    cm = collision_options(outcome.problem, robot).get("collision")   # (none in retime)
    if cm is not None:
        s.add_obstacles(cm.obstacles)
    return s


TRAJOPT = Kind(tables={"trajopt": TRAJOPT_KEYS, "task": IK.tables["task"],
                       "collision": COLLISION_KEYS, "expect": EXPECT_KEYS}, run=run_trajopt,
               plot=plot, scene=scene)
RETIME = Kind(tables={"retime": RETIME_KEYS, "expect": EXPECT_KEYS}, run=run_retime, plot=plot,
              scene=scene)
