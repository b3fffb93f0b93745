"""Mesh obstacles: capsules that hold the mesh, distances bracketed by coal's on the mesh."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot, clear_pose_solves

from optarm import collision
from optarm.collision import CollisionModel, Mesh
from optarm.errors import InputError

_CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def box_triangles(center, half) -> np.ndarray:
    """(12, 3, 3) the faces of an axis-aligned box."""
    return (np.asarray(center) + _CUBE * half)[_FACES]


def bin_triangles(width=0.4, depth=0.3, height=0.2, wall=0.01) -> np.ndarray:
    """An open bin (not convex): a floor and four walls, each a thin box, in its own frame."""
    w, d, h, t = width / 2, depth / 2, height, wall / 2
    parts = [([0, 0, t], [w, d, t]),
             ([w - t, 0, h / 2], [t, d, h / 2]), ([-w + t, 0, h / 2], [t, d, h / 2]),
             ([0, d - t, h / 2], [w, t, h / 2]), ([0, -d + t, h / 2], [w, t, h / 2])]
    return np.concatenate([box_triangles(c, half) for c, half in parts])


def write_stl(path, triangles) -> None:
    """An ASCII STL file of the triangles."""
    lines = ["solid bin"]
    for tri in triangles:
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        n = n / max(np.linalg.norm(n), 1e-12)
        lines += [f"facet normal {n[0]} {n[1]} {n[2]}", "outer loop",
                  *[f"vertex {p[0]} {p[1]} {p[2]}" for p in tri], "endloop", "endfacet"]
    path.write_text("\n".join([*lines, "endsolid bin"]) + "\n")


def _pose(xyz, yaw=0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    T[:3, 3] = xyz
    return T


BIN = Mesh(bin_triangles(), _pose([0.45, 0.1, 0.05], 0.4), count=16, name="bin")


def fixture_mesh(pose=None) -> Mesh:
    """A compact, not convex mesh of 3 252 triangles (a finger link of example-robot-data,
    0.2 m long), as a fixture at `pose`."""
    from optarm.robot.registry import example_robot_data_share

    path = example_robot_data_share() / "example-robot-data" / "robots" / \
        "finger_edu_description" / "meshes" / "middle_link.stl"
    return Mesh.from_file(path, _pose([0.4, -0.2, 0.35], 0.8) if pose is None else pose,
                          scale=1.5)


def _coal_mesh(mesh: Mesh) -> coal.BVHModelOBBRSS:
    corners = (mesh.triangles.reshape(-1, 3) @ mesh.pose[:3, :3].T) + mesh.pose[:3, 3]
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(mesh.triangles), len(corners))
    bvh.addVertices(corners)
    bvh.addTriangles(np.arange(len(corners)).reshape(-1, 3))
    bvh.endModel()
    return bvh


def _coal_link_to_mesh(cm: CollisionModel, q, bvh) -> np.ndarray:
    """Per obstacle pair, coal's distance of the link's capsules to the mesh's triangles."""
    robot = cm.robot
    data = robot.pinocchio_model.createData()
    pin.forwardKinematics(robot.pinocchio_model, data, robot.pinocchio_configuration(q))
    out = []
    for link, _ in cm.pairs:
        best = np.inf
        for a, b, r in cm.capsules[link]:
            M = data.oMi[cm.joint_of(link) + 1]
            a, b = M.act(np.asarray(a)), M.act(np.asarray(b))
            length = np.linalg.norm(b - a)
            z = (b - a) / length if length > 1e-12 else np.array([0.0, 0, 1])
            x = np.cross(z, [1.0, 0, 0]) if abs(z[0]) < 0.9 else np.cross(z, [0, 1.0, 0])
            x /= np.linalg.norm(x)
            T = coal.Transform3s(np.c_[x, np.cross(z, x), z], 0.5 * (a + b))
            best = min(best, coal.distance(coal.Capsule(r, length), T, bvh, coal.Transform3s(),
                                           coal.DistanceRequest(), coal.DistanceResult()))
        out.append(best)
    return np.array(out)


@pytest.mark.parametrize("which", ["bin", "fixture"])
def test_the_capsules_hold_every_triangle_of_the_mesh(which):
    """Corners, midpoints and random points of every triangle lie in a capsule of the mesh."""
    mesh = BIN if which == "bin" else fixture_mesh()
    rng = np.random.default_rng(0)
    tri = mesh.triangles
    u = rng.dirichlet(np.ones(3), size=(len(tri), 8))
    points = np.concatenate([tri.reshape(-1, 3), tri.mean(axis=1),
                             np.einsum("tkc,tcx->tkx", u, tri).reshape(-1, 3)])
    inside = np.zeros(len(points), dtype=bool)
    for a, b, r in mesh.capsules:
        d = b - a
        s = np.clip((points - a) @ d / max(d @ d, 1e-24), 0, 1)
        inside |= np.linalg.norm(a + s[:, None] * d - points, axis=1) <= r + 1e-12
    assert inside.all(), int((~inside).sum())
    assert len(mesh.capsules) == collision.MESH_FIT


