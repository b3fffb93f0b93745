"""What the seams between Python and the compiled programs cost, side by side in one run.

1. Builds across processes: one IK structure (a UR5 pose, method "qp") solved in three fresh
   processes with three different targets (then weights, then tolerances), on an empty cache:
   how many libraries each process built and how many the cache holds after all three.
2. A moving target per tick: `VelocityController.step(q)` with the target fixed, and with
   ``ctrl.tasks[0].target = T_k`` assigned before every tick (a new pose each tick), the
   benchmark problem of `diffik_tick.py` (pose + posture, UR5 and Panda): medians of the
   assignment plus the tick, from Python.
3. The Python around a solve: ``ik.solve(robot, ik.Pose(T), q)`` (a new task per call) and,
   where it exists, a held ``ik.Solver``'s ``solver.tasks[0].target = T; solver.solve(q)``,
   against the C time of the same solve (measured inside C: of the held solver's own call
   where there is one, else ``ik.solve_batch`` with one worker): per target the best of 3,
   then the median over targets of (wall time − C time).

Run: ``python benchmarks/seams.py`` (results in ``benchmarks/results/seams.md``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
from _common import machine, markdown_table

import optarm
from optarm import ik
from optarm.compile import wait_for_builds

_PROCESS = textwrap.dedent("""
    import json, sys, time, warnings
    import numpy as np
    import optarm
    from optarm import ik
    from optarm.compile import store
    kind, k = sys.argv[1], int(sys.argv[2])
    warnings.simplefilter("ignore")
    robot = optarm.load_robot("ur5")
    rng = np.random.default_rng(k)
    T = robot.fk(rng.uniform(-2, 2, robot.nq))
    options = {"target": {}, "weight": {"weight": 1.0 + k},
               "tolerance": {"tolerance": 1e-4 * (k + 1)}}[kind]
    solvers = lambda: [e for e in store.entries() if e["entry"].startswith("ik_")]  # noqa: E731
    before = len(solvers())
    start = time.perf_counter()
    res = ik.solve(robot, ik.Pose(T, **options), robot.mid_limits, method="qp")
    first = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(100):
        ik.solve(robot, ik.Pose(T, **options), robot.mid_limits, method="qp")
    print(json.dumps({"built": len(solvers()) - before, "first_s": first,
                      "next_us": 1e4 * (time.perf_counter() - start), "status": res.status}))
""")


def _processes(kind: str, count: int) -> dict:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "OPTARM_CACHE_DIR": cache}
        runs = []
        for k in range(count):
            out = subprocess.run([sys.executable, "-c", _PROCESS, kind, str(k)], env=env,
                                 capture_output=True, text=True, check=True)
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        env_entries = subprocess.run(
            [sys.executable, "-c", "import re; from optarm.compile import store; "
             "print(sum(bool(re.fullmatch('ik_[0-9a-f]{16}_[0-9a-f]{20}', e['entry']))"
             " for e in store.entries()))"],
            env=env, capture_output=True, text=True, check=True)
        return {"runs": runs, "ik_entries": int(env_entries.stdout.strip())}


def _tick_problem(robot: optarm.Robot, seed: int):
    rng = np.random.default_rng(seed)
    q_mid = robot.mid_limits
    span = np.where(np.isfinite(robot.upper - robot.lower), robot.upper - robot.lower, 2 * np.pi)
    q_target = np.clip(q_mid + 0.3 * span * rng.uniform(-0.5, 0.5, robot.nq), robot.lower,
                       robot.upper)
    q_start = q_mid + rng.uniform(-0.1, 0.1, robot.nq)
    return q_start, robot.fk(q_target), q_mid


def _ticks(name: str, ticks: int, seed: int, rounds: int = 5) -> dict:
    """Medians of the tick from Python and in C: the target fixed, the same pose assigned
    before every tick, and a new pose every tick (circling 2 cm); the three interleaved over
    `rounds` rounds, the best round's median of each (the machine is shared)."""
    robot = optarm.load_robot(name)
    q0, T, q_mid = _tick_problem(robot, seed)
    targets = []
    for a in np.linspace(0, 2 * np.pi, ticks):   # the target circling 2 cm about its start
        Tk = T.copy()
        Tk[:3, 3] += 0.02 * np.array([np.cos(a), np.sin(a), 0.0])
        targets.append(Tk)
    best = {}
    for _ in range(rounds):
        for label in ("fixed", "same", "moving"):
            controller = ik.VelocityController(
                robot, [ik.Pose(T, weight=[1, 1, 1, 0.3, 0.3, 0.3]), ik.Posture(q_mid, 1e-2)],
                1e-3, damping=1e-12)
            q = q0.copy()
            for _ in range(200):
                controller.step(q)
            wall, c = [], []
            task = controller.tasks[0]
            for k in range(ticks):
                target = targets[k] if label == "moving" else T
                start = time.perf_counter()
                if label != "fixed":
                    task.target = target
                qd = controller.step(q)
                wall.append(time.perf_counter() - start)
                c.append(controller.info.solve_time)
                q = q + qd * 1e-3
            here = (1e6 * float(np.median(wall)), 1e6 * float(np.median(c)))
            best[label] = min(best.get(label, here), here)
    return best


