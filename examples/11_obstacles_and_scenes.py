"""Obstacles from a scene file: reach into a shelf, move a mesh fixture, draw it all.

`problems/scenes/shelf.toml` lists three boxes; a `CollisionModel` puts capsules on the UR5's
links (one per link, or up to six fitted to its meshes) and checks them against the boxes and
against each other. Composed IK (a position and the tool's axis) reaches between the boards
and stays 1 cm clear; a mesh fixture (capsules fitted to its triangles) moves without a
rebuild; a self-contained HTML page shows the result.

Run: ``python examples/11_obstacles_and_scenes.py [OUT_DIR]`` (writes OUT_DIR/shelf.html)
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

import optarm
from optarm import collision, ik, viz
from optarm.experiments.scene import read_scene
from optarm.robot.registry import example_robot_data_share

SHELF = Path(__file__).resolve().parents[1] / "problems" / "scenes" / "shelf.toml"


def reach_into_the_shelf(robot: optarm.Robot, fit: int) -> tuple[str, np.ndarray]:
    """The tool level between the boards, pointing in, 10 cm inside the shelf."""
    cm = collision.CollisionModel(robot, obstacles=read_scene(SHELF), fit=fit)
    tasks = [ik.Position([0.55, 0.05, 0.43]), ik.Axis(None, [1, 0, 0], [1, 0, 0])]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        res = ik.solve(robot, tasks, robot.mid_limits, method="qp", collision=cm,
                       min_distance=0.01, restarts=20)
    clearance = cm.distances(res.q).min()
    assert not res.converged or clearance >= 0.01 - 1e-6
    capsules = sum(len(c) for c in cm.capsules.values())
    return (f"fit={fit} ({capsules} capsules, {len(cm.pairs)} pairs): {res.status}, "
            f"least distance {100 * clearance:.1f} cm"), res.q


def move_a_fixture(robot: optarm.Robot) -> str:
    """A mesh obstacle as capsules fitted to its triangles; moving it changes numbers only."""
    path = example_robot_data_share() / "example-robot-data" / "robots" / \
        "finger_edu_description" / "meshes" / "middle_link.stl"
    here = np.eye(4)
    here[:3, 3] = [0.4, -0.3, 0.3]
    fixture = collision.Mesh.from_file(path, here, scale=1.5)
    cm = collision.CollisionModel(robot, obstacles=[fixture], self_collision=False)
    there = here.copy()
    there[:3, 3] = [0.3, 0.4, 0.3]
    moved = cm.with_obstacles([fixture.moved(there)])
    assert moved.function is cm.function   # the pose is an input of the same function
    q = robot.mid_limits + 0.3
    return (f"a {len(fixture.triangles)}-triangle fixture as {len(fixture.capsules)} capsules "
            f"(they reach at most {100 * fixture.margin:.1f} cm beyond it): least distance "
            f"{cm.distances(q).min():.3f} m here, {moved.distances(q).min():.3f} m moved, "
            "one compiled function")


def main(out: str | None = None) -> None:
    """Reach, move, draw."""
    robot = optarm.load_robot("ur5")
    for fit in (1, 6):
        text, q = reach_into_the_shelf(robot, fit)
        print(text)
    print(move_a_fixture(robot))
    if out is not None:
        scene = viz.Scene()
        scene.add_robot(robot, q)
        scene.add_obstacles(read_scene(SHELF))
        path = scene.save_html(Path(out) / "shelf.html")
        print(f"wrote {path}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
