"""A point cloud of 5 000 points as an obstacle: distance calls, the cover, its accuracy.

    python benchmarks/collision_cloud.py [--points 5000] [--configs 200] [--robots ur5 panda]

A depth camera's view of a table top (a noisy plane 0.5 m x 0.8 m, a box of clutter on it;
seeded) as `collision.PointCloud` (points of radius 5 mm, covered by at most `spheres`
balls), with one capsule per link. Per robot and ball count: the time to cover a new view
(`with_points`: what a new camera frame costs; no rebuild), the compiled `distances(q)` per
call, the stated margin, and on `--configs` random configurations the distances against the
brute-force distance of every link capsule to every point's ball (NumPy over all points):
never above it, and how far below (mean and largest, over the pairs within 20 cm).

Results go to `benchmarks/results/collision_cloud.md`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from _common import machine, markdown_table

import optarm
from optarm.benchmark import per_call
from optarm.collision import CollisionModel, PointCloud

RADIUS = 0.005


def table_view(n: int, seed: int = 0) -> np.ndarray:
    """A noisy table top with a 0.1 x 0.1 x 0.2 m box on it (a sixth of the points)."""
    rng = np.random.default_rng(seed)
    points = np.c_[rng.uniform(0.3, 0.8, n), rng.uniform(-0.4, 0.4, n),
                   rng.normal(0.1, 0.003, n)]
    k = n // 6
    points[:k] = np.c_[rng.uniform(0.45, 0.55, k), rng.uniform(-0.05, 0.05, k),
                       rng.uniform(0.1, 0.3, k)]
    return points


def exact(cm: CollisionModel, points: np.ndarray, data, q: np.ndarray) -> np.ndarray:
    """Per pair, the least distance of the link's capsules to every point's ball [m]."""
    robot = cm.robot
    pin.forwardKinematics(robot.pinocchio_model, data, robot.pinocchio_configuration(q))
    out = []
    for link, _ in cm.pairs:
        M = data.oMi[cm.joint_of(link) + 1]
        best = np.inf
        for a, b, r in cm.capsules[link]:
            A, B = M.act(np.asarray(a)), M.act(np.asarray(b))
            d = B - A
            s = np.clip((points - A) @ d / max(d @ d, 1e-24), 0, 1)
            best = min(best, float(np.linalg.norm(A + s[:, None] * d - points, axis=1).min())
                       - r - RADIUS)
        out.append(best)
    return np.array(out)


def rows_of(name: str, n: int, configs: int, spheres: list[int]) -> list[list[str]]:
    robot = optarm.load_robot(name)
    points = table_view(n)
    data = robot.pinocchio_model.createData()
    rng = np.random.default_rng(1)
    lower, upper = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    qs = rng.uniform(lower, upper, (configs, robot.nq))
    rows = []
    for count in spheres:
        cloud = PointCloud(points, RADIUS, count)
        cm = CollisionModel(robot, obstacles=[cloud], self_collision=False)
        started = time.perf_counter()
        views = [cloud.with_points(table_view(n, seed)) for seed in range(1, 6)]
        cover_time = (time.perf_counter() - started) / len(views)
        moved = cm.with_obstacles([views[0]])
        assert moved.function is cm.function   # a new view: numbers, not code
        q = qs[0]
        call = per_call(lambda q=q, cm=cm: cm.distances(q))
        gaps, above = [], 0.0
        for q in qs:
            ours, theirs = cm.distances(q), exact(cm, points, data, q)
            above = max(above, float((ours - theirs).max()))
            gaps += (theirs - ours)[theirs < 0.2].tolist()
        gaps = np.array(gaps)
        rows.append([name, f"{n:,}", str(count), str(len(cm.pairs)),
                     f"{1e6 * call:.1f} µs", f"{1e3 * cover_time:.0f} ms",
                     f"{100 * cloud.margin:.1f} cm",
                     f"{100 * gaps.mean():.1f} / {100 * gaps.max():.1f} cm ({len(gaps)})",
                     "never" if above <= 1e-9 else f"**{above:.2e} m**"])
        print(" | ".join(rows[-1]), flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=5000)
    parser.add_argument("--configs", type=int, default=200)
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    parser.add_argument("--spheres", type=int, nargs="+", default=[32, 64])
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" /
                                             "collision_cloud.md"))
    args = parser.parse_args()
    rows = []
    for name in args.robots:
        rows += rows_of(name, args.points, args.configs, args.spheres)
    text = "\n\n".join([
        "# A point cloud as an obstacle: distance calls, the cover, its accuracy",
        f"Machine: {machine()}. Command: `python benchmarks/collision_cloud.py --points "
        f"{args.points} --configs {args.configs} --robots {' '.join(args.robots)} --spheres "
        f"{' '.join(map(str, args.spheres))}`.",
        "A table-top view (points of radius 5 mm), one capsule per link; below the points: "
        "how far the distance to the balls falls below the brute-force distance to every "
        "point's ball, mean / largest over the pairs within 20 cm (their count); above: "
        "whether it ever exceeds it.",
        markdown_table(["robot", "points", "balls", "pairs", "`distances(q)`",
                        "cover a new view", "stated margin", "below the points", "above"],
                       rows)])
    Path(args.out).write_text(text + "\n")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
