"""URDF <mimic> joints as dependent coordinates, against Pinocchio's mimic models.

q holds the independent joints; a mimic joint moves as multiplier · q_source + offset. The
reference is ``pin.buildModelFromXML(text, mimic=True)`` (its JointModelMimic), at seeded random
states of seeded random trees and of published descriptions. Pinocchio 4.1's `crba` on mimic
models disagrees with its own `rnea` (stack-of-tasks/pinocchio#2710 and #2716 fixed such cases
for some layouts), so the mass matrix reference is built column by column from Pinocchio's RNEA.
"""

from __future__ import annotations

import re
import subprocess
import sys
import warnings

import numpy as np
import pinocchio as pin
import pytest

import optarm

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _inertial(rng) -> str:
    c = rng.uniform(-0.1, 0.1, 3)
    d = rng.uniform(0.01, 0.05, 3)
    return (f'<inertial><origin xyz="{c[0]} {c[1]} {c[2]}"/><mass value="{rng.uniform(0.5, 3)}"/>'
            f'<inertia ixx="{d[1] + d[2]}" iyy="{d[0] + d[2]}" izz="{d[0] + d[1]}" ixy="0" '
            'ixz="0" iyz="0"/></inertial>')


def random_mimic_tree(rng, joints: int = 6, mimics: int = 2) -> str:
    """A random tree (each joint on a random earlier link) whose last joints mimic earlier ones
    with random multipliers and offsets; revolute and prismatic joints mixed."""
    links = ['<link name="l0"/>']
    body, kinds = [], []
    for k in range(1, joints + 1):
        links.append(f'<link name="l{k}">{_inertial(rng)}</link>')
        parent = int(rng.integers(0, k)) if k > 2 else k - 1
        kind = "prismatic" if rng.random() < 0.3 else "revolute"
        kinds.append(kind)
        xyz, rpy = rng.uniform(-0.3, 0.3, 3), rng.uniform(-np.pi, np.pi, 3)
        axis = rng.normal(size=3) if rng.random() < 0.5 else np.eye(3)[rng.integers(3)]
        mimic = ""
        if k > joints - mimics:
            source = int(rng.integers(1, joints - mimics + 1))
            mimic = (f'<mimic joint="j{source}" multiplier="{rng.uniform(-2, 2)}" '
                     f'offset="{rng.uniform(-0.5, 0.5)}"/>')
        body.append(
            f'<joint name="j{k}" type="{kind}"><parent link="l{parent}"/><child link="l{k}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
            f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>'
            f'<limit lower="-2" upper="2" effort="10" velocity="2"/>{mimic}</joint>')
    return '<robot name="mimic">' + "".join(links) + "".join(body) + "</robot>"


def _rnea_mass_matrix(model, data, q):
    zero = np.zeros(model.nv)
    bias = pin.rnea(model, data, q, zero, zero)
    return np.column_stack([pin.rnea(model, data, q, zero, e) - bias for e in np.eye(model.nv)])


