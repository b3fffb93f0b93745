"""The `optarm` command line: one subcommand per job, one readable line per error."""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from optarm import codegen, ik, viz
from optarm._validate import output_directory, output_file
from optarm.benchmark import FUNCTIONS, machine, markdown_table, python_calls
from optarm.collision import CollisionModel
from optarm.compile import c_name, store
from optarm.errors import InputError, MissingDependency, OptarmError, URDFWarning
from optarm.experiments import load_problem, load_problems, plot_outcome, run_problem, scene_of
from optarm.experiments.ik import collision_file, problem_of
from optarm.experiments.scene import read_scene
from optarm.experiments.servo import controller_of
from optarm.robot import Robot, robot_from_spec, shared_robot
from optarm.robot.registry import SHIPPED, robot_names
from optarm.study import load_study, run_study

__all__ = ["main", "json_safe"]

FUNCTIONS_DEFAULT = "fk,jacobian,rnea"
"""What `optarm codegen` exports without --functions or --problem."""


def _fmt(x: float) -> str:
    return "inf" if np.isposinf(x) else "-inf" if np.isneginf(x) else f"{x:.6g}"


def info_text(robot: Robot) -> str:
    """A human-readable description of a robot: joints, axes, limits, frames."""
    lines = [f"{robot.name}: {robot.nq} moving joints, end-effector frame '{robot.ee_frame}'"]
    header = ("joint", "type", "axis", "lower", "upper", "velocity", "effort", "mass")
    rows = [header]
    for joint, body in zip(robot.joints, robot.bodies, strict=True):
        axis = " ".join(f"{a:g}" for a in np.round(joint.axis, 6))
        kind = joint.kind if joint.mimic is None else (
            f"{joint.kind} = {joint.mimic.multiplier:g}·{joint.mimic.joint}"
            f"{joint.mimic.offset:+g}")
        rows.append((joint.name, kind, f"({axis})", _fmt(joint.lower), _fmt(joint.upper),
                     _fmt(joint.velocity_limit), _fmt(joint.effort_limit), f"{body.mass:g}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    for r in rows:
        cells = "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True))
        lines.append(("  " + cells).rstrip())
    lines.append(f"frames ({len(robot.frame_names)}): " + ", ".join(robot.frame_names))
    joint = robot.frame(robot.ee_frame).joint
    model = robot.symbolic
    moving = {model.coordinate_of[k] for k in model.ancestors(joint)} if joint >= 0 else set()
    idle = [name for k, name in enumerate(robot.joint_names) if k not in moving]
    if idle:
        lines.append(f"joints that do not move '{robot.ee_frame}' ({len(idle)}): "
                     + ", ".join(idle) + " (IK on that frame keeps them as given)")
    T = robot.fk(np.zeros(robot.nq))
    lines.append("ee position at q = 0 [m]: " + " ".join(f"{v:.5f}" for v in T[:3, 3]))
    lines.append(f"IK of '{robot.ee_frame}' in closed form (ik.all_solutions): "
                 f"{ik.decomposition(robot)}")
    return "\n".join(lines)


def _cmd_info(args: argparse.Namespace) -> int:
    print(info_text(robot_from_spec(args.robot)))
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:
    rows = [("robot", "nq", "end-effector frame", "source")]
    missing = []
    for name in robot_names():
        source = "shipped" if name in SHIPPED else "example-robot-data"
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", URDFWarning)
                robot = shared_robot(name)
        except MissingDependency:
            missing.append(name)
            continue
        except OptarmError as error:   # (one description that does not load: say so, go on)
            rows.append((name, "-", "-", f"{source}: does not load ({type(error).__name__})"))
            continue
        rows.append((name, str(robot.nq), robot.ee_frame, source))
    print(_table(rows))
    print("chain<N>: a generated chain of N revolute joints (e.g. chain12); or a path to a "
          ".urdf, .xacro or MJCF file")
    if missing:
        print(f"not installed ({', '.join(missing)}): pip install 'optarm[robots]'")
    return 0


def _table(rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                     for r in rows)


def _expect_text(outcome) -> str:
    if not outcome.checks:
        return "-"
    failed = [c for c in outcome.checks if not c.ok]
    if not failed:
        return "ok"
    return "FAIL " + "; ".join(f"{c.key}: expected {c.expected}, got {c.actual}" for c in failed)


def json_safe(value):
    """`value` as valid JSON data: arrays as lists, NumPy scalars as numbers, NaN/±inf as null."""
    if hasattr(value, "tolist") and not isinstance(value, str):   # arrays and NumPy scalars
        value = value.tolist()
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, bool | str | int) or value is None:
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return str(value)


def _cmd_solve(args: argparse.Namespace) -> int:
    problems = load_problems(args.path)  # every file is checked before anything runs
    if args.plot:
        output_directory(args.plot, "optarm solve --plot", own={})
    outcomes = []
    for problem in _progress(problems, "solving"):
        outcomes.append(run_problem(problem))
        if args.plot:
            plot_outcome(outcomes[-1], args.plot)
    if args.json:
        doc = [{"problem": o.problem.name, "path": o.problem.path, "kind": o.problem.kind,
                "robot": o.problem.robot_name, **o.summary, "passed": o.passed,
                "checks": [{"key": c.key, "expected": c.expected, "actual": c.actual,
                            "ok": c.ok} for c in o.checks]} for o in outcomes]
        print(json.dumps(json_safe(doc), indent=2, allow_nan=False))
    else:
        rows = [("problem", "robot", "method", "status", "iter", "error", "expect")]
        for o in outcomes:
            s = o.summary
            rows.append((o.problem.name, o.problem.robot_name, str(s.get("method", "")),
                         str(s.get("status", "")), str(s.get("iterations", "")),
                         f"{s['error']:.3g}" if "error" in s else "", _expect_text(o)))
        print(_table(rows))
        passed = sum(o.passed for o in outcomes)
        print(f"{passed} of {len(outcomes)} problems met their expectations.")
    return 0 if all(o.passed for o in outcomes) else 1


def _progress(items, label: str):
    """Iterate, showing progress on stderr: a counter on a terminal, else one line per item.

    (A log, where stdout is a file or a pipe, sees each item start, not only the final table.)
    """
    items = list(items)
    terminal = sys.stderr.isatty()
    show = len(items) > 1
    for i, item in enumerate(items):
        if show and terminal:
            print(f"\r{label} {i + 1}/{len(items)}", end="", file=sys.stderr, flush=True)
        elif show:
            name = getattr(item, "name", "")
            print(f"{label} {i + 1}/{len(items)}{': ' + name if name else ''}",
                  file=sys.stderr, flush=True)
        yield item
    if show and terminal:
        print("\r" + " " * (len(label) + 12) + "\r", end="", file=sys.stderr, flush=True)


def _cmd_view(args: argparse.Namespace) -> int:
    if args.html is not None:
        output_file(args.html, "optarm view --html")
    if args.target.endswith(".toml"):
        outcome = run_problem(load_problem(args.target))
        scene = scene_of(outcome)
        what = f"problem {outcome.problem.name}"
    else:
        robot = robot_from_spec(args.target)
        q = np.zeros(robot.nq) if args.q is None else np.array(args.q, dtype=float)
        if q.shape != (robot.nq,):
            raise InputError(f"--q needs {robot.nq} values for {robot.name}. Got {q.size}.")
        outside = ~np.isfinite(q) | (q < robot.lower - 1e-9) | (q > robot.upper + 1e-9)
        if outside.any():
            k = int(np.argmax(outside))
            raise InputError(f"--q: joint '{robot.joint_names[k]}' at {q[k]:g} is outside its "
                             f"limits [{robot.lower[k]:g}, {robot.upper[k]:g}].")
        scene = viz.Scene()
        scene.add_robot(robot, q)
        what = f"{robot.name} at q = {q.round(4).tolist()}"
    if args.scene is not None:
        obstacles = read_scene(args.scene)
        scene.add_obstacles(obstacles)
        what += f" in {Path(args.scene).name} ({len(obstacles)} obstacles)"
    if args.html is not None:
        path = scene.save_html(args.html)
        print(f"wrote {path} ({what}); open it in a browser, offline")
        return 0
    live = scene.serve(args.port)
    print(f"{what}: open {live.url} (meshcat on 127.0.0.1 only); Ctrl-C to stop")
    live.wait_forever()
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    study = load_study(args.study)
    rows = run_study(study, args.out, workers=args.workers, dask=args.dask)
    print((Path(args.out) / "summary.md").read_text().strip())
    print(f"\n{len(rows)} results in {Path(args.out) / 'results.csv'}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    functions = tuple(args.functions.split(",")) if args.functions else FUNCTIONS
    unknown = [f for f in functions if f not in FUNCTIONS]
    if unknown:
        raise InputError(f"Unknown functions {unknown} for optarm bench; known: "
                         f"{', '.join(FUNCTIONS)}.")
    header, rows = python_calls(args.robots, functions, batch=args.batch)
    print(machine() + "\n\n" + markdown_table(header, rows))
    return 0


def _cmd_codegen(args: argparse.Namespace) -> int:
    robot = robot_from_spec(args.robot)
    names = [n.strip() for n in args.functions.split(",") if n.strip()]
    if args.collision is not None and args.scene is not None:
        raise InputError("optarm codegen takes --collision or --scene, not both (a collision "
                         "file names its scene with scene = \"FILE.toml\").")
    cm = collision_file(args.collision, robot) if args.collision is not None else \
        CollisionModel(robot, read_scene(args.scene)) if args.scene is not None else None
    prefix = args.prefix
    chosen = [flag for flag, value in (("--functions", args.functions != FUNCTIONS_DEFAULT),
                                       ("--problem", args.problem is not None),
                                       ("--controller", args.controller is not None)) if value]
    if len(chosen) > 1:
        raise InputError(f"optarm codegen takes one of --functions, --problem and "
                         f"--controller. Got {' and '.join(chosen)}.")
    if args.problem is not None:   # a composed problem's whole solver
        names = problem_of(load_problem(args.problem), robot)
        prefix = prefix or c_name(Path(args.problem).stem)
    if args.controller is not None:   # a servo problem's tick
        if cm is not None:
            raise InputError("optarm codegen --controller takes the collision model of the "
                             "servo file's [collision] table, not --collision.")
        names = controller_of(load_problem(args.controller), robot)
        prefix = prefix or c_name(Path(args.controller).stem)
    generated = codegen.generate(robot, names, args.out, prefix=prefix, batch=args.batch,
                                 collision=cm)
    print(f"wrote {generated.source}, {generated.header} and {generated.readme}")
    print("functions: " + ", ".join(generated.symbols))
    if args.compile:
        lib = codegen.compile(robot, names, directory=args.out, prefix=prefix,
                              batch=args.batch, collision=cm)
        print(f"compiled {lib.path}" + (" (reused from the cache)" if lib.reused else ""))
    return 0


def _cmd_cache(args: argparse.Namespace) -> int:
    if args.action == "clear":
        count, freed = store.clear()
        print(f"removed {count} compiled libraries ({freed / 1e6:.1f} MB) from {store.root()}")
        return 0
    items = store.entries()
    total = sum(i["size"] for i in items)
    print(f"{store.root()}: {len(items)} compiled libraries, {total / 1e6:.1f} MB")
    by_function: dict[str, list[int]] = {}
    for item in items:
        name = str(item.get("function", f"{item['entry']} (no manifest: rebuilt on first use)"))
        if item.get("robot"):
            name += f" [{item['robot']}]"
        counts = by_function.setdefault(name, [0, 0])
        counts[0] += 1
        counts[1] += item["size"]
    if by_function:
        rows = [("what [robot]", "libraries", "size kB")] + [
            (name, str(count), f"{size / 1e3:.0f}") for name, (count, size)
            in sorted(by_function.items())]
        print("\n".join("  " + line for line in _table(rows).splitlines()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `optarm` command."""
    parser = argparse.ArgumentParser(
        prog="optarm",
        description="Optimization-based IK, trajectories and dynamics of serial robot arms.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    robots = sub.add_parser("robots", help="the robots known by name: nq, end-effector frame")
    robots.set_defaults(run=_cmd_robots)
    info = sub.add_parser("info", help="joints, axes, limits and frames of a robot")
    info.add_argument("robot", help="a robot name (ur4, ur5, panda, ...) or a URDF path")
    info.set_defaults(run=_cmd_info)
    solve = sub.add_parser("solve", help="run a problem file or every problem of a folder")
    solve.add_argument("path", help="a problem .toml file or a folder of them")
    solve.add_argument("--json", action="store_true", help="print one JSON document")
    solve.add_argument("--plot", metavar="DIR", default=None,
                       help="write one PNG per problem into DIR (named after it)")
    solve.set_defaults(run=_cmd_solve)
    compare = sub.add_parser("compare", help="run a comparison study (solvers x robots)")
    compare.add_argument("study", help="a study .toml file")
    compare.add_argument("--out", required=True, help="output folder")
    compare.add_argument("--workers", type=int, default=1, help="local worker processes")
    compare.add_argument("--dask", default=None,
                         help="a Dask scheduler address, or 'local' (a LocalCluster on loopback)")
    compare.set_defaults(run=_cmd_compare)
    bench = sub.add_parser("bench", help="per-call times against Pinocchio, from Python")
    bench.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    bench.add_argument("--functions", default=None, help="comma-separated subset")
    bench.add_argument("--batch", type=int, default=10_000)
    bench.set_defaults(run=_cmd_bench)
    view = sub.add_parser("view", help="show a robot or a problem's result in meshcat")
    view.add_argument("target", help="a robot name, a URDF path, or a problem .toml")
    view.add_argument("--q", nargs="+", type=float, default=None, help="joint positions")
    view.add_argument("--html", default=None, help="write a self-contained HTML page")
    view.add_argument("--port", type=int, default=None, help="port of the live server")
    view.add_argument("--scene", default=None, metavar="FILE.toml",
                      help="a scene file ([[obstacles]]): its obstacles drawn too")
    view.set_defaults(run=_cmd_view)
    gen = sub.add_parser("codegen", help="write C code of a robot's functions")
    gen.add_argument("robot", help="a robot name or a URDF path")
    gen.add_argument("--functions", default=FUNCTIONS_DEFAULT,
                     help=f"comma-separated names ({', '.join(codegen.EXPORTABLE)}; "
                          "<name>_batch for batched variants)")
    gen.add_argument("--out", required=True, help="output folder")
    gen.add_argument("--prefix", default=None, help="C prefix (default: the robot's name)")
    gen.add_argument("--batch", type=int, default=1000, help="calls of the _batch variants")
    gen.add_argument("--compile", action="store_true", help="also build a shared library")
    gen.add_argument("--problem", default=None, metavar="FILE.toml",
                     help="an ik problem file ([[tasks]], [[constraints]]): its whole solver, "
                          "<prefix>_solve on <prefix>_params (prefix: the file's name)")
    gen.add_argument("--controller", default=None, metavar="FILE.toml",
                     help="a servo problem file ([[tasks]], [controller]): its differential-IK "
                          "tick, <prefix>_step on <prefix>_params (prefix: the file's name)")
    gen.add_argument("--collision", default=None, metavar="FILE.toml",
                     help="a [collision] table (problem-file format): the IK solvers also "
                          "solve clear of those obstacles (*_solve_clear, obstacles an input)")
    gen.add_argument("--scene", default=None, metavar="FILE.toml",
                     help="a scene file ([[obstacles]]): as --collision, with self pairs and "
                          "the default capsules")
    gen.set_defaults(run=_cmd_codegen)
    cache = sub.add_parser("cache", help="the compile cache: what it holds, or clear it")
    cache.add_argument("action", choices=("info", "clear"))
    cache.set_defaults(run=_cmd_cache)
    return parser


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    text = str(message)
    print(text if text.startswith("optarm") else f"optarm: warning: {text}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 on bad input)."""
    warnings.showwarning = _warning_line   # one line per warning, without source lines
    parser = build_parser()
    args = parser.parse_args(argv)
    store.root()   # an unusable cache is said once, here, not inside a command's own filters
    try:
        return args.run(args)
    except OptarmError as error:
        print(f"optarm {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
