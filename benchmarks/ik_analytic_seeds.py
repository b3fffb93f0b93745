"""What analytic seeds change in constrained IK: ``seeds="analytic"`` against random restarts.

UR5, method "qp", from the middle of the limits, each case solved with ``seeds="random"`` (the
default: restarts from seeded random guesses) and ``seeds="analytic"`` (every closed-form
branch, nearest first, then the random restarts), with the same restart count and budget:

1. targets near the joint limits: random configurations with two joints within 0.05 rad of a
   limit (the pose of each);
2. an obstacle on the nearest branch: a 10 cm sphere where the nearest branch puts its
   forearm's origin (a pose kept only when another branch is clear of it), with the
   collision model (the sphere and the robot's own pairs, 1 cm clearance).

Success: converged, the pose within 1e-6 by FK and, with the obstacle, clear by the model's
distances. Time: the mean solve time of the successes (a failure counts its own time).

Run: ``python benchmarks/ik_analytic_seeds.py`` (results in
``benchmarks/results/ik_analytic_seeds.md``).
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
from _common import machine, markdown_table

import optarm
from optarm import ik
from optarm.collision import CollisionModel, Sphere
from optarm.compile import wait_for_builds

MIN_DISTANCE = 0.01


def _near_limits(robot, rng, count):
    lower, upper = robot.lower, robot.upper
    out = []
    for _ in range(count):
        q = rng.uniform(lower, upper)
        for k in rng.choice(robot.nq, 2, replace=False):
            q[k] = (lower[k] + rng.uniform(0, 0.05)) if rng.random() < 0.5 else (
                upper[k] - rng.uniform(0, 0.05))
        out.append(q)
    return out


def _blocked(robot, cm, rng, count):
    """(pose, model with the sphere on the nearest branch's forearm) pairs."""
    cases = []
    while len(cases) < count:
        q = rng.uniform(np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi))
        T = robot.fk(q)
        branches = ik.all_solutions(robot, T).inside()
        if not len(branches):
            continue
        nearest = branches[np.argmin(np.linalg.norm(branches - robot.mid_limits, axis=1))]
        model = cm.with_obstacles([Sphere(robot.fk(nearest, "forearm_link")[:3, 3], 0.1)])
        clear = [b for b in branches if model.distances(b).min() >= MIN_DISTANCE]
        if clear and model.distances(nearest).min() < MIN_DISTANCE:
            cases.append((T, model))
    return cases


def _run(robot, cases, seeds, restarts, budget):
    ok, times = 0, []
    for T, model in cases:
        options = {} if model is None else {"collision": model, "min_distance": MIN_DISTANCE}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = ik.solve(robot, ik.Pose(T), robot.mid_limits, method="qp", seeds=seeds,
                           restarts=restarts, time_budget=budget, **options)
        good = res.converged and np.abs(robot.fk(res.q) - T).max() <= 1e-6 and (
            model is None or model.distances(res.q).min() >= MIN_DISTANCE - 1e-6)
        ok += good
        times.append(res.solve_time)
    return ok, float(np.mean(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=100)
    parser.add_argument("--restarts", type=int, default=10)
    parser.add_argument("--budget", type=float, default=0.2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    robot = optarm.load_robot("ur5")
    rng = np.random.default_rng(args.seed)
    cm = CollisionModel(robot, obstacles=[Sphere([2.0, 2.0, 2.0], 0.1)])
    near = [(robot.fk(q), None) for q in _near_limits(robot, rng, args.poses)]
    blocked = _blocked(robot, cm, rng, args.poses)
    for T, model in (near[0], blocked[0]):   # the compiled programs first
        options = {} if model is None else {"collision": model, "min_distance": MIN_DISTANCE}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ik.solve(robot, ik.Pose(T), robot.mid_limits, method="qp", **options)
    wait_for_builds(timeout=1200)
    rows = []
    for label, cases in (("targets near the joint limits", near),
                         ("a sphere on the nearest branch", blocked)):
        for seeds in ("random", "analytic"):
            ok, mean = _run(robot, cases, seeds, args.restarts, args.budget)
            rows.append([label, seeds, f"{ok}/{len(cases)}", f"{mean * 1e3:.2f}"])
            print(" | ".join(rows[-1]), flush=True)
    text = "\n".join([
        "# Analytic seeds against random restarts (UR5, method qp)", "", machine(), "",
        f"Command: `python benchmarks/ik_analytic_seeds.py --poses {args.poses} --restarts "
        f"{args.restarts} --budget {args.budget} --seed {args.seed}` (from the middle of the "
        f"limits; with the obstacle, {MIN_DISTANCE * 100:.0f} cm clearance)", "",
        markdown_table(["case", "seeds", "solved", "mean solve time [ms]"], rows), ""])
    out = Path(__file__).parent / "results" / "ik_analytic_seeds.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
