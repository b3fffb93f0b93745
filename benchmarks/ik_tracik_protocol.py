"""IK benchmark, TRAC-IK protocol: random q within the limits → FK → IK from the mid-limit seed.

A solve succeeds when every position axis is within `--tol` [m], every component of the
orientation error (log map) within `--tol` [rad], and q within the joint limits — judged with a
slack that covers float32 rounding of the limits (KDL, under TRAC-IK, stores them as float32),
the same for every method. A failure is charged the budget. Every method runs on the same
targets in the same process, side by side, one call per target from Python:

- optarm ``qp`` (``ik.solve(..., method="qp", time_budget=budget)`` with its defaults: the
  whole solve in C), ``gauss-newton`` (wrapped, the unconstrained baseline), ``nlp-<solver>``;
- ``qp-batch``: ``ik.solve_batch`` over all targets (all cores; per-solve times from C, and the
  batch's wall time);
- the peers ``tracik`` (TRAC-IK, its own 5 ms timeout), ``rtb-lm`` (roboticstoolbox's C++
  Levenberg-Marquardt), ``pinocchio-dls``, ``pink``.

Run: ``python benchmarks/ik_tracik_protocol.py --robots ur5 panda --samples 10000``
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from _common import machine, markdown_table

import optarm
from optarm import ik
from optarm.errors import MissingDependency, PeerError
from optarm.peers import PEERS, make_peer
from optarm.robot import random_configuration
from optarm.study.judge import pose_errors, within_limits

DEFAULT_METHODS = ["qp", "qp-batch", "gauss-newton", "tracik", "rtb-lm"]


def optarm_method(robot, name: str, budget: float, tol: float):
    """A solve(T, seed) -> q for one of optarm's methods (one call per target).

    Each is told the protocol's tolerance (`error_tol`), as every peer is.
    """
    if name == "gauss-newton":
        options = {"method": "gauss-newton", "wrap": True, "max_iter": 100, "error_tol": tol}
    elif name == "qp":
        options = {"method": "qp", "time_budget": budget, "error_tol": tol}
    elif name.startswith("nlp-"):
        options = {"method": "nlp", "solver": name.removeprefix("nlp-"), "restarts": 10_000,
                   "time_budget": budget, "max_iter": 30, "error_tol": tol}
    else:
        raise SystemExit(f"unknown method {name}")

    def solve(T_target, seed):
        return ik.solve(robot, ik.Pose(T_target), seed, **options).q
    return solve


def judge(robot, qs, targets, times, tol, budget) -> dict:
    ok = np.array([max(pose_errors(robot.fk(q), T)) < tol and within_limits(robot, q)
                   for q, T in zip(qs, targets, strict=True)])
    times = np.asarray(times)
    charged = np.where(ok, times, np.maximum(times, budget))
    return {"solved": ok.mean(), "mean": charged.mean(), "median": np.median(charged),
            "p95": np.percentile(charged, 95), "mean_solved": times[ok].mean()}


def run_method(robot, name, targets, tol, budget):
    q_seed = robot.mid_limits
    if name == "qp-batch":
        tasks = [ik.Pose(T) for T in targets]
        ik.solve_batch(robot, tasks[:10], q_seed, time_budget=budget, error_tol=tol)  # builds
        start = time.perf_counter()
        batch = ik.solve_batch(robot, tasks, q_seed, time_budget=budget, error_tol=tol)
        wall = time.perf_counter() - start
        return judge(robot, batch.q, targets, batch.solve_time, tol, budget), wall
    if name in PEERS:
        peer = make_peer(name, robot, tol, budget)

        def solve(T, seed):
            return peer(T, seed)[0]   # q (its own verdict is not the protocol's test)
    else:
        solve = optarm_method(robot, name, budget, tol)
    solve(targets[0], q_seed)  # warm-up: builds (and compiles) what is built once
    qs, times = [], []
    for T in targets:
        start = time.perf_counter()
        q = solve(T, q_seed)
        times.append(time.perf_counter() - start)
        qs.append(q)
    return judge(robot, qs, targets, times, tol, budget), None


def run(robot_names, samples, tol, budget, seed, methods) -> str:
    rows = []
    for robot_name in robot_names:
        robot = optarm.load_robot(robot_name)
        qs = random_configuration(np.random.default_rng(seed), robot.lower, robot.upper,
                                  size=samples)
        targets = list(robot.batch("fk", qs))
        results = {}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for name in methods:
                try:
                    results[name] = run_method(robot, name, targets, tol, budget)
                except (MissingDependency, PeerError) as error:
                    rows.append([robot_name, name, f"not run: {error}", "", "", "", "", "", ""])
        for name, (r, wall) in results.items():
            ratios = [f"{r['mean'] / results[p][0]['mean']:.2f}" if p in results else "-"
                      for p in ("rtb-lm", "tracik")]
            rows.append([robot_name, name, f"{100 * r['solved']:.2f} %",
                         f"{1e3 * r['mean']:.3f}", f"{1e3 * r['median']:.3f}",
                         f"{1e3 * r['p95']:.3f}", *ratios,
                         "-" if wall is None else f"{wall:.3f}"])
    return (f"{samples} samples per robot, seed {seed}, tolerance {tol:g} per axis, budget "
            f"{budget * 1e3:g} ms (failures charged it), mid-limit seed, success requires the "
            f"limits (float32 slack)\n{machine()}\n\n"
            + markdown_table(["robot", "method", "solved", "mean ms", "median ms", "p95 ms",
                              "mean / rtb-lm", "mean / tracik", "batch wall s"], rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    parser.add_argument("--samples", type=int, default=10_000)
    parser.add_argument("--tol", type=float, default=1e-5)
    parser.add_argument("--budget", type=float, default=0.005, help="seconds per solve")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--methods", nargs="+", default=DEFAULT_METHODS)
    args = parser.parse_args()
    print(run(args.robots, args.samples, args.tol, args.budget, args.seed, args.methods))


if __name__ == "__main__":
    main()
