"""Reaching into a shelf and a bin: one capsule per link against the fitted capsules.

    python benchmarks/collision_scenes.py [--targets 40] [--fits 1 6]

Two scenes of `problems/scenes/`: a UR5 reaching into a shelf of three boxes (the tool level,
pointing in, at random points between the boards) and a Panda reaching into an open bin on a
table (the hand pointing down at random points over the bin's floor). For each collision model
(``fit`` capsules per link) and target, composed IK (a position and an axis, ``method="qp"``,
1 cm clearance, 20 restarts from one random guess within the limits, the same guesses for
both models): success, and the median and 90th-percentile time. Every converged result is
checked on coal's distances between the robot's meshes (Pinocchio's geometry model of the
description: its collision meshes, the UR5's visual ones) and the boxes: its least distance is
reported, and a result in contact counts as a failure.

(No trajectory into these scenes yet: with box obstacles `trajectory.optimize` is slow and
large, see the README's collision section.)

Results go to `benchmarks/results/collision_scenes.md`.
"""

from __future__ import annotations

import argparse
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--targets", type=int, default=40)
    parser.add_argument("--fits", type=int, nargs="+", default=[1, 6])
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" /
                                             "collision_scenes.md"))
    args = parser.parse_args()
    ik_table = []
    for label in CASES:
        ik_table += ik_rows(label, args.fits, args.targets)
    text = "\n\n".join([
        "# Reaching into a shelf and a bin: one capsule per link against fitted capsules",
        f"Machine: {machine()}. Command: `python benchmarks/collision_scenes.py --targets "
        f"{args.targets} --fits {' '.join(map(str, args.fits))}`.",
        f"Composed IK (position + tool axis, `method=\"qp\"`, {MIN_DISTANCE * 100:.0f} cm "
        f"clearance, {RESTARTS} restarts), each target from one random guess (the same for "
        "every model); a converged result counts when coal's distance between the robot's "
        "meshes and the boxes is > 0.",
        markdown_table(["scene", "fit", "capsules", "reached, clear on the meshes",
                        "median [ms]", "p90 [ms]", "least mesh distance", "model build"],
                       ik_table)])
    Path(args.out).write_text(text + "\n")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
