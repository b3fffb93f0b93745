"""The exported whole IK solver timed from C, on the TRAC-IK protocol's targets.

Exports ``ik_pose`` (`optarm.codegen`), builds ``benchmarks/native/ik_bench.c`` against it
(``cc -std=c99 -O3 -march=native``), solves the same targets as
``benchmarks/ik_tracik_protocol.py`` (random q within the limits → FK, mid-limit seed, 5 ms
budget) and reports the time per solve measured in C; success is judged as there (1e-5 per
axis, within the limits). Also times ``ik.solve_batch`` over the same targets.

Run: ``python benchmarks/ik_native_c.py --robots ur5 panda --samples 10000``
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import machine, markdown_table
from ik_tracik_protocol import judge

import optarm
from optarm import codegen, ik
from optarm.compile import compiler
from optarm.robot import random_configuration

PROGRAM = Path(__file__).parent / "native" / "ik_bench.c"
FLAGS = ("-std=c99", "-O3", "-march=native", "-Wall", "-Wextra", "-Werror")


def run(robot_names, samples, seed, tol, budget) -> str:
    rows = []
    for name in robot_names:
        robot = optarm.load_robot(name)
        qs = random_configuration(np.random.default_rng(seed), robot.lower, robot.upper,
                                  size=samples)
        targets = robot.batch("fk", qs)
        with tempfile.TemporaryDirectory() as work:
            work = Path(work)
            code = codegen.generate(robot, ("ik_pose",), work, prefix="bench")
            exe = work / "ik_bench"
            subprocess.run([compiler(), *FLAGS, "-I", str(work), str(PROGRAM), str(code.source),
                            "-lm", "-o", str(exe)], check=True)
            data = np.concatenate([[samples], targets.transpose(0, 2, 1).reshape(-1)])
            data.astype(float).tofile(work / "targets.bin")
            subprocess.run([str(exe), str(work / "targets.bin"), str(work / "out.bin"),
                            str(budget)], check=True)
            out = np.fromfile(work / "out.bin").reshape(samples, 2 + robot.nq)
        status, times, q = out[:, 0], out[:, 1], out[:, 2:]
        r = judge(robot, q, list(targets), times, tol, budget)
        rows.append([name, "C (exported ik_pose)", f"{100 * r['solved']:.2f} %",
                     f"{100 * (status == 0).mean():.2f} %", f"{1e6 * times.mean():.1f}",
                     f"{1e6 * r['mean']:.1f}", f"{1e6 * np.median(times):.1f}",
                     f"{1e6 * np.percentile(times, 95):.1f}", "-"])
        tasks = [ik.Pose(T) for T in targets]
        ik.solve_batch(robot, tasks[:10], robot.mid_limits, time_budget=budget)
        start = time.perf_counter()
        batch = ik.solve_batch(robot, tasks, robot.mid_limits, time_budget=budget)
        wall = time.perf_counter() - start
        rb = judge(robot, batch.q, list(targets), batch.solve_time, tol, budget)
        rows.append([name, "ik.solve_batch (all cores)", f"{100 * rb['solved']:.2f} %",
                     f"{100 * batch.converged.mean():.2f} %",
                     f"{1e6 * batch.solve_time.mean():.1f}", f"{1e6 * rb['mean']:.1f}",
                     f"{1e6 * np.median(batch.solve_time):.1f}",
                     f"{1e6 * np.percentile(batch.solve_time, 95):.1f}", f"{wall:.3f}"])
    return (f"{samples} targets per robot, seed {seed}, tolerance {tol:g} per axis, budget "
            f"{budget * 1e3:g} ms, mid-limit seed; C built with {' '.join(FLAGS)}\n"
            f"{machine()}\n\n"
            + markdown_table(["robot", "solver", "solved (protocol)", "solved (status)",
                              "mean µs", "mean µs (failures charged)", "median µs", "p95 µs",
                              "batch wall s"], rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    parser.add_argument("--samples", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tol", type=float, default=1e-5)
    parser.add_argument("--budget", type=float, default=0.005)
    args = parser.parse_args()
    print(run(args.robots, args.samples, args.seed, args.tol, args.budget))


if __name__ == "__main__":
    main()
