"""Reaching into a shelf and a bin: one capsule per link against the fitted capsules.

    python benchmarks/collision_scenes.py [--targets 40] [--fits 1 6] [--motions 6]
        [--trajectory-fits 1] [--part ik|trajectories|both] [--out FILE]

Two scenes of `problems/scenes/`: a UR5 reaching into a shelf of three boxes (the tool level,
pointing in, at random points between the boards) and a Panda reaching into an open bin on a
table (the hand pointing down at random points over the bin's floor). For each collision model
(``fit`` capsules per link) and target, composed IK (a position and an axis, ``method="qp"``,
1 cm clearance, 20 restarts from one random guess within the limits, the same guesses for
both models): success, and the median and 90th-percentile time. Every converged result is
checked on coal's distances between the robot's meshes (Pinocchio's geometry model of the
description: its collision meshes, the UR5's visual ones) and the boxes: its least distance is
reported, and a result in contact counts as a failure.

Then trajectories into the same scenes (`trajectory_rows`): from a start in front of the
shelf (the tool 0.3 m from the base, pointing in) or over the bin (the hand 0.4 m up) to a
target inside (composed IK from the start, its nearest 2π-equivalent), 2 s, minimum jerk, 40
knots, 1 cm clearance between the knots; each converged motion is resampled at 201 instants
and checked on the same meshes.

Results go to `benchmarks/results/collision_scenes.md`.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
from _common import machine, markdown_table

import optarm
from optarm import collision, ik
from optarm.experiments.scene import read_scene
from optarm.robot.registry import mesh_dirs

SCENES = Path(__file__).resolve().parent.parent / "problems" / "scenes"
MIN_DISTANCE = 0.01
RESTARTS = 20


def shelf_targets(rng: np.random.Generator, n: int) -> np.ndarray:
    """Points between the shelf's boards, 5-15 cm inside its front edge (x = 0.45 m)."""
    return np.c_[rng.uniform(0.50, 0.60, n), rng.uniform(-0.2, 0.2, n),
                 rng.uniform(0.36, 0.49, n)]


def bin_targets(rng: np.random.Generator, n: int) -> np.ndarray:
    """Hand positions over the bin's floor (its fingers 0.1 m below reach into the bin)."""
    return np.c_[rng.uniform(0.44, 0.56, n), rng.uniform(-0.1, 0.1, n),
                 rng.uniform(0.15, 0.22, n)]


CASES = {   # robot, scene, targets, the tool axis (in the ee frame) and its world direction
    "UR5 into a shelf": ("ur5", "shelf.toml", shelf_targets, [1, 0, 0], [1, 0, 0]),
    "Panda into a bin on a table": ("panda", "table_bin.toml", bin_targets, [0, 0, 1],
                                    [0, 0, -1]),
}


class MeshCheck:
    """Coal's least distance between a robot's geometry meshes and box obstacles."""

    def __init__(self, robot: optarm.Robot, boxes: list[collision.Box]):
        self.robot = robot
        self.model = robot.pinocchio_model
        for kind in (pin.GeometryType.COLLISION, pin.GeometryType.VISUAL):   # (the UR5: visual)
            self.geometry = pin.buildGeomFromUrdfString(
                self.model, robot.urdf, kind, package_dirs=[str(d) for d in mesh_dirs(robot)])
            if self.geometry.ngeoms:
                break
        links = [k for k, o in enumerate(self.geometry.geometryObjects) if o.parentJoint > 0]
        for i, box in enumerate(boxes):
            k = self.geometry.addGeometryObject(pin.GeometryObject(
                f"box{i}", 0, 0, pin.SE3(box.pose[:3, :3], box.pose[:3, 3]),
                coal.Box(*box.size)))
            for link in links:
                self.geometry.addCollisionPair(pin.CollisionPair(link, k))
        self.data, self.geometry_data = self.model.createData(), \
            pin.GeometryData(self.geometry)

    def least(self, q: np.ndarray) -> float:
        """The least distance [m] (negative: in contact) at q."""
        pin.computeDistances(self.model, self.data, self.geometry, self.geometry_data,
                             self.robot.pinocchio_configuration(q))
        return min(r.min_distance for r in self.geometry_data.distanceResults)


def ik_rows(label: str, fits: list[int], count: int) -> list[list[str]]:
    name, scene, targets_of, axis, direction = CASES[label]
    robot = optarm.load_robot(name)
    boxes = read_scene(SCENES / scene)
    check = MeshCheck(robot, boxes)
    rng = np.random.default_rng(0)
    targets = targets_of(rng, count)
    lower, upper = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    guesses = rng.uniform(lower, upper, (count, robot.nq))
    rows = []
    for fit in fits:
        started = time.perf_counter()
        cm = collision.CollisionModel(robot, obstacles=boxes, fit=fit)
        build = time.perf_counter() - started
        times, clear, least = [], 0, np.inf
        for p, guess in zip(targets, guesses, strict=True):
            tasks = [ik.Position(p), ik.Axis(None, axis, direction)]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                started = time.perf_counter()
                res = ik.solve(robot, tasks, guess, method="qp", collision=cm,
                               min_distance=MIN_DISTANCE, restarts=RESTARTS)
                times.append(time.perf_counter() - started)
            if res.converged:
                d = check.least(res.q)
                least = min(least, d)
                clear += d > 0
        rows.append([label, str(fit), str(sum(len(c) for c in cm.capsules.values())),
                     f"{clear} / {count}", f"{1e3 * np.median(times):.1f}",
                     f"{1e3 * np.quantile(times, 0.9):.1f}",
                     f"{100 * least:.1f} cm" if np.isfinite(least) else "–", f"{build:.1f} s"])
        print(" | ".join(rows[-1]), flush=True)
    return rows


