"""Regression tests of silent wrong answers found by mutating inputs (issue 16's examples)."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot, pin_frame_id

import optarm
from optarm import codegen, ik, trajectory
from optarm.study import load_study, run_study

STUDY = """\
[study]
name = "cache"
seed = 3
samples = 20
regime = "random"
tolerance = 1e-5
time_budget = 0.005
robots = ["ur4"]
task = "position_roll"
restarts = 0
methods = ["qp"]

[methods.qp]
max_iter = {max_iter}
"""


def test_non_native_arrays_give_the_same_pose_as_native_ones():
    robot = cached_robot("ur5")
    q = np.array([0.3, -0.7, 0.9, 0.1, -0.4, 0.2])
    reference = robot.fk(q)
    big_endian = q.astype(">f8")
    unaligned = np.frombuffer(b"\0" + q.tobytes(), dtype=float, offset=1)
    strided = np.repeat(q, 2)[::2]
    for value in (big_endian, unaligned, strided):
        assert np.array_equal(robot.fk(value), reference)
    assert np.array_equal(robot.rnea(big_endian, big_endian, big_endian), robot.rnea(q, q, q))


def test_compiled_library_refuses_arrays_of_another_shape(tmp_path):
    robot = cached_robot("ur4")
    lib = codegen.compile(robot, ("fk",), directory=tmp_path)
    with pytest.raises(optarm.InputError, match=r"must have shape \(4,\). Got shape \(2, 2\)"):
        lib.fk(np.zeros((2, 2)))
    assert np.array_equal(lib.fk(np.zeros((4, 1))), lib.fk(np.zeros(4)))


@pytest.mark.parametrize("method", ["qp", "nlp"])
def test_wrapping_never_moves_a_result_out_of_the_limits(method):
    robot = cached_robot("ur4")
    T = robot.fk(np.array([0.4, 0.1, -0.5, 0.3]))
    target = ik.PositionRoll(np.r_[T[:3, 3], optarm.rpy_from_matrix(T[:3, :3])[0]])
    lower = np.array([10.0, -0.5, -2 * np.pi, -2 * np.pi])
    upper = np.array([16.28, 0.5, 2 * np.pi, 2 * np.pi])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        res = ik.solve(robot, target, np.array([12.0, 0, 0, 0]), method=method,
                       limits=(lower, upper), wrap=True)
        one_sided = ik.solve(robot, target, np.zeros(4), method=method,
                             limits=(np.array([3.0, -0.5, -np.inf, -np.inf]),
                                     np.array([np.inf, 0.5, np.inf, np.inf])), wrap=True)
    assert ((res.q >= lower) & (res.q <= upper)).all()
    assert one_sided.q[0] >= 3.0
    assert np.all(np.abs(res.q[2:]) <= np.pi)  # the joints whose wrapped angle fits are wrapped


def test_a_second_study_in_the_process_does_not_reuse_another_solver(tmp_path):
    results = []
    for max_iter in (1, 200):
        path = tmp_path / f"s{max_iter}.toml"
        path.write_text(STUDY.format(max_iter=max_iter))
        rows = run_study(load_study(path), tmp_path / f"o{max_iter}", progress=False)
        results.append(sum(r["success"] for r in rows))
    assert results[0] < results[1]


def test_quintic_refuses_non_finite_times():
    traj = trajectory.Quintic(0.0, 1.0, 2.0)
    for call in (traj.at_time, traj.jerk):
        with pytest.raises(optarm.InputError, match="'t' argument of Quintic"):
            call(np.nan)


# -- robot files checked before anything is built -------------------------------------------

def _urdf(tmp_path, body: str, name: str = "r.urdf"):
    path = tmp_path / name
    path.write_text(f'<robot name="r">{body}</robot>')
    return path


LINK = '<link name="{0}"><inertial><mass value="{1}"/><inertia ixx="{2}" ixy="0" ixz="0" ' \
       'iyy="{3}" iyz="0" izz="{4}"/></inertial></link>'


def _joint(name, parent, child, kind="revolute", axis="0 0 1", lower="-1", upper="1"):
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0 0 0.1"/><axis xyz="{axis}"/>'
            f'<limit lower="{lower}" upper="{upper}" effort="1" velocity="1"/></joint>')


def _arm(mass="1", inertia=("0.01", "0.01", "0.01"), axis="0 0 1", lower="-1", upper="1"):
    return ('<link name="world"/>' + LINK.format("a", mass, *inertia)
            + LINK.format("b", 1, .01, .01, .01)
            + _joint("j1", "world", "a", axis=axis, lower=lower, upper=upper)
            + _joint("j2", "a", "b"))


def test_a_kinematic_loop_is_refused_not_a_crash(tmp_path):
    loop = ('<link name="world"/><link name="a"/><link name="b"/>'
            + _joint("fix", "world", "a", kind="fixed") + _joint("ab", "a", "b")
            + _joint("ba", "b", "a"))
    path = _urdf(tmp_path, loop)
    with pytest.raises(optarm.URDFError, match="link 'a' has two parents"):
        optarm.Robot.from_urdf(path)
    cycle = ('<link name="a"/><link name="b"/>' + _joint("ab", "a", "b") + _joint("ba", "b", "a"))
    with pytest.raises(optarm.URDFError, match="loop"):
        optarm.Robot.from_urdf(_urdf(tmp_path, cycle, "c.urdf"))
    missing = '<link name="a"/>' + _joint("ab", "a", "nowhere")
    with pytest.raises(optarm.URDFError, match="names the link 'nowhere'"):
        optarm.Robot.from_urdf(_urdf(tmp_path, missing, "m.urdf"))


@pytest.mark.parametrize("kwargs, message", [
    ({"axis": "0 0 0"}, "joint 'j1' has a zero axis"),
    ({"axis": "0 0 1e-320"}, "joint 'j1' has a zero axis"),
    ({"axis": "0 nan 1"}, "joint 'j1' axis"),
    ({"lower": "1", "upper": "-1"}, "joint 'j1' has the limits lower=1, upper=-1"),
    ({"mass": "abc"}, "link 'a' has the mass \"abc\""),
    ({"mass": "nan"}, "link 'a' has the mass"),
    ({"mass": "inf"}, "link 'a' has the mass"),
    ({"mass": ""}, "link 'a' has the mass"),
    ({"mass": "-2"}, "link 'a' has the mass \"-2\""),
    ({"mass": "1e+308"}, r"link 'a' has the mass \"1e\+308\": it must be a finite number in"),
    ({"inertia": ("0.01", "1e300", "0.01")}, "link 'a' has an inertia that is not six finite"),
    ({"inertia": ("0.01", "x", "0.01")}, "link 'a' has an inertia that is not six finite"),
    ({"inertia": ("0.01", "inf", "0.01")}, "link 'a' has an inertia that is not six finite"),
])
def test_impossible_joints_and_bodies_are_refused_by_name(tmp_path, kwargs, message):
    with pytest.raises(optarm.URDFError, match=message):
        optarm.Robot.from_urdf(_urdf(tmp_path, _arm(**kwargs)))


@pytest.mark.parametrize("old, new, message", [
    ('<inertial><mass', '<inertial><origin xyz="nan 0 0"/><mass',
     "link 'a' inertial origin: xyz=\"nan 0 0\" must be 3 finite numbers"),
    ('<inertial><mass', '<inertial><origin xyz="abc 0 0"/><mass', "link 'a' inertial origin"),
    ('<inertial><mass', '<inertial><origin xyz="0 1e308 0"/><mass', "beyond 1e\\+06 m"),
    ('<origin xyz="0 0 0.1"/>', '<origin xyz="0 0 0.1" rpy="0 inf 0"/>',
     "joint 'j1' origin: rpy=\"0 inf 0\" must be 3 finite numbers"),
    ('<origin xyz="0 0 0.1"/>', '<origin xyz="0 0 1e300"/>', "joint 'j1' origin: xyz="),
    ('<inertial><mass', '<collision><origin xyz="nan 0 0"/><geometry><sphere radius="0.1"/>'
     '</geometry></collision><inertial><mass', "link 'a' collision origin: xyz=\"nan 0 0\""),
    ('<inertial><mass', '<visual><origin xyz="1e300 0 0"/><geometry><sphere radius="0.1"/>'
     '</geometry></visual><inertial><mass', "link 'a' visual origin: xyz=\"1e300 0 0\" is "
     "beyond"),
])
def test_origins_no_model_can_use_are_refused_by_name(tmp_path, old, new, message):
    body = _arm().replace(old, new, 1)
    assert body != _arm()
    with pytest.raises(optarm.URDFError, match=message):
        optarm.Robot.from_urdf(_urdf(tmp_path, body))


@pytest.mark.parametrize("inertia", [("-0.01", "0.01", "0.01"), ("0.01", "0.01", "0.05")])
def test_inconsistent_but_finite_inertias_load_with_a_warning(tmp_path, inertia):
    """As in many published descriptions: the robot loads, one warning names the link, and the
    dynamics use the numbers as given, as Pinocchio's do."""
    with pytest.warns(optarm.URDFWarning, match="inertias of links 'a' are physically "
                                                "inconsistent"):
        robot = optarm.Robot.from_urdf(_urdf(tmp_path, _arm(inertia=inertia)))
    model = robot.pinocchio_model
    data = model.createData()
    q = np.array([0.3, -0.7])
    pin.crba(model, data, q)
    M = np.triu(data.M) + np.triu(data.M, 1).T
    np.testing.assert_allclose(robot.mass_matrix(q), M, rtol=0, atol=1e-12)


