"""Visualization in a real browser (headless Chromium), the live server, and plots."""

from __future__ import annotations

import os
import shutil
import subprocess
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from conftest import PROBLEMS_DIR, cached_robot

from optarm import viz
from optarm.cli import main
from optarm.robot.registry import URDF_DIR

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]
Q_A = np.array([0.0, -1.2, 1.5, -0.3, 1.57, 0.0])
Q_B = np.array([1.5, -0.5, 0.5, -1.3, 0.2, 0.0])


def _chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        message = "headless Chromium is needed (apt-get install chromium; .ci/run installs it)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return path


def screenshot(html: Path, tmp_path: Path, name: str) -> np.ndarray:
    """The page rendered by headless Chromium, as an (H, W, 3) float array."""
    import matplotlib.image

    png = tmp_path / f"{name}.png"
    profile = tmp_path / f"profile_{name}"
    subprocess.run([_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                    "--window-size=640,480", "--virtual-time-budget=10000",
                    f"--screenshot={png}", html.as_uri()], check=True, capture_output=True,
                   timeout=600)
    return matplotlib.image.imread(png)[:, :, :3]


def _differing(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels that differ visibly."""
    return float((np.abs(a - b).max(axis=2) > 0.1).mean())


def test_static_page_draws_the_robot_and_different_q_look_different(tmp_path):
    robot = cached_robot("ur5")
    pages = {}
    for name, q in (("a", Q_A), ("b", Q_B)):
        scene = viz.Scene()
        drawing = scene.add_robot(robot, q)
        assert drawing.from_meshes  # the UR5 meshes of example-robot-data resolve
        pages[name] = scene.save_html(tmp_path / f"{name}.html")
    empty = viz.Scene().save_html(tmp_path / "empty.html")
    shot_a, shot_b = (screenshot(pages[k], tmp_path, k) for k in ("a", "b"))
    shot_empty = screenshot(empty, tmp_path, "empty")
    assert _differing(shot_a, shot_empty) > 0.005  # the robot is drawn: not the empty scene
    assert _differing(shot_a, shot_b) > 0.005      # another q, another picture
    assert "http" not in pages["a"].read_text()[-5000:]  # nothing fetched from the network


def test_fallback_shapes_draw_any_urdf(tmp_path):
    robot = cached_robot("odd")  # no visual meshes at all
    scene = viz.Scene()
    drawing = scene.add_robot(robot, np.zeros(robot.nq))
    assert not drawing.from_meshes and len(drawing.visuals) > robot.nq
    page = scene.save_html(tmp_path / "odd.html")
    empty = viz.Scene().save_html(tmp_path / "empty.html")
    assert _differing(screenshot(page, tmp_path, "odd"),
                      screenshot(empty, tmp_path, "empty")) > 0.002


def test_animation_markers_and_paths_are_in_the_page(tmp_path):
    robot = cached_robot("ur4")
    scene = viz.Scene()
    drawing = scene.add_robot(robot)
    scene.add_marker([-0.5, -0.2, 0.5])
    scene.add_line([0.3, 0.1, 0.3], [-0.5, -0.2, 0.5])
    t = np.linspace(0, 1, 11)
    scene.animate(drawing, t, np.outer(t, np.ones(4)))
    import umsgpack

    kinds = [umsgpack.unpackb(c)["type"] for c in scene.commands]
    assert kinds.count("set_animation") == 1 and "set_object" in kinds
    html = scene.save_html(tmp_path / "anim.html").read_text()
    assert "MeshCat.Viewer" in html and html.count("v.handle_command_bytearray(") == len(kinds)


def test_resolve_mesh_through_package_dirs(tmp_path):
    (tmp_path / "pkg" / "meshes").mkdir(parents=True)
    mesh = tmp_path / "pkg" / "meshes" / "a.stl"
    mesh.write_text("solid a\nendsolid a\n")
    assert viz.resolve_mesh("package://pkg/meshes/a.stl", [tmp_path]) == mesh
    assert viz.resolve_mesh("package://pkg/meshes/missing.stl", [tmp_path]) is None
    assert viz.resolve_mesh(f"file://{mesh}", []) == mesh


def test_live_server_listens_on_loopback_only():
    import psutil

    robot = cached_robot("ur4")
    scene = viz.Scene()
    drawing = scene.add_robot(robot)
    live = scene.serve()
    try:
        assert live.url.startswith("http://127.0.0.1:")
        drawing.set_q(np.ones(4))  # sent live, acknowledged by the server
        with urllib.request.urlopen(live.url, timeout=120) as response:
            assert response.status == 200 and b"meshcat" in response.read().lower()
        listening = [c.laddr.ip for c in psutil.Process(live.process.pid).net_connections("inet")
                     if c.status == psutil.CONN_LISTEN]
        assert listening and set(listening) == {"127.0.0.1"}, listening
    finally:
        live.close()


def test_urdf_colors_without_rgba_draw_in_the_default_color(tmp_path):
    """urdfdom accepts <color/> without rgba (or with junk): the page is drawn, not a traceback."""
    import xml.etree.ElementTree as ET

    from optarm.viz.drawing import DEFAULT_COLOR, _urdf_color
    text = (URDF_DIR / "ur4.urdf").read_text()
    for name, color in {"none": "<color/>", "junk": '<color rgba="x y"/>'}.items():
        path = tmp_path / f"{name}.urdf"
        path.write_text(text.replace("<visual>", f'<visual><material name="m">{color}</material>'))
        assert main(["view", str(path), "--html", str(tmp_path / f"{name}.html")]) == 0
        assert (tmp_path / f"{name}.html").stat().st_size > 0
    cases = {'<color rgba="1 0 0 1"/>': 0xFF0000, '<color rgba="0 0.5 1 1"/>': 0x0080FF,
             "<color/>": DEFAULT_COLOR, '<color rgba="x y"/>': DEFAULT_COLOR,
             '<color rgba="0.5 0.5"/>': DEFAULT_COLOR, '<color rgba="2 -1 0 1"/>': 0xFF0000}
    for element, expected in cases.items():
        assert _urdf_color(ET.fromstring(element)) == expected, element
    assert _urdf_color(None) == DEFAULT_COLOR


def test_cli_view_writes_pages(tmp_path, capsys):
    assert main(["view", "ur4", "--q", "0", "-1", "1", "0", "--html",
                 str(tmp_path / "r.html")]) == 0
    assert main(["view", str(PROBLEMS_DIR / "lab_2_5_line_ur4_position.toml"), "--html",
                 str(tmp_path / "p.html")]) == 0
    calls = [(tmp_path / f).read_text().count("v.handle_command_bytearray(")
             for f in ("r.html", "p.html")]
    assert 0 < calls[0] < calls[1]  # the problem page adds the path, the line, the animation
    assert main(["view", "ur4", "--q", "1", "2", "--html", str(tmp_path / "x.html")]) == 2
    assert "--q needs 4 values" in capsys.readouterr().err


def test_solve_plot_writes_one_png_per_problem(tmp_path):
    problems = tmp_path / "problems"
    problems.mkdir()
    for name in ("lab_2_4_elbow_up_line_search", "lab_3_7_end_stops", "lab_2_5_joint_quintic",
                 "lab_2_5_line_ur4_velocity"):
        shutil.copy(PROBLEMS_DIR / f"{name}.toml", problems)
    out = tmp_path / "plots"
    assert main(["solve", str(problems), "--plot", str(out)]) == 0
    pngs = sorted(out.glob("*.png"))
    assert [p.stem for p in pngs] == sorted(p.stem for p in problems.glob("*.toml"))
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
