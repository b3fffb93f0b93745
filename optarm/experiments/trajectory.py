"""The "trajectory" problem kind: the lab's joint-space quintic move and Cartesian lines.

``type = "joint"``: solve the IK of [task] from [solver] q_init, then move from q_start to the
solution with a rest-to-rest quintic in `duration`; record the end-effector path, its largest
deviation from the straight segment between its ends, and the joint travel; optionally compare
the quintic with ruckig under the robot's velocity limit (and given acceleration and jerk
limits). ``type = "line"``: `track_line` from start_point (default: the ee position at q_init)
to end_point at the given level.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from optarm import plots, trajectory, viz
from optarm.errors import ProblemError
from optarm.experiments.ik import KIND as IK
from optarm.experiments.ik import make_task, solve_options
from optarm.experiments.schema import Kind, Outcome, Problem, Reader
from optarm.ik import solve
from optarm.robot import Robot

EXPECT_KEYS = ("status", "ik_converged", "within_limits", "max_deviation", "min_deviation",
               "max_error", "min_error", "max_travel", "min_travel", "max_duration_ratio",
               "min_duration_ratio", "max_run_time")
TRAJECTORY_KEYS = ("type", "q_start", "duration", "dt", "max_acceleration", "max_jerk",
                   "start_point", "end_point", "level", "q_init", "task")


def _joint(problem: Problem, robot: Robot, table: Reader) -> tuple[dict, dict]:
    q_start = table.vector("q_start", robot.nq)
    task = make_task(problem, robot)
    options = solve_options(problem, robot)
    q_init = problem.reader("solver").vector("q_init", robot.nq, default=q_start)
    res = solve(robot, task, q_init, **options)
    quintic = trajectory.Quintic(q_start, res.q, table.number("duration"))
    t, q, qd, qdd = quintic.sample(table.number("dt", 1e-2))
    positions = np.array([robot.fk(qi)[:3, 3] for qi in q])
    deviation = trajectory.distance_to_segment(positions, positions[0], positions[-1])
    summary = {"method": "quintic", "status": res.status, "iterations": res.iterations,
               "ik_converged": res.converged, "error": res.error,
               "deviation": float(deviation.max()),
               "travel": float(np.abs(res.q - q_start).sum()), "q": res.q.tolist()}
    if table.has("max_acceleration") or table.has("max_jerk"):
        report = trajectory.compare_with_ruckig(
            quintic, robot.velocity_limit, table.vector("max_acceleration", robot.nq),
            table.vector("max_jerk", robot.nq))
        summary.update(within_limits=report.within_limits, ruckig_duration=report.ruckig_duration,
                       duration_ratio=report.duration_ratio)
    return {"t": t, "q": q, "qd": qd, "qdd": qdd, "positions": positions, "ik": res}, summary


def _line(problem: Problem, robot: Robot, table: Reader) -> tuple:
    q_init = table.vector("q_init", robot.nq, default=robot.mid_limits)
    start = table.vector("start_point", 3, default=robot.fk(q_init)[:3, 3])
    level = table.string("level", "position", choices=trajectory.cartesian.LEVELS)
    task = table.string("task", "position", choices=tuple(trajectory.cartesian.TASKS))
    line = trajectory.track_line(robot, start, table.vector("end_point", 3),
                                 table.number("duration"), level=level,
                                 dt=table.number("dt", 1e-3), q_init=q_init, task=task)
    summary = {"method": f"line/{level}", "status": line.status,
               "iterations": len(line.t) - 1, "error": line.max_error,
               "deviation": line.max_deviation,
               "travel": float(np.abs(np.diff(line.q, axis=0)).sum()),
               "run_time": line.run_time, "q": line.q[-1].tolist()}
    return line, summary


def run(problem: Problem):
    """Run the joint move or the line and summarise it."""
    robot = problem.robot()
    table = problem.reader("trajectory")
    kind = table.string("type", choices=("joint", "line"))
    if kind == "joint":
        if "task" not in problem.tables:
            raise ProblemError(f"{problem.path}: a joint trajectory needs a [task] table (the "
                               "IK target it moves to).")
        return _joint(problem, robot, table)
    return _line(problem, robot, table)


def _tables() -> dict[str, tuple[str, ...]]:
    return {"trajectory": TRAJECTORY_KEYS, "task": IK.tables["task"],
            "solver": IK.tables["solver"], "posture": IK.tables["posture"],
            "expect": EXPECT_KEYS}


def plot(outcome: Outcome, path: Path) -> Path:
    """The end-effector path (joint move) or the line tracking."""
    result = outcome.result
    if isinstance(result, dict):  # joint-space move
        return plots.joint_path(result["positions"], path, title=(
            f"{outcome.problem.name}: {outcome.summary['deviation'] * 100:.1f} cm off the line"))
    return plots.line_tracking(result, path, title=f"{outcome.problem.name}: "
                               f"{result.max_deviation:.1e} m off the line")


def scene(outcome: Outcome) -> viz.Scene:
    """The motion animated, with the end-effector path."""
    robot = outcome.problem.robot()
    result = outcome.result
    s = viz.Scene()
    if isinstance(result, dict):
        t, q, positions = result["t"], result["q"], result["positions"]
    else:
        t, q, positions = result.t, result.q, result.positions
        s.add_line(result.desired[0], result.desired[-1], name="desired")
    s.add_path(positions, name="end_effector")
    drawing = s.add_robot(robot, q[0])
    s.animate(drawing, t, q)
    return s


KIND = Kind(tables=_tables(), run=run, plot=plot, scene=scene)