def test_oversized_and_empty_files_are_refused(tmp_path):
    chain = '<link name="l0"/>' + "".join(
        f'<link name="l{k + 1}"/>' + _joint(f"j{k}", f"l{k}", f"l{k + 1}", kind="fixed")
        for k in range(1001))
    with pytest.raises(optarm.URDFError, match="it has 1002 links; optarm reads robots of at "
                                               "most 1000"):
        optarm.Robot.from_urdf(_urdf(tmp_path, chain, "long.urdf"))
    with pytest.raises(optarm.URDFError, match="it defines no link"):
        optarm.Robot.from_urdf(_urdf(tmp_path, "", "empty.urdf"))


def test_urdf_text_with_a_byte_order_mark_is_text(tmp_path):
    text = '\ufeff<?xml version="1.0"?><robot name="r">' + _arm() + "</robot>"
    robot = optarm.Robot.from_urdf(text)
    assert robot.nq == 2
    path = tmp_path / "bom.urdf"
    path.write_text(text, encoding="utf-8")
    assert optarm.Robot.from_urdf(path).nq == 2


def test_massless_robots_load_with_a_warning(tmp_path):
    body = ('<link name="world"/><link name="a"/><link name="b"/>' + _joint("j1", "world", "a")
            + _joint("j2", "a", "b"))
    with pytest.warns(optarm.URDFWarning, match="no moving link has mass"):
        robot = optarm.Robot.from_urdf(_urdf(tmp_path, body))
    assert robot.fk(np.zeros(2)).shape == (4, 4)
    with pytest.warns(optarm.URDFWarning, match=r"joints \['j1'\] have no mass"):
        optarm.Robot.from_urdf(_urdf(tmp_path, _arm(mass="0"), "one.urdf"))


