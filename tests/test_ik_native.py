"""Whole IK solves in C: one compiled call per solve, batches across threads, exported C99."""

from __future__ import annotations

import ctypes
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot, pin_frame_id, random_q

import optarm
from optarm import codegen, ik
from optarm.compile import compiler, jit_enabled
from optarm.ik.options import IK_OPTIONS, QP_MAX_ITER, QP_RESTARTS
from optarm.ik.problem import lower
from optarm.ik.solvers.qp import c_solver

C_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror")
TOL_SAME = 1e-12  # the exported C and the Python-facing call: the same code


@pytest.fixture(autouse=True)
def _need_a_compiler():
    if not jit_enabled():
        pytest.fail("no C compiler: the C solvers cannot be tested here")


def _tasks(robot, kind: str, qs: np.ndarray) -> list[ik.Task]:
    Ts = robot.batch("fk", qs)
    if kind == "pose":
        return [ik.Pose(T) for T in Ts]
    if kind == "position":
        return [ik.Position(T[:3, 3]) for T in Ts]
    return [ik.PositionRoll(np.r_[T[:3, 3], optarm.rpy_from_matrix(T[:3, :3])[0]]) for T in Ts]


def _quiet_solve(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        return ik.solve(*args, **kwargs)


@pytest.mark.parametrize("name", ["ur5", "panda", "odd"])
@pytest.mark.parametrize("kind", ["pose", "position", "position_roll"])
def test_the_exported_solver_gives_the_q_of_ik_solve(name, kind, tmp_path):
    robot = cached_robot(name)
    lib = codegen.compile(robot, (f"ik_{kind}",), directory=tmp_path, prefix="exp")
    rng = np.random.default_rng(3)
    tasks = _tasks(robot, kind, random_q(robot, rng, 12))
    guesses = random_q(robot, rng, 12)
    c_solver(robot, lower(robot, tasks[:1]), wait=True)   # not the Python path of its build
    for k, (task, guess) in enumerate(zip(tasks, guesses, strict=True)):
        ours = _quiet_solve(robot, task, guess, method="qp", seed=k)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ik.IKWarning)
            exported = getattr(lib, f"ik_{kind}")(task.parameters() if kind != "pose"
                                                  else task.T_world_ee, guess, seed=k)
        assert exported.status == ours.status and exported.iterations == ours.iterations
        assert np.abs(exported.q - ours.q).max() <= TOL_SAME


def _export(robot, tmp_path, kinds=("pose",), prefix="exp"):
    code = codegen.generate(robot, tuple(f"ik_{k}" for k in kinds), tmp_path, prefix=prefix)
    library = tmp_path / f"lib{prefix}.so"
    subprocess.run([compiler(), *C_FLAGS, "-fPIC", "-shared", str(code.source), "-o",
                    str(library), "-lm"], check=True)
    return code, ctypes.CDLL(str(library))


def test_the_standalone_build_and_the_c_example_solve_poses_pinocchio_agrees_with(tmp_path):
    robot = cached_robot("ur5")
    code = codegen.generate(robot, ("ik_pose",), tmp_path, prefix="ur5")
    header = code.header.read_text()
    for declaration in ("ur5_ik_options ur5_ik_default_options(void);", "} ur5_ik_info;",
                        "int ur5_ik_pose(const double target[16]", "UR5_IK_SOLVED = 0",
                        "UR5_IK_BAD_INPUT = -1"):
        assert declaration in header
    assert "## Whole IK solvers" in code.readme.read_text()
    exe = tmp_path / "ik"
    example = Path(__file__).parents[1] / "examples" / "c" / "ik.c"
    subprocess.run([compiler(), *C_FLAGS, "-I", str(tmp_path), str(example), str(code.source),
                    "-lm", "-o", str(exe)], check=True)
    q_true = random_q(robot, np.random.default_rng(11), 50)
    targets = robot.batch("fk", q_true)
    text = "\n".join(" ".join(f"{v:.17g}" for v in T.ravel("F")) for T in targets)
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    model = robot.pinocchio_model
    data = model.createData()
    fid = pin_frame_id(robot, robot.ee_frame)
    solved = 0
    for T, line in zip(targets, out.stdout.splitlines(), strict=True):
        fields = line.split()
        q = np.array(fields[4:], dtype=float)
        assert ((q >= robot.lower) & (q <= robot.upper)).all()
        pin.framesForwardKinematics(model, data, robot.pinocchio_configuration(q))
        reached = data.oMf[fid].homogeneous
        if fields[0] == "0":
            solved += 1
            assert np.abs(reached[:3, 3] - T[:3, 3]).max() < 1e-5
            assert np.abs(pin.log3(reached[:3, :3] @ T[:3, :3].T)).max() < 1e-5
    assert solved >= 49


