"""Every IK branch in closed form: the decomposition found from the model, every branch checked
by Pinocchio's FK, no branch missed (numerical IK from many seeds finds none outside the set),
singular poses as sampled families, 2π-equivalents within the limits, named refusals."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot, pin_frame_id, writable_symbols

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
SHOULDER = [((0, 0, 0.4), (0, 0, 0), (0, 0, 1)), ((0, 0, 0), (0, 0, 0), (0, 1, 0)),
            ((0, 0, 0), (0, 0, 0), (1, 0, 0)), ((0.35, 0, 0.04), (0, 0, 0), (0, 1, 0)),
            ((0.3, 0, -0.03), (0, 0, 0), (1, 0, 0)), ((0, 0, 0), (0, 0, 0), (0, 0, 1))]
"""Axes 1, 2, 3 meeting (a spherical shoulder), 5 and 6 meeting: solved read from the tool."""
BASE_SEVEN = [((0, 0, 0.1), (0, 0, 0), (1, 0, 0)), ((0, 0, 0.5), (0, 0, 0), (0, 0, 1)),
              *PUMA[1:]]
"""PUMA on a joint about x at its base (7 joints): solved with j1 held, in C."""
TOOL = (0.05, 0.02, 0.12)


def _urdf(name: str, joints, tool=TOOL, links=None, prismatic=()) -> str:
    links = links or [f"l{k}" for k in range(len(joints) + 1)]
    inertial = ('<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" '
                'iyz="0" izz="0.01"/></inertial>')
    body = "".join(f'<link name="{link}">{inertial}</link>' for link in links) + "".join(
        f'<joint name="j{k + 1}" type="{"prismatic" if k in prismatic else "revolute"}">'
        f'<parent link="{links[k]}"/>'
        f'<child link="{links[k + 1]}"/>'
        f'<origin xyz="{" ".join(map(str, xyz))}" rpy="{" ".join(map(str, rpy))}"/>'
        f'<axis xyz="{" ".join(map(str, axis))}"/>'
        f'<limit lower="-3.1" upper="3.1" effort="10" velocity="2"/></joint>'
        for k, (xyz, rpy, axis) in enumerate(joints))
    tip = (f'<link name="tool"/><joint name="tool_joint" type="fixed"><parent '
           f'link="{links[-1]}"/><child link="tool"/><origin xyz="{" ".join(map(str, tool))}"'
           ' rpy="0.3 -0.2 0.1"/></joint>')
    return f'<robot name="{name}">{body}{tip}</robot>'


def _synthetic(name: str) -> optarm.Robot:
    joints = {"puma": PUMA, "abb": ABB, "offset_wrist": OFFSET_WRIST, "seven": SEVEN,
              "shoulder": SHOULDER, "base_seven": BASE_SEVEN}[name]
    return optarm.Robot.from_urdf(_urdf(name, joints), ee_frame="tool", name=name)


def _robot(name: str) -> optarm.Robot:
    return _synthetic(name) if name in ("puma", "abb", "offset_wrist", "seven", "shoulder",
                                        "base_seven") else cached_robot(name)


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
    ("shoulder", "analytic: spherical shoulder (1, 2, 3; axes 5 and 6 meet); up to 8 "
                 "solutions"),
    ("offset_wrist", "not decomposable: axes 4 and 5 neither intersect nor are parallel "
                     "(0.012 m apart) (no spherical wrist); axes 3 and 4 are not parallel (90° "
                     "apart) (no three parallel axes)"),
    ("ur4", "not decomposable: 4 joints move 'ee_link'; the closed forms take 6 (hold the "
            "others with free={name: value})"),
])
def test_the_decomposition_is_found_from_the_model_or_named(name, expected):
    assert str(ik.decomposition(_robot(name))) == expected


@pytest.mark.parametrize("name", ["ur5", "ur10", "z1", "kinova", "puma", "abb", "shoulder"])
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


def test_the_python_call_and_the_ctypes_call_of_the_c_give_the_same_branches():
    """(A (4, 4) float64 C-ordered pose, or a list made one, goes through the CPython call
    compiled with the C; a Fortran-ordered array through ctypes.)"""
    robot = _robot("ur5")
    T = robot.fk(np.array([0.4, -1.0, 1.2, -0.8, 1.1, 0.2]))
    a = ik.all_solutions(robot, T)
    b = ik.all_solutions(robot, np.asfortranarray(T))
    c = ik.all_solutions(robot, T.tolist())
    assert len(a) == 8 and a.status == b.status == c.status == "ok"
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.q, c.q)
    from optarm.ik.analytic.api import _entry
    run = _entry(robot, None)[2]
    assert run(T, [], 8)[0] == 0 and run(np.asfortranarray(T), [], 8)[0] == 0
    family = ik.all_solutions(robot, robot.fk(np.array([0.3, -1.2, 1.1, -0.4, 0.0, 0.7])),
                              samples=64)   # (more than the call's stack room: the heap)
    assert family.status == "singular" and len(family) > 64
    assert np.all(family.residual <= 1e-8)


def test_the_ctypes_call_is_safe_from_threads():
    """(ctypes lets go of the GIL during the call; its buffers are shared by every call of
    a chain.)"""
    import threading

    robot = _robot("ur5")
    rng = np.random.default_rng(51)
    poses = [np.asfortranarray(robot.fk(_random_q(robot, rng))) for _ in range(40)]
    found = [[] for _ in range(3)]

    def work(out):
        for _ in range(25):
            for k, T in enumerate(poses):
                out.append((k, ik.all_solutions(robot, T).q))
    threads = [threading.Thread(target=work, args=(out,)) for out in found]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k, q in (item for out in found for item in out):   # (checked here: FK is not
        assert len(q) and np.abs(robot.batch("fk", q) - poses[k]).max() < 1e-8   # threaded)


def test_a_held_prismatic_joint_is_solved_in_numpy():
    robot = optarm.Robot.from_urdf(_urdf("rail", BASE_SEVEN, prismatic=(0,)), ee_frame="tool",
                                   name="rail")
    rng = np.random.default_rng(52)
    for _ in range(5):
        q = _random_q(robot, rng)
        T = _pin_pose(robot, q, "tool")
        sols = ik.all_solutions(robot, T, free={"j1": float(q[0])})
        assert sols.status == "ok" and any(_same(x, q) for x in sols.q)
        for x in sols.q:
            assert np.abs(_pin_pose(robot, x, "tool") - T).max() < 1e-8
        batch = ik.all_solutions_batch(robot, T[None], free={"j1": float(q[0])})
        np.testing.assert_array_equal(batch[0].q, sols.q)


def test_empty_batches_and_indices_from_the_end():
    robot = _robot("ur5")
    empty = ik.all_solutions_batch(robot, np.zeros((0, 4, 4)))
    assert len(empty) == 0 and empty.q.shape == (0, 6) and list(empty.first) == [0]
    T = robot.fk(np.array([0.4, -1.0, 1.2, -0.8, 1.1, 0.2]))
    far = T.copy()
    far[:3, 3] = [5.0, 0.0, 0.0]
    batch = ik.all_solutions_batch(robot, np.array([T, far]))
    assert len(batch[-1]) == 0 and len(batch[-2]) == 8 and batch[-1].status == "unreachable"
    with pytest.raises(IndexError):
        batch[2]
    solver = ik.Solver(robot, [ik.Pose(T)], seeds="analytic")
    assert solver.solve_batch(np.zeros((0, 6))).q.shape == (0, 6)


def test_a_batch_whose_branches_exceed_a_round_is_solved_in_rounds():
    """(300 singular poses at 64 samples: more branches than one round's room.)"""
    robot = _robot("ur5")
    T = robot.fk(np.array([0.3, -1.2, 1.1, -0.4, 0.0, 0.7]))
    one = ik.all_solutions(robot, T, samples=64)
    from optarm.ik.analytic.export import CAPACITY
    count = CAPACITY // len(one) + 20
    batch = ik.all_solutions_batch(robot, np.repeat(T[None], count, axis=0), samples=64)
    assert len(batch.q) == count * len(one) > CAPACITY
    assert set(batch.status) == {"singular"}
    for k in (0, count // 2, count - 1):
        np.testing.assert_array_equal(batch[k].q, one.q)


def test_a_seven_joint_arm_names_the_joints_to_hold():
    found = str(ik.decomposition(_robot("panda")))
    # (holding joint 4 leaves axes 4 and 5 of the six meeting, a spherical wrist read from the
    # hand back; joint 5, the wrist's position by subproblem 5)
    assert ("hold one of ['panda_joint4', 'panda_joint5', 'panda_joint6', 'panda_joint7']"
            in found), found
    assert str(ik.decomposition(_robot("panda"), free={"panda_joint7": 0.3})) == (
        "analytic: spherical shoulder (1, 2, 3; axes 5 and 6 meet); up to 8 solutions")
    assert "hold one of ['j1'" in str(ik.decomposition(_robot("base_seven")))


@pytest.mark.parametrize("held", ["panda_joint4", "panda_joint5", "panda_joint6"])
def test_the_panda_held_at_its_elbow_or_joint_5_or_6_gives_every_branch(held):
    """(Held between the six solved: the NumPy subproblems; at random values of the held
    joint, the configuration a pose came from is among the branches, each on the pose.)"""
    robot = _robot("panda")
    rng = np.random.default_rng(8)
    for _ in range(6):
        q = _random_q(robot, rng)
        T = robot.fk(q)
        sols = ik.all_solutions(robot, T, free={held: float(q[robot.joint_names.index(held)])})
        assert sols.status == "ok" and any(_same(x, q, 1e-6) for x in sols.q)
        assert all(np.abs(_pin_pose(robot, x, robot.ee_frame) - T).max() < 1e-8
                   for x in sols.q)


@pytest.mark.parametrize("name, held", [("panda", "panda_joint7"), ("base_seven", "j1")])
def test_a_joint_held_before_or_after_the_six_is_solved_in_c_as_in_numpy(name, held):
    from optarm.ik.analytic.export import compiled_solver
    from optarm.ik.analytic.solutions import reference_solutions

    robot = _robot(name)
    k = robot.joint_names.index(held)
    assert compiled_solver(robot, robot.ee_frame, (held,)) is not None, "no C compiler"
    rng = np.random.default_rng(12)
    for _ in range(20):
        q_true = _random_q(robot, rng)
        T = _pin_pose(robot, q_true, robot.ee_frame)
        ours = ik.all_solutions(robot, T, free={held: q_true[k]})   # (the C)
        c = ik.analytic.chain(robot, None, {held: q_true[k]})
        ref = reference_solutions(robot, T, c, ik.analytic.decompose(c), 8, 0.0)
        assert ours.status == ref.status == "ok" and len(ours) == len(ref)
        for x in ref.q:
            assert any(_same(x, y, 1e-9) for y in ours.q)
        assert np.all(ours.q[:, k] == q_true[k])
        assert any(_same(x, q_true) for x in ours.q)
        for x in ours.q:
            assert np.abs(_pin_pose(robot, x, robot.ee_frame) - T).max() < 1e-8


def test_a_swept_joint_takes_samples_values_over_its_limits_each_with_every_branch():
    from optarm.ik.analytic.api import sweep_values

    robot = _robot("panda")
    k = 6
    values = sweep_values(robot, "panda_joint7", 5)
    np.testing.assert_allclose(values, np.linspace(robot.lower[k], robot.upper[k], 5))
    q_true = np.array([0.3, -0.4, 0.5, -2.0, 0.4, 1.6, values[3]])
    T = _pin_pose(robot, q_true, robot.ee_frame)
    sols = ik.all_solutions(robot, T, free={"panda_joint7": None}, samples=5)
    assert sols.status == "ok"
    assert any(_same(x, q_true) for x in sols.q)
    for v in values:   # each value's branches, all of them
        at = ik.all_solutions(robot, T, free={"panda_joint7": float(v)})
        assert int(np.sum(sols.q[:, k] == v)) == len(at)
    assert int(np.isin(sols.q[:, k], values).sum()) == len(sols)
    for x in sols.q:
        assert np.abs(_pin_pose(robot, x, robot.ee_frame) - T).max() < 1e-8
    with pytest.raises(InputError, match="one free joint at a time"):
        ik.all_solutions(robot, T, free={"panda_joint7": None, "panda_joint1": None})
    with pytest.raises(InputError, match="must be a dict"):
        ik.all_solutions(robot, T, free=["panda_joint7"])
    with pytest.raises(InputError, match="'nope'.*is not a joint"):
        ik.all_solutions(robot, T, free={"nope": None})


def test_a_joint_held_between_the_solved_ones_is_solved_in_numpy_when_it_decomposes():
    robot = _robot("base_seven")   # j5 held: three parallel axes at 0 only
    q = np.array([2.94, -1.25, -1.15, 2.43, 0.0, -0.18, 1.69])
    T = robot.fk(q)
    sols = ik.all_solutions(robot, T, free={"j5": 0.0})
    assert sols.status == "ok" and any(_same(x, q) for x in sols.q)
    for x in sols.q:
        assert np.abs(_pin_pose(robot, x, robot.ee_frame) - T).max() < 1e-8
    with pytest.raises(InputError, match="axes 4 and 5 neither intersect nor are parallel"):
        ik.all_solutions(robot, T, free={"j5": 0.7})


@pytest.mark.parametrize("name, free", [("ur5", None), ("panda", {"panda_joint7": 0.4}),
                                        ("seven", {"j4": 0.3})])
def test_a_batch_of_poses_gives_each_pose_what_all_solutions_gives(name, free):
    robot = _robot(name)
    rng = np.random.default_rng(21)
    qs = np.array([_random_q(robot, rng) for _ in range(12)])
    for k, v in (free or {}).items():
        qs[:, robot.joint_names.index(k)] = v
    poses = np.array([robot.fk(q) for q in qs])
    poses[3, :3, 3] = [5.0, 0.0, 0.0]   # unreachable
    if name == "ur5":
        poses[5] = robot.fk(np.array([0.3, -1.2, 1.1, -0.4, 0.0, 0.7]))   # singular
    batch = ik.all_solutions_batch(robot, poses, free=free)
    assert len(batch) == 12 and batch.first[0] == 0 and batch.first[-1] == len(batch.q)
    for k in range(12):
        one = ik.all_solutions(robot, poses[k], free=free)
        assert batch.status[k] == one.status and batch.counts[k] == len(one)
        np.testing.assert_array_equal(batch[k].q, one.q)
        assert np.all(batch.pose[batch.first[k]:batch.first[k + 1]] == k)
    assert batch.status[3] == "unreachable" and batch.counts[3] == 0
    if name == "ur5":
        assert batch.status[5] == "singular"
    np.testing.assert_array_equal(
        batch.within, ((batch.q >= robot.lower) & (batch.q <= robot.upper)).all(axis=1))
    bad = poses.copy()
    bad[7, :3, :3] *= 1.1
    with pytest.raises(InputError, match=r"pose 7.*rigid transform"):
        ik.all_solutions_batch(robot, bad, free=free)
    with pytest.raises(InputError, match=r"\(N, 4, 4\)"):
        ik.all_solutions_batch(robot, poses[0], free=free)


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


@pytest.mark.parametrize("method", ["qp", "nlp"])
def test_analytic_seeds_start_from_the_nearest_branch_inside_the_limits(method):
    robot = _robot("ur5")
    T = robot.fk(np.array([0.4, -1.0, 1.2, -0.8, 1.1, 0.2]))
    q_init = robot.mid_limits + 0.1
    res = ik.solve(robot, ik.Pose(T), q_init, method=method, seeds="analytic")
    assert res.converged and res.restarts == 0
    sols = ik.all_solutions(robot, T)
    nearest = min(sols.inside(), key=lambda q: np.linalg.norm(q - q_init))
    np.testing.assert_allclose(res.q, nearest, atol=1e-6)
    assert np.abs(robot.fk(res.q) - T).max() < 1e-6


def test_analytic_seeds_go_past_a_branch_a_constraint_excludes():
    robot = _robot("ur5")
    T = robot.fk(np.array([0.4, -1.0, 1.2, -0.8, 1.1, 0.2]))
    q_init = robot.mid_limits
    sols = ik.all_solutions(robot, T)
    order = sorted(sols.inside(), key=lambda q: np.linalg.norm(q - q_init))
    elbow = [robot.fk(q, "forearm_link")[2, 3] for q in order]
    # the forearm's origin kept 5 cm above where the nearest branch puts it
    band = ik.Position([0, 0, elbow[0] + 0.05 + 1.0], "forearm_link",
                       tolerance=[np.inf, np.inf, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        res = ik.solve(robot, ik.Pose(T), q_init, method="qp", constraints=[band],
                       seeds="analytic", restarts=0)
    assert res.converged, res.status
    assert not np.allclose(res.q, order[0], atol=1e-3)
    assert robot.fk(res.q, "forearm_link")[2, 3] >= elbow[0] + 0.05 - 1e-6
    assert np.abs(robot.fk(res.q) - T).max() < 1e-6


def test_analytic_seeds_without_a_pose_goal_are_the_random_restarts():
    robot = _robot("ur5")
    p = robot.fk(np.array([0.4, -1.0, 1.2, -0.8, 1.1, 0.2]))[:3, 3]
    a = ik.solve(robot, ik.Position(p), robot.mid_limits, method="qp", seeds="analytic")
    b = ik.solve(robot, ik.Position(p), robot.mid_limits, method="qp")
    assert a.converged and np.array_equal(a.q, b.q) and a.restarts == b.restarts


def test_the_seeds_option_is_checked():
    robot = _robot("ur5")
    with pytest.raises(InputError, match="'seeds' option .* must be one of"):
        ik.solve(robot, ik.Position([0.3, 0.1, 0.4]), robot.mid_limits, method="qp",
                 seeds="nearest")


def test_a_seven_joint_arm_is_seeded_with_its_held_joint_at_q_init_and_swept():
    from optarm.ik.seeding import SWEEP, branch_guesses

    robot = _robot("panda")
    rng = np.random.default_rng(41)
    q_init = robot.mid_limits
    qs = np.array([_random_q(robot, rng) for _ in range(6)])
    qs[0, 6] = q_init[6]   # (a branch at q_init's joint 7 is inside the limits: qs[0] itself)
    targets = [robot.fk(q) for q in qs]
    solver = ik.Solver(robot, [ik.Pose(targets[0])], method="qp", seeds="analytic")
    guesses = branch_guesses(solver._prepared, [ik.Pose(targets[0])], q_init)
    assert 0 < len(guesses) <= 8 * (1 + SWEEP)
    assert np.any(np.isclose(guesses[:, 6], q_init[6]))   # (held at q_init's value)
    gaps = np.linalg.norm(guesses - q_init, axis=1)
    assert np.all(np.diff(gaps) >= 0)   # nearest first
    for T in targets:   # every guess a solution of the pose, inside the limits
        for g in branch_guesses(solver._prepared, [ik.Pose(T)], q_init):
            assert np.abs(robot.fk(g) - T).max() < 1e-8
            assert np.all((g >= robot.lower) & (g <= robot.upper))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        batch = ik.solve_batch(robot, [[ik.Pose(T)] for T in targets], q_init, method="qp",
                               seeds="analytic")
        for k, T in enumerate(targets):
            one = ik.solve(robot, ik.Pose(T), q_init, method="qp", seeds="analytic")
            assert one.converged and batch.status[k] == one.status
            np.testing.assert_allclose(batch.q[k], one.q, atol=1e-9)


@pytest.mark.parametrize("method", ["qp", "nlp"])
def test_a_batch_with_analytic_seeds_solves_each_problem_as_one_solve_does(method):
    robot = _robot("ur5")
    rng = np.random.default_rng(31)
    targets = [robot.fk(_random_q(robot, rng)) for _ in range(10)]
    q_init = robot.mid_limits + 0.1
    # the forearm's origin kept above 0.25 m: the nearest branch of some poses breaks it, all
    # branches of others (those fall back to the random restarts)
    band = ik.Position([0, 0, 1.25], "forearm_link", tolerance=[np.inf, np.inf, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        batch = ik.solve_batch(robot, [[ik.Pose(T)] for T in targets], q_init, method=method,
                               constraints=[band], seeds="analytic", restarts=2)
        ones = [ik.solve(robot, ik.Pose(T), q_init, method=method, constraints=[band],
                         seeds="analytic", restarts=2) for T in targets]
    assert batch.restarts.max() >= 1   # (past a branch the band excludes)
    for k, one in enumerate(ones):
        assert batch.status[k] == one.status and batch.restarts[k] == one.restarts, k
        assert batch.iterations[k] == one.iterations, k
        np.testing.assert_allclose(batch.q[k], one.q, atol=1e-9)
        if one.converged:
            assert np.abs(robot.fk(batch.q[k]) - targets[k]).max() < 1e-6
            assert robot.fk(batch.q[k], "forearm_link")[2, 3] >= 0.25 - 1e-6
    solver = ik.Solver(robot, [ik.Pose(targets[0])], method=method, seeds="analytic")
    held = solver.solve_batch(np.tile(q_init, (3, 1)))
    np.testing.assert_allclose(held.q, np.tile(solver.solve(q_init).q, (3, 1)), atol=1e-9)
    p = targets[0][:3, 3]   # (no Pose goal: the random restarts, as without the option)
    a = ik.solve_batch(robot, [[ik.Position(p)]] * 2, q_init, method=method, seeds="analytic")
    b = ik.solve_batch(robot, [[ik.Position(p)]] * 2, q_init, method=method)
    np.testing.assert_array_equal(a.q, b.q)


@pytest.mark.parametrize("name", ["ur5", "z1", "kinova", "puma", "abb", "shoulder"])
def test_the_generated_c_gives_the_branches_of_the_numpy_reference(name):
    from optarm.ik.analytic.api import decomposed
    from optarm.ik.analytic.export import compiled_solver
    from optarm.ik.analytic.solutions import reference_solutions

    robot = _robot(name)
    assert compiled_solver(robot, robot.ee_frame) is not None, "no C compiler"
    c, d = decomposed(robot, robot.ee_frame)
    rng = np.random.default_rng(9)
    singular = np.array([0.3, -1.2, 1.1, -0.4, 0.0, 0.7]) if name == "ur5" else None
    for k in range(30):
        q = singular if k == 0 and singular is not None else _random_q(robot, rng)
        T = robot.fk(q)
        ours = ik.all_solutions(robot, T)   # (the C)
        ref = reference_solutions(robot, T, c, d, 8, 0.0)
        assert ours.status == ref.status and len(ours) == len(ref), (ours.status, ref.status)
        for x in ref.q:
            assert any(_same(x, y, 1e-9) for y in ours.q)
        assert np.all(ours.residual <= 1e-8)


def test_ik_all_is_exported_as_c_that_builds_standalone_and_returns_a_status(tmp_path):
    import subprocess

    from optarm import codegen
    from optarm.compile import compiler

    robot = _robot("ur5")
    code = codegen.generate(robot, ("ik_all", "fk"), tmp_path, prefix="ur5")
    assert "ur5_ik_all" in code.symbols
    for level in ("-O0", "-O1", "-O2", "-O3"):
        subprocess.run([compiler(), "-std=c99", level, "-Wall", "-Wextra", "-Werror", "-c",
                        str(code.source), "-o", str(tmp_path / "ur5.o")], check=True)
    assert not writable_symbols(tmp_path / "ur5.o")   # no global state
    T = robot.fk(np.array([0.4, -1.0, 1.2, -0.8, 1.1, 0.2]))
    main = tmp_path / "main.c"
    main.write_text(
        '#include <stdio.h>\n#include <math.h>\n#include "ur5.h"\n'
        "int main(void) {\n"
        f"  double T[16] = {{{', '.join(repr(float(v)) for v in T.ravel(order='F'))}}};\n"
        "  double q[8 * 6], r[8], bad[16] = {0};\n  int n = -1, m = -1, k, j;\n"
        "  int status = ur5_ik_all(T, NULL, 8, 8, q, r, &n);\n"
        "  printf(\"%d %d\\n\", status, n);\n"
        "  for (k = 0; k < n; ++k) { for (j = 0; j < 6; ++j) printf(\"%.17g \", q[6 * k + j]);"
        " printf(\"\\n\"); }\n"
        "  bad[0] = NAN;\n  status = ur5_ik_all(bad, NULL, 8, 8, q, r, &m);\n"
        "  printf(\"%d %d\\n\", status, m);\n"
        "  printf(\"%d\\n\", ur5_ik_all(T, NULL, 8, 3, q, r, &m));\n"
        "  return 0;\n}\n")
    subprocess.run([compiler(), "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                    str(main), str(code.source), "-I", str(tmp_path), "-lm", "-o",
                    str(tmp_path / "main")], check=True)
    out = subprocess.run([str(tmp_path / "main")], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    status, n = map(int, out[0].split())
    assert (status, n) == (0, 8)
    branches = np.array([[float(v) for v in line.split()] for line in out[1:1 + n]])
    for q in ik.all_solutions(robot, T).q:
        assert any(_same(q, b, 1e-12) for b in branches)
    assert out[1 + n] == "3 0"   # bad input: a status, no branch
    assert out[2 + n] == "4"     # more branches than the room given
    lib = codegen.compile(robot, ("ik_all",), tmp_path / "lib", prefix="ur5all")
    sols = lib.ik_all(T)
    assert sols.status == "ok" and len(sols) == 8


@pytest.mark.parametrize("name", ["kinova", "abb", "shoulder", "panda", "base_seven", "ur5",
                                  "wrist23m", "wrist12p", "parallel6", "wrist5",
                                  "parallel123"])
def test_every_class_of_ik_all_builds_without_a_warning_or_global_state(name, tmp_path):
    """(Axes 1 and 2 meeting, 2 and 3 parallel, a chain read from the tool, a joint held
    after and before the six, three parallel axes, axes 2 and 3 meeting, 1 and 2 parallel,
    three parallel axes by subproblem 6, a wrist by subproblem 5, axes 1-3 parallel: each
    leaves different helpers out of the C.)"""
    import subprocess

    from optarm import codegen
    from optarm.compile import compiler

    robot = _random_robot(name) if name in _KINDS else _robot(name)
    code = codegen.generate(robot, ("ik_all",), tmp_path, prefix="c")
    subprocess.run([compiler(), "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-pedantic",
                    "-c", str(code.source), "-o", str(tmp_path / "c.o")], check=True)
    assert not writable_symbols(tmp_path / "c.o")


def test_a_seven_joint_export_holds_a_joint_whose_value_is_an_argument(tmp_path):
    from optarm import codegen

    robot = _robot("panda")
    codegen.generate(robot, ("ik_all",), tmp_path / "src", prefix="panda_all")
    header = (tmp_path / "src" / "panda_all.h").read_text()
    lib = codegen.compile(robot, ("ik_all",), tmp_path / "lib", prefix="panda_all")
    assert "panda_joint7" in header and "PANDA_ALL_IK_ALL_NFREE 1" in header
    q = np.array([0.3, -0.4, 0.5, -2.0, 0.4, 1.6, -0.8])
    T = robot.fk(q)
    sols = lib.ik_all(T, free={"panda_joint7": -0.8})
    same = ik.all_solutions(robot, T, free={"panda_joint7": -0.8})
    assert len(sols) == len(same) > 0 and any(_same(x, q) for x in sols.q)
    with pytest.raises(InputError, match=r"must give the joints this export holds, "
                                         r"\['panda_joint7'\]"):
        lib.ik_all(T)


def test_optarm_codegen_exports_ik_all_or_says_in_one_line_why_not(tmp_path, capsys):
    from optarm.cli import main

    assert main(["codegen", "ur5", "--functions", "ik_all", "--out", str(tmp_path / "a")]) == 0
    assert "ur5_ik_all" in capsys.readouterr().out
    assert main(["codegen", "ur4", "--functions", "ik_all", "--out", str(tmp_path / "b")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "4 joints move 'ee_link'" in err
    info = main(["info", "ur5"])
    assert info == 0 and "analytic: three parallel axes" in capsys.readouterr().out


def test_a_held_solver_takes_its_new_pose_as_the_analytic_seeds():
    robot = _robot("ur5")
    T = robot.fk(np.array([0.4, -1.0, 1.2, -0.8, 1.1, 0.2]))
    T2 = robot.fk(np.array([0.1, -1.3, 1.0, -0.5, 1.4, 0.6]))
    solver = ik.Solver(robot, [ik.Pose(T)], seeds="analytic")
    assert np.abs(robot.fk(solver.solve(robot.mid_limits).q) - T).max() < 1e-9
    solver.tasks[0].target = T2
    res = solver.solve(robot.mid_limits)
    assert res.converged and res.iterations == 0   # it starts on a branch of T2
    assert np.abs(robot.fk(res.q) - T2).max() < 1e-9


def test_an_arm_of_its_class_only_within_the_tolerance_gets_branches_on_the_pose():
    """(The Puma 560 of rtbdata has axes 4 and 6 1e-10 m apart: a spherical wrist within the
    class's tolerance, whose closed-form branches were 2e-10 off the pose, accepted under
    `RESIDUAL`; those above `POLISH_ABOVE` are now polished.) The PUMA with axis 6 moved
    3e-10 m off the wrist centre: every branch, in C and in NumPy, within 1e-10 of the pose."""
    from optarm.ik.analytic.api import decomposed
    from optarm.ik.analytic.solutions import reference_solutions

    joints = [*PUMA[:5], ((3e-10, 0, 0), (0, 0, 0), (0, 0, 1))]
    robot = optarm.Robot.from_urdf(_urdf("near_puma", joints), ee_frame="tool", name="near")
    c, d = decomposed(robot, "tool")
    assert d.kind == "spherical wrist", str(d)
    rng = np.random.default_rng(9)
    for _ in range(6):
        q = _random_q(robot, rng)
        T = robot.fk(q)
        for sols in (ik.all_solutions(robot, T), reference_solutions(robot, T, c, d, 8, 0.0)):
            assert len(sols) and any(_same(x, q, 1e-6) for x in sols.q)
            assert max(np.abs(robot.fk(x) - T).max() for x in sols.q) < 1e-10


def test_a_pose_in_fortran_order_takes_the_cpython_call_with_the_same_branches():
    """(`Robot.fk` returns CasADi's column-major matrices: they went the ctypes way, 30 µs a
    call instead of 5.)"""
    from optarm.ik.analytic.api import _direct

    for name, free in (("ur5", None), ("panda", {"panda_joint7": 0.3})):
        robot = _robot(name)
        q = _random_q(robot, np.random.default_rng(2))
        if free:
            q[robot.joint_names.index("panda_joint7")] = 0.3
        T = robot.fk(q)
        assert T.flags["F_CONTIGUOUS"] and not T.flags["C_CONTIGUOUS"]
        fast = _direct(robot, T, None, free, 8, 0.0)
        same = ik.all_solutions(robot, np.ascontiguousarray(T), free=free)
        assert fast is not None and fast.status == same.status
        np.testing.assert_array_equal(fast.q, same.q)
        assert any(_same(x, q) for x in fast.q)


def test_a_held_joint_that_does_not_move_the_frame_keeps_its_value():
    """(The common path set it to 0: the joints that do not move the frame were counted among
    those that do. Found by review.)"""
    robot = _robot("panda")
    q = np.array([0.3, -0.5, 0.2, -1.8, 0.4, 1.5, 0.3])
    T = robot.fk(q, "panda_link6")
    for value in (1.0, 1, np.float64(1.0)):
        sols = ik.all_solutions(robot, T, frame="panda_link6", free={"panda_joint7": value})
        assert sols.status == "ok" and len(sols) and np.all(sols.q[:, 6] == 1.0), value


@pytest.mark.parametrize("name", ["puma", "abb"])
def test_a_wrist_at_or_near_its_singularity_is_never_ok_without_its_branch(name):
    """(Near q5 = 0 the wrist's subproblems lose digits; an exactness test at 1e-9 dropped the
    true branch with status "ok" on every pose at q5 = 1e-7. Found by review.) At q5 = 0,
    1e-9 and 1e-7: the configuration a pose came from is among the branches, or the result
    says "singular" (a sampled family); never "ok" without it, never "unreachable"."""
    from optarm.ik.analytic.api import decomposed

    robot = _robot(name)
    c, _ = decomposed(robot, robot.ee_frame)
    k5 = list(c.coordinates)[4]
    rng = np.random.default_rng(5)
    for q5 in (0.0, 1e-9, 1e-7):
        for _ in range(10):
            q = _random_q(robot, rng)
            q[k5] = q5
            sols = ik.all_solutions(robot, robot.fk(q))
            found = any(_same(x, q, 1e-4) for x in sols.q)
            assert sols.status == "singular" or (sols.status == "ok" and found), (q5, sols.status)
            assert all(np.abs(robot.fk(x) - robot.fk(q)).max() < 1e-8 for x in sols.q)


def test_links_named_like_the_joints_do_not_change_the_screws():
    """(The SO-100 of example-robot-data names the link after joint k like joint k + 1: the
    screws were read from the frames by name, took the link's, and the classified chain had no
    branch at all.) Here the link after joint k is named j(k + 2)."""
    links = ["base", *(f"j{k + 2}" for k in range(6))]
    robot = optarm.Robot.from_urdf(_urdf("puma_names", PUMA, links=links), ee_frame="tool")
    assert ik.decomposition(robot).kind == "spherical wrist"
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = _random_q(robot, rng)
        sols = ik.all_solutions(robot, robot.fk(q))
        assert any(_same(x, q) for x in sols.q), sols.status


def test_a_failed_build_of_ik_all_warns_and_numpy_answers(monkeypatch):
    from optarm.errors import CacheWarning, CompilerError
    from optarm.ik.analytic import export

    def broken(*args, **kwargs):
        raise CompilerError("cc: not today")

    monkeypatch.setattr(export, "cached_library", broken)
    robot = optarm.load_robot("ur5")   # (a fresh one: nothing of it built yet)
    T = robot.fk(np.array([0.4, -1.0, 1.2, -0.8, 1.1, 0.2]))
    with pytest.warns(CacheWarning, match="ik_all C of 'ur5'.*not today.*NumPy"):
        sols = ik.all_solutions(robot, T)
    assert sols.status == "ok" and len(sols) == 8


def _random_arm(kind: str, rng: np.random.Generator) -> list:
    """(origin, rpy, axis) per joint of a random arm whose axes fall in `kind` at q = 0.

    The joint frames keep the world's orientation at q = 0 (rpy 0), so each axis is its world
    axis and each origin the step from the joint before; "rev-" kinds are the arm of the
    class read from the tool back (its joints in reverse order).
    """
    base = kind.removeprefix("rev-")
    w = [_unit(rng.normal(size=3)) for _ in range(6)]
    p = [rng.uniform(-0.35, 0.35, 3) + [0.0, 0.0, 0.3 * k] for k in range(6)]
    if base.startswith("wrist"):
        centre = p[4]
        for k in (3, 4, 5):
            p[k] = centre + rng.uniform(-0.2, 0.2) * w[k]
        if base == "wrist12":   # axes 1 and 2 meet
            p[1] = p[0] + rng.uniform(-0.2, 0.2) * w[0]
        elif base == "wrist23":   # axes 2 and 3 parallel
            w[2] = w[1] * rng.choice([-1.0, 1.0])
        elif base == "wrist23m":   # axes 2 and 3 meet
            p[2] = p[1] + rng.uniform(-0.2, 0.2) * w[1]
        elif base == "wrist12p":   # axes 1 and 2 parallel
            w[1] = w[0] * rng.choice([-1.0, 1.0])
        # ("wrist5": axes 1 to 3 general)
    elif base == "parallel123":   # three parallel axes 1, 2, 3; 5 and 6 meeting
        w[1], w[2] = w[0] * rng.choice([-1.0, 1.0]), w[0].copy()
        p[5] = p[4] + rng.uniform(-0.2, 0.2) * w[4]
    else:   # three parallel axes 2, 3, 4; 5 and 6 meeting ("parallel") or not ("parallel6")
        w[2], w[3] = w[1] * rng.choice([-1.0, 1.0]), w[1].copy()
        if base == "parallel":
            p[5] = p[4] + rng.uniform(-0.2, 0.2) * w[4]
    if kind.startswith("rev-"):
        w, p = w[::-1], p[::-1]
    steps = [p[0], *(p[k] - p[k - 1] for k in range(1, 6))]
    return [(tuple(s), (0, 0, 0), tuple(a)) for s, a in zip(steps, w, strict=True)]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


_KINDS = {   # kind: (seed, how its position is solved)
    "wrist12": (60, "axes 1 and 2 meet"), "wrist23": (61, "axes 2 and 3 parallel"),
    "parallel": (62, "axes 5 and 6 meet"), "rev-wrist12": (63, "axes 5 and 6 meet"),
    "rev-wrist23": (64, "axes 4 and 5 parallel"), "rev-parallel": (65, "axes 1 and 2 meet"),
    "wrist23m": (70, "axes 2 and 3 meet"), "wrist12p": (71, "axes 1 and 2 parallel"),
    "rev-wrist23m": (72, "axes 4 and 5 meet"), "rev-wrist12p": (73, "axes 5 and 6 parallel"),
    "parallel6": (74, "axes 1 and 5 by subproblem 6"),
    "rev-parallel6": (75, "axes 2 and 6 by subproblem 6"),
    "wrist5": (76, "axes 1 to 3 by subproblem 5"),
    "rev-wrist5": (77, "axes 4 to 6 by subproblem 5"),
    "parallel123": (78, "axes 5 and 6 meet"), "rev-parallel123": (79, "axes 1 and 2 meet")}


def _random_robot(kind: str, with_rng: bool = False):
    """The seeded random arm of a class kind (`_KINDS`), and the generator after it."""
    rng = np.random.default_rng(_KINDS[kind][0])
    robot = optarm.Robot.from_urdf(_urdf(kind, _random_arm(kind, rng)), ee_frame="tool",
                                   name=kind)
    return (robot, rng) if with_rng else robot


@pytest.mark.parametrize("kind", list(_KINDS))
def test_random_arms_of_every_class_give_every_branch_in_c_as_in_numpy(kind):
    """Seeded random geometries of each class (axes in any direction, offsets along them):
    the class is found, every branch reaches the pose by Pinocchio, the true configuration is
    among them, and the C gives the NumPy reference's set."""
    from optarm.ik.analytic.api import decomposed
    from optarm.ik.analytic.solutions import reference_solutions

    robot, rng = _random_robot(kind, with_rng=True)   # (one arm each: every one builds its C)
    position = _KINDS[kind][1]
    c, d = decomposed(robot, "tool")
    assert d.kind is not None, (kind, str(d))
    assert d.reversed == kind.startswith("rev-") and d.position == position, str(d)
    for _ in range(12):
        q_true = _random_q(robot, rng)
        T = _pin_pose(robot, q_true, "tool")
        ours = ik.all_solutions(robot, T)   # (the C)
        ref = reference_solutions(robot, T, c, d, 8, 0.0)
        assert ours.status == ref.status and len(ours) == len(ref), kind
        for x in ref.q:
            assert any(_same(x, y, 1e-8) for y in ours.q), kind
        for x in ours.q:
            assert np.abs(_pin_pose(robot, x, "tool") - T).max() < 1e-8
        assert any(_same(x, q_true, 1e-6) for x in ours.q), (kind, ours.status)
