"""First calls on a cold compile cache: how long a fresh process waits, and the speed after.

    python benchmarks/first_call.py [--robots chain60 panda] [--timeout 900]
                                    [--out benchmarks/results/first_call.md]

Each robot runs in a fresh Python process with an empty cache directory (``OPTARM_CACHE_DIR``
set to a new temporary folder): it loads the robot, then times the first `Robot.fk`, the first
`Robot.mass_matrix`, the first Gauss-Newton IK and the first ``qp`` IK (a reachable pose from
a seeded configuration, the guess another seeded configuration) and, for arms of up to 12
joints, the first `trajectory.optimize` (50 knots, the URDF's torque limits: minimum jerk in
2 s, and minimum time under 5 rad/s²). It then waits for the
compiled builds still running in the background (`optarm.compile.wait_for_builds`, when the
version has it; the `Robot` calls are first warmed up, as they compile once hot) and times the
same calls again (median of repeats): "later" is the speed once every build is done. A process
that does not finish within `--timeout` seconds is reported as such, with what it had
measured so far.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import machine, markdown_table

_CHILD = r"""
import json, sys, time
import numpy as np
start = time.perf_counter()
import optarm
from optarm import compile as oc, ik
from optarm.robot import random_configuration
out = {}
def report(key, value):
    out[key] = value
    print(json.dumps(out), flush=True)
robot = optarm.load_robot(sys.argv[1])
report("load", time.perf_counter() - start)
rng = np.random.default_rng(0)
lower, upper = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
q = random_configuration(rng, lower, upper)
guess = random_configuration(rng, lower, upper)
calls = {
    "fk": lambda: robot.fk(q),
    "mass_matrix": lambda: robot.mass_matrix(q),
}
for name, call in calls.items():
    t = time.perf_counter(); call(); report(name, time.perf_counter() - t)
target = ik.Pose(robot.fk(q))
solves = {
    "gauss-newton": lambda: ik.solve(robot, target, guess, method="gauss-newton"),
    "qp": lambda: ik.solve(robot, target, guess, method="qp"),
}
if robot.nq <= 12:   # a trajectory NLP of a 60-joint chain is another benchmark's
    from optarm import trajectory
    mid = robot.mid_limits
    start, goal = mid - 0.2 * (upper - lower) / 4, mid + 0.2 * (upper - lower) / 4
    solves["optimize_jerk"] = lambda: trajectory.optimize(robot, start, goal, duration=2.0,
                                                          cost="jerk")
    solves["optimize_time"] = lambda: trajectory.optimize(robot, start, goal, cost="time",
                                                          acceleration_limit=5.0)
for name, solve in solves.items():
    t = time.perf_counter(); result = solve(); report(name, time.perf_counter() - t)
    report(name + "_status", result.status)
wait = getattr(oc, "wait_for_builds", None)
t = time.perf_counter()
if wait is not None:   # what compiles once hot (optarm.benchmark.warm_up), and every build
    from optarm.benchmark import warm_up
    for call in calls.values():
        warm_up(call)
    wait()
report("builds_done_after", time.perf_counter() - t)
for name, call in {**calls, **solves}.items():
    times = []
    for _ in range(20):
        t = time.perf_counter(); call(); times.append(time.perf_counter() - t)
    report(name + "_later", float(np.median(times)))
"""

_ROWS = [("load", "load the robot"), ("fk", "first fk"), ("mass_matrix", "first mass_matrix"),
         ("gauss-newton", "first Gauss-Newton IK"), ("qp", "first qp IK"),
         ("optimize_jerk", "first optimize, 50 knots, min jerk 2 s, torque limits"),
         ("optimize_time", "first optimize, 50 knots, min time, 5 rad/s², torque limits")]


def run(robot: str, timeout: float) -> tuple[dict, str]:
    """The child's measurements on a fresh cache, and "" or why it stopped early."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "OPTARM_CACHE_DIR": os.path.join(cache, "c")}
        try:
            proc = subprocess.run([sys.executable, "-c", _CHILD, robot], env=env, text=True,
                                  capture_output=True, timeout=timeout)
            lines, note = proc.stdout.strip().splitlines(), ""
            if proc.returncode != 0:
                note = f"exit {proc.returncode}: {proc.stderr.strip().splitlines()[-1:]}"
        except subprocess.TimeoutExpired as expired:
            out = expired.stdout or b""
            text = out.decode() if isinstance(out, bytes) else out
            lines, note = text.strip().splitlines(), f"stopped after {timeout:.0f} s"
    return (json.loads(lines[-1]) if lines else {}), note


def _cell(value) -> str:
    return "—" if value is None else f"{value:.3g}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["chain60", "panda"])
    parser.add_argument("--timeout", type=float, default=900.0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/first_call.md"))
    args = parser.parse_args()
    rows, notes = [], []
    for robot in args.robots:
        got, note = run(robot, args.timeout)
        print(robot, got, note, file=sys.stderr)
        for key, label in _ROWS:
            if key not in got and key.startswith("optimize"):
                continue
            later = got.get(key + "_later") if key != "load" else None
            rows.append([robot, label, _cell(got.get(key)),
                         _cell(None if later is None else later * 1e3),
                         str(got.get(key + "_status", ""))])
        rows.append([robot, "wait for background builds", _cell(got.get("builds_done_after")),
                     "", ""])
        if note:
            notes.append(f"- {robot}: {note}")
    text = "\n".join([
        "# First calls on a cold compile cache", "",
        f"Machine: {machine()}. Command: `python benchmarks/first_call.py "
        f"--robots {' '.join(args.robots)}`.", "",
        markdown_table(["robot", "call", "first call [s]", "later calls [ms]", "status"],
                       rows), "", *notes, ""])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
