"""Gauss-Newton IK: the lab's behaviours as assertions, random targets, error paths."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot, random_q

import optarm
from optarm import ik

TARGET = [-0.5, -0.2, 0.5, np.pi / 3]
OUTSIDE = [-1.0, -0.2, 0.5, np.pi / 3]
ELBOW_UP = [0.5, -1.5, 1.0, -np.pi]
ELBOW_DOWN = [-0.5, 1.0, -0.8, -np.pi]
BAD_GUESS = [-5.0, 5.0, -0.8, -np.pi]
Q0 = [np.pi, -np.pi / 8, -np.pi / 6, 0.0]


def _solve(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        return ik.solve(*args, **kwargs)


def _task_value(robot, q):
    T = robot.fk(q)
    return np.concatenate([T[:3, 3], [optarm.rpy_from_matrix(T[:3, :3])[0]]])


def test_line_search_converges_in_about_ten_and_faster_than_constant_step():
    robot = cached_robot("ur4")
    task = ik.PositionRoll(TARGET)
    plain = ik.solve(robot, task, ELBOW_UP)
    searched = ik.solve(robot, task, ELBOW_UP, line_search=True)
    assert plain.converged and searched.converged
    assert 8 <= searched.iterations <= 12
    assert searched.iterations < plain.iterations


@pytest.mark.parametrize("guess", [ELBOW_UP, ELBOW_DOWN, BAD_GUESS, Q0])
@pytest.mark.parametrize("line_search", [False, True])
def test_sanity_check_fk_of_solution_meets_the_task(guess, line_search):
    robot = cached_robot("ur4")
    res = ik.solve(robot, ik.PositionRoll(TARGET), guess, line_search=line_search)
    assert res.converged and res.status == "converged"
    x = _task_value(robot, res.q)
    assert np.abs(x[:3] - TARGET[:3]).max() < 1e-5
    assert abs(optarm.wrap_angles(x[3] - TARGET[3])) < 1e-5
    assert res.error == res.errors[-1] and len(res.errors) == res.iterations + 1


def test_the_guess_selects_elbow_up_or_down():
    robot = cached_robot("ur4")
    task = ik.PositionRoll(TARGET)
    up = ik.solve(robot, task, Q0, line_search=True, wrap=True)
    down = ik.solve(robot, task, ELBOW_DOWN, line_search=True, wrap=True)
    assert up.converged and down.converged
    assert np.abs(optarm.wrap_angles(up.q - down.q)).max() > 0.5  # two different solutions


def test_wrapping_keeps_angles_in_range():
    robot = cached_robot("ur4")
    raw = ik.solve(robot, ik.PositionRoll(TARGET), ELBOW_UP)
    wrapped = ik.solve(robot, ik.PositionRoll(TARGET), ELBOW_UP, wrap=True)
    assert np.abs(raw.q).max() > 2 * np.pi  # the lab's "very large" joint values
    assert (wrapped.q >= -np.pi).all() and (wrapped.q < np.pi).all()
    assert np.abs(robot.fk(raw.q) - robot.fk(wrapped.q)).max() < 1e-9


def test_wrap_leaves_prismatic_joints_alone():
    robot = cached_robot("odd")
    q = np.array([4.0, 4.0, 0.3, 4.0, 1.0])  # slide (prismatic) is index 2
    wrapped = ik.wrap_joints(robot, q)
    assert wrapped[2] == 0.3 and abs(wrapped[0] - (4.0 - 2 * np.pi)) < 1e-12


def test_max_iter_3_4_5_give_decreasing_errors():
    robot = cached_robot("ur4")
    errors = [_solve(robot, ik.PositionRoll(TARGET), Q0, line_search=True, max_iter=n).error
              for n in (3, 4, 5)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[1] < 1e-3  # "very close to the target already after 4 iterations"


def test_errors_decrease_monotonically_with_line_search():
    robot = cached_robot("ur4")
    res = ik.solve(robot, ik.PositionRoll(TARGET), BAD_GUESS, line_search=True)
    assert (np.diff(res.errors) < 0).all()


def test_outside_workspace_never_converges_without_line_search():
    robot = cached_robot("ur4")
    with pytest.warns(ik.IKWarning, match="status 'max_iter'"):
        res = ik.solve(robot, ik.PositionRoll(OUTSIDE), Q0)
    assert not res.converged and res.status == "max_iter" and res.iterations == 200


def test_outside_workspace_with_damping_stops_on_the_gradient_at_the_least_error():
    robot = cached_robot("ur4")
    searched = _solve(robot, ik.PositionRoll(OUTSIDE), Q0, line_search=True)
    damped = _solve(robot, ik.PositionRoll(OUTSIDE), Q0, line_search=True, damping=0.01)
    assert searched.status == "max_iter"
    assert damped.status == "local_minimum" and damped.iterations < 200
    assert damped.gradients[-1] < 1e-6
    assert damped.error <= searched.error + 1e-6
    # The least error: the closest reachable point. Random restarts find nothing better.
    rng = np.random.default_rng(0)
    others = [_solve(robot, ik.PositionRoll(OUTSIDE), g, line_search=True, damping=0.01).error
              for g in random_q(robot, rng, 10)]
    assert damped.error <= min(others) + 1e-6


def test_posture_solution_does_not_depend_on_small_changes_of_the_guess():
    robot = cached_robot("ur5")
    q_p = np.array([0.0, -np.pi / 2, np.pi / 2, 0.0, 0.0, 0.0])
    posture = ik.Posture(q_p, weight=0.01)
    rng = np.random.default_rng(3)
    sols = [ik.solve(robot, ik.Position([0.5, -0.2, 0.5]), q_p + rng.uniform(-0.1, 0.1, 6),
                     line_search=True, posture=posture, tol=1e-9, error_tol=1e-3).q
            for _ in range(5)]
    spread = max(np.abs(s - sols[0]).max() for s in sols)
    assert spread < 1e-4
    assert np.abs(robot.fk(sols[0])[:3, 3] - [0.5, -0.2, 0.5]).max() < 1e-3


def test_posture_step_is_the_labs_formula():
    """One step equals −(JᵀJ + w²I)⁻¹(Jᵀe_x + w²e_q) computed by hand (damping 0)."""
    robot = cached_robot("ur5")
    q = np.array([0.1, -1.2, 1.4, 0.2, 0.3, -0.1])
    q_p = np.array([0.0, -1.0, 1.0, 0.0, 0.0, 0.0])
    w, p_d = 0.3, np.array([0.5, -0.2, 0.5])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one = ik.solve(robot, ik.Position(p_d), q, posture=ik.Posture(q_p, w), damping=0.0,
                       max_iter=1)
    J = robot.jacobian(q)[:3]
    e_x = robot.fk(q)[:3, 3] - p_d
    dq = -np.linalg.solve(J.T @ J + w**2 * np.eye(6), J.T @ e_x + w**2 * (q - q_p))
    assert np.abs(one.q - (q + dq)).max() < 1e-12
    assert abs(one.gradients[0] - np.linalg.norm(J.T @ e_x + w**2 * (q - q_p))) < 1e-12


@pytest.mark.parametrize("name", ["ur4", "ur5", "panda"])
def test_random_reachable_targets_are_solved(name):
    robot = cached_robot(name)
    rng = np.random.default_rng(11)
    solved = 0
    n = 30
    for q_true in random_q(robot, rng, n):
        T = robot.fk(q_true)
        if robot.nq == 4:
            task = ik.PositionRoll(_task_value(robot, q_true))
        else:
            task = ik.Pose(T)
        res = _solve(robot, task, q_true + rng.uniform(-0.3, 0.3, robot.nq), line_search=True)
        if res.converged:
            solved += 1
            if robot.nq == 4:
                reached = _task_value(robot, res.q) - task.parameters()
                reached[3] = optarm.wrap_angles(reached[3])
                assert np.abs(reached).max() < 1e-5
            else:
                assert np.abs(robot.fk(res.q) - T).max() < 1e-5
    assert solved >= n - 1


def test_pose_task_from_far_guesses_converges_mostly():
    robot = cached_robot("ur5")
    rng = np.random.default_rng(12)
    ok = 0
    for q_true in random_q(robot, rng, 40):
        res = _solve(robot, ik.Pose(robot.fk(q_true)), robot.mid_limits, line_search=True)
        ok += res.converged
    assert ok >= 28  # one guess for every target; the benchmark measures the real rate


def test_log3_jacobian_matches_finite_differences():
    robot = cached_robot("ur5")
    rng = np.random.default_rng(13)
    T_d = robot.fk(random_q(robot, rng))
    task = ik.Pose(T_d)
    import casadi as ca

    from optarm.ik.kernels import step_function
    from optarm.ik.problem import lower
    from optarm.ik.tasks import symbolic_robot

    step = step_function(robot, lower(robot, (task,)))
    model = symbolic_robot(robot)

    def expressions(t):
        e = t.error(model, ca.DM(t.target))
        return e, t.jacobian(model, ca.DM(t.target), e)

    e, J = expressions(task)
    f = ca.Function("f", [robot.symbolic.q], [e, J])
    q0 = random_q(robot, rng)
    e0, J0 = (np.array(v) for v in f(q0))
    h = 1e-6
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = h
        fd = (np.array(f(q0 + dq)[0]) - np.array(f(q0 - dq)[0])).ravel() / (2 * h)
        assert np.abs(J0[:, k] - fd).max() < 1e-6
    assert step.name_in() == ["x", "p", "q_posture", "weight", "damping"]
    # At the target the error is exactly zero and its Jacobian finite (no NaN at identity).
    q_star = np.array([0.3, -1.0, 1.2, 0.1, 0.4, -0.2])
    task2 = ik.Pose(robot.fk(q_star))
    e2, J2 = expressions(task2)
    values = ca.Function("g", [robot.symbolic.q], [e2, J2])(q_star)
    assert np.abs(np.array(values[0])).max() < 1e-12 and np.isfinite(np.array(values[1])).all()


def test_step_function_is_built_once_per_robot_and_problem_structure():
    robot = cached_robot("ur4")
    from optarm.ik.kernels import step_function
    from optarm.ik.problem import lower

    a = step_function(robot, lower(robot, (ik.PositionRoll(TARGET),)))
    b = step_function(robot, lower(robot, (ik.PositionRoll(OUTSIDE),)))
    assert a is b   # new numbers, the same structure
    c = step_function(robot, lower(robot, (ik.PositionRoll(TARGET, frame="wrist_1_link"),)))
    assert c is not a


def test_result_is_frozen():
    robot = cached_robot("ur4")
    res = ik.solve(robot, ik.PositionRoll(TARGET), Q0)
    with pytest.raises(AttributeError):
        res.q = None


# -- error paths ----------------------------------------------------------------------------

def test_bad_inputs_have_clear_messages():
    robot = cached_robot("ur4")
    task = ik.PositionRoll(TARGET)
    cases = [
        (dict(q_init=[0, 0]), r"'q_init' argument of ik.solve must have shape \(4,\)"),
        (dict(damping=-1), r"The 'damping' option of ik.solve must be a float >= 0. Got -1."),
        (dict(tol=0), r"'tol' option of ik.solve must be a float > 0"),
        (dict(beta=1.5), r"'beta' option of ik.solve must be a float in \(0, 1\)"),
        (dict(max_iter=-3), r"'max_iter' option of ik.solve must be an integer in \[0, "),
        (dict(max_iter=2.5), r"'max_iter' option of ik.solve must be an integer"),
        (dict(posture="no"), r"'posture' option of ik.solve must be an ik.Posture"),
        (dict(posture=ik.Posture([0, 0, 0], 0.1)),
         r"'q_posture' argument of ik.Posture must have shape \(4,\) for ur4"),
        (dict(limits=(np.zeros(4), np.ones(4))), r"do not apply to method 'gauss-newton'"),
    ]
    for kwargs, message in cases:
        args = dict(q_init=Q0) | kwargs
        with pytest.raises(optarm.InputError, match=message):
            ik.solve(robot, task, **args)
    message = "Unknown IK method 'newton'. Available: 'gauss-newton'"
    with pytest.raises(optarm.SolverNotFound, match=message):
        ik.solve(robot, task, Q0, method="newton")
    with pytest.raises(optarm.InputError, match="must be an optarm.Robot"):
        ik.solve("ur4", task, Q0)
    with pytest.raises(optarm.InputError, match="'task' argument of ik.solve must hold ik tasks"):
        ik.solve(robot, [1, 2, 3], Q0)
    with pytest.raises(optarm.InputError, match="must be an ik task or a list of them"):
        ik.solve(robot, 5, Q0)
    with pytest.raises(optarm.FrameNotFound):
        ik.solve(robot, ik.Position([0, 0, 0], frame="hand"), Q0)


def test_bad_task_arguments():
    message = r"'p_and_roll' argument of ik.PositionRoll must have shape \(4,\)"
    with pytest.raises(optarm.InputError, match=message):
        ik.PositionRoll([1, 2, 3])
    with pytest.raises(optarm.InputError, match=r"'p' argument of ik.Position"):
        ik.Position([1, 2])
    with pytest.raises(optarm.InputError, match="rotation matrix"):
        ik.Pose(np.diag([1, 1, 2, 1.0]))
    message = "'weight' argument of ik.Posture must be one or one per error row of finite"
    with pytest.raises(optarm.InputError, match=message):
        ik.Posture([0, 0], weight=-1)


def test_compiled_and_interpreted_iterations_agree(monkeypatch):
    """The C solver and the Python reference (CasADi's virtual machine) reach the same q and
    status: the lab's Gauss-Newton is the same algorithm in both."""
    from optarm.compile import jit_enabled
    from optarm.ik.problem import lower
    from optarm.ik.solvers import native
    from optarm.ik.solvers.qp import c_solver

    task = ik.PositionRoll(TARGET)
    compiled_robot = optarm.load_robot("ur4")
    monkeypatch.setenv("OPTARM_JIT", "0")
    vm_robot = optarm.load_robot("ur4")
    vm = ik.solve(vm_robot, task, BAD_GUESS)
    assert not native.available_for(vm_robot)   # the reference answered
    monkeypatch.delenv("OPTARM_JIT")
    if not jit_enabled():
        pytest.fail("no C compiler: the compiled path cannot be tested here")
    comp = ik.solve(compiled_robot, task, BAD_GUESS)
    assert c_solver(compiled_robot, lower(compiled_robot, (task,)),
                    wait=False) is not None   # the solve ran in C
    assert comp.iterations == vm.iterations
    assert np.abs(comp.q - vm.q).max() < 1e-9
    assert np.abs(comp.errors - vm.errors).max() < 1e-9


def _turned_by_pi(robot, rng):
    """A start q0 and a reachable target pose turned by π from its pose (the last joint's half
    turn: a rotation of the tool by exactly π, in floating point)."""
    while True:
        q0 = random_q(robot, rng)
        q_goal = q0.copy()
        q_goal[-1] += np.pi if q0[-1] + np.pi <= robot.upper[-1] else -np.pi
        if robot.lower[-1] <= q_goal[-1] <= robot.upper[-1]:
            return q0, robot.fk(q_goal)


def _angle(R_a, R_b) -> float:
    return float(np.linalg.norm(pin.log3(R_a.T @ R_b)))


@pytest.mark.parametrize("name", ["ur5", "panda"])
@pytest.mark.parametrize("method", ["gauss-newton", "qp", "nlp"])
def test_a_rotation_by_pi_is_a_rotation_not_none(name, method):
    """A pose or orientation target turned π from the start is far, not reached at iteration 0
    (log3 near π); the result reaches it, Pinocchio says so."""
    robot = cached_robot(name)
    rng = np.random.default_rng(31)
    for _ in range(3):
        q0, T = _turned_by_pi(robot, rng)
        assert abs(_angle(robot.fk(q0)[:3, :3], T[:3, :3]) - np.pi) < 1e-9
        options = {} if method == "nlp" else {"line_search": True}
        res = _solve(robot, ik.Pose(T), q0, method=method, **options)
        assert res.iterations > 0
        assert res.converged, res.status
        assert _angle(robot.fk(res.q)[:3, :3], T[:3, :3]) < 1e-5
        assert np.abs(robot.fk(res.q)[:3, 3] - T[:3, 3]).max() < 1e-5
    for axis in np.eye(3):   # "tool pointing down" from up: π about each tool axis
        q0 = random_q(robot, rng)
        R = robot.fk(q0)[:3, :3] @ pin.exp3(np.pi * axis)
        res = _solve(robot, ik.Orientation(R), q0, method=method, **options)
        assert res.converged and _angle(robot.fk(res.q)[:3, :3], R) < 1e-5


def test_a_rotation_by_pi_on_the_python_path_the_tick_and_a_trajectory(monkeypatch):
    from optarm import trajectory

    rng = np.random.default_rng(32)
    robot = cached_robot("ur5")
    q0, T = _turned_by_pi(robot, rng)
    monkeypatch.setenv("OPTARM_JIT", "0")   # the interpreted path of "qp"
    interpreted = optarm.load_robot("ur5")
    res = _solve(interpreted, ik.Pose(T), q0, method="qp")
    assert res.converged and _angle(robot.fk(res.q)[:3, :3], T[:3, :3]) < 1e-5
    monkeypatch.delenv("OPTARM_JIT")
    controller = ik.VelocityController(robot, ik.Pose(T), 1e-3, gains=0.05)
    first = controller.step(q0)
    assert np.abs(first).max() > 1e-3   # it moves, and says how far it is
    assert abs(controller.info.error - np.pi) < 0.01
    log = ik.servo(controller, q0, 4.0)
    assert _angle(robot.fk(log.q[-1])[:3, :3], T[:3, :3]) < 1e-4
    plan = trajectory.Optimizer(robot, 20, "jerk").solve(q0, ik.Pose(T), 3.0)
    assert plan.converged
    end = robot.fk(plan.q[-1])
    assert _angle(end[:3, :3], T[:3, :3]) < 1e-5 and np.abs(end[:3, 3] - T[:3, 3]).max() < 1e-5


def test_a_rotation_by_pi_in_the_exported_c(tmp_path):
    from optarm import codegen

    robot = cached_robot("ur5")
    lib = codegen.compile(robot, ("ik_pose",), directory=tmp_path, prefix="pi")
    rng = np.random.default_rng(33)
    for k in range(3):
        q0, T = _turned_by_pi(robot, rng)
        out = lib.ik_pose(T, q0, seed=k)
        assert out.status == "converged" and out.iterations > 0
        assert _angle(robot.fk(out.q)[:3, :3], T[:3, :3]) < 1e-5