def _raw_call(robot, solver):
    """The compiled program's own call of a held solver's problem and options (no Python
    around it but the bound call), or None without the Solver or a compiler."""
    from optarm.ik.options import c_options
    from optarm.ik.solvers import native

    c = native.native_solver(robot, solver.problem)
    if c is None:
        return None
    options = c.options(c_options(solver.options))
    call = c.bound(options, native.SQP, c.log_capacity(solver.options.max_iter), "qp",
                   solver.problem)
    call.options = options   # (kept alive with the call)
    return call


def _best(call, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - start)
    return best


def _solves(name: str, count: int, seed: int) -> dict:
    """Per target, the best of 3 of: ik.solve with a new Pose, a held Solver (assignment and
    solve) and, where it is there, the compiled call alone; against the C time of that call
    (measured inside C)."""
    robot = optarm.load_robot(name)
    rng = np.random.default_rng(seed)
    qs = np.array([np.clip(robot.mid_limits + rng.uniform(-1, 1, robot.nq), robot.lower,
                           robot.upper) for _ in range(count)])
    Ts = robot.batch("fk", qs)
    q0 = robot.mid_limits
    held = getattr(ik, "Solver", None)
    rows = {"c": [], "solve": [], "held": [], "call": []}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ik.solve(robot, ik.Pose(Ts[0]), q0, method="qp")
        wait_for_builds()   # (a large robot's solver is compiled in the background)
        ik.solve(robot, ik.Pose(Ts[0]), q0, method="qp")   # built
        solver = None if held is None else held(robot, [ik.Pose(Ts[0])], method="qp")
        if solver is not None:
            solver.solve(q0)
        call = None if solver is None else _raw_call(robot, solver)
        batch = ik.solve_batch(robot, [ik.Pose(T) for T in Ts], q0, method="qp", workers=1)
        for k, T in enumerate(Ts):
            rows["c"].append(batch.solve_time[k])
            rows["solve"].append(_best(lambda T=T: ik.solve(robot, ik.Pose(T), q0,
                                                            method="qp")))
            if solver is not None:
                task = solver.tasks[0]

                def held_solve(T=T, task=task):
                    task.target = T
                    solver.solve(q0)
                rows["held"].append(_best(held_solve))
                if call is not None:
                    out = call(solver.parameters, q0)
                    rows["c"][-1] = out["solve_time"]   # this call's own C time
                    rows["call"].append(_best(lambda: call(solver.parameters, q0)))
    c = np.array(rows["c"])
    out = {"c_us": 1e6 * float(np.median(c)),
           "solve_over_c_us": 1e6 * float(np.median(np.array(rows["solve"]) - c))}
    if rows["held"]:
        out["held_over_c_us"] = 1e6 * float(np.median(np.array(rows["held"]) - c))
    if rows["call"]:
        out["call_over_c_us"] = 1e6 * float(np.median(np.array(rows["call"]) - c))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--solves", type=int, default=2000)
    parser.add_argument("--processes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/seams.md"))
    args = parser.parse_args()
    build_rows = []
    for kind in ("target", "weight", "tolerance"):
        result = _processes(kind, args.processes)
        runs = result["runs"]
        build_rows.append([f"new {kind}s", " / ".join(str(r["built"]) for r in runs),
                           " / ".join(f"{r['first_s']:.2f}" for r in runs),
                           " / ".join(f"{r['next_us']:.0f}" for r in runs),
                           str(result["ik_entries"])])
    tick_rows, solve_rows = [], []
    for name in args.robots:
        t = _ticks(name, args.ticks, args.seed)
        tick_rows.append([name, *(f"{t[k][0]:.2f} ({t[k][1]:.2f})"
                                  for k in ("fixed", "same", "moving")),
                          f"{t['same'][0] / t['fixed'][0]:.2f}",
                          f"{t['moving'][0] / t['fixed'][0]:.2f}"])
        s = _solves(name, args.solves, args.seed)
        solve_rows.append([name, f"{s['c_us']:.1f}", f"{s['solve_over_c_us']:.1f}",
                           f"{s['held_over_c_us']:.1f}" if "held_over_c_us" in s else "n/a",
                           f"{s['call_over_c_us']:.1f}" if "call_over_c_us" in s else "n/a"])
    text = "\n".join([
        "# The seams between Python and the compiled programs", "", machine(), "",
        f"Command: `python benchmarks/seams.py` (seed {args.seed})", "",
        f"## One structure in {args.processes} fresh processes, one after the other, on an "
        "empty cache (UR5 pose, \"qp\")", "",
        markdown_table(["what changes", "IK libraries built per process", "first solve s",
                        "next solves µs", "IK libraries in the cache after"], build_rows), "",
        f"## A tick, the target fixed or assigned every tick ({args.ticks} ticks, medians, the "
        "best of 5 interleaved rounds)",
        "",
        markdown_table(["robot", "fixed: tick µs (in C)", "the same pose assigned: assign + "
                        "tick µs (in C)", "a new pose: assign + tick µs (in C)",
                        "same / fixed", "new / fixed"], tick_rows), "",
        f"## The Python around a solve ({args.solves} targets, \"qp\")", "",
        markdown_table(["robot", "C solve µs (median)", "ik.solve − C µs (median)",
                        "held Solver: assign + solve − C µs (median)",
                        "the compiled call alone − C µs"], solve_rows), ""])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