def test_the_margin_is_small_for_a_compact_mesh_and_large_for_a_hollow_one():
    """Relative to the mesh's largest extent (as measured: 10 % for the fixture, 35 % for the
    bin; capsules suit solid shapes, a bin's walls are better five Boxes)."""
    for mesh, low, high in ((fixture_mesh(), 0.0, 0.12), (BIN, 0.25, 0.5)):
        extent = float(np.ptp(mesh.triangles.reshape(-1, 3), axis=0).max())
        assert low * extent < mesh.margin < high * extent, (mesh.name, mesh.margin, extent)


@pytest.mark.parametrize("which", ["bin", "fixture"])
def test_distances_to_a_mesh_are_never_above_coals_and_within_the_margin(which):
    """A UR5 around an open bin or a fixture (neither convex): ours <= coal's distance to the
    triangles, and >= it minus the mesh's stated margin, in random configurations."""
    mesh = BIN if which == "bin" else fixture_mesh()
    cm = CollisionModel(cached_robot("ur5"), obstacles=[mesh], self_collision=False)
    bvh = _coal_mesh(mesh)
    margin = mesh.margin
    rng = np.random.default_rng(2)
    lower, upper = np.maximum(cm.robot.lower, -np.pi), np.minimum(cm.robot.upper, np.pi)
    gaps, near = [], 0
    for _ in range(100):
        q = rng.uniform(lower, upper)
        ours, theirs = cm.distances(q), _coal_link_to_mesh(cm, q, bvh)
        apart = theirs > 1e-6
        assert np.all(ours <= theirs + 1e-9), (q, ours - theirs)
        assert np.all(ours[apart] >= theirs[apart] - margin - 1e-9), (q, theirs - ours)
        gaps += (theirs[apart] - ours[apart]).tolist()
        near += int((theirs < 0.1).sum())
    assert near > 20   # pairs near the mesh were exercised
    assert max(gaps) > 0.2 * margin   # (the margin is not a loose bound of nothing)


def test_a_moved_mesh_changes_numbers_not_code():
    cm = CollisionModel(cached_robot("ur5"), obstacles=[BIN])
    there = _pose([0.1, -0.45, 0.0], -1.0)
    moved = cm.with_obstacles([BIN.moved(there)])
    assert moved.function is cm.function
    assert BIN.moved(there).capsules is BIN.capsules   # no refit
    fresh = CollisionModel(cached_robot("ur5"), obstacles=[Mesh(bin_triangles(), there)])
    q = np.array([0.3, -1.0, 1.2, -1.5, -1.4, 0.2])
    assert np.allclose(moved.distances(q), fresh.distances(q), atol=1e-12)
    assert not np.allclose(moved.distances(q), cm.distances(q))
    other = Mesh(box_triangles([0, 0, 0], [0.1, 0.1, 0.1]), there)
    with pytest.raises(InputError, match="another mesh"):
        cm.with_obstacles([other])


def test_ik_stays_clear_of_a_mesh_by_coals_distances():
    mesh = fixture_mesh()
    cm = CollisionModel(cached_robot("ur5"), obstacles=[mesh])
    bvh = _coal_mesh(mesh)
    converged = [r for r in clear_pose_solves(cm, 12, seed=5, restarts=5) if r.converged]
    for result in converged:
        assert _coal_link_to_mesh(cm, result.q, bvh).min() >= 0.01 - 1e-6
    assert len(converged) >= 8, len(converged)


def test_mesh_files_load_and_bad_meshes_are_refused(tmp_path):
    path = tmp_path / "bin.stl"
    write_stl(path, bin_triangles())
    mesh = Mesh.from_file(path, _pose([0.5, 0, 0]), count=4)
    assert mesh.triangles.shape == (60, 3, 3) and len(mesh.capsules) == 4
    scaled = Mesh.from_file(path, scale=0.5, count=1)
    assert np.allclose(np.ptp(scaled.triangles.reshape(-1, 3), axis=0), [0.2, 0.15, 0.1])
    assert np.allclose(mesh.parameters()[:3], [0.5, 0, 0])
    with pytest.raises(InputError, match="does not exist"):
        Mesh.from_file(tmp_path / "missing.stl")
    (tmp_path / "empty.stl").write_text("solid x\nendsolid x\n")
    with pytest.raises(InputError, match="empty.stl"):
        Mesh.from_file(tmp_path / "empty.stl")
    with pytest.raises(InputError, match="triangles"):
        Mesh(np.zeros((4, 3)))
    with pytest.raises(InputError, match="count"):
        Mesh(bin_triangles(), count=0)
    with pytest.raises(InputError, match="rigid"):
        BIN.moved(np.diag([2.0, 1, 1, 1]))
    assert collision.MESH_FIT == Mesh(bin_triangles()).count