def test_defaults_of_the_c_options_are_the_qp_methods(tmp_path):
    """Every member of the C options struct defaults to the "qp" option it is generated from
    (read back from the compiled ``<prefix>_ik_default_options``), the limits to the URDF's."""
    import ctypes
    import dataclasses

    from optarm.ik.options import IK_OPTIONS, QPOptions

    robot = cached_robot("panda")
    library = ctypes.CDLL(str(codegen.compile(robot, ("ik_pose",), directory=tmp_path,
                                              prefix="d").path))
    make = library.d_ik_default_options
    make.restype = IK_OPTIONS.ctypes("Options", {"nq": robot.nq})
    o = make()
    defaults = {f.name: f.default for f in dataclasses.fields(QPOptions)}
    checked = 0
    for member in IK_OPTIONS.members:
        value = getattr(o, member.name)
        if member.python in ("lower", "upper"):
            assert np.array_equal(np.array(value), getattr(robot, member.python))
        elif member.python is not None:
            assert value == defaults[member.python], member.name
            checked += 1
        else:
            assert np.all(np.array(value) == member.default), member.name
    assert checked == 10 and (o.max_iter, o.restarts) == (QP_MAX_ITER, QP_RESTARTS)


@pytest.mark.parametrize("name", ["ur5", "panda", "odd"])
def test_never_outside_the_limits_reachable_or_not(name):
    robot = cached_robot(name)
    rng = np.random.default_rng(5)
    reachable = [ik.Position(p) for p in robot.batch("fk", random_q(robot, rng, 1500))[:, :3, 3]]
    far = [ik.Position(p) for p in rng.uniform(-3, 3, (1500, 3))]
    lower, upper = robot.lower, robot.upper
    narrow = (np.where(np.isfinite(lower), 0.7 * lower, -2.0),
              np.where(np.isfinite(upper), 0.7 * upper, 2.0))
    for limits in (None, narrow):
        lo, hi = (lower, upper) if limits is None else limits
        for tasks in (reachable, far):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ik.IKWarning)  # guesses outside `narrow`
                batch = ik.solve_batch(robot, tasks, random_q(robot, rng, len(tasks)),
                                       limits=limits, max_iter=8, restarts=2,
                                       seeds=np.arange(len(tasks)))
            assert (batch.q >= lo).all() and (batch.q <= hi).all()  # exactly: clipped in C
        assert batch.converged.mean() < 0.5  # the far targets are mostly out of reach


def test_batches_do_not_depend_on_the_worker_count_and_equal_single_solves():
    robot = cached_robot("panda")
    rng = np.random.default_rng(8)
    tasks = _tasks(robot, "pose", random_q(robot, rng, 300))
    seeds = np.arange(300) * 7
    runs = [ik.solve_batch(robot, tasks, robot.mid_limits, workers=w, seeds=seeds)
            for w in (1, 2, 5)]
    for other in runs[1:]:
        assert np.array_equal(other.q, runs[0].q)
        assert np.array_equal(other.status, runs[0].status)
        assert np.array_equal(other.iterations, runs[0].iterations)
    for k in range(0, 300, 37):
        single = _quiet_solve(robot, tasks[k], robot.mid_limits, method="qp", seed=int(seeds[k]))
        assert np.array_equal(single.q, runs[0].q[k]) and single.status == runs[0].status[k]
    assert runs[0].converged.mean() > 0.99 and (runs[0].solve_time > 0).all()


