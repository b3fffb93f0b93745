"""Robots from xacro, URDF text and MJCF, checked against Pinocchio; parser output captured."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pinocchio as pin
import pytest
from conftest import DATA, TOL_DYNAMICS, TOL_KINEMATICS

import optarm
from optarm.cli import main
from optarm.robot.registry import URDF_DIR

XACRO = DATA / "ur5.urdf.xacro"
MJCF = DATA / "arm5.mjcf.xml"


def _against_pinocchio(robot: optarm.Robot, model: pin.Model, frame: str, seed: int) -> None:
    """FK, the frame Jacobian (world-aligned), RNEA and the mass matrix at seeded states."""
    data = model.createData()
    fid = model.getFrameId(frame)
    rng = np.random.default_rng(seed)
    for _ in range(10):
        q = rng.uniform(robot.lower, robot.upper)
        qd, qdd = rng.uniform(-1, 1, robot.nq), rng.uniform(-1, 1, robot.nq)
        pin.framesForwardKinematics(model, data, q)
        assert np.abs(robot.fk(q, frame) - data.oMf[fid].homogeneous).max() < TOL_KINEMATICS
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        assert np.abs(robot.jacobian(q, frame) - J).max() < TOL_KINEMATICS
        assert np.abs(robot.rnea(q, qd, qdd) - pin.rnea(model, data, q, qd, qdd)).max() \
            < TOL_DYNAMICS
        M = pin.crba(model, data, q)
        assert np.abs(robot.mass_matrix(q) - (np.triu(M) + np.triu(M, 1).T)).max() \
            < TOL_DYNAMICS


def test_a_xacro_of_the_shipped_ur5_is_the_ur5():
    pytest.importorskip("xacro")
    robot = optarm.Robot.from_urdf(XACRO)
    shipped = optarm.load_robot("ur5")
    assert robot.joint_names == shipped.joint_names and robot.ee_frame == "ee_link"
    assert np.array_equal(robot.lower, shipped.lower)
    assert np.array_equal(robot.effort_limit, shipped.effort_limit)
    # the reference: Pinocchio's own model of the shipped URDF file (not of the expansion)
    _against_pinocchio(robot, pin.buildModelFromUrdf(str(URDF_DIR / "ur5.urdf")), "ee_link", 5)
    assert robot.urdf_path == str(XACRO) and "<robot" in robot.urdf
    assert "<xacro:" not in robot.urdf and "${" not in robot.urdf


def test_xacro_arguments_are_passed():
    pytest.importorskip("xacro")
    robot = optarm.Robot.from_urdf(XACRO, xacro_args={"prefix": "left_", "tool_length": "0.2"},
                                   ee_frame="left_ee_link")
    assert robot.joint_names[0] == "left_shoulder_pan_joint"
    shipped = optarm.load_robot("ur5")
    q = np.random.default_rng(2).uniform(-3, 3, 6)
    T, T0 = robot.fk(q), shipped.fk(q)
    # the flange runs along wrist_3's y: 0.2 m instead of 0.0823 m
    offset = shipped.fk(q, "wrist_3_link")[:3, :3] @ np.array([0.0, 0.2 - 0.0823, 0.0])
    assert np.abs(T[:3, 3] - (T0[:3, 3] + offset)).max() < 1e-12
    assert np.abs(T[:3, :3] - T0[:3, :3]).max() < 1e-12


def test_urdf_text_reads_as_the_file():
    text = (URDF_DIR / "ur5.urdf").read_text()
    robot = optarm.Robot.from_urdf(text)
    assert robot.urdf_path is None and robot.urdf == text and robot.name == "ur5"
    _against_pinocchio(robot, pin.buildModelFromUrdf(str(URDF_DIR / "ur5.urdf")), "ee_link", 6)


def test_an_mjcf_arm_against_pinocchio():
    robot = optarm.Robot.from_mjcf(MJCF, ee_frame="tool")
    assert robot.nq == 5 and robot.joint_types == ["revolute"] * 4 + ["prismatic"]
    assert np.allclose(robot.lower, [-2.9, -1.8, -2.5, -3.0, 0.0])
    assert np.allclose(robot.upper, [2.9, 1.8, 2.5, 3.0, 0.1])
    assert robot.urdf is None and robot.mjcf_path == str(MJCF)
    model = pin.buildModelFromMJCF(str(MJCF))
    for frame in ("tool", "link2", "slider"):
        _against_pinocchio(robot, model, frame, 7)
    # and IK on it, within its limits
    target = robot.fk(np.array([0.5, -0.4, 0.9, 0.3, 0.05]), "tool")
    result = optarm.ik.solve(robot, optarm.ik.Position(target[:3, 3]), np.zeros(5), method="qp")
    assert result.converged and (result.q >= robot.lower).all() and (result.q <= robot.upper).all()


def test_an_mjcf_arm_has_capsules_from_its_geoms():
    from optarm.collision import CollisionModel

    model = CollisionModel(optarm.Robot.from_mjcf(MJCF, ee_frame="tool"))
    assert {"link1", "link2", "link3", "link4"} <= set(model.capsules)
    d = model.distances(np.zeros(5))
    assert d.shape == (len(model.pairs),) and np.isfinite(d).all()


def test_load_robot_and_info_take_robot_files(capsys):
    pytest.importorskip("xacro")
    assert optarm.load_robot(str(MJCF)).ee_frame == "tool"
    assert optarm.load_robot(str(XACRO)).nq == 6
    assert main(["info", str(MJCF)]) == 0
    out = capsys.readouterr().out
    assert "optarm_test_arm: 5 moving joints, end-effector frame 'tool'" in out
    assert "j5     prismatic  (1 0 0)  0      0.1" in out
    assert main(["info", str(XACRO)]) == 0
    assert "ur5: 6 moving joints" in capsys.readouterr().out


def test_bad_robot_files_are_one_clear_error(tmp_path):
    pytest.importorskip("xacro")
    broken = tmp_path / "broken.urdf.xacro"
    broken.write_text(XACRO.read_text().replace("${half_pi}", "${no_such_property}", 1))
    with pytest.raises(optarm.URDFError, match="Cannot read the xacro file .*xacro could not "
                                               "expand it: .*no_such_property"):
        optarm.Robot.from_urdf(broken)
    free = tmp_path / "free.xml"
    free.write_text(MJCF.read_text().replace('<joint name="j1" type="hinge" axis="0 0 1" '
                                             'range="-2.9 2.9" limited="true"/>',
                                             '<freejoint name="j1"/>'))
    with pytest.raises(optarm.UnsupportedJointError, match="'j1'"):
        optarm.Robot.from_mjcf(free)
    malformed = tmp_path / "malformed.xml"
    malformed.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(optarm.URDFError, match="Cannot read the MJCF file .*malformed XML "
                                               r"\(mismatched tag: line 1"):
        optarm.Robot.from_mjcf(malformed)
    deep = tmp_path / "deep.xml"   # (Pinocchio's parser recursed into a crash on this)
    deep.write_text("<mujoco><worldbody>" + '<body><joint type="hinge"/>' * 1500
                    + "</body>" * 1500 + "</worldbody></mujoco>")
    with pytest.raises(optarm.URDFError, match="it has 1500 <body> elements; optarm reads "
                                               "robots of at most 1000"):
        optarm.Robot.from_mjcf(deep)
    with pytest.raises(optarm.URDFError, match="xacro arguments apply to .xacro files only"):
        optarm.Robot.from_urdf(URDF_DIR / "ur5.urdf", xacro_args={"a": "1"})
    with pytest.raises(optarm.URDFError, match="no such file"):
        optarm.Robot.from_mjcf(tmp_path / "missing.xml")


def test_a_missing_xacro_package_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "xacro", None)
    with pytest.raises(optarm.MissingDependency, match=r"pip install 'optarm\[robots\]'"):
        optarm.Robot.from_urdf(XACRO)


def test_the_urdf_parsers_console_output_becomes_one_line(tmp_path):
    """urdfdom prints several lines per error on the process's stderr; the user sees one."""
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="r"><link name="a"/><link name="b"><inertial><mass value="1"/>'
                   '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>'
                   '</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
                   '<origin xyz="0 0 1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1"/>'
                   '</joint></robot>')   # (a limit without effort: urdfdom's own refusal)
    proc = subprocess.run([sys.executable, "-m", "optarm", "info", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "the URDF parser refused it: joint [j]: limit has no effort" in lines[0]


def test_every_description_of_example_robot_data_loads_and_agrees_with_pinocchio(monkeypatch):
    """Every URDF of example-robot-data with a moving joint loads (arms, mobile manipulators,
    hands, legged robots as trees from their base; finite but inconsistent inertias warn) and
    its kinematics equal Pinocchio's at seeded states: the default end-effector frame and the
    body of the last joint. The three files without a moving joint are refused by name. Every
    one gets the closed-form class of its end-effector chain or why not, never an exception;
    where there is one, the branches of a pose include the configuration it came from."""
    from optarm import ik
    from optarm.robot.registry import example_robot_data_share

    share = example_robot_data_share()
    files = sorted((share / "example-robot-data" / "robots").rglob("*.urdf"))
    assert len(files) >= 60
    refused, loaded, decomposed = {}, 0, []
    rng = np.random.default_rng(5)
    for path in files:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optarm.URDFWarning)
            try:
                robot = optarm.Robot.from_urdf(path, package_dirs=[share])
            except optarm.URDFError as error:
                refused[path.name] = str(error)
                continue
        loaded += 1
        model = robot.pinocchio_model
        data = model.createData()
        last = [f.name for f in model.frames if f.type == pin.FrameType.BODY
                and f.parentJoint == model.njoints - 1][0]
        low = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
        high = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
        for _ in range(2):
            q = rng.uniform(low, high)
            pin.framesForwardKinematics(model, data, robot.pinocchio_configuration(q))
            for frame in (robot.ee_frame, last):
                reference = data.oMf[model.getFrameId(frame)].homogeneous
                np.testing.assert_allclose(robot.fk(q, frame=frame), reference, rtol=0,
                                           atol=1e-12, err_msg=f"{path.name} {frame}")
        found = ik.decomposition(robot)
        assert str(found).startswith(("analytic: ", "not decomposable: ")), path.name
        if found.kind is not None:
            with monkeypatch.context() as env:   # (the NumPy path: the C is tested elsewhere)
                env.setenv("OPTARM_JIT", "0")
                sols = ik.all_solutions(robot, robot.fk(q))
            moving = list(ik.analytic.chain(robot).coordinates)
            gaps = [np.abs((x[moving] - q[moving] + np.pi) % (2 * np.pi) - np.pi).max()
                    for x in sols.q]
            assert gaps and min(gaps) < 1e-6, (path.name, sols.status)
            decomposed.append(path.name)
    # the UR family (8 files), Kinova's j2s6s200, TALOS's left arm, the human model's arm
    # (a spherical shoulder: solved read from the hand back) and the SO-100 (three parallel
    # axes, axes 5 and 6 apart: subproblem 6; it was once classified and returned no branch,
    # while its joint screws were read from frames by name: its links share its joints' names)
    assert len(decomposed) == 12 and "human.urdf" in decomposed, decomposed
    assert "so100.urdf" in decomposed
    assert set(refused) == {"quadrotor_base.urdf", "iris_simple.urdf", "ur3.urdf"}, refused
    assert "no moving joint" in refused["iris_simple.urdf"]
    assert "it defines no link" in refused["ur3.urdf"]
    assert loaded == len(files) - 3


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _about(axis, angle):
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.mark.parametrize("name", ["ur5.urdf", "ur4.urdf"])
def test_the_shipped_trees_match_an_independent_reading_of_their_urdf(name):
    """The URDF's XML read by the standard library, each link placed by composing its joints'
    origins (xyz, rpy) and axis rotations by hand: the same placements as optarm's fk of every
    link, at seeded states (no Pinocchio on this side)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(URDF_DIR / name).getroot()
    robot = optarm.Robot.from_urdf(URDF_DIR / name)
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}
    index = {n: k for k, n in enumerate(robot.joint_names)}

    def placement(link, q):
        if link not in joints:
            return np.eye(4)
        joint = joints[link]
        origin = joint.find("origin")
        xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None
                                  else "0 0 0").split()]
        rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None
                                  else "0 0 0").split()]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = _rpy(*rpy), xyz
        if joint.get("type") != "fixed":
            axis = [float(v) for v in joint.find("axis").get("xyz").split()]
            motion = np.eye(4)
            if joint.get("type") == "prismatic":
                motion[:3, 3] = np.asarray(axis) * q[index[joint.get("name")]]
            else:
                motion[:3, :3] = _about(axis, q[index[joint.get("name")]])
            T = T @ motion
        return placement(joint.find("parent").get("link"), q) @ T

    rng = np.random.default_rng(9)
    links = [link.get("name") for link in root.findall("link")]
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, robot.nq)
        for link in links:
            np.testing.assert_allclose(robot.fk(q, frame=link), placement(link, q), rtol=0,
                                       atol=1e-12, err_msg=link)
