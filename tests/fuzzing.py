"""Mutated inputs, as a careless or hostile user writes them, for the property tests and the fuzz
benchmark (`benchmarks/fuzz_inputs.py`).

Each target takes ``draw(options, label)``, a function that picks one of `options`: hypothesis
(``data.draw(st.sampled_from(options))``) in the tests, a seeded random generator in the
benchmark. A target runs its input and returns normally or raises; the only exception a user
may see is an `OptarmError`. Targets also check properties of what they return (a robot that
loads has finite kinematics and dynamics; a converged constrained IK result is within its
limits; a simulation log is finite).
"""

from __future__ import annotations

import math
import re
import tomllib
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).parents[1]
PROBLEM_FILES = sorted((ROOT / "problems").glob("*.toml"))   # (trajopt and retime ones too)
STUDY_FILES = sorted((ROOT / "problems" / "studies").glob("*.toml"))
UR4_URDF = ROOT / "optarm" / "urdf" / "ur4.urdf"

Draw = Callable[[Sequence[Any], str], Any]


def mostly(valid: Sequence[Any], hostile: Sequence[Any]) -> list[Any]:
    """Options where the valid ones come up about four times as often as the hostile ones
    (several hostile arguments in one call would otherwise almost never leave a valid call)."""
    return [*valid] * max(1, 4 * len(hostile) // max(1, len(valid))) + [*hostile]

HOSTILE_NUMBERS = [0, -1, 1, 3, 10**18, -10**18, 2**63 - 1, 10**100, 1e308, -1e308, 1e-320,
                   1e-12, 0.0, -0.0, math.nan, math.inf, -math.inf]
HOSTILE_TEXT = ["abc", "", "pi/0", "-" * 500 + "1", "1e999", "2**2**2**2**2", "é", "x" * 5000]
HOSTILE = [*HOSTILE_NUMBERS, *HOSTILE_TEXT, True, False, None, [], [0, 1, 1e308, math.nan, "x"],
           [[1, 2], [3]], [1.0] * 7, {"a": 1}]
"""Values where numbers, names, flags and vectors go."""


# -- files ----------------------------------------------------------------------------------------

def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def _toml(data: dict) -> str:
    out = []
    for table, values in data.items():
        if isinstance(values, dict):
            nested = {k: v for k, v in values.items() if isinstance(v, dict)}
            out.append(f"[{table}]\n" + "".join(f"{k} = {_toml_value(v)}\n"
                                                for k, v in values.items() if k not in nested))
            out += [f"[{table}.{k}]\n" + "".join(f"{kk} = {_toml_value(vv)}\n"
                                                 for kk, vv in v.items())
                    for k, v in nested.items()]
    return "".join(out)


def _mutated_toml(draw: Draw, files: Sequence[Path]) -> str:
    """A shipped file with one value replaced (None: the key removed) or a table emptied."""
    path = draw(files, "file")
    data = tomllib.loads(path.read_text())
    table = draw(sorted(t for t in data if isinstance(data[t], dict) and data[t]), "table")
    values = data[table]
    nested = [k for k, v in values.items() if isinstance(v, dict) and v]
    if nested and draw([False, True], "nested"):
        values = values[draw(sorted(nested), "subtable")]
    key = draw(sorted(values), "key")
    value = draw(HOSTILE, "value")
    if value is None:
        del values[key]
    else:
        values[key] = value
    return _toml(data)


def problem_file(draw: Draw, folder: Path) -> None:
    """Load and run a mutated problem file."""
    from optarm.experiments import load_problem, run_problem

    path = folder / "mutated.toml"
    path.write_text(_mutated_toml(draw, PROBLEM_FILES))
    run_problem(load_problem(path))


def study_file(draw: Draw, folder: Path) -> None:
    """Load a mutated study file and run what loads on its first two samples."""
    import dataclasses

    from optarm.study import load_study, run_study

    path = folder / "mutated.toml"
    path.write_text(_mutated_toml(draw, STUDY_FILES))
    study = load_study(path)
    targets = None if study.targets is None else study.targets[:2]
    small = dataclasses.replace(study, samples=min(study.samples, 2), targets=targets)
    rows = run_study(small, folder / "study", chunk=2, progress=False)
    assert len(rows) == small.samples * len(small.robots) * len(small.methods)


# -- URDF ------------------------------------------------------------------------------------------

_ATTRIBUTE = re.compile(r'(\w+)="([^"]*)"')


def mutated_urdf(draw: Draw) -> str:
    """The shipped ur4 with one attribute value replaced, one element removed, or one joint's
    parent or child renamed (loops, two parents, missing links)."""
    text = UR4_URDF.read_text()
    kind = draw(["attribute", "element", "link"], "mutation")
    if kind == "attribute":
        spots = [m for m in _ATTRIBUTE.finditer(text) if m.group(1) != "filename"]
        spot = draw(spots, "attribute")
        value = draw([*map(str, HOSTILE_NUMBERS), *HOSTILE_TEXT, "0 0 0", "1e-320 0 0",
                      "nan 0 1", "1 2", "1 2 3 4", "-1", "0"], "value")
        return text[:spot.start(2)] + value.replace('"', "") + text[spot.end(2):]
    if kind == "element":
        tags = ["<inertial>", "<limit ", "<axis ", "<origin ", "<mass ", "<inertia ",
                "<parent ", "<child "]
        tag = draw(tags, "tag")
        starts = [m.start() for m in re.finditer(re.escape(tag), text)]
        start = draw(starts, "which")
        end = text.index("</inertial>", start) + 11 if tag == "<inertial>" else \
            text.index(">", start) + 1
        return text[:start] + text[end:]
    links = re.findall(r'<link name="([^"]+)"', text) + ["no_such_link"]
    spots = list(re.finditer(r'<(parent|child) link="([^"]+)"', text))
    spot = draw(spots, "joint end")
    return text[:spot.start(2)] + draw(links, "link") + text[spot.end(2):]


def urdf_text(draw: Draw, folder: Path) -> None:
    """Load a mutated URDF; what loads must have finite kinematics and dynamics."""
    import optarm

    path = folder / "mutated.urdf"
    path.write_text(mutated_urdf(draw))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = optarm.Robot.from_urdf(path)
    q = np.linspace(-0.5, 0.5, robot.nq)
    assert np.isfinite(robot.fk(q)).all() and np.isfinite(robot.jacobian(q)).all()
    assert np.isfinite(robot.mass_matrix(q)).all() and np.isfinite(robot.gravity(q)).all()


# -- ik.solve --------------------------------------------------------------------------------------

IK_KEYWORDS = ["line_search", "damping", "tol", "max_iter", "beta", "wrap", "limits", "solver",
               "error_tol", "restarts", "time_budget", "seed", "error_damping", "posture",
               "min_distance", "collision"]


def ik_call(draw: Draw, folder: Path) -> None:
    """ik.solve with hostile methods, tasks, guesses and options on the ur4; a converged result
    of a constrained method is within its limits."""
    import optarm
    from optarm import ik

    robot = _robot("ur4")
    method = draw(mostly(["gauss-newton", "qp", "nlp", "qp"], [*HOSTILE[:4], "newton", None]),
                  "method")
    reachable = robot.fk(np.array([0.3, -0.5, 0.8, 0.2]))
    task = draw(mostly([ik.Position(reachable[:3, 3]), ik.Pose(reachable),
                        ik.PositionRoll(np.r_[reachable[:3, 3], 0.3]), ik.Position([3.0, 0, 0])],
                       ["position", None, reachable]), "task")
    q_init = draw(mostly([np.zeros(4), np.full(4, 10.0), np.zeros(4).astype(">f8"),
                          [0, 0, 0, 0]], [np.zeros(3), np.full(4, np.nan), "abc",
                                          np.zeros((1, 4))]), "q_init")
    options = {}
    for _ in range(draw([0, 1, 2, 3], "option count")):
        key = draw(IK_KEYWORDS, "option")
        options[key] = draw(mostly(_ik_values(robot, key), HOSTILE), key)
    if method in ("qp", "nlp"):
        options.setdefault("time_budget", 0.5)   # restarts from an unreachable target
    result = ik.solve(robot, task, q_init, method=method, **options)
    assert isinstance(result, optarm.ik.IKResult)
    if result.converged and method in ("qp", "nlp"):
        lower, upper = options.get("limits", (robot.lower, robot.upper))
        assert (result.q >= np.asarray(lower) - 1e-9).all()
        assert (result.q <= np.asarray(upper) + 1e-9).all()
    if result.converged:   # on its target, by FK (not the solver's own error)
        tolerance = options.get("error_tol", _default("error_tol"))
        assert _task_error(robot, task, result.q) <= tolerance + 1e-9, (task, result)


def _default(option: str) -> float:
    """An option's default, read from the options classes (the same for every method)."""
    import dataclasses

    from optarm import ik

    defaults = {f.default for cls in (ik.QPOptions, ik.NLPOptions, ik.GaussNewtonOptions)
                for f in dataclasses.fields(cls) if f.name == option}
    assert len(defaults) == 1, defaults
    return defaults.pop()


def _angle(R: np.ndarray) -> float:
    """The angle [rad] of a rotation matrix, accurate near 0 (arccos of the trace is not: its
    error there is ~1.5e-8) and near π."""
    sine = np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    return float(np.arctan2(sine, (np.trace(R) - 1) / 2))


def _task_error(robot, task, q) -> float:
    """The error of a fuzzed task at q from FK alone: position, rotation angle, roll."""
    import optarm
    from optarm import ik

    T = robot.fk(q)
    if isinstance(task, ik.Pose):
        R = task.target[:3, :3].T @ T[:3, :3]
        angle = _angle(R)
        return float(np.hypot(np.linalg.norm(T[:3, 3] - task.target[:3, 3]), angle))
    position = np.linalg.norm(T[:3, 3] - task.target[:3])
    if isinstance(task, ik.PositionRoll):
        roll = optarm.wrap_angles(optarm.rpy_from_matrix(T[:3, :3])[0] - task.target[3])
        return float(np.hypot(position, roll))
    return float(position)


def _ik_values(robot, key: str) -> list:
    from optarm import ik

    z = np.zeros(robot.nq)
    return {
        "limits": [(z - 1, z + 1), (z + 10, z + 16.28), (z + np.inf, z + 1), (z + 1, z - 1),
                   (z - np.inf, z + 2), (z, z)],
        "posture": [ik.Posture(z, 0.1), ik.Posture(z[:2], 1.0)],
        "solver": ["ipopt", "daqp", "fatrop", "nope"],
        "collision": [object()],
        "line_search": [True, False], "wrap": [True, False], "max_iter": [1, 5, 50],
        "restarts": [0, 2], "seed": [0, 7], "beta": [0.5, 0.9], "time_budget": [0.01, 0.0],
    }.get(key, [1e-6, 1e-3, 0.1])



COMPOSED_ROBOTS = {"ur4": "forearm_link", "ur5": "forearm_link", "panda": "panda_link4"}
"""The robots of the composed target, each with a frame in mid-chain (a second task's frame)."""


def composed_call(draw: Draw, folder: Path) -> None:
    """Composed IK on several robots: 1–3 tasks (weights, tolerances, frames along the chain)
    and 0–2 constraints, on every method, from hostile guesses and options. A converged result
    is within the limits, every constraint within its tolerance and the goal tasks' error
    within error_tol — each error recomputed from FK here, not read from the solver."""
    from optarm import ik

    name = draw(list(COMPOSED_ROBOTS), "robot")
    robot, middle = _robot(name), COMPOSED_ROBOTS[name]
    q_true = [robot.mid_limits + 0.3 * np.sin(np.arange(robot.nq) + k) for k in range(3)][
        draw([0, 1, 2], "pose")]
    T, M = robot.fk(q_true), robot.fk(q_true, middle)
    rest = robot.mid_limits
    tolerance = draw(mostly([0.0, 0.0, 0.02, [0.0, 0.0, 0.05]], HOSTILE[:8]), "tolerance")
    weight = draw(mostly([1.0, 1.0, 0.1, [1.0, 2.0, 0.5]], HOSTILE[:8]), "weight")
    menu = {
        "position": lambda: ik.Position(T[:3, 3], tolerance=tolerance, weight=weight),
        "pose": lambda: ik.Pose(T),
        "axis": lambda: ik.Axis(None, [0, 0, 1], T[:3, 2], tolerance=0.05),
        "middle": lambda: ik.Position(M[:3, 3], middle, weight=0.5),
        "posture": lambda: ik.Posture(rest, 0.01),
        "secondary": lambda: ik.Posture(rest, 0.1, secondary=True),
        "unreachable": lambda: ik.Position([5.0, 0.0, 0.0]),
        "hostile": lambda: ik.Position(draw(HOSTILE[:14], "target")),
    }
    tasks = [menu[draw(mostly(["position", "pose", "axis", "middle", "posture", "secondary",
                                "unreachable"], ["hostile"]), "task")]()
             for _ in range(draw([1, 1, 2, 3], "task count"))]
    hard = {
        "cone": lambda: ik.Axis(None, [0, 0, 1], T[:3, 2], tolerance=0.1),
        "band": lambda: ik.Position([0, 0, M[2, 3]], middle, tolerance=[np.inf, np.inf, 0.05]),
        "rigid": lambda: ik.RelativePose(np.linalg.inv(M) @ T, robot.ee_frame, middle),
        "exact": lambda: ik.Position(M[:3, 3], middle),
    }
    constraints = [hard[draw(list(hard), "constraint")]()
                   for _ in range(draw([0, 0, 1, 2], "constraint count"))]
    method = draw(mostly(["qp", "qp", "nlp", "gauss-newton"], ["newton", None, 3]), "method")
    q_init = draw(mostly([rest, q_true + 0.2, rest - 0.3],
                         [np.full(robot.nq, np.nan), np.zeros(robot.nq + 1), "q"]), "q_init")
    options = {"time_budget": 0.5, "restarts": draw([0, 2], "restarts")}
    for _ in range(draw([0, 1], "option count")):
        key = draw(["error_tol", "max_iter", "seed", "tol", "solver"], "option")
        options[key] = draw(mostly(_ik_values(robot, key), HOSTILE), key)
    result = ik.solve(robot, tasks, q_init, method=method, constraints=constraints, **options)
    if not result.converged:
        return
    q = result.q
    assert (q >= robot.lower - 1e-9).all() and (q <= robot.upper + 1e-9).all(), q
    for c in constraints:
        assert _composed_rows(robot, c, q) <= ik.CONSTRAINT_TOLERANCE + 1e-9, (c, result)
    goal = [_composed_rows(robot, t, q) for t in tasks if t.goal]
    error_tol = options.get("error_tol", _default("error_tol"))
    assert float(np.linalg.norm(goal)) <= error_tol + 1e-9, (tasks, result)


def _composed_rows(robot, task, q) -> float:
    """|the dead-zoned error rows| of a composed target's task at q, from FK alone (rows whose
    weight is 0 do not count, as in the solvers' goal error; the target's poses have tolerance
    0)."""
    from optarm import ik

    T = robot.fk(q, task.frame)
    if isinstance(task, ik.RelativePose):
        T = np.linalg.inv(robot.fk(q, task.relative_to)) @ T
    if isinstance(task, (ik.Pose, ik.RelativePose)):
        target = task.target.reshape(4, 4)
        R = target[:3, :3].T @ T[:3, :3]
        angle = _angle(R)
        return float(np.hypot(np.linalg.norm(T[:3, 3] - target[:3, 3]), angle))   # (tol. 0)
    if isinstance(task, ik.Axis):
        axis = T[:3, :3] @ np.asarray(task.axis)
        angle = np.arctan2(np.linalg.norm(np.cross(axis, task.direction)), axis @ task.direction)
        return max(0.0, float(angle) - float(task.tolerance))
    e = T[:3, 3] - task.target
    t = np.broadcast_to(task.tolerance, 3)
    inside = np.where(np.broadcast_to(task.weight, 3) > 0, np.maximum(np.abs(e) - t, 0), 0)
    return float(np.linalg.norm(inside))

# -- trajectories and simulation ------------------------------------------------------------------

SMALL = [0.0, 0.01, 0.05, 1, 3, -1, 1e-320, 1e308, math.nan, math.inf, "a", None, [0.1] * 4]


def trajectory_call(draw: Draw, folder: Path) -> None:
    """Quintic, its sampling and ruckig check, simulate.run and track_line with hostile values
    (bounded costs); a simulation log is finite."""
    from optarm import simulate, trajectory

    robot = _robot("ur4")
    entry = draw(["quintic", "ruckig", "simulate", "track_line"], "entry")
    if entry in ("quintic", "ruckig"):
        traj = trajectory.Quintic(draw(mostly([np.zeros(4), 0.0], ["a", [np.nan] * 4, [0, 1]]),
                                       "start"),
                                  draw(mostly([np.ones(4), 1.0], [[1e308] * 4, None]), "end"),
                                  draw(mostly([0.5, 2.0], SMALL), "duration"))
        if entry == "quintic":
            traj.sample(draw(mostly([1e-3, 0.01], [1e-12, 0.0, -1, math.nan, "x", 10.0]), "dt"))
            traj.at_time(draw(mostly([0.0, 0.3], [-1, math.nan, math.inf, "t", [0.1, 0.2]]),
                              "t"))
        else:
            limits = mostly([1.0, [1.0] * 4, [2.0, 3.0, 1.0, 5.0]],
                            [[1.0, 2.0], 1e-300, 1e300, "abc", -1, math.nan, np.ones((2, 4))])
            trajectory.compare_with_ruckig(traj, draw(limits, "v"), draw(limits, "a"),
                                           draw(limits, "j"))
    elif entry == "simulate":
        log = simulate.run(robot, draw(mostly([np.zeros(4)], [np.zeros(3), "q", [np.inf] * 4]),
                                       "q0"),
                           draw([np.zeros(4), np.ones(4) * 100], "qd0"),
                           draw(mostly([0.05, 0.2], SMALL), "duration"),
                           dt=draw(mostly([1e-3, 1.0], [1e-12, 0, "x"]), "dt"),
                           damping=draw(mostly([0.0, 1.0, 1e6], [-1, "abc", {"a": 1}, [1, 2]]),
                                        "damping"),
                           torque=draw(mostly([None, lambda t, q, qd: np.ones(4)],
                                              [5, lambda t, q, qd: np.full(4, np.nan),
                                               lambda t, q, qd: "abc",
                                               lambda t, q, qd: np.zeros(2)]), "torque"))
        assert np.isfinite(log.q).all() and np.isfinite(log.energy).all()
    else:
        start = robot.fk(np.array([0.3, -0.5, 0.8, 0.2]))[:3, 3]
        trajectory.track_line(robot, draw(mostly([start], [[3.0, 0, 0], "p", [0, 0]]), "p0"),
                              draw(mostly([start + 0.02], [[np.nan, 0, 0]]), "p1"),
                              draw(mostly([0.05, 0.2], SMALL), "duration"),
                              level=draw(mostly(["position", "velocity", "acceleration"],
                                                ["jerk", 3]), "level"),
                              dt=draw(mostly([1e-3, 0.01], [1e-12, -1, math.nan]), "dt"),
                              gains=draw(mostly([None], [{"kp": 10.0}, {"kp": math.nan},
                                                         {"kp": -1}, {"zz": 1}, "g"]), "gains"))


def trajopt_call(draw: Draw, folder: Path) -> None:
    """trajectory.optimize, retime, Optimizer.solve (full or a real-time iteration: prepare and
    feedback with hostile shifts and states) and receding_horizon with hostile goals,
    durations, costs, limits and knots (small: bounded costs) on the ur4; a usable motion is
    within its limits on a dense resampling and ends at rest."""
    from optarm import ik, trajectory

    robot = _robot("ur4")
    q0 = np.array([0.3, -0.5, 0.8, 0.2])
    reach = robot.fk(q0 + 0.3)
    entry = draw(["optimize", "retime", "optimizer", "receding"], "entry")
    goal = draw(mostly([q0 + 0.3, ik.Position(reach[:3, 3]), ik.Pose(reach)],
                       [q0 + 100.0, [np.nan] * 4, "goal", ik.Position([5.0, 0, 0]), None,
                        np.zeros(3)]), "goal")
    cost = draw(mostly(["time", "jerk", "acceleration", "effort"],
                       ["nope", {"jerk": -1.0}, {"time": math.nan}, 3]), "cost")
    duration = draw(mostly([None] if cost == "time" else [1.0, 2.0],   # (mostly consistent)
                           [None, 1.0, 0.0, -1.0, 1e-12, 1e9, math.nan, "d"]), "duration")
    limit = draw(mostly([None, 2.0], [0.0, -1.0, math.nan, [1.0, 2.0], "v"]), "limit")
    knots = draw(mostly([6, 8], [2, 0, 10**9, 3.5, "k"]), "knots")
    if entry == "optimize":
        traj = trajectory.optimize(robot, q0, goal, duration, cost, knots=knots,
                                   velocity_limit=limit, max_iter=60)
    elif entry == "retime":
        path = draw(mostly([np.linspace(q0, q0 + 0.5, 5)], [np.zeros((1, 4)), [[np.nan] * 4] * 3,
                                                           np.zeros((3, 3)), "w"]), "waypoints")
        timed = trajectory.retime(robot, path, velocity_limit=limit,
                                  grid=draw(mostly([50], [1, 0, 10**9]), "grid"))
        assert np.isfinite(timed.duration)
        return
    else:
        mode = draw(mostly(["full", "rti"], ["fast", 3, None]), "mode")
        optimizer = trajectory.Optimizer(robot, knots, cost if isinstance(cost, str) else "jerk",
                                         velocity_limit=limit, mode=mode)
        if entry == "optimizer":
            traj = optimizer.solve(q0, goal, duration)
            if mode == "rti" and traj.usable:   # one real-time iteration, hostile parts
                shift = draw(mostly([0.05, 0.0], [-1.0, math.nan, "s", 1e9]), "shift")
                state = draw(mostly([traj.sample([0.05])[0][0]], [q0 + 100.0, [np.nan] * 4,
                                                                  "q", np.zeros(3)]), "state")
                optimizer.prepare(goal, duration, traj, shift)
                traj = optimizer.feedback(state)
        else:
            log = trajectory.receding_horizon(optimizer, q0, goal, steps=draw([1, 3], "steps"),
                                              duration=duration)
            assert len(log.q) >= 1
            return
    if traj.usable:
        q, qd, _ = traj.sample(np.linspace(0, traj.duration, 101))
        assert (q >= robot.lower - 1e-6).all() and (q <= robot.upper + 1e-6).all()
        assert (np.abs(qd) <= traj.limits.velocity * (1 + 1e-6)).all()
        np.testing.assert_allclose(traj.qd[-1], 0, atol=1e-7)


# -- the other public entry points -------------------------------------------------------------

def robot_call(draw: Draw, folder: Path) -> None:
    """The `Robot` methods with hostile configurations, frames and batch inputs; what they
    return for a good q is finite."""
    robot = _robot("ur4")
    q = draw(mostly([np.zeros(4), np.full(4, 0.3), [0.1, 0.2, 0.3, 0.4]],
                    [*HOSTILE[:12], np.zeros(3), np.full(4, np.nan), np.zeros((2, 4)), "q"]),
             "q")
    method = draw(["fk", "jacobian", "rnea", "mass_matrix", "coriolis", "forward_dynamics",
                   "batch", "gravity"], "method")
    if method == "fk":
        out = robot.fk(q, frame=draw(mostly([None, "ee_link", "world"],
                                            ["nowhere", 3, "", "x" * 5000]), "frame"))
    elif method == "batch":
        out = robot.batch(draw(mostly(["fk", "rnea"], ["nope", 3, None]), "function"),
                          draw(mostly([np.zeros((3, 4))], [np.zeros((3, 5)), np.full((2, 4),
                                                           np.inf), "x", []]), "inputs"))
    elif method in ("rnea", "forward_dynamics"):
        out = getattr(robot, method)(q, draw(mostly([np.zeros(4)], HOSTILE[:10]), "qd"),
                                     draw(mostly([np.zeros(4)], HOSTILE[:10]), "third"))
    elif method == "coriolis":
        out = robot.coriolis(q, draw(mostly([np.ones(4)], HOSTILE[:10]), "qd"))
    else:
        out = getattr(robot, method)(q)
    assert np.isfinite(np.asarray(out, dtype=float)).all()


def collision_call(draw: Draw, folder: Path) -> None:
    """CollisionModel with hostile obstacles, capsules, pairs and options; its distances at a
    good q are finite."""
    from optarm.collision import Capsule, CollisionModel, Plane, Sphere

    robot = _robot("ur4")
    obstacles = draw(mostly([[], [Sphere([0.3, 0, 0.3], 0.1)],
                             [Capsule([0, 0, 0], [0, 0, 1], 0.05), Plane([0, 0, 1], -0.1)]],
                            [5, "sphere", [None], [[0.3, 0, 0.3, 0.1]], None]), "obstacles")
    options = {}
    for _ in range(draw([0, 1, 2], "option count")):
        key = draw(["capsules", "ignore", "touching", "samples", "near", "seed", "srdf",
                    "self_collision"], "option")
        options[key] = draw(mostly({
            "capsules": [{"link_2": ([0, 0, 0], [0, 0, 0.2], 0.05)}],
            "ignore": [[("link_2", "link_4")], []], "touching": [0.01, 0.0],
            "samples": [0, 50], "near": [0.1, 1.0], "seed": [0, 3],
            "srdf": [], "self_collision": [True, False]}[key] or [None],
            [*HOSTILE[:14], {"nowhere": 1}, [("a",)], folder / "missing.srdf"]), key)
    cm = CollisionModel(robot, obstacles=obstacles, **options)
    assert np.isfinite(cm.distances(np.zeros(4))).all()


def controller_call(draw: Draw, folder: Path) -> None:
    """ik.VelocityController and its step with hostile tasks, limits, options and states; a tick
    that returns is finite and within the velocity limits."""
    from optarm import ik

    robot = _robot("ur4")
    target = robot.fk(np.array([0.3, -0.5, 0.8, 0.2]))
    tasks = draw(mostly([ik.Pose(target), [ik.Position(target[:3, 3]), ik.Posture(np.zeros(4),
                                                                                  0.1)]],
                        [None, [], "pose", [ik.Posture(np.zeros(4), secondary=True)]]), "tasks")
    dt = draw(mostly([1e-3, 0.01], HOSTILE[:12]), "dt")
    limits = draw(mostly([None, ik.Limits(acceleration=5.0), ik.Limits(velocity=0.5)],
                         [ik.Limits(velocity="1"), ik.Limits(lower=np.inf),
                          ik.Limits(acceleration=-1.0), ik.Limits(configuration_gain=2.0),
                          "limits", 5]), "limits")
    options = {}
    for _ in range(draw([0, 1, 2], "option count")):
        key = draw(["gains", "damping", "min_distance", "margin", "collision_gain"], "option")
        options[key] = draw(mostly([0.5, 0.01, 1.0], HOSTILE[:14]), key)
    controller = ik.VelocityController(robot, tasks, dt, limits=limits, **options)
    q = draw(mostly([np.zeros(4), np.full(4, 3.0)], [np.full(4, np.nan), np.zeros(3), "q",
                                                      [1e308] * 4]), "q")
    qd = controller.step(q)
    assert np.isfinite(qd).all()
    assert (np.abs(qd) <= controller.limits.velocity * (1 + 1e-9)).all()


def batch_and_codegen_call(draw: Draw, folder: Path) -> None:
    """ik.solve_batch and codegen.generate with hostile tasks, guesses, names and folders."""
    from optarm import codegen, ik

    robot = _robot("ur4")
    if draw(["batch", "codegen"], "entry") == "batch":
        target = robot.fk(np.array([0.3, -0.5, 0.8, 0.2]))
        ik.solve_batch(robot, draw(mostly([[ik.Position(target[:3, 3])] * 3],
                                          [None, [], [None], "x", [ik.Pose(target), "p"]]),
                                   "tasks"),
                       draw(mostly([np.zeros(4), np.zeros((3, 4))],
                                   [np.zeros((2, 4)), np.full(4, np.nan), "q"]), "q_init"),
                       workers=draw(mostly([1, 2], [0, -1, 10**9, "2", 1.5]), "workers"))
    else:
        codegen.generate(robot, draw(mostly([("fk",), ("rnea", "fk_batch")],
                                            [("nope",), "fk", (), None, (3,)]), "functions"),
                         draw(mostly([folder / "out"], ["", "/proc/self/fdinfo",
                                                        folder / "x" / ("y" * 300)]), "directory"),
                         prefix=draw(mostly([None, "ur4x"], ["a" * 5000, "9x", "", "x__y", 3]),
                                     "prefix"))


_ROBOTS: dict[str, Any] = {}


def _robot(name: str):
    if name not in _ROBOTS:
        import optarm
        _ROBOTS[name] = optarm.load_robot(name)
    return _ROBOTS[name]


TARGETS: dict[str, Callable[[Draw, Path], None]] = {
    "problem files": problem_file, "study files": study_file, "URDF text": urdf_text,
    "ik.solve": ik_call, "composed IK": composed_call,
    "trajectories and simulation": trajectory_call,
    "trajectory optimization": trajopt_call,
    "Robot methods": robot_call, "CollisionModel": collision_call,
    "VelocityController": controller_call, "solve_batch and codegen": batch_and_codegen_call,
}
"""Every fuzz target by name."""
