"""Every IK task's error and Jacobian against Pinocchio and finite differences.

Each task builds CasADi rows e(q; target) and ∂e/∂q; here they are evaluated at seeded random
states of the UR5, the Panda and the odd test tree and compared with what Pinocchio computes
from its own placements (frame placements, `actInv`, `log3` and `Jlog3`, `centerOfMass` and
`jacobianCenterOfMass`), and with central differences of the error itself.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot, pin_frame_id, random_q

import optarm
from optarm import ik
from optarm.ik.tasks import symbolic_robot

ROBOTS = ["ur5", "panda", "odd"]
STATES = 20
TOL = 1e-9          # against Pinocchio
TOL_FD = 1e-9       # against Richardson's central differences (h 1e-4: error ~1e-11)


def _frames(robot) -> tuple[str, str]:
    """Two frames of the robot: the ee frame and one on another branch or lower link."""
    other = {"ur5": "forearm_link", "panda": "panda_link4", "odd": "side"}[robot.name]
    return robot.ee_frame, other


def _evaluate(robot, task):
    """(e(q), J(q)) of a task as a function of q (its target fixed)."""
    model = symbolic_robot(robot)
    target = ca.DM(task.target) if task.target.ndim == 2 else ca.DM(task.target.reshape(-1, 1))
    e = ca.vec(task.error(model, target))
    J = task.jacobian(model, target, e)
    f = ca.Function("f", [robot.symbolic.q], [e, ca.densify(J)])
    return lambda q: tuple(np.array(v) for v in f(q))


def _placement(robot, q, frame):
    model = robot.pinocchio_model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.pinocchio_configuration(q))
    pin.computeJointJacobians(model, data, robot.pinocchio_configuration(q))
    fid = pin_frame_id(robot, frame)
    M = data.oMf[fid]
    J_world = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    J_local = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
    return M, J_world, J_local


def _finite_differences(f, q, h=1e-4):
    """Central differences, Richardson-extrapolated: (4 D(h/2) − D(h)) / 3, error O(h⁴)."""
    def central(step):
        columns = []
        for k in range(len(q)):
            dq = np.zeros(len(q))
            dq[k] = step
            columns.append((f(q + dq)[0] - f(q - dq)[0]).ravel() / (2 * step))
        return np.column_stack(columns)
    return (4 * central(h / 2) - central(h)) / 3


def _random_pose(rng):
    T = np.eye(4)
    T[:3, :3] = pin.exp3(rng.normal(size=3))
    T[:3, 3] = rng.uniform(-0.5, 0.5, 3)
    return T


def _states(robot, seed):
    rng = np.random.default_rng(seed)
    return rng, random_q(robot, rng, STATES)


@pytest.mark.parametrize("name", ROBOTS)
def test_position_orientation_pose_against_pinocchio(name):
    robot = cached_robot(name)
    rng, qs = _states(robot, 1)
    for frame in _frames(robot):
        T_d = _random_pose(rng)
        tasks = {"position": ik.Position(T_d[:3, 3], frame), "orientation":
                 ik.Orientation(T_d[:3, :3], frame), "pose": ik.Pose(T_d, frame)}
        f = {k: _evaluate(robot, t) for k, t in tasks.items()}
        M_d = pin.SE3(T_d[:3, :3], T_d[:3, 3])
        for q in qs:
            M, J_world, J_local = _placement(robot, q, frame)
            relative = M_d.actInv(M)   # the placement in the target's frame
            Jlog = pin.Jlog3(relative.rotation)
            e, J = f["position"](q)
            assert np.abs(e.ravel() - (M.translation - T_d[:3, 3])).max() < TOL
            assert np.abs(J - J_world[:3]).max() < TOL
            e, J = f["orientation"](q)
            assert np.abs(e.ravel() - pin.log3(relative.rotation)).max() < TOL
            assert np.abs(J - Jlog @ J_local[3:]).max() < 1e-8
            e, J = f["pose"](q)
            assert np.abs(e.ravel() - np.r_[relative.translation,
                                            pin.log3(relative.rotation)]).max() < TOL
            reference = np.vstack([T_d[:3, :3].T @ J_world[:3], Jlog @ J_local[3:]])
            assert np.abs(J - reference).max() < 1e-8
            assert np.abs(J - _finite_differences(f["pose"], q)).max() < TOL_FD


@pytest.mark.parametrize("name", ROBOTS)
def test_relative_pose_from_two_pinocchio_placements(name):
    robot = cached_robot(name)
    rng, qs = _states(robot, 2)
    frame, reference_frame = _frames(robot)
    T_d = _random_pose(rng)
    f = _evaluate(robot, ik.RelativePose(T_d, frame, reference_frame))
    M_d = pin.SE3(T_d[:3, :3], T_d[:3, 3])
    for q in qs:
        M, _, _ = _placement(robot, q, frame)
        M_ref, _, _ = _placement(robot, q, reference_frame)
        relative = M_d.actInv(M_ref.actInv(M))
        e, J = f(q)
        assert np.abs(e.ravel() - np.r_[relative.translation,
                                        pin.log3(relative.rotation)]).max() < TOL
        assert np.abs(J - _finite_differences(f, q)).max() < TOL_FD


@pytest.mark.parametrize("name", ROBOTS)
def test_position_roll_is_the_labs_task(name):
    robot = cached_robot(name)
    rng, qs = _states(robot, 3)
    target = np.r_[rng.uniform(-0.5, 0.5, 3), 0.4]
    f = _evaluate(robot, ik.PositionRoll(target))
    for q in qs:
        M, J_world, _ = _placement(robot, q, robot.ee_frame)
        roll = optarm.rpy_from_matrix(M.rotation)[0]
        e, J = f(q)
        assert np.abs(e.ravel()[:3] - (M.translation - target[:3])).max() < TOL
        assert abs(optarm.wrap_angles(e.ravel()[3] - (roll - target[3]))) < TOL
        assert np.abs(J[:3] - J_world[:3]).max() < TOL
        assert np.abs(J - _finite_differences(f, q)).max() < TOL_FD


@pytest.mark.parametrize("name", ROBOTS)
def test_axis_and_look_at_angles_from_the_placement(name):
    robot = cached_robot(name)
    rng, qs = _states(robot, 4)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    direction = rng.normal(size=3)
    point = rng.uniform(-1, 1, 3)
    frame = robot.ee_frame
    along = _evaluate(robot, ik.Axis(frame, axis, 2.0 * direction))   # any length
    look = _evaluate(robot, ik.LookAt(frame, point, axis))
    unit = direction / np.linalg.norm(direction)
    for q in qs:
        M, _, _ = _placement(robot, q, frame)
        world_axis = M.rotation @ axis
        sight = (point - M.translation) / np.linalg.norm(point - M.translation)
        e, J = along(q)
        assert abs(e.item() - np.arccos(np.clip(world_axis @ unit, -1, 1))) < 1e-8
        assert np.abs(J - _finite_differences(along, q)).max() < TOL_FD
        e, J = look(q)
        assert abs(e.item() - np.arccos(np.clip(world_axis @ sight, -1, 1))) < 1e-8
        assert np.abs(J - _finite_differences(look, q)).max() < TOL_FD


def test_an_aligned_axis_has_a_zero_error_and_a_finite_jacobian():
    robot = cached_robot("ur5")
    q = np.array([0.3, -1.0, 1.2, 0.1, 0.4, -0.2])
    R = robot.fk(q)[:3, :3]
    e, J = _evaluate(robot, ik.Axis(None, [0, 0, 1], R[:, 2]))(q)
    assert abs(e.item()) < 1e-11 and np.isfinite(J).all()


@pytest.mark.parametrize("name", ROBOTS)
def test_com_and_its_jacobian_against_pinocchio(name):
    robot = cached_robot(name)
    rng, qs = _states(robot, 5)
    target = rng.uniform(-0.2, 0.2, 3)
    f = _evaluate(robot, ik.Com(target))
    model = robot.pinocchio_model
    data = model.createData()
    for q in qs:
        configuration = robot.pinocchio_configuration(q)
        com = pin.centerOfMass(model, data, configuration)
        J_com = pin.jacobianCenterOfMass(model, data, configuration)
        e, J = f(q)
        assert np.abs(e.ravel() - (com - target)).max() < TOL
        assert np.abs(J - J_com).max() < TOL


@pytest.mark.parametrize("name", ROBOTS)
def test_posture_and_joint_centering(name):
    robot = cached_robot(name)
    rng, qs = _states(robot, 6)
    q_p = random_q(robot, rng)
    posture = _evaluate(robot, ik.Posture(q_p))
    some = robot.joint_names[1:3]
    partial = _evaluate(robot, ik.Posture(q_p[1:3], joints=some))
    centering = _evaluate(robot, ik.JointCentering())
    finite = np.isfinite(robot.lower) & np.isfinite(robot.upper)
    lo, hi = robot.lower[finite], robot.upper[finite]
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    for q in qs:
        e, J = posture(q)
        assert np.array_equal(e.ravel(), q - q_p) and np.array_equal(J, np.eye(robot.nq))
        e, J = partial(q)
        assert np.array_equal(e.ravel(), q[1:3] - q_p[1:3])
        e, J = centering(q)
        assert np.abs(e.ravel() - (q[finite] - mid) / half).max() < 1e-15
        assert np.abs(J - np.eye(robot.nq)[finite] / half[:, None]).max() < 1e-15


def test_targets_are_checked_by_name():
    cases = [
        (lambda: ik.Position([1, 2]), r"'p' argument of ik.Position must have shape \(3,\)"),
        (lambda: ik.Orientation(np.diag([1, 1, -1.0])), "'R' argument of ik.Orientation"),
        (lambda: ik.Pose(np.diag([1, 1, 2, 1.0])), "rotation matrix"),
        (lambda: ik.Pose(np.r_[np.eye(4)[:3], [[1, 1, 1, 5]]]), "bottom row"),
        (lambda: ik.Axis("tool0", [0, 0, 0], [0, 0, 1]), "'axis' argument of ik.Axis must not"),
        (lambda: ik.Axis("tool0", [0, 0, 1], [0, 0, 0]), "'direction' argument of ik.Axis"),
        (lambda: ik.LookAt("tool0", [np.nan, 0, 0]), "'point' argument of ik.LookAt"),
        (lambda: ik.Com([0, 0]), r"'p' argument of ik.Com must have shape \(3,\)"),
        (lambda: ik.Pose(np.eye(4), weight=[1, 2]), "'weight' argument of ik.Pose must be one "
                                                    "number or 6"),
        (lambda: ik.Pose(np.eye(4), weight=-1), "'weight' argument of ik.Pose"),
        (lambda: ik.Position([0, 0, 0], tolerance=np.nan), "'tolerance' argument of ik.Position"),
        (lambda: ik.Position([0, 0, 0], frame=3), "'frame' of ik.Position must be a frame name"),
        (lambda: ik.Posture([0, 0], joints="a"), "'joints' of ik.Posture must be a non-empty"),
        (lambda: ik.RelativePose(np.eye(4), "a", 5), "'relative_to' frame of ik.RelativePose"),
    ]
    for make, message in cases:
        with pytest.raises(optarm.InputError, match=message):
            make()
    task = ik.Position([0, 0, 0], tolerance=[0, 0, np.inf])   # inf frees a row
    assert task.tolerance.tolist() == [0, 0, np.inf]
    with pytest.raises(ValueError):
        task.target[0] = 1.0   # read-only: assign a new target instead
    task.target = [1, 2, 3]
    assert task.target.tolist() == [1, 2, 3]


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_angle_tasks_give_the_least_squares_the_rotation_vector_of_their_angle(name):
    """Axis and LookAt: a residual vector of length their angle, smooth where it is zero."""
    robot = cached_robot(name)
    rng, qs = _states(robot, 8)
    model = symbolic_robot(robot)
    for task in (ik.Axis(None, [0, 0, 1], rng.normal(size=3)),
                 ik.LookAt(None, rng.uniform(-1, 1, 3))):
        target = ca.DM(task.target)
        e = task.error(model, target)
        v = task.residual(model, target, e)
        f = ca.Function("f", [robot.symbolic.q], [e, v, ca.jacobian(v, robot.symbolic.q)])
        for q in qs:
            angle, vector, J = (np.array(x) for x in f(q))
            assert abs(np.linalg.norm(vector) - angle.item()) < 1e-11   # ANGLE_EPSILON
            assert np.isfinite(J).all()


def test_a_look_at_task_with_a_posture_converges_on_every_method():
    """A cone-shaped residual (an angle) zig-zags under least squares once a posture pulls;
    its rotation vector does not: every method converges, to the same point."""
    robot = cached_robot("panda")
    q_true = np.array([0.2, -0.4, 0.3, -2.0, 0.1, 1.8, 0.5])
    T = robot.fk(q_true)
    tasks = [ik.Position(T[:3, 3]), ik.LookAt(None, T[:3, 3] + 0.4 * T[:3, 2]),
             ik.Posture(np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8]), 1e-3)]
    guess = tasks[2].target
    results = [ik.solve(robot, tasks, guess, method, **options) for method, options in
               (("qp", {"restarts": 0}), ("nlp", {"restarts": 0}),
                ("gauss-newton", {"line_search": True}))]
    assert all(r.converged and r.iterations <= 20 for r in results)
    spread = max(np.abs(r.q - results[1].q).max() for r in results)
    assert spread < 2e-5   # (measured 5.5e-6: each method stops at its own tolerance)


def _every_built_in_task(robot):
    T = robot.fk(robot.mid_limits)
    return [ik.Position(T[:3, 3]), ik.Orientation(T[:3, :3]), ik.Pose(T),
            ik.PositionRoll([*T[:3, 3], 0.1]), ik.RelativePose(np.eye(4), frame=robot.ee_frame,
                                                               relative_to="base_link"),
            ik.Axis(None, [0, 0, 1], [0, 0, -1]), ik.LookAt(None, [0.5, 0, 0]),
            ik.Com([0, 0, 0.3]), ik.Posture(robot.mid_limits),
            ik.JointCentering(joints=[robot.joint_names[0]], secondary=True)]


def test_built_in_tasks_set_only_their_declared_attributes():
    from optarm.ik.tasks.base import _STRUCTURE  # the registry under test
    from optarm.ik.tasks.numbers import NUMBERS

    for task in _every_built_in_task(cached_robot("ur5")):
        undeclared = set(vars(task)) - set(_STRUCTURE[type(task)]) - NUMBERS
        assert not undeclared, (type(task).__name__, undeclared)
        assert NUMBERS <= set(vars(task))   # (the fingerprint counts on every one of them)


def test_an_attribute_set_on_a_task_from_outside_is_part_of_its_structure():
    robot = cached_robot("ur5")
    plain = ik.Posture(robot.mid_limits)
    marked = ik.Posture(robot.mid_limits)
    marked.goal = True   # not a constructor argument: the fingerprint still sees it
    assert plain.fingerprint() != marked.fingerprint()
    assert plain.fingerprint() == ik.Posture(robot.mid_limits + 0.1).fingerprint()


def test_task_names_never_give_two_fields_one_name():
    from optarm.ik.problem import lower

    robot = cached_robot("ur5")
    p = robot.fk(robot.mid_limits)[:3, 3]
    problem = lower(robot, (ik.Position(p), ik.Position(p),
                            ik.Position(p, name="ee_link_position_2")))
    names = [f.name for f in problem.layout.fields]
    assert len(names) == len(set(names)) and "ee_link_position_2" in names
    with pytest.raises(optarm.InputError, match="a_weight"):
        lower(robot, (ik.Position(p, name="a"), ik.Position(p, name="a_weight")))


def test_the_rotation_residual_has_the_angle_next_to_opposite_directions():
    from optarm.ik.tasks.directions import rotation_between

    u, d = ca.SX.sym("u", 3), ca.SX.sym("d", 3)
    f = ca.Function("f", [u, d], [rotation_between(u, d)])
    for tilt in (1e-8, 1e-6, 1e-3, 0.1):
        v = np.array([tilt, 0.0, -1.0]) / np.hypot(tilt, 1.0)
        angle = np.pi - np.arctan(tilt)   # (arccos of v_z is inexact next to -1)
        assert abs(np.linalg.norm(np.array(f([0, 0, 1], v)).ravel()) - angle) < 1e-9
