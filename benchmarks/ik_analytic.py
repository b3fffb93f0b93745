"""Every IK branch in closed form: optarm's `ik.all_solutions` against eaik, side by side.

For seeded random configurations q_k of the UR5 (within ±π), each solver gets the pose of q_k
by its own forward kinematics (optarm's ee_link; eaik's end frame) and returns every branch;
the joint-angle sets are compared modulo 2π (eaik's least-squares branches, `is_LS`, are left
out: they do not reach the pose). Reported: poses whose sets agree, branches per pose, the
true q among them, the worst FK residual of optarm's branches, and the time per pose (eaik's
C++ from Python; optarm's generated C from Python, and its NumPy reference).

eaik runs in its own environment (``--eaik-python``, default ``/work/venvs/eaik/bin/python``;
``pip install eaik numpy`` there); without it only optarm's rows are printed.

Run: ``python benchmarks/ik_analytic.py`` (results in ``benchmarks/results/ik_analytic.md``).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import textwrap
import time
from pathlib import Path

import numpy as np
from _common import machine, markdown_table

import optarm
from optarm import ik
from optarm.ik.analytic.api import decomposed
from optarm.ik.analytic.export import compiled_solver
from optarm.ik.analytic.solutions import reference_solutions

_EAIK = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    from eaik.IK_URDF import UrdfRobot
    urdf, qs = sys.argv[1], np.array(json.loads(sys.stdin.read()))
    robot = UrdfRobot(urdf)
    poses = [robot.fwdKin(q) for q in qs]
    out = []
    for T in poses:
        s = robot.IK(T)
        out.append([list(map(float, q)) for q, ls in zip(s.Q, s.is_LS) if not ls])
    best = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        for T in poses:
            robot.IK(T)
        best = min(best, (time.perf_counter() - start) / len(poses))
    print(json.dumps({"solutions": out, "per_pose_us": best * 1e6,
                      "family": str(robot.getKinematicFamily())}))
""")


def _same_set(a: np.ndarray, b: np.ndarray, atol: float = 1e-6) -> bool:
    def covered(x, y):
        return all(any(np.abs((u - v + math.pi) % (2 * math.pi) - math.pi).max() <= atol
                       for v in y) for u in x)
    return len(a) == len(b) and covered(a, b) and covered(b, a)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eaik-python", default="/work/venvs/eaik/bin/python")
    args = parser.parse_args()
    robot = optarm.load_robot("ur5")
    rng = np.random.default_rng(args.seed)
    qs = rng.uniform(-math.pi, math.pi, (args.poses, robot.nq))
    poses = robot.batch("fk", qs)
    c, d = decomposed(robot, robot.ee_frame)
    solvers = {"optarm `ik.all_solutions` (generated C, from Python)":
               lambda T: ik.all_solutions(robot, T),
               "optarm's NumPy reference (no compiler)":
               lambda T: reference_solutions(robot, T, c, d, 8, 0.0)}
    assert compiled_solver(robot, robot.ee_frame) is not None, "no C compiler"
    rows, results = [], {}
    for label, solve in solvers.items():
        found = results[label] = [solve(T) for T in poses]
        best = math.inf
        for _ in range(3):
            start = time.perf_counter()
            for T in poses:
                solve(T)
            best = min(best, (time.perf_counter() - start) / len(poses))
        counts = np.array([len(s) for s in found])
        true_found = sum(any(np.abs((q - x + math.pi) % (2 * math.pi) - math.pi).max() < 1e-6
                             for x in s.q) for q, s in zip(qs, found, strict=True))
        worst = max(float(s.residual.max()) for s in found if len(s))
        same = sum(_same_set(a.q, b.q) for a, b in zip(found, next(iter(results.values())),
                                                       strict=True))
        rows.append([label, f"{best * 1e6:.1f}", f"{counts.mean():.2f}",
                     f"{true_found}/{len(qs)}", f"{worst:.1e}", f"{same}/{len(qs)}"])
    ours = next(iter(results.values()))
    try:
        proc = subprocess.run([args.eaik_python, "-c", _EAIK, str(robot.urdf_path)],
                              input=json.dumps(qs.tolist()), capture_output=True, text=True,
                              check=True, timeout=600)
        eaik = json.loads(proc.stdout)
    except (OSError, subprocess.SubprocessError) as error:
        print(f"eaik not run ({error}); optarm only")
        eaik = None
    if eaik is not None:
        theirs = [np.array(s).reshape(-1, robot.nq) for s in eaik["solutions"]]
        agree = sum(_same_set(s.q, t) for s, t in zip(ours, theirs, strict=True))
        found = sum(any(np.abs((q - x + math.pi) % (2 * math.pi) - math.pi).max() < 1e-6
                        for x in t) for q, t in zip(qs, theirs, strict=True))
        rows.append([f"eaik 1.2 ({eaik['family']})", f"{eaik['per_pose_us']:.1f}",
                     f"{np.mean([len(t) for t in theirs]):.2f}", f"{found}/{len(qs)}", "–",
                     f"{agree}/{len(qs)}"])
    text = "\n".join([
        "# Every IK branch in closed form: optarm against eaik", "", machine(), "",
        f"Command: `python benchmarks/ik_analytic.py --poses {args.poses} --seed {args.seed}` "
        f"(UR5, {args.poses} random configurations in ±π; optarm: "
        f"{ik.decomposition(robot)})", "",
        markdown_table(["solver", "µs per pose", "branches per pose", "true q found",
                        "worst residual", "same set as optarm"], rows), ""])
    out = Path(__file__).parent / "results" / "ik_analytic.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