TRAJECTORY_KNOTS = 40


def motion_pairs(robot, cm, label: str, count: int, rng) -> list[tuple[np.ndarray, ...]]:
    """(start, goal) joint pairs of a scene: the start reached from a fixed guess, the goal
    from the start (its nearest 2π-equivalent within the limits), both clear by 1 cm."""
    _, _, targets_of, axis, direction = CASES[label]
    guess = robot.mid_limits if robot.nq != 6 else np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    pairs = []
    for p in targets_of(rng, 4 * count):
        start = p.copy()
        if label.startswith("UR5"):
            start[0] = 0.30   # in front of the shelf
        else:
            start[2] = 0.40   # over the bin
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = ik.solve(robot, [ik.Position(start), ik.Axis(None, axis, direction)], guess,
                         method="qp", collision=cm, min_distance=MIN_DISTANCE,
                         restarts=RESTARTS)
            if not a.converged:
                continue
            b = ik.solve(robot, [ik.Position(p), ik.Axis(None, axis, direction)], a.q,
                         method="qp", collision=cm, min_distance=MIN_DISTANCE, restarts=0)
        if not b.converged:
            continue
        goal = a.q + (b.q - a.q + np.pi) % (2 * np.pi) - np.pi
        if np.all((goal >= robot.lower) & (goal <= robot.upper)):
            pairs.append((a.q, goal))
        if len(pairs) == count:
            break
    return pairs


def trajectory_rows(label: str, fits: list[int], count: int) -> list[list[str]]:
    from optarm import trajectory

    name, scene, *_ = CASES[label]
    robot = optarm.load_robot(name)
    boxes = read_scene(SCENES / scene)
    check = MeshCheck(robot, boxes)
    rows = []
    for fit in fits:
        cm = collision.CollisionModel(robot, obstacles=boxes, fit=fit)
        pairs = motion_pairs(robot, cm, label, count, np.random.default_rng(1))
        times, clear, least, first = [], 0, np.inf, None
        for q0, q1 in pairs:
            started = time.perf_counter()
            motion = trajectory.optimize(robot, q0, q1, duration=2.0, cost="jerk",
                                         knots=TRAJECTORY_KNOTS, collision=cm,
                                         min_distance=MIN_DISTANCE)
            elapsed = time.perf_counter() - started
            if first is None:
                first = elapsed   # (with the stage library's build)
            else:
                times.append(elapsed)
            if motion.converged:
                dense = motion.sample(np.linspace(0.0, motion.duration, 201))[0]
                d = min(check.least(q) for q in dense)
                least = min(least, d)
                clear += d > 0
            print(f"  {label} fit {fit}: {motion.status} {motion.iterations} it "
                  f"{elapsed:.2f} s {[a[:2] for a in motion.attempts]}", flush=True)
        rows.append([label, str(fit), f"{clear} / {len(pairs)}",
                     f"{np.median(times):.2f}" if times else "–",
                     f"{np.max(times):.2f}" if times else "–",
                     f"{first:.1f}" if first is not None else "–",
                     f"{100 * least:.1f} cm" if np.isfinite(least) else "–"])
        print(" | ".join(rows[-1]), flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--targets", type=int, default=40)
    parser.add_argument("--fits", type=int, nargs="+", default=[1, 6])
    parser.add_argument("--motions", type=int, default=6)
    parser.add_argument("--trajectory-fits", type=int, nargs="+", default=[1])
    parser.add_argument("--part", choices=["ik", "trajectories", "both"], default="both")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" /
                                             "collision_scenes.md"))
    args = parser.parse_args()
    ik_table, motion_table = [], []
    for label in CASES:
        ik_table += ik_rows(label, args.fits, args.targets) if args.part != "trajectories" \
            else []
    for label in CASES:
        motion_table += trajectory_rows(label, args.trajectory_fits, args.motions) if \
            args.part != "ik" else []
    sync = "OPTARM_JIT=sync " if os.environ.get("OPTARM_JIT") == "sync" else ""
    text = "\n\n".join([
        "# Reaching into a shelf and a bin: one capsule per link against fitted capsules",
        f"Machine: {machine()}. Command: `{sync}python benchmarks/collision_scenes.py --targets "
        f"{args.targets} --fits {' '.join(map(str, args.fits))} --motions {args.motions} "
        f"--trajectory-fits {' '.join(map(str, args.trajectory_fits))} --part {args.part}`.",
        f"Composed IK (position + tool axis, `method=\"qp\"`, {MIN_DISTANCE * 100:.0f} cm "
        f"clearance, {RESTARTS} restarts), each target from one random guess (the same for "
        "every model); a converged result counts when coal's distance between the robot's "
        "meshes and the boxes is > 0.",
        markdown_table(["scene", "fit", "capsules", "reached, clear on the meshes",
                        "median [ms]", "p90 [ms]", "least mesh distance", "model build"],
                       ik_table) if ik_table else "(IK not run: `--part trajectories`.)",
        f"Trajectories into the scenes (2 s, minimum jerk, {TRAJECTORY_KNOTS} knots, "
        f"{MIN_DISTANCE * 100:.0f} cm clearance between the knots, the URDF's limits), from "
        "a start in front of the shelf or over the bin to a target inside; a converged motion "
        "counts when coal's least distance between the meshes and the boxes over 201 "
        "instants is > 0. The first motion's time includes building the stage's library when "
        "the store does not have it; median and largest are of the others.",
        markdown_table(["scene", "fit", "converged, clear on the meshes", "median [s]",
                        "largest [s]", "first [s]", "least mesh distance"],
                       motion_table) if motion_table else "(Trajectories not run: `--part ik`.)"])
    Path(args.out).write_text(text + "\n")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
