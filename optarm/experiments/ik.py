"""The "ik" problem kind: tasks, constraints, a guess and solver options, run by `ik.solve`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from optarm import collision, ik, plots, viz
from optarm.errors import InputError, ProblemError
from optarm.experiments.scene import read_scene
from optarm.experiments.schema import Kind, Outcome, Problem, Reader, read_toml
from optarm.experiments.tasks import TASK_KEYS, problem_tasks
from optarm.robot import Robot
from optarm.rotations import matrix_from_rpy

SOLVER_KEYS = ("method", "q_init", "line_search", "damping", "tol", "max_iter", "beta", "wrap",
               "error_tol", "solver", "lower", "upper", "restarts", "time_budget", "seed",
               "error_damping")
EXPECT_KEYS = ("converged", "status", "max_iterations", "min_iterations", "max_error",
               "min_error", "max_abs_q", "min_abs_q", "max_limit_violation",
               "min_limit_violation", "max_gradient", "min_restarts", "max_restarts",
               "lower", "upper", "min_clearance", "max_clearance", "max_violation")
COLLISION_KEYS = ("scene", "spheres", "capsules", "planes", "boxes", "self_collision",
                  "min_distance", "fit")
"""The [collision] table: a scene file's obstacles (`optarm.experiments.scene`, its path
relative to the file), then obstacles as rows [x, y, z, r], [ax, ay, az, bx, by, bz, r],
[nx, ny, nz, offset], [x, y, z, roll, pitch, yaw, sx, sy, sz] (a box: its centre, orientation
and full sizes; world frame, m, rad), whether self pairs count, the clearance, and the most
capsules fitted to a link (`fit`, 1 to 64; default 1)."""


def collision_options(problem: Problem, robot: Robot) -> dict:
    """`collision` and `min_distance` keywords from the [collision] table (empty without)."""
    if "collision" not in problem.allowed:   # a kind without obstacles
        return {}
    table = problem.reader("collision")
    if not table.values:
        return {}
    return {"collision": _collision_model(table, robot),
            "min_distance": table.number("min_distance", 0.0)}


def collision_file(path: str | Path, robot: Robot) -> collision.CollisionModel:
    """The collision model of a TOML file's [collision] table (the problem files' format).

    Raises:
        ProblemError: unreadable file, TOML syntax, other tables, bad keys or obstacles.
    """
    data = read_toml(path)
    if set(data) != {"collision"}:
        raise ProblemError(f"{path}: a collision file has one [collision] table (keys "
                           f"{', '.join(COLLISION_KEYS)}). Got {sorted(data)}.")
    return _collision_model(Reader(str(path), "collision", data["collision"], COLLISION_KEYS),
                            robot)


def _collision_model(table: Reader, robot: Robot) -> collision.CollisionModel:
    obstacles = read_scene(Path(table.path).parent / table.string("scene")) \
        if table.has("scene") else []
    for key, columns, make in (
            ("spheres", 4, lambda r: collision.Sphere(r[:3], r[3])),
            ("capsules", 7, lambda r: collision.Capsule(r[:3], r[3:6], r[6])),
            ("planes", 4, lambda r: collision.Plane(r[:3], r[3])),
            ("boxes", 9, lambda r: collision.Box(r[6:9], _pose(r[:6])))):
        if table.has(key):
            for row in table.matrix(key, columns):
                try:
                    obstacles.append(make([float(x) for x in row]))
                except InputError as error:
                    raise ProblemError(f"{table.path}: [collision] {key}: {error}") from None
    return collision.CollisionModel(robot, obstacles=obstacles,
                                    self_collision=table.boolean("self_collision", True),
                                    fit=table.integer("fit", 1, minimum=1, maximum=64))


def _pose(row: list[float]) -> np.ndarray:
    """(4, 4) from x, y, z [m], roll, pitch, yaw [rad] (a box row: pose, then its size)."""
    T = np.eye(4)
    T[:3, 3] = row[:3]
    T[:3, :3] = matrix_from_rpy(row[3:6])
    return T


def make_task(problem: Problem, robot: Robot) -> ik.Task:
    """The first ik task of a problem (its [task] table, else its first [[tasks]] entry)."""
    tasks, constraints = problem_tasks(problem, robot)
    return (tasks or constraints)[0]


def solve_options(problem: Problem, robot: Robot) -> dict:
    """Keyword arguments of `ik.solve` from the [solver] and [posture] tables."""
    solver = problem.reader("solver")
    options = {}
    method = solver.string("method", "gauss-newton")
    if method not in ik.METHODS:
        raise ProblemError(f"{problem.path}: [solver] method must be one of "
                           f"{', '.join(sorted(ik.METHODS))}. Got {method!r}.")
    options["method"] = method
    for key in ("line_search", "wrap"):
        if solver.has(key):
            options[key] = solver.boolean(key)
    for key in ("damping", "tol", "beta", "error_tol", "time_budget", "error_damping"):
        if solver.has(key):
            options[key] = solver.number(key)
    for key in ("max_iter", "restarts", "seed"):
        if solver.has(key):
            options[key] = solver.integer(key)
    if solver.has("solver"):
        options["solver"] = solver.string("solver")
    if solver.has("lower") or solver.has("upper"):
        options["limits"] = (solver.vector("lower", robot.nq, default=robot.lower),
                             solver.vector("upper", robot.nq, default=robot.upper))
    posture = problem.reader("posture")
    if posture.values:
        options["posture"] = ik.Posture(posture.vector("q", robot.nq),
                                        posture.number("weight"))
    return {**options, **collision_options(problem, robot)}


def run(problem: Problem):
    """Solve the problem's IK and summarise the result."""
    robot = problem.robot()
    tasks, constraints = problem_tasks(problem, robot)
    options = solve_options(problem, robot)
    q_init = problem.reader("solver").vector("q_init", robot.nq, default=np.zeros(robot.nq))
    res = ik.solve(robot, tasks, q_init, constraints=constraints, **options)
    expect = problem.reader("expect")
    limits = options.get("limits", (robot.lower, robot.upper))
    if expect.has("lower") or expect.has("upper"):  # the limits the result is checked against
        limits = (expect.vector("lower", robot.nq, default=limits[0]),
                  expect.vector("upper", robot.nq, default=limits[1]))
    violation = float(np.max(np.maximum(limits[0] - res.q, 0) + np.maximum(res.q - limits[1], 0)))
    summary = {
        "method": res.method, "status": res.status, "converged": res.converged,
        "iterations": res.iterations, "error": res.error, "gradient": float(res.gradients[-1]),
        "abs_q": float(np.abs(res.q).max()), "limit_violation": violation,
        "restarts": res.restarts, "violation": _violation(res, constraints),
        "solve_time": res.solve_time, "q": res.q.tolist(),
    }
    if "collision" in options:   # the smallest distance of the result [m]
        distances = options["collision"].distances(res.q)
        summary["clearance"] = float(distances.min(initial=np.inf))
    return res, summary