@pytest.mark.parametrize("frame", ["a__b", "9tool", "outil_é", "my tool", 'q"uote', "x" * 5000,
                                   "null", "jac"])
def test_any_frame_name_gives_valid_function_names(tmp_path, frame):
    body = ('<link name="world"/>' + LINK.format("a", 1, .01, .01, .01)
            + LINK.format(frame.replace('"', "&quot;"), 1, .01, .01, .01)
            + _joint("j1", "world", "a")
            + _joint("j2", "a", frame.replace('"', "&quot;")))
    robot = optarm.Robot.from_urdf(_urdf(tmp_path, body))
    q = np.array([0.2, -0.3])
    T = robot.fk(q, frame=frame)
    model = robot.pinocchio_model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.pinocchio_configuration(q))
    assert np.abs(T - data.oMf[pin_frame_id(robot, frame)].homogeneous).max() < 1e-12
    res = ik.solve(robot, ik.Position(T[:3, 3], frame=frame), np.zeros(2), method="qp")
    assert res.converged
    assert codegen.generate(robot, ("fk",), tmp_path / "out").symbols == ["r_fk"]


@pytest.mark.parametrize("prefix", ["x__y", "_", "_x", "x_", "9x", "null"])
def test_codegen_refuses_prefixes_casadi_would_refuse(tmp_path, prefix):
    with pytest.raises(optarm.InputError, match=f"The prefix '{prefix}' is not a C identifier"):
        codegen.generate(cached_robot("ur4"), ("fk",), tmp_path, prefix=prefix)
    assert not any(tmp_path.iterdir())


