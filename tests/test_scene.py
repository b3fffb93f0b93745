"""Scene files: obstacles by kind in TOML, read by problems, view, codegen."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from test_collision_shapes import bin_triangles, write_stl

from optarm import collision
from optarm.cli import main
from optarm.errors import ProblemError
from optarm.experiments import load_problem, run_problem
from optarm.experiments.scene import OBSTACLE_KEYS, read_scene

SCENE = """
[scene]
description = "every kind"

[[obstacles]]
kind = "sphere"
center = [0.45, 0.0, 0.35]
radius = 0.1

[[obstacles]]
kind = "capsule"
a = [0.4, -0.3, 0.2]
b = [0.2, -0.2, 0.6]
radius = 0.05

[[obstacles]]
kind = "plane"
normal = [0, 0, 1]
offset = -0.05

[[obstacles]]
kind = "box"
size = [0.3, 0.6, 0.05]
xyz = [0.45, 0.0, 0.3]
rpy = [0.0, 0.0, "pi/2"]

[[obstacles]]
kind = "mesh"
path = "meshes/bin.stl"
scale = 0.5
xyz = [-0.4, 0.3, 0.0]
capsules = 4
"""


@pytest.fixture
def scene_file(tmp_path):
    (tmp_path / "meshes").mkdir()
    write_stl(tmp_path / "meshes" / "bin.stl", bin_triangles())
    path = tmp_path / "scene.toml"
    path.write_text(SCENE)
    return path


def test_a_scene_gives_every_kind_of_obstacle(scene_file):
    obstacles = read_scene(scene_file)
    assert [type(o) for o in obstacles] == [collision.Sphere, collision.Capsule,
                                            collision.Plane, collision.Box, collision.Mesh]
    sphere, capsule, plane, box, mesh = obstacles
    assert np.allclose(sphere.center, [0.45, 0, 0.35]) and sphere.radius == 0.1
    assert np.allclose(capsule.b, [0.2, -0.2, 0.6]) and capsule.radius == 0.05
    assert np.allclose(plane.normal, [0, 0, 1]) and plane.offset == -0.05
    assert np.allclose(box.pose[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert np.allclose(box.size, [0.3, 0.6, 0.05])
    assert np.allclose(mesh.pose[:3, 3], [-0.4, 0.3, 0]) and len(mesh.capsules) == 4
    assert np.allclose(np.ptp(mesh.triangles.reshape(-1, 3), axis=0), [0.2, 0.15, 0.1])
    assert set(OBSTACLE_KEYS) == {"sphere", "capsule", "plane", "box", "mesh", "points"}


@pytest.mark.parametrize("text, message", [
    ("[[obstacles]]\nkind = \"cube\"\n", "obstacles]] 0 needs a kind, one of sphere"),
    ("[[obstacles]]\ncenter = [0, 0, 0]\n", "needs a kind"),
    ("[[obstacles]]\nkind = \"sphere\"\ncenter = [0, 0, 0]\nradius = 1\nsize = 2\n",
     "unknown key(s) ['size'] in [obstacles[0] (sphere)]"),
    ("[[obstacles]]\nkind = \"sphere\"\ncenter = [0, 0]\nradius = 1\n", "must have 3 entries"),
    ("[[obstacles]]\nkind = \"sphere\"\ncenter = [0, 0, 0]\n", "radius is required"),
    ("[[obstacles]]\nkind = \"sphere\"\ncenter = [0, 0, 0]\nradius = -1\n",
     "[[obstacles]] 0 (sphere): The 'radius' option of collision.Sphere"),
    ("[[obstacles]]\nkind = \"box\"\nsize = [1, 1, 0]\nxyz = [0, 0, 0]\n",
     "3 positive lengths"),
    ("[[obstacles]]\nkind = \"mesh\"\npath = \"nowhere.stl\"\nxyz = [0, 0, 0]\n",
     "nowhere.stl' does not exist"),
    ("[obstacles]\nkind = \"sphere\"\n", "must be an array of tables"),
    ("[world]\nx = 1\n", "unknown table(s) ['world']"),
])
def test_bad_scenes_name_the_obstacle_and_what_is_wrong(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ProblemError) as error:
        read_scene(path)
    assert message in str(error.value) and "bad.toml" in str(error.value)


PROBLEM = """
[problem]
robot = "ur5"
kind = "ik"

[task]
type = "pose"
target = [0.35, 0.35, 0.25]
rpy = ["pi", 0.0, 0.0]

[solver]
q_init = [0.0, -1.2, 1.5, -1.9, -1.57, 0.0]
method = "qp"

[collision]
scene = "scenes/ball.toml"
min_distance = 0.01

[expect]
converged = true
max_error = 1e-5
min_clearance = 0.00999
"""


def test_a_problem_names_its_scene_relative_to_itself(tmp_path, capsys):
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "ball.toml").write_text(
        "[[obstacles]]\nkind = \"sphere\"\ncenter = [0.45, 0.0, 0.35]\nradius = 0.1\n")
    path = tmp_path / "around.toml"
    path.write_text(PROBLEM)
    outcome = run_problem(load_problem(path))
    assert outcome.passed, outcome.checks
    assert outcome.summary["clearance"] >= 0.01 - 1e-6
    (tmp_path / "scenes" / "ball.toml").unlink()
    assert main(["solve", str(path)]) == 2
    assert "ball.toml" in capsys.readouterr().err


def test_view_and_codegen_take_a_scene(scene_file, tmp_path):
    html = tmp_path / "view.html"
    proc = subprocess.run([sys.executable, "-m", "optarm", "view", "ur5", "--scene",
                           str(scene_file), "--html", str(html)], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "5 obstacles" in proc.stdout and html.stat().st_size > 10_000
    out = tmp_path / "c"
    proc = subprocess.run([sys.executable, "-m", "optarm", "codegen", "ur5", "--functions",
                           "ik_pose", "--out", str(out), "--scene", str(scene_file)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    readme = (out / "README.md").read_text()
    assert "4: mesh (position (3), rotation (9, row by row) of its frame)" in readme
    assert "ur5_ik_pose_solve_clear" in (out / "ur5.h").read_text()
    proc = subprocess.run([sys.executable, "-m", "optarm", "codegen", "ur5", "--out",
                           str(out), "--scene", str(scene_file), "--collision",
                           str(scene_file)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2 and "--collision or --scene, not both" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
