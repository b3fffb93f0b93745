"""What analytic seeds change in constrained IK: ``seeds="analytic"`` against random restarts.

The UR5 and the Panda (its joint 7 held by the closed form: at q_init's value and swept),
method "qp", from the middle of the limits, each case solved with ``seeds="random"`` (the
default: restarts from seeded random guesses) and ``seeds="analytic"`` (every closed-form
branch, nearest first, then the random restarts), with the same restart count and budget:

1. targets near the joint limits: random configurations with two joints within 0.05 rad of a
   limit (the pose of each);
2. an obstacle on the nearest branch: a 10 cm sphere where the nearest branch puts its
   elbow (the UR5's forearm_link, the Panda's panda_link4 origin; a pose kept only when
   another branch is clear of it), with the collision model (the sphere and the robot's own
   pairs, 1 cm clearance).

Success: converged, the pose within 1e-6 by FK and, with the obstacle, clear by the model's
distances. Time: mean and median solve time over all cases (a failure counts its own time);
the near-limit targets also as one `ik.solve_batch` (per problem).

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


ROBOTS = {"ur5": ("forearm_link", None), "panda": ("panda_link4", "panda_joint7")}
"""name: (the link whose origin the sphere covers, the joint the closed form holds)."""


def _blocked(robot, cm, rng, count, elbow, held):
    """(pose, model with the sphere on the nearest branch's elbow) pairs."""
    cases = []
    while len(cases) < count:
        q = rng.uniform(np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi))
        T = robot.fk(q)
        free = {held: float(robot.mid_limits[robot.joint_names.index(held)])} if held else None
        branches = ik.all_solutions(robot, T, free=free).inside()
        if not len(branches):
            continue
        nearest = branches[np.argmin(np.linalg.norm(branches - robot.mid_limits, axis=1))]
        model = cm.with_obstacles([Sphere(robot.fk(nearest, elbow)[:3, 3], 0.1)])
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
    return ok, times


def _batch(robot, cases, seeds, restarts, budget):
    targets = [T for T, _ in cases]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = ik.solve_batch(robot, [[ik.Pose(T)] for T in targets], robot.mid_limits,
                             method="qp", seeds=seeds, restarts=restarts, time_budget=budget)
    ok = sum(bool(c) and np.abs(robot.fk(q) - T).max() <= 1e-6
             for c, q, T in zip(res.converged, res.q, targets, strict=True))
    return ok, res.wall_time / len(targets)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=200)
    parser.add_argument("--restarts", type=int, default=10)
    parser.add_argument("--budget", type=float, default=0.2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    args = parser.parse_args()
    rows = []
    for name in args.robots:
        robot = optarm.load_robot(name)
        elbow, held = ROBOTS[name]
        rng = np.random.default_rng(args.seed)
        cm = CollisionModel(robot, obstacles=[Sphere([2.0, 2.0, 2.0], 0.1)])
        near = [(robot.fk(q), None) for q in _near_limits(robot, rng, args.poses)]
        blocked = _blocked(robot, cm, rng, args.poses, elbow, held)
        for T, model in (near[0], blocked[0]):   # the compiled programs first
            options = {} if model is None else {"collision": model,
                                                "min_distance": MIN_DISTANCE}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for seeds in ("random", "analytic"):
                    ik.solve(robot, ik.Pose(T), robot.mid_limits, method="qp", seeds=seeds,
                             **options)
        _batch(robot, near[:2], "analytic", args.restarts, args.budget)
        wait_for_builds(timeout=1200)
        for label, cases in (("targets near the joint limits", near),
                             ("a sphere on the nearest branch", blocked)):
            for seeds in ("random", "analytic"):
                ok, times = _run(robot, cases, seeds, args.restarts, args.budget)
                rows.append([name, label, seeds, f"{ok}/{len(cases)}",
                             f"{np.mean(times) * 1e3:.2f}", f"{np.median(times) * 1e3:.2f}"])
                print(" | ".join(rows[-1]), flush=True)
        for seeds in ("random", "analytic"):
            ok, per = _batch(robot, near, seeds, args.restarts, args.budget)
            rows.append([name, "near the limits, ik.solve_batch", seeds, f"{ok}/{len(near)}",
                         f"{per * 1e3:.2f} (wall / problem)", ""])
            print(" | ".join(rows[-1]), flush=True)
    text = "\n".join([
        "# Analytic seeds against random restarts (method qp)", "", machine(), "",
        f"Command: `python benchmarks/ik_analytic_seeds.py --poses {args.poses} --restarts "
        f"{args.restarts} --budget {args.budget} --seed {args.seed} --robots "
        f"{' '.join(args.robots)}` (from the middle of the limits; with the obstacle, "
        f"{MIN_DISTANCE * 100:.0f} cm clearance)", "",
        markdown_table(["robot", "case", "seeds", "solved", "mean solve time [ms]",
                        "median [ms]"], rows), ""])
    out = Path(__file__).parent / "results" / "ik_analytic_seeds.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