def test_sample_counts_are_bounded_with_a_message_that_says_how_many():
    from optarm import simulate

    robot = cached_robot("ur4")
    with pytest.raises(optarm.InputError, match=r"asks for 3e\+12 samples; at most 10,000,000"):
        trajectory.Quintic(np.zeros(4), np.ones(4), 3.0).sample(1e-12)
    with pytest.raises(optarm.InputError, match="simulate.run: a duration of 10 s at dt = 1e-09"):
        simulate.run(robot, np.zeros(4), np.zeros(4), duration=10.0, dt=1e-9)
    with pytest.raises(optarm.InputError, match="trajectory.track_line: .* asks for"):
        trajectory.track_line(robot, [0.3, 0.1, 0.4], [0.3, -0.1, 0.4], 2.0, dt=1e-300)


@pytest.mark.parametrize("gains, message", [
    ({"kp": float("nan")}, r"'gains\['kp'\]' option of trajectory.track_line must be a float >= 0"),
    ({"kd": -1.0}, r"'gains\['kd'\]'"),
    ([1, 2], "must be a dict of kp_velocity"),
])
def test_track_line_refuses_bad_gains(gains, message):
    with pytest.raises(optarm.InputError, match=message):
        trajectory.track_line(cached_robot("ur5"), [0.4, 0.1, 0.4], [0.4, -0.1, 0.4], 2.0,
                              level="acceleration", gains=gains)


@pytest.mark.parametrize("duration", [1e-320, 1e-6, 1e62, 1e308])
def test_quintic_durations_outside_the_exact_range_are_refused(duration):
    with pytest.raises(optarm.InputError, match=r"'duration' of a quintic must be in \[0.0001"):
        trajectory.Quintic(np.zeros(3), np.ones(3), duration)


def test_codegen_and_bench_refuse_a_zero_batch_and_foreign_files(tmp_path):
    import subprocess
    import sys

    robot = cached_robot("ur5")
    with pytest.raises(optarm.InputError, match="'batch' option of optarm.codegen"):
        codegen.generate(robot, ["fk_batch"], tmp_path / "a", batch=0)
    with pytest.raises(optarm.InputError, match="must not be empty"):
        codegen.generate(robot, ["fk"], "")
    (tmp_path / "file").write_text("x")
    with pytest.raises(optarm.InputError, match="is a file"):
        codegen.generate(robot, ["fk"], tmp_path / "file")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "README.md").write_text("# my own notes\n")
    with pytest.raises(optarm.InputError, match="will not overwrite .*README.md"):
        codegen.generate(robot, ["fk"], mine)
    assert (mine / "README.md").read_text() == "# my own notes\n"
    first = codegen.generate(robot, ["fk"], tmp_path / "out")
    again = codegen.generate(robot, ["fk", "rnea"], tmp_path / "out")   # its own files: replaced
    assert again.source == first.source and "ur5_rnea" in again.header.read_text()
    proc = subprocess.run([sys.executable, "-m", "optarm", "bench", "--robots", "ur5",
                           "--batch", "0"], capture_output=True, text=True)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "'batch' option of optarm bench" in lines[0]