def _violation(res: ik.IKResult, constraints: list[ik.Task]) -> float:
    """The largest excess of a constraint row over its tolerance (0 when all hold)."""
    worst = 0.0
    for e, c in zip(res.constraint_errors, constraints, strict=True):
        worst = max(worst, float((np.abs(e) - c.row_numbers("tolerance", e.size)).max()))
    return worst


def problem_of(problem: Problem, robot: Robot) -> ik.Problem:
    """The `ik.Problem` of a problem file (its tasks and constraints), e.g. to export as C.

    Raises:
        ProblemError: the file is not of kind "ik" (a servo file exports with --controller).
    """
    if problem.kind != "ik":
        hint = " (a servo file's tick exports with --controller)" if problem.kind == "servo" \
            else ""
        raise ProblemError(f"{problem.path}: an IK problem comes from a problem of kind "
                           f"\"ik\"; this one is {problem.kind!r}{hint}.")
    return ik.Problem(*problem_tasks(problem, robot))


def plot(outcome: Outcome, path: Path) -> Path:
    """The convergence plot of the solve."""
    return plots.ik_convergence(outcome.result, path, title=f"{outcome.problem.name}: "
                                f"{outcome.result.status} in {outcome.result.iterations} it.")


def scene(outcome: Outcome) -> viz.Scene:
    """The robot at the solution, each task's frame and its target."""
    problem = outcome.problem
    robot = problem.robot()
    s = viz.Scene()
    q = outcome.result.q
    s.add_robot(robot, q)
    tasks, constraints = problem_tasks(problem, robot)
    for k, task in enumerate([*tasks, *constraints]):
        draw_task(s, robot, q, task, f"task{k}")
    cm = collision_options(problem, robot).get("collision")
    if cm is not None:
        s.add_obstacles(cm.obstacles)
        s.add_capsules(cm, outcome.result.q)
    return s


def draw_task(s: viz.Scene, robot: Robot, q: np.ndarray, task: ik.Task, name: str) -> None:
    """A task's frame at q (axes) and its target.

    A ball at a position, axes at a pose, a line along a direction or to a point.
    """
    frame = task.frames()[0] if task.frames() else None
    T = robot.fk(q, frame) if task.frames() else None
    if T is not None:
        s.add_frame(T, f"{name}/frame", length=0.08)
    target = task.target
    if isinstance(task, (ik.Pose,)):
        s.add_frame(target, f"{name}/target", length=0.12)
    elif isinstance(task, ik.Orientation) and T is not None:
        placed = np.eye(4)
        placed[:3, :3], placed[:3, 3] = target, T[:3, 3]
        s.add_frame(placed, f"{name}/target", length=0.12)
    elif isinstance(task, (ik.Position, ik.PositionRoll, ik.Com)):
        s.add_marker(target[:3], f"{name}/target")
    elif isinstance(task, ik.LookAt) and T is not None:
        s.add_marker(target, f"{name}/target")
        s.add_line(T[:3, 3], target, f"{name}/sight")
    elif isinstance(task, ik.Axis) and T is not None:
        s.add_line(T[:3, 3], T[:3, 3] + 0.2 * target, f"{name}/direction")


KIND = Kind(
    tables={"task": TASK_KEYS, "tasks": TASK_KEYS, "constraints": TASK_KEYS,
            "solver": SOLVER_KEYS, "posture": ("q", "weight"), "collision": COLLISION_KEYS,
            "expect": EXPECT_KEYS},
    run=run,
    plot=plot,
    scene=scene,
    arrays=("tasks", "constraints"),
)
