"""Composed IK problems, side by side in one run: the figures of the composable-IK issue.

Every row solves the same kind of targets as the TRAC-IK protocol (random q within the limits →
forward kinematics → IK from the middle of the joint range, 5 ms budget) and is judged the
same way: each pose row in the target's frame within `--tol` beyond the row's tolerance
(`optarm.study.judge.pose_errors`), q within the limits. Times are the per-solve times
measured inside C (`ik.solve_batch`, one worker), failures charged the budget.

- UR5 and Panda: the plain pose (the reference), pose + posture (weight 1e-3, weighted as the
  lab's, and secondary: dropped for each attempt's last stage), pose with a free yaw;
- Baxter (17 coordinates; its fingers' mimic joints follow): both hands at once, one hand
  (the other arm, the head and the grippers take no part), against the Panda's pose;
- Python: `ik.solve` per call (a new task object each, as a user writes it) against the C time
  of the same solves;
- a UR5 and a Panda clear of one sphere (min_distance 1 cm), against the same targets
  without it.

Run: ``python benchmarks/ik_composed.py --samples 10000`` (results in
``benchmarks/results/ik_composed.md``)
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np
from _common import machine, markdown_table

import optarm
from optarm import ik
from optarm.collision import CollisionModel, Sphere
from optarm.compile import wait_for_builds
from optarm.robot import random_configuration
from optarm.study.judge import pose_errors, within_limits

FREE_YAW = np.array([0, 0, 0, 0, 0, np.inf])
OBSTACLE = Sphere([0.45, 0.0, 0.45], 0.1)


def _solved(robot, q, poses, tolerance, tol):
    """Whether q meets every (frame, T) of `poses` within tol beyond `tolerance`."""
    return all(max(pose_errors(robot.fk(q, frame), T, tolerance)) < tol
               for frame, T in poses) and within_limits(robot, q)


def _batch(robot, problems, judged, tol, budget, **options):
    """Solve in C (one worker): (solved share, mean charged time [s], mean C time [s]).

    The batch runs twice (the same seeded outcomes); the times are the quieter run's.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ik.solve_batch(robot, problems[:4], robot.mid_limits, time_budget=budget,
                       error_tol=tol, **options)
        wait_for_builds(timeout=1200)
        batch = min((ik.solve_batch(robot, problems, robot.mid_limits, time_budget=budget,
                                    workers=1, seeds=np.arange(len(problems)), error_tol=tol,
                                    **options) for _ in range(2)),
                    key=lambda b: b.solve_time.mean())   # the quieter of two runs (seeded)
    ok = np.array([_solved(robot, q, poses, tolerance, tol) for q, (poses, tolerance)
                   in zip(batch.q, judged, strict=True)])
    charged = np.where(ok, batch.solve_time, np.maximum(batch.solve_time, budget))
    return ok.mean(), charged.mean(), batch.solve_time.mean()


def _targets(robot, samples, seed, frames):
    qs = random_configuration(np.random.default_rng(seed), robot.lower, robot.upper,
                              size=samples)
    return {frame: robot.batch("fk", qs, frame=frame) for frame in frames}


def arm_rows(name, samples, tol, budget):
    robot = optarm.load_robot(name)
    T = _targets(robot, samples, 0, [robot.ee_frame])[robot.ee_frame]
    frame = robot.ee_frame
    rest = robot.mid_limits
    variants = {
        "pose": ([[ik.Pose(t)] for t in T], None),
        "pose + posture 1e-3 (weighted)": ([[ik.Pose(t), ik.Posture(rest, 1e-3)] for t in T],
                                           None),
        "pose + posture 1e-3 (secondary)": ([[ik.Pose(t), ik.Posture(rest, 1e-3,
                                                                     secondary=True)]
                                             for t in T], None),
        "pose, free yaw": ([[ik.Pose(t, tolerance=FREE_YAW)] for t in T], FREE_YAW),
    }
    rows, reference = [], None
    for label, (problems, tolerance) in variants.items():
        judged = [([(frame, t)], tolerance) for t in T]
        solved, charged, c_time = _batch(robot, problems, judged, tol, budget)
        reference = reference or c_time
        rows.append([name, label, f"{100 * solved:.2f} %", f"{1e6 * c_time:.1f}",
                     f"{1e6 * charged:.1f}", f"{c_time / reference:.2f}"])
    return rows


def baxter_rows(samples, tol, budget, panda_c_time):
    robot = optarm.load_robot("baxter")
    T = _targets(robot, samples, 1, ["left_gripper", "right_gripper"])
    left, right = T["left_gripper"], T["right_gripper"]
    variants = {
        "both hands": ([[ik.Pose(a, frame="left_gripper"), ik.Pose(b, frame="right_gripper")]
                        for a, b in zip(left, right, strict=True)],
                       [([("left_gripper", a), ("right_gripper", b)], None)
                        for a, b in zip(left, right, strict=True)]),
        "left hand (one arm of the tree)": ([[ik.Pose(a, frame="left_gripper")] for a in left],
                                            [([("left_gripper", a)], None) for a in left]),
    }
    rows = []
    for label, (problems, judged) in variants.items():
        solved, charged, c_time = _batch(robot, problems, judged, tol, budget)
        rows.append(["baxter", label, f"{100 * solved:.2f} %", f"{1e6 * c_time:.1f}",
                     f"{1e6 * charged:.1f}", f"{c_time / panda_c_time:.2f} × Panda pose"])
    return rows


