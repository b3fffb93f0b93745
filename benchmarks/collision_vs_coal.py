"""Collision distances against Pinocchio + coal, and IK clear of an obstacle, side by side.

    python benchmarks/collision_vs_coal.py [--robots ur5 panda] [--samples 500]
                                           [--out benchmarks/results/collision.md]

- distances: `CollisionModel.distances(q)` (self pairs, no obstacle) against Pinocchio's
  ``computeDistances`` (forward kinematics, geometry placements and coal's distances) on a
  GeometryModel of the same capsules (``coal.Capsule`` on the same joints) and the same capsule
  pairs (a pair's distance the least over its capsule pairs);
  best-of-5 mean per call, both from Python, alternately. The distances are checked equal
  (separated pairs) first. `with_obstacles` (new placements, no rebuild) is timed too.
- IK, TRAC-IK protocol with one obstacle: random configurations within the limits whose
  distances all exceed `--min-distance` (a 10 cm sphere in the workspace, self pairs too) →
  FK → IK from the mid-limit seed, `qp` and `nlp` with the collision model, against `qp`
  without it on the same targets. Solved: converged, within 1e-4 of the pose (`IKResult`'s
  test), within the limits, every distance >= min_distance − 1e-6.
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
from optarm import ik
from optarm.benchmark import per_call, per_call_pair
from optarm.collision import CollisionModel, Sphere

OBSTACLE = Sphere([0.45, 0.0, 0.45], 0.1)


def coal_model(cm: CollisionModel) -> tuple[pin.GeometryModel, pin.GeometryData, list]:
    """The capsules and pairs of `cm` as a Pinocchio GeometryModel of coal capsules.

    Returns the model, its data, and per self pair of `cm` the rows of its capsule pairs (a
    pair's distance is the least over them).
    """
    geometry = pin.GeometryModel()
    ids = {}
    for link, capsules in cm.capsules.items():
        for k, (a, b, r) in enumerate(capsules):
            axis = b - a
            length = float(np.linalg.norm(axis))
            z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
            x = np.cross(z, [1.0, 0, 0]) if abs(z[0]) < 0.9 else np.cross(z, [0, 1.0, 0])
            x /= np.linalg.norm(x)
            placement = pin.SE3(np.c_[x, np.cross(z, x), z], 0.5 * (a + b))
            obj = pin.GeometryObject(f"{link}_{k}", cm.joint_of(link) + 1, placement,
                                     coal.Capsule(r, length))
            ids[link, k] = geometry.addGeometryObject(obj)
    rows = []
    for first, second in cm.pairs:
        rows.append([])
        for i, j in cm.shape_pairs[(first, second)]:
            rows[-1].append(len(geometry.collisionPairs))
            geometry.addCollisionPair(pin.CollisionPair(ids[first, i], ids[second, j]))
    return geometry, pin.GeometryData(geometry), rows


def distances_row(name: str, samples: int) -> list[str]:
    robot = optarm.load_robot(name)
    cm = CollisionModel(robot)
    model, data = robot.pinocchio_model, robot.pinocchio_model.createData()
    geometry, geometry_data, rows = coal_model(cm)
    rng = np.random.default_rng(0)
    qs = rng.uniform(np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi),
                     (samples, robot.nq))
    worst = 0.0
    for q in qs:
        pin.computeDistances(model, data, geometry, geometry_data, q)
        each = np.array([r.min_distance for r in geometry_data.distanceResults])
        theirs = np.array([each[r].min() for r in rows])
        ours = cm.distances(q)
        apart = theirs > 1e-6
        worst = max(worst, float(np.abs(ours[apart] - theirs[apart]).max(initial=0)))
    q = qs[0]
    scene, moved = CollisionModel(robot, obstacles=[OBSTACLE]), [Sphere([0.3, 0.3, 0.5], 0.1)]
    t_move = per_call(lambda: scene.with_obstacles(moved), number=200)
    t_ours, t_pin = per_call_pair(lambda: cm.distances(q),
                                  lambda: pin.computeDistances(model, data, geometry,
                                                               geometry_data, q))
    return [name, f"{len(cm.pairs)} / {len(geometry.collisionPairs)}", f"{t_ours * 1e6:.2f}",
            f"{t_pin * 1e6:.2f}", f"{t_ours / t_pin:.2f}", f"{worst:.1e}", f"{t_move * 1e6:.0f}"]


def ik_rows(name: str, samples: int, min_distance: float) -> list[list[str]]:
    robot = optarm.load_robot(name)
    cm = CollisionModel(robot, obstacles=[OBSTACLE])
    lower, upper = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    seed = 0.5 * (lower + upper)
    rng = np.random.default_rng(1)
    targets = []
    while len(targets) < samples:
        q = rng.uniform(lower, upper)
        if cm.distances(q).min() > min_distance:
            targets.append(ik.Pose(robot.fk(q)))
    runs = {"qp, no obstacle": {"method": "qp"},
            "qp + collision": {"method": "qp", "collision": cm, "min_distance": min_distance},
            "nlp + collision": {"method": "nlp", "collision": cm,
                                "min_distance": min_distance}}
    rows = []
    for label, options in runs.items():
        ik.solve(robot, targets[0], seed, **options)   # compile outside the timing
        optarm.compile.wait_for_builds()
        solved, times = 0, []
        for task in targets:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ik.IKWarning)
                start = time.perf_counter()
                result = ik.solve(robot, task, seed, **options)
                times.append(time.perf_counter() - start)
            clear = cm.distances(result.q).min() >= min_distance - 1e-6
            inside = np.all(result.q >= robot.lower - 1e-9) and np.all(
                result.q <= robot.upper + 1e-9)
            solved += bool(result.converged and inside and (clear or "no" in label))
        rows.append([name, label, f"{100 * solved / samples:.1f}",
                     f"{1e3 * np.mean(times):.3f}", f"{1e3 * np.median(times):.3f}"])
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--min-distance", type=float, default=0.01)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/collision.md"))
    args = parser.parse_args()
    distance_rows = [distances_row(name, args.samples) for name in args.robots]
    ik_table = [row for name in args.robots for row in ik_rows(name, args.samples,
                                                               args.min_distance)]
    text = "\n".join([
        "# Collision distances and IK clear of an obstacle", "",
        f"Machine: {machine()}. Command: `python benchmarks/collision_vs_coal.py --robots "
        f"{' '.join(args.robots)} --samples {args.samples}`.", "",
        "## Distances, self pairs (per call, from Python)", "",
        markdown_table(["robot", "pairs / capsule pairs", "optarm [µs]",
                        "Pinocchio + coal [µs]", "ratio", "largest difference [m]",
                        "with_obstacles [µs]"], distance_rows), "",
        f"## IK, TRAC-IK protocol, one sphere obstacle, min_distance {args.min_distance} m", "",
        markdown_table(["robot", "method", "solved [%]", "mean [ms]", "median [ms]"], ik_table),
        ""])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
