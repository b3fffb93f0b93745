"""Shared fixtures and tolerances of the test suite."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import optarm
from optarm.robot import random_configuration

# The suite compiles at -O0 (`optarm.compile.background.level_override`): from a cold cache
# compiling is most of its time, and it checks numbers, not speed. OPTARM_OPT=-O3 tests the
# default level; builds at each level are kept apart.
os.environ.setdefault("OPTARM_OPT", "-O0")

# The longest tests from a cold cache (seconds each, measured on 2 cores), run first: two
# workers then finish together instead of one waiting on a long test at the end.
FIRST = ("test_receding.py::test_every_goal_kind_and_cost_gives_a_status_never_an_exception",
         "test_collision.py::test_an_optimized_motion_goes_around_an_obstacle_on_its_straight",
         "test_ik_compose.py::test_exported_problems_of_every_flag_combination_build_under",
         "test_experiments.py::test_every_shipped_problem_meets_its_expectations",
         "test_robot_files.py::test_every_description_of_example_robot_data_loads_and_agrees",
         "test_collision.py::test_distances_equal_coals",
         "test_collision.py::test_an_exported_c_solver_takes_the_obstacles_as_an_input",
         "test_readme.py::test_every_readme_python_block_runs_as_written",
         "test_examples.py::test_example_runs",
         "test_collision.py::test_optarm_codegen_takes_a_collision_file",
         "test_collision.py::test_a_collision_file_takes_the_fit",
         "test_trajopt.py::test_trajopt_and_retime_problems_run_plot_and_animate",
         "test_ik_velocity.py::test_the_exported_tick_equals_the_controller_over_a_loop",
         "test_cli.py::test_output_paths_that_cannot_be_written_are_one_line",
         "test_viz.py::test_static_page_draws_the_robot_and_different_q_look_different")


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist, hand out tests two at a time: with the `FIRST` tests first, the
    workers then finish together (by default each starts with a quarter of the suite)."""
    if getattr(config.option, "maxschedchunk", 0) is None:
        config.option.maxschedchunk = 2


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Run the `FIRST` tests first, in that order (the others keep theirs)."""
    def rank(item: pytest.Item) -> int:
        node = item.nodeid.split("/")[-1]
        return next((k for k, prefix in enumerate(FIRST) if node.startswith(prefix)),
                    len(FIRST))
    items.sort(key=rank)


DATA = Path(__file__).parent / "data"
ODD_URDF = DATA / "odd.urdf"
PROBLEMS_DIR = Path(__file__).parents[1] / "problems"

# Tolerances, in one place.
TOL_KINEMATICS = 1e-10   # FK, Jacobians, J̇q̇ against Pinocchio
TOL_DYNAMICS = 1e-9      # RNEA, g, M, c, forward dynamics against Pinocchio
TOL_TABLE = 5e-6         # the lab's printed tables (5 decimals)

ROBOT_NAMES = ["ur4", "ur5", "panda", "odd"]


def make_robot(name: str) -> optarm.Robot:
    """A robot of the test set: shipped, from example-robot-data, or the odd test tree."""
    if name == "odd":
        return optarm.Robot.from_urdf(ODD_URDF, ee_frame="tool")
    return optarm.load_robot(name)


_CACHE: dict[str, optarm.Robot] = {}


def cached_robot(name: str) -> optarm.Robot:
    if name not in _CACHE:
        _CACHE[name] = make_robot(name)
    return _CACHE[name]


@pytest.fixture(params=ROBOT_NAMES)
def robot(request) -> optarm.Robot:
    return cached_robot(request.param)


def random_q(robot: optarm.Robot, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Seeded random configurations within the limits (±π for unbounded joints)."""
    return random_configuration(rng, robot.lower, robot.upper, size=n)


def edge_q(robot: optarm.Robot) -> list[np.ndarray]:
    """Edge configurations: zero, ±π, at the limits (clipped into range)."""
    lower = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    upper = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    out = [np.zeros(robot.nq), lower.copy(), upper.copy()]
    for value in (np.pi, -np.pi):
        out.append(np.clip(np.full(robot.nq, value), lower, upper))
    return out


def pin_frame_id(robot: optarm.Robot, frame: str) -> int:
    """Pinocchio's id of a frame, preferring the body frame when names repeat."""
    model = robot.pinocchio_model
    ids = [i for i, f in enumerate(model.frames) if f.name == frame]
    body = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    return (body or ids)[0]


def writable_symbols(object_file) -> list[str]:
    """The symbols of a compiled object in writable sections (.data, .bss, common): global
    state. Tables in .rodata or .data.rel.ro (const, relocated once at load) are not."""
    import subprocess

    table = subprocess.run(["objdump", "-t", str(object_file)], capture_output=True, text=True,
                           check=True).stdout.splitlines()
    assert any("SYMBOL TABLE" in line for line in table), table[:5]
    out = []
    for line in table:
        fields = line.split()
        section = next((f for f in fields if f.startswith((".", "*COM"))), "")
        if section.startswith((".data", ".bss", "*COM")) and not section.startswith(
                ".data.rel.ro") and fields[-1] != section:
            out.append(line)
    return out


def clear_pose_solves(cm, count: int, seed: int, **options) -> list:
    """`count` "qp" solves, 1 cm clear of `cm`, each of the pose of a random configuration
    clear of it by 2 cm from a random guess (continuous joints within ±π): the results."""
    import warnings

    from optarm import ik

    robot = cm.robot
    rng = np.random.default_rng(seed)
    lower, upper = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    results = []
    while len(results) < count:
        goal = rng.uniform(lower, upper)
        if not cm.is_clear(goal, 0.02):
            continue
        guess = rng.uniform(lower, upper)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ik.IKWarning)
            results.append(ik.solve(robot, ik.Pose(robot.fk(goal)), guess, method="qp",
                                    collision=cm, min_distance=0.01, **options))
    return results
