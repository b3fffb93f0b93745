"""What compiling a huge generated unit at -O0 costs at run time (issue 32, item 8).

Generated C beyond `HUGE_SOURCE` bytes compiles at -O0 (GCC's optimizers grew to 14 GB on a
300-constraint problem). Here one UR5 problem below that size — a pose and `--constraints`
position boxes on the forearm and the ee frame (0.64 MB of C at 100) — is built twice, each in
an empty cache: at the default -O3 and forced to -O0 (`HUGE_SOURCE` set to 0), then both
solve the same seeded targets from the same guesses. Reported: build time, and the solve time
of the compiled program measured inside C (median over targets, best of 3 each).

Run: ``python benchmarks/o0_units.py`` (results in ``benchmarks/results/o0_units.md``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from _common import machine, markdown_table

_RUN = textwrap.dedent("""
    import json, sys, time, warnings
    import numpy as np
    import optarm
    from optarm import ik
    from optarm.compile import background
    if sys.argv[1] == "-O0":
        background.HUGE_SOURCE = 0
    count, targets = int(sys.argv[2]), int(sys.argv[3])
    robot = optarm.load_robot("ur5")
    rng = np.random.default_rng(0)
    qs = rng.uniform(-2.5, 2.5, (targets, robot.nq))
    boxes = [ik.Position([0.0, 0.0, 0.0], frame, tolerance=5.0 + 0.01 * k)
             for k in range(count) for frame in ["forearm_link" if k % 2 else "ee_link"]]
    solver = ik.Solver(robot, [ik.Pose(robot.fk(qs[0]))], boxes, method="qp", restarts=0)
    start = time.perf_counter()
    assert solver.compiled(wait=True)
    build = time.perf_counter() - start
    times, solved = [], 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for q in qs:
            solver.tasks[0].target = robot.fk(q)
            best = min((solver.solve(robot.mid_limits) for _ in range(3)),
                       key=lambda r: r.solve_time)
            times.append(best.solve_time)
            solved += best.converged
    print(json.dumps({"build_s": build, "median_us": float(np.median(times)) * 1e6,
                      "solved": solved, "targets": targets}))
""")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--constraints", type=int, default=100)
    parser.add_argument("--targets", type=int, default=30)
    args = parser.parse_args()
    rows, out = [], {}
    for level in ("-O3", "-O0"):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "OPTARM_CACHE_DIR": cache}
            proc = subprocess.run([sys.executable, "-c", _RUN, level, str(args.constraints),
                                   str(args.targets)], capture_output=True, text=True,
                                  env=env, check=True)
            out[level] = r = json.loads(proc.stdout.strip().splitlines()[-1])
        rows.append([level, f"{r['build_s']:.1f}", f"{r['median_us']:.1f}",
                     f"{r['solved']}/{r['targets']}"])
        print(" | ".join(rows[-1]), flush=True)
    ratio = out["-O0"]["median_us"] / out["-O3"]["median_us"]
    text = "\n".join([
        "# A huge generated unit at -O0: its run time", "", machine(), "",
        f"Command: `python benchmarks/o0_units.py --constraints {args.constraints} --targets "
        f"{args.targets}` (UR5, a pose and {args.constraints} position constraints, qp, "
        "no restarts)", "",
        markdown_table(["flags", "build [s]", "median solve in C [µs]", "solved"], rows), "",
        f"-O0 / -O3 solve time: {ratio:.2f}", ""])
    (Path(__file__).parent / "results" / "o0_units.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
