"""Composed IK problems: several tasks, weights, tolerances, constraints, user tasks, active
joints — on every method, in C, in batches and exported."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest
from conftest import cached_robot, random_q, writable_symbols

import optarm
from optarm import codegen, ik
from optarm.ik.problem import CONSTRAINT_TOLERANCE, lower
from optarm.ik.solvers.qp import c_solver
from optarm.study.judge import pose_errors


def _quiet(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        return ik.solve(*args, **kwargs)


class Coordinate(ik.Task):
    """A user task: one world coordinate of a frame, e = p_axis(q) − target (no class attribute)."""

    def __init__(self, target, axis, frame=None):
        self.axis = axis   # part of the structure: two axes are two problems
        super().__init__(target, frame=frame)

    def error(self, model, target):
        _, p = model.placement(self.frame)
        return p[self.axis] - target


class Reach(ik.Task):
    """Another user task, with its own Jacobian: e = p(q) − target."""

    def error(self, model, target):
        _, p = model.placement(self.frame)
        return p - target

    def jacobian(self, model, target, error):
        return model.jacobian(self.frame)[0:3, :]


METHODS = [("gauss-newton", {}), ("qp", {}), ("qp", {"solver": "proxqp"}), ("nlp", {})]


@pytest.mark.parametrize("method, options", METHODS)
def test_user_tasks_are_solved_on_every_method_and_never_share_a_solver(method, options):
    robot = cached_robot("ur5")
    q_true = np.array([0.3, -1.1, 1.3, -0.4, 0.9, 0.2])
    p = robot.fk(q_true)[:3, 3]
    guess = q_true + 0.2
    x = _quiet(robot, Coordinate(p[0], axis=0), guess, method, **options)
    y = _quiet(robot, Coordinate(p[1] - 0.05, axis=1), guess, method, **options)
    both = _quiet(robot, [Reach(p), Coordinate(p[2], axis=2)], guess, method, **options)
    assert x.converged and abs(robot.fk(x.q)[0, 3] - p[0]) < 1e-5
    assert y.converged and abs(robot.fk(y.q)[1, 3] - (p[1] - 0.05)) < 1e-5   # its own task
    assert both.converged and np.abs(robot.fk(both.q)[:3, 3] - p).max() < 1e-5
    first, second = lower(robot, (Coordinate(0.0, axis=0),)), lower(robot, (Coordinate(0.0, 1),))
    assert first.digest != second.digest and first is not second
    assert lower(robot, (Coordinate(0.5, axis=0),)) is first   # new numbers, the same problem


def test_user_tasks_run_in_c_in_batches_and_exported(tmp_path):
    robot = cached_robot("ur5")
    rng = np.random.default_rng(1)
    qs = random_q(robot, rng, 40)
    ps = robot.batch("fk", qs)[:, :3, 3]
    problems = [[Reach(p), Coordinate(p[2], axis=2)] for p in ps]
    c_solver(robot, lower(robot, problems[0]), wait=True)
    batch = ik.solve_batch(robot, problems, robot.mid_limits, seeds=np.arange(40))
    assert batch.converged.mean() >= 0.95
    reached = robot.batch("fk", batch.q)[:, :3, 3]
    assert np.abs(reached - ps)[batch.converged].max() < 1e-5
    lib = codegen.compile(robot, ik.Problem(problems[0]), directory=tmp_path, prefix="user")
    for k in range(0, 40, 7):
        ours = _quiet(robot, problems[k], robot.mid_limits, method="qp", seed=k)
        exported = lib.solve(robot.mid_limits, problems[k], seed=k)
        assert (exported.status, exported.iterations) == (ours.status, ours.iterations)
        assert np.abs(exported.q - ours.q).max() <= 1e-12


def _cost(result: ik.IKResult, tasks) -> float:
    return 0.5 * sum(float(np.sum((t.row_numbers("weight", e.size) * e) ** 2))
                     for t, e in zip(tasks, result.task_errors, strict=True))


@pytest.mark.parametrize("with_constraint", [False, True])
def test_qp_and_nlp_reach_the_same_optimum(with_constraint):
    robot = cached_robot("panda")
    q_true = np.array([0.2, -0.4, 0.3, -2.0, 0.1, 1.8, 0.5])
    T = robot.fk(q_true)
    q_rest = robot.mid_limits
    tasks = [ik.Position(T[:3, 3]), ik.Posture(q_rest, weight=0.05)]
    constraints = [ik.Axis(None, [0, 0, 1], T[:3, 2], tolerance=0.02)] if with_constraint \
        else []
    guess = q_true + 0.1
    options = dict(tol=1e-10, max_iter=500, error_tol=0.05, restarts=0)   # a trade-off
    a = _quiet(robot, tasks, guess, "qp", constraints=constraints, **options)
    b = _quiet(robot, tasks, guess, "nlp", constraints=constraints, **options)
    assert a.converged and b.converged
    assert abs(_cost(a, tasks) - _cost(b, tasks)) < 1e-6
    for ea, eb in zip(a.task_errors, b.task_errors, strict=True):
        assert np.abs(ea - eb).max() < 1e-6
    if with_constraint:
        for r in (a, b):
            assert abs(r.constraint_errors[0][0]) <= 0.02 + CONSTRAINT_TOLERANCE


@pytest.mark.parametrize("method, options", [("qp", {}), ("qp", {"solver": "proxqp"}),
                                             ("nlp", {})])
def test_constraints_hold_whenever_converged(method, options):
    robot = cached_robot("ur5")
    rng = np.random.default_rng(4)
    held = 0
    for q_true in random_q(robot, rng, 25):
        T = robot.fk(q_true)
        elbow = robot.fk(q_true, "forearm_link")[:3, 3]
        constraints = [ik.Axis(None, [0, 0, 1], T[:3, 2], tolerance=0.05),   # a cone
                       ik.Position([0, 0, elbow[2]], "forearm_link",
                                   tolerance=[np.inf, np.inf, 0.1])]          # a height band
        res = _quiet(robot, ik.Position(T[:3, 3]), robot.mid_limits, method,
                     constraints=constraints, **options)
        if res.converged:
            held += 1
            angle, height = res.constraint_errors
            assert abs(angle[0]) <= 0.05 + CONSTRAINT_TOLERANCE
            assert abs(height[2]) <= 0.1 + CONSTRAINT_TOLERANCE
            assert np.abs(robot.fk(res.q)[:3, 3] - T[:3, 3]).max() < 1e-4
        else:   # an honest status: something is really not met
            angle, height = res.constraint_errors
            missed = (abs(angle[0]) > 0.05 + CONSTRAINT_TOLERANCE
                      or abs(height[2]) > 0.1 + CONSTRAINT_TOLERANCE or res.error > 1e-4)
            assert res.status != "converged" and missed
    assert held >= 20


def _tangent_gradient(robot, q, q_rest) -> float:
    """|N (q − q_rest)|: the posture's gradient along the pose's self-motion within the limits.

    N projects onto the null space of the end frame's Jacobian and of the joints at a limit: it
    is zero where the posture is (first-order) optimal among the pose's solutions.
    """
    at_limit = (q <= robot.lower + 1e-9) | (q >= robot.upper - 1e-9)
    A = np.vstack([robot.jacobian(q), np.eye(robot.nq)[at_limit]])
    N = np.eye(robot.nq) - np.linalg.pinv(A) @ A
    return float(np.linalg.norm(N @ (q - q_rest)))


@pytest.mark.parametrize("method, options", [
    ("gauss-newton", {"line_search": True, "wrap": True, "tol": 1e-9}),   # (constant steps wander)
    *METHODS[1:]])
def test_a_secondary_posture_is_the_weighted_choice_with_the_pose_exact(method, options):
    robot = cached_robot("panda")
    rng = np.random.default_rng(8)
    q_rest = robot.mid_limits
    compared, plain_gradients = 0, []
    for q_true in random_q(robot, rng, 4):
        T = robot.fk(q_true)
        guess = np.clip(q_true + rng.normal(0.0, 0.3, robot.nq), robot.lower, robot.upper)
        secondary = _quiet(robot, [ik.Pose(T), ik.Posture(q_rest, 1e-3, secondary=True)],
                           guess, method, error_tol=1e-7, **options)
        weighted = _quiet(robot, [ik.Pose(T), ik.Posture(q_rest, 1e-3)], guess, method,
                          error_tol=1.0, **options)   # its optimum is off the pose
        plain = _quiet(robot, ik.Pose(T), guess, method, error_tol=1e-7, **options)
        assert secondary.converged and weighted.converged and plain.converged
        assert max(pose_errors(robot.fk(secondary.q), T)) < 1e-7   # the pose as if alone
        assert max(pose_errors(robot.fk(weighted.q), T)) > 1e-6    # the weighted one gives way
        if secondary.restarts == weighted.restarts == 0 and weighted.error < 1e-4:
            # the same attempt, which reached the weighted optimum (no stall), polished
            compared += 1
            assert np.abs(secondary.q - weighted.q).max() < 1e-3
            assert (_tangent_gradient(robot, secondary.q, q_rest)
                    <= _tangent_gradient(robot, weighted.q, q_rest) + 1e-3)
        plain_gradients.append(_tangent_gradient(robot, plain.q, q_rest))
    assert compared >= 2
    assert max(plain_gradients) > 1e-1   # a solution of the pose alone is not the choice


def test_a_secondary_posture_in_c_equals_the_export_and_its_batch(tmp_path):
    robot = cached_robot("panda")
    rng = np.random.default_rng(9)
    qs = random_q(robot, rng, 12)
    problems = [[ik.Pose(T), ik.Posture(robot.mid_limits, 1e-3, secondary=True)]
                for T in robot.batch("fk", qs)]
    c_solver(robot, lower(robot, problems[0]), wait=True)
    batch = ik.solve_batch(robot, problems, robot.mid_limits, seeds=np.arange(12))
    lib = codegen.compile(robot, ik.Problem(problems[0]), directory=tmp_path, prefix="tie")
    for k in range(12):
        ours = _quiet(robot, problems[k], robot.mid_limits, method="qp", seed=k)
        exported = lib.solve(robot.mid_limits, problems[k], seed=k)
        assert (exported.status, exported.iterations) == (ours.status, ours.iterations)
        assert np.abs(exported.q - ours.q).max() <= 1e-12
        assert np.abs(batch.q[k] - ours.q).max() <= 1e-12


def test_a_free_yaw_is_free_and_the_other_rows_hold():
    robot = cached_robot("ur5")
    q_true = np.array([0.3, -1.1, 1.3, -0.4, 0.9, 0.2])
    T = robot.fk(q_true)
    free_yaw = ik.Pose(T, tolerance=[0, 0, 0, 0, 0, np.inf])
    rng = np.random.default_rng(7)
    yaws = []
    for _ in range(8):
        guess = q_true.copy()
        guess[5] += rng.uniform(-2.5, 2.5)   # the last joint turns the tool about its z axis
        res = _quiet(robot, free_yaw, guess, "qp", restarts=0, tol=1e-12, error_tol=1e-9)
        assert res.converged
        e = res.task_errors[0]
        assert np.abs(e[:5]).max() < 1e-9      # position and tilt of the target's z axis
        yaws.append(e[5])
    assert np.ptp(yaws) > 1.0   # the yaw stays wherever the guess put it


def test_a_tolerance_is_a_dead_zone():
    robot = cached_robot("ur5")
    q0 = np.array([0.3, -1.1, 1.3, -0.4, 0.9, 0.2])
    p = robot.fk(q0)[:3, 3]
    band = ik.Position(p + [0, 0, 0.05], tolerance=[0, 0, 0.02])   # z within 0.03..0.07 above
    res = _quiet(robot, band, q0, "qp")
    assert res.converged
    e = res.task_errors[0]
    assert np.abs(e[:2]).max() < 1e-6 and abs(e[2]) <= 0.02 + 1e-6
    assert abs(e[2]) > 0.02 - 1e-3   # it stopped at the edge of the band, not at the target


@pytest.mark.parametrize("method", ["gauss-newton", "qp", "nlp"])
def test_joints_that_move_no_frame_keep_their_values_exactly(method):
    robot = cached_robot("odd")
    rng = np.random.default_rng(2)
    guess = random_q(robot, rng)
    q_true = random_q(robot, rng)
    branch = robot.joint_names.index("branch")   # a side branch: it cannot move the tool
    res = _quiet(robot, ik.Position(robot.fk(q_true)[:3, 3]), guess, method)
    assert branch not in lower(robot, (ik.Position(np.zeros(3)),)).active
    assert res.q[branch] == guess[branch]
    assert res.converged


def test_gauss_newton_refuses_tolerances_and_constraints_by_name():
    robot = cached_robot("ur5")
    with pytest.raises(optarm.InputError, match="'gauss-newton' method of ik.solve takes tasks "
                                                "without tolerances; Position"):
        ik.solve(robot, ik.Position([0.3, 0, 0.3], tolerance=0.1), np.zeros(6))
    with pytest.raises(optarm.InputError, match="takes no constraints; use method='qp'"):
        ik.solve(robot, ik.Position([0.3, 0, 0.3]), np.zeros(6),
                 constraints=[ik.Position([0, 0, 0.3], "forearm_link")])


def test_contradicting_constraints_are_infeasible_not_converged():
    robot = cached_robot("ur5")
    constraints = [ik.Position([0, 0, 0.3], "forearm_link", tolerance=[np.inf, np.inf, 0]),
                   ik.Position([0, 0, 0.5], "forearm_link", tolerance=[np.inf, np.inf, 0])]
    for method in ("qp", "nlp"):
        res = _quiet(robot, ik.Position([0.3, 0.2, 0.3]), np.zeros(6), method,
                     constraints=constraints, restarts=2)
        assert not res.converged and res.status in ("infeasible", "max_iter", "solver_failed")
        # the forearm cannot be at 0.3 and 0.5 m at once: a row misses by 0.1 m or more
        assert max(abs(c[2]) for c in res.constraint_errors) >= 0.1 - 1e-9


def _two_hands(robot, rng, count):
    qs = random_q(robot, rng, count)
    left = robot.batch("fk", qs, frame="left_gripper")
    right = robot.batch("fk", qs, frame="right_gripper")
    return [[ik.Pose(a, frame="left_gripper"), ik.Pose(b, frame="right_gripper")]
            for a, b in zip(left, right, strict=True)]


def test_two_arms_are_two_independent_parts_solved_as_the_parts_alone():
    import dataclasses

    from optarm.ik.solvers import METHODS
    from optarm.ik.solvers.base import PART_SEED_STEP

    robot = cached_robot("baxter")
    rng = np.random.default_rng(5)
    problems = _two_hands(robot, rng, 30)
    lowered = lower(robot, problems[0])
    left, right = ([robot.joint_names.index(f"{side}_{j}") for j in ("s0", "s1", "e0", "e1",
                                                                      "w0", "w1", "w2")]
                   for side in ("left", "right"))
    assert [list(p.problem.active) for p in lowered.parts] == [left, right]
    c_solver(robot, lowered, wait=True)
    for p in lowered.parts:
        c_solver(robot, p.problem, wait=True)
    qp = METHODS["qp"]
    options = qp.options_type.from_keywords(robot, "test")
    alone = [qp.prepare(robot, p.problem, dataclasses.replace(   # each part's own C solve,
        options, seed=k * PART_SEED_STEP % 2**64)) for k, p in enumerate(lowered.parts)]
    for tasks in problems[:10]:   # one after the other, the seed advanced per part
        whole = _quiet(robot, tasks, robot.mid_limits, "qp")   # the C solve of both parts
        parameters, q = lowered.parameters(tasks, ()), robot.mid_limits
        rows, iterations, errors = np.zeros(lowered.rows.shape[0]), 0, []
        for part, ready in zip(lowered.parts, alone, strict=True):
            result = ready.solve(parameters[part.parameters], q)
            assert result.converged
            q, rows[part.rows] = result.q, result.rows
            iterations, errors = iterations + result.iterations, errors + [result.error]
        assert whole.converged and whole.iterations == iterations
        assert np.abs(whole.q - q).max() <= 1e-12
        assert abs(whole.error - np.linalg.norm(errors)) < 1e-15
        assert np.array_equal(whole.rows, rows)
    batch = ik.solve_batch(robot, problems, robot.mid_limits)
    assert batch.converged.mean() >= 0.95
    for q, tasks, ok in zip(batch.q, problems, batch.converged, strict=True):
        if ok:
            for task in tasks:
                T = robot.fk(q, task.frame)
                assert np.abs(T - task.target).max() < 1e-4
    nlp = _quiet(robot, problems[0], robot.mid_limits, "nlp")   # parts in Python too
    assert nlp.converged


def test_the_codegen_cli_exports_a_problem_file_that_builds_under_werror(tmp_path, capsys):
    import subprocess
    from pathlib import Path

    from optarm.cli import main
    from optarm.compile import compiler

    problem = Path(__file__).parents[1] / "problems" / "ik_constrained_tool_down.toml"
    assert main(["codegen", "ur5", "--problem", str(problem), "--out", str(tmp_path)]) == 0
    assert "ik_constrained_tool_down_solve" in capsys.readouterr().out
    header = (tmp_path / "ik_constrained_tool_down.h").read_text()
    for field in ("ee_link_position[3]", "ee_link_axis[3]", "ee_link_axis_tolerance[1]",
                  "forearm_link_position_tolerance[3]"):
        assert f"double {field};" in header
    subprocess.run([compiler(), "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-c",
                    str(tmp_path / "ik_constrained_tool_down.c"), "-o", str(tmp_path / "p.o")],
                   check=True)
    assert main(["codegen", "ur5", "--problem", str(problem), "--functions", "fk", "--out",
                 str(tmp_path / "b")]) == 2   # one or the other
    assert "takes one of --functions, --problem and --controller" in capsys.readouterr().err


def _with_collision(robot):
    from optarm.collision import CollisionModel, Sphere

    return CollisionModel(robot, obstacles=[Sphere([0.45, 0.0, 0.45], 0.1)])


@pytest.mark.parametrize("case", ["secondary+constrained", "collision", "secondary+collision",
                                  "parts+secondary"])
def test_exported_problems_of_every_flag_combination_build_under_werror(case, tmp_path):
    import subprocess

    from optarm.compile import compiler

    name = "baxter" if case.startswith("parts") else "ur5"
    robot = cached_robot(name)
    rest = robot.mid_limits
    if case.startswith("parts"):
        tasks = [ik.Pose(robot.fk(rest, "left_gripper"), frame="left_gripper"),
                 ik.Pose(robot.fk(rest, "right_gripper"), frame="right_gripper"),
                 ik.Posture(rest[:1], 1e-3, joints=robot.joint_names[:1], secondary=True)]
        problem, collision = ik.Problem(tasks), None
    else:
        T = robot.fk(rest)
        tasks = [ik.Pose(T, name="double")] + ([ik.Posture(rest, 1e-3, secondary=True,
                                                           name="int")]
                                               if "secondary" in case else [])
        constraints = [ik.Axis(None, [0, 0, 1], T[:3, 2], tolerance=0.1)] \
            if "constrained" in case else []
        problem = ik.Problem(tasks, constraints)
        collision = _with_collision(robot) if "collision" in case else None
    code = codegen.generate(robot, problem, tmp_path, prefix="flags", collision=collision)
    # at every -O level (issue 32: -O1 warned of a maybe-uninitialized array in the dual QP),
    # and with tasks named as C keywords (issue 32: `double double[3];`), mangled
    levels = ("-O0", "-O1", "-O2", "-O3", "-Os") if case == "secondary+collision" else \
        ("-O1", "-O2")
    for level in levels:
        subprocess.run([compiler(), "-std=c99", level, "-Wall", "-Wextra", "-Werror", "-c",
                        str(code.source), "-o", str(tmp_path / "flags.o")], check=True)
    # no global state (the README's claim: re-entrant): no symbol in a writable section
    assert not writable_symbols(tmp_path / "flags.o")
    if not case.startswith("parts"):
        source = code.source.read_text()
        assert "double double[" not in source and "double double_2ce06a9e[16];" in source


class _NaNRow(ik.Task):
    """A user task whose error is NaN at every q (a bug in the user's maths)."""

    def __init__(self):
        super().__init__(np.zeros(1))

    def error(self, model, target):
        return model.q[0] * 0 + ca.SX(float("nan")) + target[0]


@pytest.mark.parametrize("method", ["qp", "nlp", "gauss-newton"])
@pytest.mark.parametrize("path", ["compiled", "reference"])
def test_a_row_whose_error_is_nan_is_never_converged(method, path, monkeypatch):
    """(Issue 32, item 2: qp reported a NaN constraint "converged", its row NaN; fmax drops a
    NaN, so the violation read 0.) As a constraint ("qp", "nlp") or a task ("gauss-newton")."""
    if path == "reference":
        monkeypatch.setenv("OPTARM_JIT", "0")
    robot = optarm.load_robot("ur4")   # (a fresh one: the environment decides its path)
    target = robot.fk(robot.mid_limits + 0.2)[:3, 3]
    tasks, constraints = ([ik.Position(target)], [_NaNRow()]) if method != "gauss-newton" \
        else ([ik.Position(target), _NaNRow()], [])
    solver = ik.Solver(robot, tasks, constraints, method=method)
    if path == "compiled" and method != "nlp":
        assert solver.compiled(wait=True)
    with pytest.warns(ik.IKWarning, match="did not converge"):
        result = solver.solve(robot.mid_limits)
    assert not result.converged and result.status != "converged"
    assert np.isnan(result.rows[-1])


def test_a_relative_pose_depends_on_the_joints_between_its_frames_only():
    """Composed from the frames' common ancestor down: the joints above both drop out
    structurally, so they do not take part (checked against Pinocchio's placements)."""
    import pinocchio as pin

    robot = cached_robot("panda")
    q = random_q(robot, np.random.default_rng(5))
    T = robot.fk(q, "panda_link4")
    T_rel = np.linalg.solve(T, robot.fk(q, "panda_link7"))
    task = ik.RelativePose(T_rel, "panda_link7", "panda_link4")
    lowered = lower(robot, (task,))
    assert lowered.active == (4, 5, 6)   # (joints 5, 6, 7: below link4, above link7)
    model, data = robot.pinocchio_model, robot.pinocchio_model.createData()
    pin.framesForwardKinematics(model, data, robot.pinocchio_configuration(q))
    ids = [model.getFrameId(f) for f in ("panda_link4", "panda_link7")]
    relative = data.oMf[ids[0]].actInv(data.oMf[ids[1]])
    np.testing.assert_allclose(T_rel, relative.homogeneous, atol=1e-12)
    assert np.abs(ik.solve(robot, task, q).rows).max() < 1e-12


def test_a_constraint_no_joint_moves_is_met_or_infeasible_at_once():
    """(Issue 32, item 7: wrist_3_link in ee_link, two rigidly joined frames, took 2
    iterations in 40-51 s for a 3 s budget.) Violated, the solve stops at iteration 0 and
    says why; met, it does not get in the way."""
    robot = cached_robot("ur5")
    q0 = robot.mid_limits
    T_fixed = np.linalg.solve(robot.fk(q0, "ee_link"), robot.fk(q0, "wrist_3_link"))
    target = robot.fk(q0 + 0.2)[:3, 3]
    met = ik.RelativePose(T_fixed, "wrist_3_link", "ee_link", tolerance=1e-9)
    assert lower(robot, [ik.Position(target)], [met]).fixed == ("wrist_3_link_in_ee_link_pose",)
    for method in ("qp", "nlp"):
        res = ik.solve(robot, ik.Position(target), q0, method, constraints=[met])
        assert res.converged, (method, res.status)
        off = T_fixed.copy()
        off[0, 3] += 0.01
        with pytest.warns(ik.IKWarning, match=r"\['wrist_3_link_in_ee_link_pose'\] depend on "
                                              "no joint and are violated as they stand"):
            res = ik.solve(robot, ik.Position(target), q0, method, time_budget=3.0,
                           constraints=[ik.RelativePose(off, "wrist_3_link", "ee_link")])
        assert res.status == "infeasible" and res.iterations == 0
        # its errors are those at the guess (the task's distance there, by FK)
        assert res.error == pytest.approx(np.linalg.norm(robot.fk(q0)[:3, 3] - target),
                                          rel=1e-9)