def test_json_output_has_no_nan():
    import json

    from optarm.cli import json_safe

    doc = json_safe([{"error": float("nan"), "drift": np.float64(np.inf), "q": np.array([1.0]),
                      "n": np.int64(3), "ok": True, "name": "x", "nested": [np.nan, 2.5]}])
    text = json.dumps(doc, allow_nan=False)
    assert json.loads(text) == [{"error": None, "drift": None, "q": [1.0], "n": 3, "ok": True,
                                 "name": "x", "nested": [None, 2.5]}]


@pytest.mark.parametrize("entry", ["simulate.run", "codegen.generate", "codegen.compile",
                                   "trajectory.optimize", "trajectory.retime",
                                   "trajectory.track_line", "collision.CollisionModel",
                                   "ik.solve", "ik.solve_batch"])
def test_every_entry_point_refuses_a_missing_robot_by_name(tmp_path, entry):
    from optarm import collision, simulate
    z = np.zeros(6)
    calls = {
        "simulate.run": lambda: simulate.run(None, z, z, 1.0),
        "codegen.generate": lambda: codegen.generate(None, ["fk"], tmp_path),
        "codegen.compile": lambda: codegen.compile(None, ["fk"]),
        "trajectory.optimize": lambda: trajectory.optimize(None, z, z + 0.1),
        "trajectory.retime": lambda: trajectory.retime(None, np.zeros((3, 6))),
        "trajectory.track_line": lambda: trajectory.track_line(None, [0.3, 0, 0.4],
                                                               [0.4, 0, 0.4], 1.0),
        "collision.CollisionModel": lambda: collision.CollisionModel(None),
        "ik.solve": lambda: ik.solve(None, ik.Position([0.3, 0, 0.4]), z),
        "ik.solve_batch": lambda: ik.solve_batch(None, [ik.Position([0.3, 0, 0.4])], z),
    }
    with pytest.raises(optarm.InputError, match=f"'robot' argument of {entry} must be an "
                                                "optarm.Robot"):
        calls[entry]()
    assert not any(tmp_path.iterdir())


def test_codegen_and_options_escapes_are_named_errors(tmp_path):
    robot = cached_robot("ur4")
    with pytest.raises(optarm.InputError, match="The prefix is 5000 characters long; at most "
                                                "200"):
        codegen.generate(robot, ("fk",), tmp_path / "long", prefix="a" * 5000)
    with pytest.raises(optarm.InputError, match="cannot write its files into /proc/self/fdinfo"):
        codegen.generate(robot, ("fk",), "/proc/self/fdinfo")
    for text in ("1", 1j, np.complex128(1.0)):
        with pytest.raises(optarm.InputError, match="'time_budget' option of ik.solve must be "
                                                    "a float"):
            ik.solve(robot, ik.PositionRoll([0.3, 0.1, 0.2, 0.0]), np.zeros(4), method="qp",
                     time_budget=text)


def test_random_configurations_within_huge_limits_do_not_overflow():
    from optarm.robot import random_configuration

    q = random_configuration(np.random.default_rng(0), np.array([-1e308, 0.0]),
                             np.array([1e308, 1.0]), size=100)
    assert np.isfinite(q).all() and (np.abs(q[:, 0]) <= 1e308).all()
    assert (q[:, 1] >= 0).all() and (q[:, 1] <= 1).all()


