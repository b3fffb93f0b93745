"""IK benchmark, TRAC-IK protocol: random q within the limits → FK → IK from the mid-limit seed.

A solve succeeds when every position axis is within `--tol` [m], every component of the
orientation error (log map) within `--tol` [rad], and q within the joint limits. Reported per
method: success rate, mean time per solve (failures included), median and p95. Every method
runs on the same targets in the same process, side by side:

- optarm ``gauss-newton`` (constant step), ``gauss-newton-ls`` (line search), ``gauss-newton-wrap``
  (wrapped: the unconstrained baseline; fails when it leaves the limits);
- optarm constrained ``nlp-<solver>`` and ``qp-<solver>`` with restarts within `--budget`;
- ``pinocchio-dls``: the damped least-squares loop of Pinocchio's IK example;
- ``tracik``: TRAC-IK itself (the ``pytracik`` wheel), with the same budget and tolerance.

Run: ``python benchmarks/ik_tracik_protocol.py --robot ur5 --samples 10000``
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import pinocchio as pin
from _common import machine, markdown_table, stats_ms

import optarm
from optarm import ik
from optarm.errors import MissingDependency
from optarm.peers import PEERS, make_peer

DEFAULT_METHODS = ["gauss-newton", "gauss-newton-wrap", "nlp-fatrop", "nlp-ipopt", "qp-daqp",
                   "qp-proxqp", "pinocchio-dls", "tracik"]


def pose_errors(robot, q, T_target) -> tuple[float, float]:
    """Largest position-axis error [m] and orientation-component error [rad]."""
    T = robot.fk(q)
    dp = np.abs(T[:3, 3] - T_target[:3, 3]).max()
    dR = np.abs(pin.log3(T[:3, :3] @ T_target[:3, :3].T)).max()
    return float(dp), float(dR)


def optarm_method(robot, name: str, budget: float, max_iter: int):
    """A solve function for one of optarm's methods."""
    if name.startswith("gauss-newton"):
        options = {"line_search": name == "gauss-newton-ls", "wrap": name == "gauss-newton-wrap",
                   "max_iter": 100}
    else:
        method, solver = name.split("-", 1)
        options = {"method": method, "solver": solver, "restarts": 10_000,
                   "time_budget": budget, "max_iter": max_iter,
                   "line_search": method == "qp"}

    def solve(T_target, seed):
        return ik.solve(robot, ik.Pose(T_target), seed, **options).q
    return solve


def run(robot_name: str, samples: int, tol: float, budget: float, seed: int,
        methods: list[str], max_iter: int) -> str:
    robot = optarm.load_robot(robot_name)
    rng = np.random.default_rng(seed)
    qs = rng.uniform(robot.lower, robot.upper, (samples, robot.nq))
    targets = [robot.fk(q) for q in qs]
    q_seed = robot.mid_limits
    rows = []
    for name in methods:
        if name in PEERS:
            try:
                solve = make_peer(name, robot, tol, budget)
            except MissingDependency as error:
                rows.append([name, f"not run: {error}", "", "", ""])
                continue
        else:
            solve = optarm_method(robot, name, budget, max_iter)
        solve(targets[0], q_seed)  # warm-up: builds (and compiles) what is built once
        times, ok = [], 0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for T in targets:
                start = time.perf_counter()
                q = solve(T, q_seed)
                elapsed = time.perf_counter() - start
                dp, dR = pose_errors(robot, q, T)
                inside = (q >= robot.lower - 1e-9).all() and (q <= robot.upper + 1e-9).all()
                success = dp < tol and dR < tol and inside
                ok += success
                times.append(elapsed)
        s = stats_ms(np.array(times))
        rows.append([name, f"{100 * ok / samples:.2f} %", f"{s['mean']:.3f}",
                     f"{s['median']:.3f}", f"{s['p95']:.3f}"])
    return (f"robot {robot_name}, {samples} samples, seed {seed}, tolerance {tol:g} per axis, "
            f"budget {budget * 1e3:g} ms, mid-limit seed, success requires the limits\n"
            f"{machine()}\n\n"
            + markdown_table(["method", "solved", "mean ms", "median ms", "p95 ms"], rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="ur5")
    parser.add_argument("--samples", type=int, default=10_000)
    parser.add_argument("--tol", type=float, default=1e-5)
    parser.add_argument("--budget", type=float, default=0.005, help="seconds per solve")
    parser.add_argument("--max-iter", type=int, default=15,
                        help="iterations per attempt of the constrained methods")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--methods", nargs="+", default=DEFAULT_METHODS)
    args = parser.parse_args()
    print(run(args.robot, args.samples, args.tol, args.budget, args.seed, args.methods,
              args.max_iter))


if __name__ == "__main__":
    main()
