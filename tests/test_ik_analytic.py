"""Every IK branch in closed form: the decomposition found from the model, every branch checked
by Pinocchio's FK, no branch missed (numerical IK from many seeds finds none outside the set),
singular poses as sampled families, 2π-equivalents within the limits, named refusals."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot, pin_frame_id

import optarm
from optarm import InputError, ik

# synthetic arms (not shipped): (origin xyz, origin rpy, axis) per joint, then the tool offset
PUMA = [((0, 0, 0.6), (0, 0, 0), (0, 0, 1)), ((0, 0.2, 0), (0, 0, 0), (0, 1, 0)),
        ((0.43, -0.05, 0), (0, 0, 0), (0, 1, 0)), ((0.02, 0, 0.43), (0, 0, 0), (0, 0, 1)),
        ((0, 0, 0), (0, 0, 0), (0, 1, 0)), ((0, 0, 0), (0, 0, 0), (0, 0, 1))]
"""Axes 1 and 2 meeting (a 0.2 m shoulder offset along axis 2), 2 ∥ 3, a spherical wrist."""
ABB = [((0, 0, 0.3), (0, 0, 0), (0, 0, 1)), ((0.15, 0, 0.2), (0, 0, 0), (0, 1, 0)),
       ((0, 0, 0.7), (0, 0, 0), (0, 1, 0)), ((0.3, 0, 0.1), (0, 0, 0), (1, 0, 0)),
       ((0.4, 0, 0), (0, 0, 0), (0, 1, 0)), ((0, 0, 0), (0, 0, 0), (1, 0, 0))]
"""Axes 1 and 2 not meeting (0.15 m apart), 2 ∥ 3, a spherical wrist."""
OFFSET_WRIST = [*ABB[:4], ((0.4, 0, 0.012), (0, 0, 0), (0, 1, 0)), ABB[5]]
"""ABB with axis 5 moved 12 mm off the wrist centre: not decomposable."""
SEVEN = [*PUMA[:3], ((0.02, 0, 0.2), (0, 0, 0), (1, 0, 0)), ((0, 0, 0.23), (0, 0, 0), (0, 0, 1)),
         *PUMA[4:]]
"""PUMA with an extra joint in the forearm (7 joints): solved with it free."""
TOOL = (0.05, 0.02, 0.12)


def _urdf(name: str, joints, tool=TOOL) -> str:
    links = "".join(f'<link name="l{k}"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" '
                    f'ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
                    for k in range(len(joints) + 1))
    body = "".join(
        f'<joint name="j{k + 1}" type="revolute"><parent link="l{k}"/><child link="l{k + 1}"/>'
        f'<origin xyz="{" ".join(map(str, xyz))}" rpy="{" ".join(map(str, rpy))}"/>'
        f'<axis xyz="{" ".join(map(str, axis))}"/>'
        f'<limit lower="-3.1" upper="3.1" effort="10" velocity="2"/></joint>'
        for k, (xyz, rpy, axis) in enumerate(joints))
    tip = (f'<link name="tool"/><joint name="tool_joint" type="fixed"><parent '
           f'link="l{len(joints)}"/><child link="tool"/><origin xyz="{" ".join(map(str, tool))}"'
           ' rpy="0.3 -0.2 0.1"/></joint>')
    return f'<robot name="{name}">{links}{body}{tip}</robot>'


def _synthetic(name: str) -> optarm.Robot:
    joints = {"puma": PUMA, "abb": ABB, "offset_wrist": OFFSET_WRIST, "seven": SEVEN}[name]
    return optarm.Robot.from_urdf(_urdf(name, joints), ee_frame="tool", name=name)


def _robot(name: str) -> optarm.Robot:
    return _synthetic(name) if name in ("puma", "abb", "offset_wrist", "seven") else \
        cached_robot(name)


def _pin_pose(robot: optarm.Robot, q: np.ndarray, frame: str) -> np.ndarray:
    model = robot.pinocchio_model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.pinocchio_configuration(q))
    return data.oMf[pin_frame_id(robot, frame)].homogeneous


def _random_q(robot, rng):
    lo = np.maximum(robot.lower, -math.pi)
    hi = np.minimum(robot.upper, math.pi)
    return lo + (hi - lo) * rng.random(robot.nq)


def _same(a: np.ndarray, b: np.ndarray, atol: float = 1e-6) -> bool:
    return bool((np.abs((a - b + math.pi) % (2 * math.pi) - math.pi) <= atol).all())


@pytest.mark.parametrize("name, expected", [
    ("ur5", "analytic: three parallel axes (2, 3, 4; axes 5 and 6 meet); up to 8 solutions"),
    ("ur10", "analytic: three parallel axes (2, 3, 4; axes 5 and 6 meet); up to 8 solutions"),
    ("z1", "analytic: three parallel axes (2, 3, 4; axes 5 and 6 meet); up to 8 solutions"),
    ("kinova", "analytic: spherical wrist (4, 5, 6; axes 1 and 2 meet); up to 8 solutions"),
    ("puma", "analytic: spherical wrist (4, 5, 6; axes 1 and 2 meet); up to 8 solutions"),
    ("abb", "analytic: spherical wrist (4, 5, 6; axes 2 and 3 parallel); up to 8 solutions"),
    ("offset_wrist", "not decomposable: axes 4 and 5 neither intersect nor are parallel "
                     "(0.012 m apart) (no spherical wrist); axes 3 and 4 are not parallel (90° "
                     "apart) (no three parallel axes)"),
    ("ur4", "not decomposable: 4 joints move 'ee_link'; the closed forms take 6 (hold the "
            "others with free={name: value})"),
])
def test_the_decomposition_is_found_from_the_model_or_named(name, expected):
    assert str(ik.decomposition(_robot(name))) == expected


@pytest.mark.parametrize("name", ["ur5", "ur10", "z1", "kinova", "puma", "abb"])
def test_every_branch_reaches_the_pose_by_pinocchio_and_the_true_one_is_among_them(name):
    robot = _robot(name)
    frame = robot.ee_frame
    rng = np.random.default_rng(3)
    counts = []
    for _ in range(25):
        q_true = _random_q(robot, rng)
        T = _pin_pose(robot, q_true, frame)
        sols = ik.all_solutions(robot, T)
        assert sols.status == "ok", sols.status
        assert 1 <= len(sols) <= 8
        for q in sols.q:   # each by Pinocchio's FK, not optarm's
            F = _pin_pose(robot, q, frame)
            assert np.abs(F - T).max() < 1e-8, (q, F, T)
        moving = list(ik.analytic.chain(robot).coordinates)   # (the Z1's gripper: not)
        assert any(_same(q[moving], q_true[moving]) for q in sols.q), (q_true, sols.q)
        counts.append(len(sols))
    assert max(counts) == 8 or name == "z1", counts   # (the Z1's joint limits are not used)


@pytest.mark.parametrize("name", ["ur5", "puma"])
def test_numerical_ik_from_many_seeds_finds_no_branch_outside_the_set(name):
    robot = _robot(name)
    rng = np.random.default_rng(5)
    T = robot.fk(np.array([0.4, -1.0, 1.2, -0.8, 1.1, 0.2]))
    sols = ik.all_solutions(robot, T)
    assert len(sols) == 8
    reached = set()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        for _ in range(60):
            res = ik.solve(robot, ik.Pose(T), _random_q(robot, rng), method="gauss-newton",
                           line_search=True, max_iter=300, tol=1e-14, error_tol=1e-10)
            if res.converged:
                near = [k for k, q in enumerate(sols.q) if _same(res.q, q, 1e-6)]
                assert near, res.q   # a solution the closed form missed
                reached.add(near[0])
    assert len(reached) >= 4, reached   # the seeds land on several branches, all in the set


def test_a_redundant_arm_is_solved_with_its_free_joint_held():
    robot = _robot("seven")
    rng = np.random.default_rng(8)
    for _ in range(10):
        q_true = _random_q(robot, rng)
        T = robot.fk(q_true)
        sols = ik.all_solutions(robot, T, free={"j4": q_true[3]})
        assert sols.status == "ok"
        assert np.all(sols.q[:, 3] == q_true[3])
        assert any(_same(q, q_true) for q in sols.q)
        for q in sols.q:
            assert np.abs(_pin_pose(robot, q, "tool") - T).max() < 1e-8
    assert "7 joints move 'tool'" in str(ik.decomposition(robot))


def test_a_wrist_singularity_is_a_sampled_family_every_member_on_the_pose():
    robot = _robot("ur5")
    q = np.array([0.3, -1.2, 1.1, -0.4, 0.0, 0.7])   # q5 = 0: axes 4 and 6 parallel
    T = robot.fk(q)
    sols = ik.all_solutions(robot, T, samples=6)
    assert sols.status == "singular"
    assert len(sols) > 8 and np.all(sols.residual <= 1e-8)
    for x in sols.q:
        assert np.abs(_pin_pose(robot, x, robot.ee_frame) - T).max() < 1e-8


def test_an_unreachable_pose_has_no_branch():
    robot = _robot("ur5")
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 0.5]
    sols = ik.all_solutions(robot, T)
    assert sols.status == "unreachable" and len(sols) == 0 and sols.q.shape == (0, 6)


def test_limits_and_two_pi_equivalents():
    robot = _robot("ur10")   # ±2π on five joints (the elbow ±π): two equivalents each
    T = robot.fk(np.array([0.4, -1.0, 1.2, -0.8, 1.1, 0.2]))
    sols = ik.all_solutions(robot, T)
    assert sols.within.all() and len(sols) == 8
    for q, eq in zip(sols.q, sols.equivalents, strict=True):
        assert len(eq) == 2 ** 5
        assert ((eq >= robot.lower) & (eq <= robot.upper)).all()
        for e in eq:
            assert _same(e, q, 1e-12)
    puma = _robot("puma")   # ±3.1: a branch with an angle beyond it is outside
    rng = np.random.default_rng(2)
    outside = 0
    for _ in range(10):
        sols = ik.all_solutions(puma, puma.fk(_random_q(puma, rng)))
        inside = ((sols.q >= puma.lower) & (sols.q <= puma.upper)).all(axis=1)
        np.testing.assert_array_equal(sols.within, inside)
        outside += int((~sols.within).sum())
        assert sum(len(e) for e in sols.equivalents) == int(sols.within.sum())
    assert outside > 0


@pytest.mark.parametrize("T, free, match", [
    (np.full((4, 4), np.nan), None, "finite"),
    (np.eye(3), None, r"\(4, 4\)"),
    (np.diag([1.0, 1.0, -1.0, 1.0]), None, "rigid transform"),
    (np.eye(4), {"nope": 0.1}, "'nope'.*is not a joint"),
    (np.eye(4), {"shoulder_pan_joint": float("nan")}, "finite number"),
])
def test_bad_inputs_are_named(T, free, match):
    with pytest.raises(InputError, match=match):
        ik.all_solutions(_robot("ur5"), T, free=free)


def test_a_chain_that_does_not_decompose_is_refused_with_the_reason():
    with pytest.raises(InputError, match="neither intersect nor are parallel"):
        ik.all_solutions(_robot("offset_wrist"), np.eye(4))