def python_rows(name, samples, budget):
    """ik.solve per call from Python against the C time of the same solves."""
    robot = optarm.load_robot(name)
    T = _targets(robot, samples, 2, [robot.ee_frame])[robot.ee_frame]
    seed = robot.mid_limits
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for t in T[:20]:
            ik.solve(robot, ik.Pose(t), seed, method="qp", time_budget=budget)
        wait_for_builds(timeout=1200)
        c_time = min(ik.solve_batch(robot, [ik.Pose(t) for t in T], seed, time_budget=budget,
                                    workers=1).solve_time.mean() for _ in range(2))
        tasks = [ik.Pose(t) for t in T]   # built outside the timing, as a user's loop would
        per_call = np.inf
        for _ in range(2):   # the quieter of two passes
            start = time.perf_counter()
            for task in tasks:
                ik.solve(robot, task, seed, method="qp", time_budget=budget)
            per_call = min(per_call, (time.perf_counter() - start) / len(tasks))
    return [[name, f"{1e6 * per_call:.1f}", f"{1e6 * c_time:.1f}",
             f"{1e6 * (per_call - c_time):.1f}"]]


def collision_rows(name, samples, min_distance, tol, budget):
    robot = optarm.load_robot(name)
    cm = CollisionModel(robot, obstacles=[OBSTACLE])
    rng = np.random.default_rng(3)
    lower, upper = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    targets = []
    while len(targets) < samples:   # poses reachable clear of the obstacle (and itself)
        q = rng.uniform(lower, upper)
        if cm.distances(q).min() > min_distance:
            targets.append(robot.fk(q))
    problems = [[ik.Pose(t)] for t in targets]
    judged = [([(robot.ee_frame, t)], None) for t in targets]
    rows, reference = [], None
    for label, options in (("no obstacle", {}),
                           ("clear of the sphere and itself",
                            {"collision": cm, "min_distance": min_distance})):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            times, ok = [], 0
            ik.solve(robot, problems[0], robot.mid_limits, method="qp", **options)
            wait_for_builds(timeout=1200)
            for tasks, (poses, tolerance) in zip(problems, judged, strict=True):
                result = ik.solve(robot, tasks, robot.mid_limits, method="qp",
                                  time_budget=budget, error_tol=tol, **options)
                clear = not options or cm.distances(result.q).min() >= min_distance - 1e-6
                good = clear and _solved(robot, result.q, poses, tolerance, tol)
                ok += good
                times.append(result.solve_time if good else max(result.solve_time, budget))
        mean = float(np.mean(times))
        reference = reference or mean
        rows.append([name, label, f"{100 * ok / samples:.2f} %", f"{1e6 * mean:.1f}",
                     f"{mean / reference:.2f}"])
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000)
    parser.add_argument("--collision-samples", type=int, default=2000)
    parser.add_argument("--tol", type=float, default=1e-5)
    parser.add_argument("--budget", type=float, default=0.005)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/ik_composed.md"))
    args = parser.parse_args()
    arms = [row for name in ("ur5", "panda") for row in arm_rows(name, args.samples, args.tol,
                                                                  args.budget)]
    panda_pose = float(arms[4][3]) * 1e-6
    baxter = baxter_rows(args.samples, args.tol, args.budget, panda_pose)
    python = [row for name in ("ur5", "panda") for row in python_rows(name, args.samples,
                                                                       args.budget)]
    collision = [row for name in ("ur5", "panda")
                 for row in collision_rows(name, args.collision_samples, 0.01, args.tol,
                                           args.budget)]
    text = "\n".join([
        "# Composed IK problems", "",
        f"{args.samples} targets per row (random q within the limits → FK), mid-limit seed, "
        f"budget {args.budget * 1e3:g} ms (failures charged it), judged {args.tol:g} per axis "
        "of the target frame beyond each row's tolerance and within the limits; times per "
        "solve measured in C (`ik.solve_batch`, one worker, the quieter of two runs).", "",
        machine(), "",
        f"Command: `python benchmarks/ik_composed.py --samples {args.samples}`", "",
        "## One arm: pose, pose + posture, free yaw", "",
        markdown_table(["robot", "problem", "solved", "mean C µs", "mean µs (failures "
                        "charged)", "C time / pose"], arms), "",
        "## A tree: both hands of Baxter, one hand", "",
        markdown_table(["robot", "problem", "solved", "mean C µs", "mean µs (failures "
                        "charged)", "C time"], baxter), "",
        "## ik.solve from Python (a new ik.Pose per call) against its C time", "",
        markdown_table(["robot", "ik.solve µs per call", "C µs (same solves)",
                        "Python above C µs"], python), "",
        f"## Clear of one sphere and of itself, min_distance 0.01 m "
        f"({args.collision_samples} targets reachable clear; time from Python)", "",
        markdown_table(["robot", "problem", "solved", "mean µs (failures charged)",
                        "/ no obstacle"], collision), ""])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