def _agrees_with_pinocchio(robot: optarm.Robot, rng, states: int = 3, frames=None) -> None:
    model = robot.pinocchio_model
    data = model.createData()
    assert model.nv == robot.nv   # (nq counts a continuous joint as cos, sin)
    frames = frames or [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    low = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    high = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    for _ in range(states):
        q = rng.uniform(low, high)
        qd, qdd, tau = rng.uniform(-1, 1, (3, robot.nq))
        qp = robot.pinocchio_configuration(q)
        pin.framesForwardKinematics(model, data, qp)
        pin.computeJointJacobians(model, data, qp)
        for frame in frames:
            fid = model.getFrameId(frame)
            np.testing.assert_allclose(robot.fk(q, frame=frame), data.oMf[fid].homogeneous,
                                       rtol=0, atol=1e-12, err_msg=frame)
            np.testing.assert_allclose(robot.jacobian(q, frame=frame),
                                       pin.getFrameJacobian(model, data, fid, LWA),
                                       rtol=0, atol=1e-11, err_msg=frame)
        np.testing.assert_allclose(robot.rnea(q, qd, qdd), pin.rnea(model, data, qp, qd, qdd),
                                   rtol=0, atol=1e-10)
        M = _rnea_mass_matrix(model, data, qp)
        np.testing.assert_allclose(robot.mass_matrix(q), M, rtol=0, atol=1e-10)
        np.testing.assert_allclose(robot.gravity(q), pin.computeGeneralizedGravity(model, data, qp),
                                   rtol=0, atol=1e-10)
        nle = pin.nle(model, data, qp, qd)
        np.testing.assert_allclose(robot.coriolis(q, qd),
                                   nle - pin.computeGeneralizedGravity(model, data, qp),
                                   rtol=0, atol=1e-10)
        np.testing.assert_allclose(robot.forward_dynamics(q, qd, tau),
                                   np.linalg.solve(M, tau - nle), rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("seed", range(4))
def test_random_trees_with_mimic_joints_agree_with_pinocchios_mimic_models(seed):
    rng = np.random.default_rng(seed)
    text = random_mimic_tree(rng)
    robot = optarm.Robot.from_urdf(text, ee_frame="l6")
    assert robot.nq == 4 and set(robot.mimic_joints) == {"j5", "j6"}
    assert robot.joint_names == ["j1", "j2", "j3", "j4"]
    assert len(robot.joints) == 6      # the tree as read, mimic joints too
    _agrees_with_pinocchio(robot, rng)


@pytest.mark.parametrize("name", ["baxter", "pr2", "tiago_pro"])
def test_published_descriptions_with_mimic_joints_agree_with_pinocchio(name):
    from optarm.robot.registry import example_robot_data_share

    share = example_robot_data_share()
    paths = {"pr2": "pr2_description/urdf/pr2.urdf",
             "tiago_pro": "tiago_pro_description/robots/tiago_pro.urdf"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optarm.URDFWarning)   # inconsistent sensor inertias
        if name == "baxter":
            robot = optarm.load_robot("baxter")
        else:
            robot = optarm.Robot.from_urdf(
                share / "example-robot-data" / "robots" / paths[name], package_dirs=[share])
    assert robot.mimic_joints, name
    frames = [robot.ee_frame] + [f for f in robot.frame_names if robot.frame(f).joint >= 0
                                 and robot.joints[robot.frame(f).joint].mimic is not None][:6]
    assert len(frames) > 1
    _agrees_with_pinocchio(robot, np.random.default_rng(11), states=2, frames=frames)


def test_ik_moves_a_frame_through_its_mimic_joints():
    """A target only reachable with the mimic joints moving with their sources: IK on q (the
    independent joints) reaches it, and the Jacobian it used is d fk / d q by finite
    differences."""
    rng = np.random.default_rng(3)
    robot = optarm.Robot.from_urdf(random_mimic_tree(rng, joints=7, mimics=2), ee_frame="l7")
    q_goal = rng.uniform(-1, 1, robot.nq)
    T = robot.fk(q_goal)
    result = optarm.ik.solve(robot, optarm.ik.Position(T[:3, 3]), np.zeros(robot.nq),
                             method="qp")
    assert result.converged, result
    np.testing.assert_allclose(robot.fk(result.q)[:3, 3], T[:3, 3], atol=1e-5)
    J = robot.jacobian(q_goal)[:3]
    h = 1e-6
    numeric = np.column_stack([(robot.fk(q_goal + h * e)[:3, 3] - robot.fk(q_goal - h * e)[:3, 3])
                               / (2 * h) for e in np.eye(robot.nq)])
    np.testing.assert_allclose(J, numeric, atol=1e-7)


def _retag(text: str, name: str, **attributes: str) -> str:
    """`text` with attributes of joint `name`'s <mimic> tag replaced."""
    start = text.index(f'<joint name="{name}"')
    end = text.index("</joint>", start)
    tag = re.search(r"<mimic [^>]*/>", text[start:end])
    new = tag.group(0)
    for key, value in attributes.items():
        new = re.sub(f'{key}="[^"]*"', f'{key}="{value}"', new)
    return text[:start + tag.start()] + new + text[start + tag.end():]


def test_mimic_tags_optarm_cannot_follow_warn_by_name_and_leave_the_joint_independent():
    text = random_mimic_tree(np.random.default_rng(0))
    with pytest.warns(optarm.URDFWarning, match=r"cannot follow the <mimic> of joints 'j5' "
                      r"\(it names 'nowhere', no other joint of the file\)"):
        robot = optarm.Robot.from_urdf(_retag(text, "j5", joint="nowhere"))
    assert robot.nq == 5 and list(robot.mimic_joints) == ["j6"]
    with pytest.warns(optarm.URDFWarning, match=r"'j6' \(it follows 'j5', itself a mimic"):
        robot = optarm.Robot.from_urdf(_retag(text, "j6", joint="j5"))
    assert robot.nq == 5 and list(robot.mimic_joints) == ["j5"]
    _agrees_with_pinocchio(robot, np.random.default_rng(0), states=1)


@pytest.mark.parametrize("attribute, value", [("multiplier", "nan"), ("offset", "inf"),
                                              ("offset", "1e999")])
def test_mimic_numbers_that_are_not_finite_are_refused_by_name(attribute, value):
    text = _retag(random_mimic_tree(np.random.default_rng(1)), "j5", **{attribute: value})
    with pytest.raises(optarm.URDFError, match=f"joint 'j5' mimics 'j\\d' with {attribute}="
                       f"\"{value}\": it must be a finite number"):
        optarm.Robot.from_urdf(text)


@pytest.mark.parametrize("value", ["1e300", "-2e6"])
def test_mimic_multipliers_whose_dynamics_overflow_are_refused_by_name(value):
    """(Issue 32, item 6: multiplier 1e300 loaded silently, its mass matrix not finite.)"""
    text = _retag(random_mimic_tree(np.random.default_rng(1)), "j5", multiplier=value)
    with pytest.raises(optarm.URDFError, match=re.escape(
            f"the <mimic> of joint 'j5' has multiplier {float(value):g}") + ".* within ±1e\\+06"):
        optarm.Robot.from_urdf(text)
    robot = optarm.Robot.from_urdf(_retag(text, "j5", multiplier="1e5"))   # (a geared joint)
    assert np.isfinite(robot.mass_matrix(np.full(robot.nq, 0.1))).all()


def test_mimic_limits_the_sources_range_exceeds_are_warned_of_by_name():
    """(Issue 32, item 5: j = 10·q2 reached 5.96 beyond its URDF limits [-0.2, 0.2], silently.)
    Their limits are not imposed (see `check_mimics`): the warning names the joint and both
    ranges; a tree without such a joint loads without it."""
    text = _retag(random_mimic_tree(np.random.default_rng(1)), "j5", multiplier="10",
                  offset="0")
    text = re.sub(r'(<joint name="j5".*?<limit) lower="-2" upper="2"',
                  r'\1 lower="-0.2" upper="0.2"', text, flags=re.S)
    with pytest.warns(optarm.URDFWarning, match=r"limits of mimic joints are not imposed "
                      r"\(only their sources' are\): 'j5' = 10·'j(\d)' \+ 0 reaches \[-20, 20\], "
                      r"its own limits \[-0.2, 0.2\]"):
        robot = optarm.Robot.from_urdf(text)
    assert "j5" in robot.mimic_joints   # (followed, so its limits are the ones not imposed)
    with warnings.catch_warnings():
        warnings.simplefilter("error", optarm.URDFWarning)
        optarm.Robot.from_urdf(random_mimic_tree(np.random.default_rng(1), mimics=0))


def test_locking_a_joint_that_another_follows_is_refused_and_locking_the_follower_works():
    text = _retag(random_mimic_tree(np.random.default_rng(2)), "j5", joint="j1")
    with pytest.raises(optarm.URDFError, match="joint 'j5' mimics 'j1', which is locked: "
                       "lock 'j5' too"):
        optarm.Robot.from_urdf(text, locked_joints=["j1"])
    robot = optarm.Robot.from_urdf(text, locked_joints=["j5"])
    assert robot.nq == 4 and list(robot.mimic_joints) == ["j6"]
    _agrees_with_pinocchio(robot, np.random.default_rng(0), states=1)


def test_info_shows_how_a_mimic_joint_follows_and_posture_names_its_source(tmp_path):
    path = tmp_path / "m.urdf"
    path.write_text(random_mimic_tree(np.random.default_rng(0)))
    out = subprocess.run([sys.executable, "-m", "optarm", "info", str(path)],
                         capture_output=True, text=True, check=True).stdout
    robot = optarm.Robot.from_urdf(path)
    mimic = robot.mimic_joints["j5"]
    assert f"= {mimic.multiplier:g}·{mimic.joint}{mimic.offset:+g}" in out
    assert out.startswith("mimic: 4 moving joints")
    posture = optarm.ik.Posture(np.zeros(1), joints=["j5"])
    with pytest.raises(optarm.InputError, match=f"'j5' mimics '{mimic.joint}': name that joint"):
        optarm.ik.solve(robot, [optarm.ik.Position(np.zeros(3)), posture], np.zeros(4))


@pytest.mark.parametrize("path, joint, source", [
    ("romeo_description/urdf/romeo.urdf", "LFinger21", "LHand"),
    ("talos_data/robots/talos_full_v2.urdf", "gripper_left_inner_double_joint",
     "gripper_left_joint")])
def test_published_fingers_that_follow_a_joint_further_down_warn_by_name(path, joint, source):
    """The README's claim: Romeo's and TALOS's fingers follow a joint further down the tree;
    they warn by name and move independently."""
    from optarm.robot.registry import example_robot_data_share

    share = example_robot_data_share()
    with pytest.warns(optarm.URDFWarning, match=rf"cannot follow the <mimic> of joints .*"
                      rf"'{joint}' \(it follows '{source}', which comes after it in the tree\)"):
        robot = optarm.Robot.from_urdf(share / "example-robot-data" / "robots" / path,
                                       package_dirs=[share])
    assert joint in robot.joint_names and joint not in robot.mimic_joints
