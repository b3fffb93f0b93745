"""Loading robots, their properties, and every error path of the model."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ODD_URDF, cached_robot

import optarm
from optarm.robot import robot_names


def test_shipped_robots_properties():
    ur4, ur5 = cached_robot("ur4"), cached_robot("ur5")
    assert (ur4.nq, ur4.nv, ur5.nq) == (4, 4, 6)
    assert ur5.joint_names == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                               "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
    assert ur4.ee_frame == "ee_link" and "ee_link" in ur4.frame_names
    assert np.allclose(ur5.lower, -3.14159265) and np.allclose(ur5.upper, 3.14159265)
    assert ur5.velocity_limit.tolist() == [3.15, 3.15, 3.15, 3.2, 3.2, 3.2]
    assert ur5.effort_limit.tolist() == [150, 150, 150, 28, 28, 28]


def test_odd_tree_joint_kinds_and_limits():
    odd = cached_robot("odd")
    # Pinocchio's depth-first order (its idx_q): the branch comes before the slide.
    assert odd.joint_names == ["tilted", "branch", "slide", "spin", "wrist"]
    assert odd.joint_types == ["revolute", "revolute", "prismatic", "continuous", "revolute"]
    spin = odd.joint_names.index("spin")
    assert np.isinf(odd.lower[spin]) and np.isinf(odd.upper[spin])
    assert np.allclose(odd.joints[0].axis, [0.48, 0.6, 0.64])
    assert "link2b" in odd.frame_names  # the mid-chain fixed link is a frame


def test_every_example_robot_data_name_loads():
    for name in robot_names():
        robot = optarm.load_robot(name)
        T = robot.fk(np.zeros(robot.nq))
        assert T.shape == (4, 4) and np.isfinite(T).all()


def test_default_ee_frame_is_last_frame_without_ee_link():
    robot = optarm.Robot.from_urdf(ODD_URDF)
    assert robot.ee_frame == robot.frame_names[-1]


def test_unknown_robot_lists_known_names():
    message = "Unknown robot 'nope'. Known robots: 'ur4', 'ur5'"
    with pytest.raises(optarm.RobotNotFound, match=message):
        optarm.load_robot("nope")


def test_missing_urdf(tmp_path):
    with pytest.raises(optarm.URDFError, match="no such file"):
        optarm.Robot.from_urdf(tmp_path / "missing.urdf")


def test_malformed_urdf_names_the_line(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text('<?xml version="1.0"?>\n<robot name="x">\n  <link name="a">\n</robot>\n')
    with pytest.raises(optarm.URDFError, match="malformed XML at line 4"):
        optarm.Robot.from_urdf(path)


def test_not_a_robot_root(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text("<sdf/>")
    with pytest.raises(optarm.URDFError, match="expected <robot>"):
        optarm.Robot.from_urdf(path)


@pytest.mark.parametrize("kind", ["floating", "planar", "spherical"])
def test_unsupported_joint_names_joint_and_type(tmp_path, kind):
    text = ODD_URDF.read_text().replace('name="slide" type="prismatic"',
                                        f'name="slide" type="{kind}"')
    path = tmp_path / "unsupported.urdf"
    path.write_text(text)
    message = f"joint 'slide' has type '{kind}'"
    with pytest.raises(optarm.UnsupportedJointError, match=message) as info:
        optarm.Robot.from_urdf(path)
    assert info.value.joint == "slide" and info.value.joint_type == kind


def test_robot_without_moving_joints(tmp_path):
    path = tmp_path / "static.urdf"
    path.write_text('<robot name="s"><link name="a"/><link name="b"/>'
                    '<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>'
                    '</robot>')
    with pytest.raises(optarm.URDFError, match="no moving joint"):
        optarm.Robot.from_urdf(path)


def test_unknown_frame_lists_valid_frames():
    robot = cached_robot("ur4")
    message = "no frame 'tool0'. Valid frames: 'universe'"
    with pytest.raises(optarm.FrameNotFound, match=message) as info:
        robot.fk(np.zeros(4), frame="tool0")
    assert "ee_link" in info.value.valid
    with pytest.raises(optarm.FrameNotFound):
        optarm.Robot.from_urdf(ODD_URDF, ee_frame="nowhere")


@pytest.mark.parametrize("method",
                         ["fk", "jacobian", "analytic_jacobian", "gravity", "mass_matrix"])
def test_q_of_wrong_length_says_expected_length(method):
    robot = cached_robot("ur4")
    message = rf"'q' argument of Robot.{method} must have shape \(4,\). Got shape \(6,\)"
    with pytest.raises(optarm.InputError, match=message):
        getattr(robot, method)(np.zeros(6))


def test_non_finite_and_non_numeric_q():
    robot = cached_robot("ur4")
    with pytest.raises(optarm.InputError, match="must be finite"):
        robot.fk([0, np.nan, 0, 0])
    with pytest.raises(optarm.InputError, match="must be finite"):
        robot.jacobian([0, np.inf, 0, 0])
    with pytest.raises(optarm.InputError, match="must be an array of numbers"):
        robot.fk(["a", "b", "c", "d"])
    with pytest.raises(optarm.InputError, match=r"'qd' argument of Robot.jdot_qdot"):
        robot.jdot_qdot(np.zeros(4), np.zeros(3))


def test_results_are_independent_copies():
    robot = cached_robot("ur4")
    T1 = robot.fk(np.zeros(4))
    T2 = robot.fk(np.ones(4))
    assert not np.allclose(T1, T2)
    assert np.allclose(T1, robot.fk(np.zeros(4)))


def test_errors_are_optarm_errors():
    for cls in (optarm.URDFError, optarm.FrameNotFound, optarm.RobotNotFound, optarm.InputError,
                optarm.UnsupportedJointError, optarm.MissingDependency):
        assert issubclass(cls, optarm.OptarmError)


def test_rnea_errors_name_rnea_on_every_call_path():
    robot = cached_robot("ur4")
    z = np.zeros(4)
    message = r"'q' argument of Robot.rnea must have shape \(4,\)"
    with pytest.raises(optarm.InputError, match=message):
        robot.rnea(np.zeros(3), z, z)
    with pytest.raises(optarm.InputError, match=r"'qdd' argument of Robot.rnea must be finite"):
        robot.rnea(z, z, [0, np.nan, 0, 0], gravity=[0, 0, -9.81])
    assert np.array_equal(robot.rnea(z + 0.3, z, z),
                          robot.rnea(z + 0.3, z, z, gravity=[0, 0, -9.81]))


def test_what_solvers_build_is_built_once_per_robot_builder_and_key():
    from optarm.robot import built_once

    calls = []

    @built_once()
    def first(robot, k):
        calls.append(("first", k))
        return object()

    @built_once(key=lambda robot, k: k % 2)
    def second(robot, k):
        calls.append(("second", k))
        return object()

    a, b = cached_robot("ur4"), optarm.load_robot("ur4")
    assert first(a, 1) is first(a, 1) and first(a, 1) is not first(b, 1)
    assert second(a, 1) is second(a, 3) and second(a, 1) is not first(a, 1)
    assert calls == [("first", 1), ("first", 1), ("second", 1)]


def test_a_generated_chain_against_pinocchio():
    """``chain<N>`` robots: N joints, limits as documented, kinematics and dynamics exact."""
    import pinocchio as pin

    robot = optarm.load_robot("chain9")
    assert (robot.nq, robot.ee_frame) == (9, "ee_link")
    assert np.allclose(robot.upper, 3.14159) and np.allclose(robot.effort_limit, 100)
    model = robot.pinocchio_model
    data = model.createData()
    ee = model.getFrameId("ee_link")
    rng = np.random.default_rng(9)
    for _ in range(5):
        q, qd, qdd = rng.uniform(-3, 3, 9), rng.uniform(-1, 1, 9), rng.uniform(-1, 1, 9)
        pin.framesForwardKinematics(model, data, q)
        assert np.abs(robot.fk(q) - data.oMf[ee].homogeneous).max() < 1e-12
        assert np.abs(robot.rnea(q, qd, qdd) - pin.rnea(model, data, q, qd, qdd)).max() < 1e-9
        M = pin.crba(model, data, q)
        assert np.abs(robot.mass_matrix(q) - (np.triu(M) + np.triu(M, 1).T)).max() < 1e-9
    with pytest.raises(optarm.InputError, match="1 to 500 joints"):
        optarm.load_robot("chain0")
    with pytest.raises(optarm.RobotNotFound, match="chain<N>"):
        optarm.load_robot("chains")