def test_concurrent_solves_in_threads_equal_serial_ones():
    robot = cached_robot("ur5")
    rng = np.random.default_rng(9)
    tasks = _tasks(robot, "pose", random_q(robot, rng, 200))
    serial = ik.solve_batch(robot, tasks, robot.mid_limits, workers=1)
    results = {}

    def solve(part):
        results[part] = ik.solve_batch(robot, tasks[part::2], robot.mid_limits, workers=2)

    threads = [threading.Thread(target=solve, args=(p,)) for p in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert np.array_equal(results[0].q, serial.q[0::2])
    assert np.array_equal(results[1].q, serial.q[1::2])


def restart_guesses(seed: int, lower: np.ndarray, upper: np.ndarray, count: int) -> np.ndarray:
    """The restart guesses as the README documents them (this test's own SplitMix64)."""
    mask, state, out = (1 << 64) - 1, seed, []
    lo = np.where(np.isfinite(lower), lower, np.where(np.isfinite(upper), upper - 2 * np.pi,
                                                      -np.pi))
    hi = np.where(np.isfinite(upper), upper, lo + 2 * np.pi)
    for _ in range(count):
        guess = []
        for low, high in zip(lo, hi, strict=True):
            state = (state + 0x9E3779B97F4A7C15) & mask
            z = state
            z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
            z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
            z ^= z >> 31
            guess.append(low + (high - low) * (z >> 11) * 2.0**-53)
        out.append(guess)
    return np.array(out).reshape(count, len(lo))


def test_restart_guesses_are_the_documented_splitmix64_sequence():
    """The C draws the README's sequence: with no iteration, its best of 7 attempts is the
    guess (or restart) nearest the unreachable target, among exactly these candidates."""
    robot = cached_robot("panda")
    far = ik.Position([3.0, 0.0, 0.0])
    res = _quiet_solve(robot, far, robot.mid_limits, method="qp", max_iter=0, restarts=6,
                       seed=42)
    active = list(lower(robot, (far,)).active)   # the joints that move the hand's position
    assert len(active) < robot.nq
    candidates = np.tile(robot.mid_limits, (7, 1))
    candidates[1:, active] = restart_guesses(42, robot.lower[active], robot.upper[active], 6)
    errors = [np.linalg.norm(robot.fk(q)[:3, 3] - far.p) for q in candidates]
    assert res.restarts == 6 and np.abs(res.q - candidates[int(np.argmin(errors))]).max() == 0


def test_compiled_and_python_paths_agree(monkeypatch):
    """The C solve and the Python reference reach the same statuses, and the same q where both
    converge from the first guess (their restart guesses are their own)."""
    rng = np.random.default_rng(12)
    compiled = cached_robot("panda")
    monkeypatch.setenv("OPTARM_JIT", "0")
    interpreted = optarm.load_robot("panda")
    tasks = _tasks(compiled, "pose", random_q(compiled, rng, 12))
    same = first = 0
    for k, task in enumerate(tasks):
        a = _quiet_solve(interpreted, task, compiled.mid_limits, method="qp", seed=k)
        monkeypatch.delenv("OPTARM_JIT")
        b = _quiet_solve(compiled, task, compiled.mid_limits, method="qp", seed=k)
        monkeypatch.setenv("OPTARM_JIT", "0")
        assert a.converged and b.converged
        if a.restarts == b.restarts == 0:
            first += 1
            same += np.abs(a.q - b.q).max() < 1e-8
    assert first >= 6 and same >= first - 1   # (the QPs differ in rounding only)


def test_the_two_stages_of_a_secondary_task_agree_in_c_and_in_python(monkeypatch):
    """The reference's two stages and the C's ``attempt_any``: the same results."""
    rng = np.random.default_rng(13)
    compiled = cached_robot("panda")
    monkeypatch.setenv("OPTARM_JIT", "0")
    interpreted = optarm.load_robot("panda")
    rest = compiled.mid_limits
    same = 0
    for k, task in enumerate(_tasks(compiled, "pose", random_q(compiled, rng, 10))):
        tasks = [task, ik.Posture(rest, 1e-3, secondary=True)]
        a = _quiet_solve(interpreted, tasks, rest, method="qp", seed=k, error_tol=1e-7)
        monkeypatch.delenv("OPTARM_JIT")
        b = _quiet_solve(compiled, tasks, rest, method="qp", seed=k, error_tol=1e-7)
        monkeypatch.setenv("OPTARM_JIT", "0")
        assert a.converged and b.converged
        same += a.restarts == b.restarts == 0 and a.iterations == b.iterations and np.abs(
            a.q - b.q).max() < 1e-8
    assert same >= 8  # the box QPs differ in rounding only; a rare iterate may branch off


def test_bad_inputs_in_c_give_a_status_and_leave_q_out_alone(tmp_path):
    robot = cached_robot("ur5")
    _, lib = _export(robot, tmp_path, prefix="bad")
    Options = IK_OPTIONS.ctypes("Options", {"nq": robot.nq})
    make = lib.bad_ik_default_options
    make.restype = Options
    solve = lib.bad_ik_pose
    solve.restype = ctypes.c_int
    solve.argtypes = [ctypes.c_void_p] * 5
    T = robot.fk(np.full(6, 0.3)).ravel("F").copy()
    q0 = np.zeros(6)

    def run(target, guess, options):
        out = np.full(6, 123.0)
        pointer = None if options is None else ctypes.addressof(options)
        status = solve(target.ctypes.data, guess.ctypes.data, pointer, out.ctypes.data, None)
        return status, out

    assert run(T, q0, None)[0] == 0  # NULL options and NULL info are allowed
    nan_target, inf_guess = T.copy(), q0.copy()
    nan_target[3] = np.nan
    inf_guess[2] = np.inf
    skewed = T.copy()
    skewed[0] = 2.0  # not a rotation
    for target, guess in ((nan_target, q0), (T, inf_guess), (skewed, q0)):
        status, out = run(target, guess, None)
        assert status == -1 and (out == 123.0).all()
    for field, value in (("time_budget", -1.0), ("tolerance", 0.0), ("max_iter", -1),
                         ("beta", 1.0), ("restarts", -2), ("damping", np.nan)):
        options = make()
        setattr(options, field, value)
        status, out = run(T, q0, options)
        assert status == -2 and (out == 123.0).all(), field
    options = make()
    options.lower[1], options.upper[1] = 1.0, -1.0
    assert run(T, q0, options)[0] == -2
    options = make()
    options.lower[1] = options.upper[1] = np.inf
    assert run(T, q0, options)[0] == -2


def test_bad_inputs_in_python_are_named_errors():
    robot = cached_robot("ur5")
    task = ik.Pose(robot.fk(np.zeros(6)))
    with pytest.raises(optarm.InputError, match="empty range for joint 'shoulder_pan_joint'"):
        ik.solve(robot, task, np.zeros(6), method="qp",
                 limits=(np.full(6, np.inf), np.full(6, np.inf)))
    with pytest.raises(optarm.InputError, match="'time_budget' option of ik.solve"):
        ik.solve(robot, task, np.zeros(6), method="qp", time_budget=-1)
    with pytest.raises(optarm.InputError, match=r"'q_init' argument of ik.solve_batch"):
        ik.solve_batch(robot, [task, task], np.zeros((3, 6)))
    with pytest.raises(optarm.InputError, match="must share one structure"):
        ik.solve_batch(robot, [task, ik.Position(np.zeros(3))], np.zeros(6))
    with pytest.raises(optarm.InputError, match="non-empty list of ik tasks"):
        ik.solve_batch(robot, [], np.zeros(6))
    with pytest.raises(optarm.InputError, match="'seeds' option of ik.solve_batch"):
        ik.solve_batch(robot, [task], np.zeros(6), seeds=[-1])
    with pytest.raises(optarm.InputError, match="'workers' option of ik.solve_batch"):
        ik.solve_batch(robot, [task], np.zeros(6), workers=0)
    with pytest.raises(optarm.InputError, match=r"\['limits'\] of ik.solve_batch do not apply"):
        ik.solve_batch(robot, [task], np.zeros(6), method="gauss-newton",
                       limits=(robot.lower, robot.upper))


def test_a_long_first_build_says_so_once(tmp_path, monkeypatch):
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    code = ("import numpy as np, optarm\nfrom optarm import ik\nfrom optarm.compile import "
            "store\nstore.SLOW_BUILD = 0.0\nr = optarm.load_robot('ur4')\n"
            "ik.solve(r, ik.Position([0.3, 0.1, 0.4]), np.zeros(4), method='qp')\n"
            "ik.solve(r, ik.Position([0.3, 0.2, 0.4]), np.zeros(4), method='qp')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    lines = [line for line in proc.stderr.splitlines()
             if "compiling the IK solver" in line]
    assert lines == [f"optarm: compiling the IK solver of ee_link_position for ur4 once "
                     f"(cached in {tmp_path})..."]


def test_codegen_cli_exports_the_solver(tmp_path, capsys):
    from optarm.cli import main

    assert main(["codegen", "ur5", "--functions", "ik_pose,ik_position", "--out",
                 str(tmp_path)]) == 0
    assert "ur5_ik_pose, ur5_ik_position" in capsys.readouterr().out
    subprocess.run([compiler(), *C_FLAGS, "-c", str(tmp_path / "ur5.c"), "-o",
                    str(tmp_path / "ur5.o")], check=True)


def test_the_python_call_compiled_with_a_solver_builds_under_werror(tmp_path):
    """The CPython extension beside each C solver (``ik_python.c.in``): warnings as errors."""
    import subprocess
    import sysconfig

    from optarm.collision import CollisionModel, Sphere
    from optarm.compile import compiler
    from optarm.ik.problem import lower
    from optarm.ik.solvers.qp import c_solver

    robot = cached_robot("ur5")
    cm = CollisionModel(robot, obstacles=[Sphere([0.45, 0.0, 0.45], 0.1)])
    problem = lower(robot, (ik.Pose(robot.fk(robot.mid_limits)),))
    for collision in (None, cm):
        solver = c_solver(robot, problem, wait=True, collision=collision)
        folder = solver.library.parent
        (source,) = folder.glob("_optarm_*.c")
        subprocess.run([compiler(), "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                        f"-I{sysconfig.get_paths()['include']}", f"-I{np.get_include()}",
                        f"-I{folder}", "-c", str(source), "-o", str(tmp_path / "check.o")],
                       check=True)


def test_one_structure_is_built_once_across_processes(tmp_path, monkeypatch):
    """New targets, weights and tolerances in a new process use the library built before: no
    number of theirs is in the generated text, which keys the cache."""
    from optarm.compile import store

    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    code = ("import sys, numpy as np, optarm\nfrom optarm import ik\nfrom optarm.compile import "
            "store\nstore.SLOW_BUILD = 0.0\nk = float(sys.argv[1])\n"
            "r = optarm.load_robot('ur4')\n"
            "task = ik.Position([0.3, 0.1 * k, 0.4], weight=1 + k, tolerance=1e-4 * k)\n"
            "print(ik.solve(r, task, np.zeros(4), method='qp').status)\n")
    for k in (1, 2, 3):
        proc = subprocess.run([sys.executable, "-c", code, str(k)], capture_output=True,
                              text=True, check=True)
        built = [line for line in proc.stderr.splitlines() if "compiling the IK solver" in line]
        assert len(built) == (k == 1), proc.stderr
    solvers = [e for e in store.entries() if e["entry"].startswith("ik_")]
    assert len(solvers) == 1, [e["entry"] for e in solvers]
