"""Point clouds: balls that hold every point, distances bracketed by the points' own."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot, clear_pose_solves

from optarm import collision
from optarm.collision import CollisionModel, PointCloud
from optarm.collision.cloud import cover
from optarm.errors import InputError, ProblemError


def table_cloud(n: int = 5000, seed: int = 0) -> np.ndarray:
    """A depth camera's view of a table top (a 1 cm noisy plane) with a box of clutter."""
    rng = np.random.default_rng(seed)
    points = np.c_[rng.uniform(0.3, 0.8, n), rng.uniform(-0.4, 0.4, n),
                   rng.normal(0.1, 0.003, n)]
    k = n // 6
    points[:k] = np.c_[rng.uniform(0.45, 0.55, k), rng.uniform(-0.05, 0.05, k),
                       rng.uniform(0.1, 0.3, k)]
    return points


def _exact(cm: CollisionModel, points: np.ndarray, radius: float, q) -> np.ndarray:
    """Per (link, cloud) pair, the least distance of the link's capsules to the points' balls,
    by brute force over every point (Pinocchio's placements of the links)."""
    robot = cm.robot
    data = robot.pinocchio_model.createData()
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
                       - r - radius)
        out.append(best)
    return np.array(out)


def test_the_balls_hold_every_point():
    points = table_cloud()
    centres, radii = cover(points, 64)
    inside = np.linalg.norm(points[:, None] - centres[None], axis=2) <= radii[None] + 1e-12
    assert inside.any(axis=1).all()
    assert centres.shape == (64, 3) and (radii > 0).all()
    few = points[:10]   # fewer points than balls: each its own (radius 0), the rest repeat
    centres, radii = cover(few, 16)
    assert np.allclose(radii, 0) and {tuple(c) for c in centres} == {tuple(p) for p in few}


def test_distances_to_a_cloud_are_never_above_the_points_and_within_the_margin():
    """A UR5 over 5 000 points: ours <= the brute-force distance to every point's ball, and
    >= it minus the stated margin, in random configurations."""
    points = table_cloud()
    cloud = PointCloud(points, radius=0.005)
    cm = CollisionModel(cached_robot("ur5"), obstacles=[cloud], self_collision=False)
    rng = np.random.default_rng(1)
    lower, upper = np.maximum(cm.robot.lower, -np.pi), np.minimum(cm.robot.upper, np.pi)
    gaps, near = [], 0
    for _ in range(80):
        q = rng.uniform(lower, upper)
        ours, exact = cm.distances(q), _exact(cm, points, 0.005, q)
        assert np.all(ours <= exact + 1e-9), (q, ours - exact)
        assert np.all(ours >= exact - cloud.margin - 1e-9), (q, exact - ours)
        gaps += (exact - ours)[exact < 0.2].tolist()
        near += int((exact < 0.2).sum())
    assert near > 30 and max(gaps) > 0.1 * cloud.margin


def test_a_new_or_moved_cloud_changes_numbers_not_code():
    points = table_cloud()
    cloud = PointCloud(points, radius=0.005)
    cm = CollisionModel(cached_robot("ur5"), obstacles=[cloud], self_collision=False)
    other = cloud.with_points(table_cloud(3000, seed=5))   # another view, fewer points
    assert cm.with_obstacles([other]).function is cm.function
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = [0.1, 0.2, 0.0]
    moved = cloud.moved(T)
    assert np.allclose(moved.points, points @ T[:3, :3].T + T[:3, 3])
    assert np.allclose(moved.centres, cloud.centres @ T[:3, :3].T + T[:3, 3])
    q = np.array([0.8, -1.0, 1.4, -1.6, -1.5, 0.3])
    there = cm.with_obstacles([moved])
    assert there.function is cm.function
    exact = _exact(cm, moved.points, 0.005, q)
    assert np.all(there.distances(q) <= exact + 1e-9)
    assert np.all(there.distances(q) >= exact - moved.margin - 1e-9)
    with pytest.raises(InputError, match="same kinds"):
        cm.with_obstacles([collision.Sphere([0, 0, 0], 0.1)])
    with pytest.raises(InputError, match="obstacle 0"):   # another capacity: other code
        cm.with_obstacles([PointCloud(points, 0.005, spheres=8)])


def test_an_empty_view_and_few_points():
    robot = cached_robot("ur5")
    empty = PointCloud(np.zeros((0, 3)))
    cm = CollisionModel(robot, obstacles=[empty], self_collision=False)
    assert cm.distances(robot.mid_limits).min() > 1e5 and empty.margin == 0.0
    few = table_cloud(12)
    cloud = PointCloud(few, radius=0.01, spheres=16)   # every point its own ball: exact
    assert cloud.margin == 0.0
    exact = _exact(cm, few, 0.01, robot.mid_limits + 0.2)
    small = CollisionModel(robot, obstacles=[cloud], self_collision=False)
    assert np.allclose(small.distances(robot.mid_limits + 0.2), exact, atol=1e-12)


def test_bad_clouds_are_refused():
    with pytest.raises(InputError, match="'points' of collision.PointCloud"):
        PointCloud([[0, 0, np.nan]])
    with pytest.raises(InputError, match="'points'"):
        PointCloud("cloud")
    with pytest.raises(InputError, match=r"Got shape \(3, 2\)"):   # (never reshaped)
        PointCloud(np.zeros((3, 2)))
    with pytest.raises(InputError, match="spheres"):
        PointCloud(table_cloud(10), spheres=0)
    with pytest.raises(InputError, match="radius"):
        PointCloud(table_cloud(10), radius=-1)


def test_a_scene_file_takes_a_point_cloud(tmp_path):
    from optarm.experiments.scene import read_scene

    np.save(tmp_path / "view.npy", table_cloud(500))
    (tmp_path / "scene.toml").write_text(
        '[[obstacles]]\nkind = "points"\npath = "view.npy"\nradius = 0.005\nspheres = 32\n'
        "xyz = [0.0, 0.0, 0.5]\n")
    (cloud,) = read_scene(tmp_path / "scene.toml")
    assert isinstance(cloud, PointCloud) and cloud.spheres == 32
    assert np.allclose(cloud.points, table_cloud(500) + [0, 0, 0.5])
    np.save(tmp_path / "bad.npy", np.zeros((4, 2)))
    (tmp_path / "bad.toml").write_text('[[obstacles]]\nkind = "points"\npath = "bad.npy"\n')
    with pytest.raises(ProblemError, match=r"shape \(4, 2\); a point cloud is \(N, 3\)"):
        read_scene(tmp_path / "bad.toml")


def test_ik_stays_clear_of_a_cloud_by_the_points_themselves():
    points = table_cloud()
    cm = CollisionModel(cached_robot("ur5"), obstacles=[PointCloud(points, radius=0.005)],
                        self_collision=False)
    converged = [r for r in clear_pose_solves(cm, 8, seed=3) if r.converged]
    for result in converged:
        assert _exact(cm, points, 0.005, result.q).min() >= 0.01 - 1e-6
    assert len(converged) >= 6, len(converged)