ONE_JOINT = ('<link name="world"/>' + '<link name="a"><inertial><origin xyz="0.4 0.1 0"/>'
             '<mass value="2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" '
             'izz="0.03"/></inertial></link>' + _joint("j1", "world", "a", axis="0 1 1"))


def test_a_robot_of_one_coordinate_keeps_its_matrices_matrices(tmp_path):
    """(Issue 32: mass_matrix was (1,) and jacobian (6,) for nq = 1.) Against Pinocchio."""
    robot = optarm.Robot.from_urdf(_urdf(tmp_path, ONE_JOINT))
    model = robot.pinocchio_model
    data = model.createData()
    q = np.array([0.37])
    M, J = robot.mass_matrix(q), robot.jacobian(q, "a")
    assert M.shape == (1, 1) and J.shape == (6, 1) and robot.analytic_jacobian(q, "a").shape \
        == (6, 1)
    np.testing.assert_allclose(M, pin.crba(model, data, q), atol=1e-12)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    pin_J = pin.getFrameJacobian(model, data, pin_frame_id(robot, "a"), pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(J, pin_J.reshape(6, 1), atol=1e-12)   # (eigenpy gives (6,))
    assert np.abs(J).max() > 0.5   # (the axis 0 1 1 moves the frame: not a zero column)
    qs = np.array([[0.1], [0.37], [-0.2]])
    assert robot.batch("mass_matrix", qs).shape == (3, 1, 1)
    assert robot.batch("jacobian", qs, frame="a").shape == (3, 6, 1)
    assert robot.batch("gravity", qs).shape == (3, 1)   # (vectors stay vectors)
    np.testing.assert_allclose(robot.batch("jacobian", qs, frame="a")[1], J, atol=1e-12)


@pytest.mark.parametrize("tail", ["\0", "\n\0\0  \n", "\r\n\t"])
def test_urdf_files_ending_in_nul_bytes_and_whitespace_load(tmp_path, tail):
    """(Issue 32: pybullet's humanoid.urdf ends in a NUL byte; pybullet loads it.)"""
    path = tmp_path / "tail.urdf"
    path.write_text(f'<robot name="r">{_arm()}</robot>{tail}')
    assert optarm.Robot.from_urdf(path).nq == 2


def test_escapes_of_the_hostile_input_pass_are_named_errors():
    """(Issue 32, items 9-11 and 16: each was a raw Python error or an unhelpful message.)"""
    robot = cached_robot("ur4")
    T = robot.fk(robot.mid_limits)
    with pytest.raises(optarm.InputError, match="takes tasks only .* constraints .*are not "
                                                "imposed per tick"):
        ik.VelocityController(robot, ik.Problem([ik.Position(T[:3, 3])],
                                                [ik.Position(T[:3, 3])]), 1e-3)

    class Skipped(ik.Task):
        def __init__(self, p):   # (no super().__init__)
            self.p = p

        def error(self, model, target):
            return model.placement(None)[1] - target

    with pytest.raises(optarm.InputError, match=r"Skipped has no '_target': its __init__ must "
                                                r"call super\(\).__init__"):
        ik.solve(robot, Skipped([0.1, 0.2, 0.3]), robot.mid_limits)
    with pytest.raises(optarm.InputError, match="must be finite numbers .*Got None"):
        ik.Position(None)
    huge = "x" * 100_000
    with pytest.raises(optarm.FrameNotFound) as raised:
        ik.solve(robot, ik.Position([0.1, 0.2, 0.3], frame=huge), robot.mid_limits)
    assert len(str(raised.value)) < 2_000 and "(100002 characters)" in str(raised.value)
    assert len(repr(ik.Position([0.1, 0.2, 0.3], frame=huge))) < 200
    with pytest.raises(optarm.InputError, match="start state of simulate.run has no finite "
                                                "dynamics"):
        optarm.simulate.run(robot, robot.mid_limits, [0, 0, 1e308, 0], 0.1)
