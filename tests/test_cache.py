"""The compile cache: checked before loading, rebuilt when tampered, never in the way."""

import hashlib
import json
import os
import shutil
import subprocess
import sys
import threading
import time
import warnings

import casadi as ca
import numpy as np
import pytest

from optarm import CacheWarning
from optarm.compile import cached_library, jit, jit_enabled, store

pytestmark = pytest.mark.skipif(not jit_enabled(), reason="needs a C compiler")


def square_function(name):
    x = ca.SX.sym("x", 3)
    return ca.Function(name, [x], [x * x + 1.0])


def library_of(root, name):
    (entry,) = [p for p in root.iterdir() if p.name.startswith(f"{name}_")]
    return entry / f"{name}.so"


@pytest.mark.parametrize("damage", ["tampered", "truncated", "empty"])
def test_a_damaged_library_is_detected_and_rebuilt(tmp_path, monkeypatch, damage):
    # built but not loaded by this process (a process that loaded a library keeps its copy)
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    name = f"square_{damage}"
    library = cached_library([square_function(name)], name)
    good = library.read_bytes()
    manifest = json.loads((library.parent / store.MANIFEST).read_text())
    assert manifest["sha256"] == hashlib.sha256(good).hexdigest()
    if damage == "tampered":   # another library's code under this name
        other = cached_library([square_function("square_other")], "square_other")
        library.write_bytes(other.read_bytes())
    elif damage == "truncated":
        library.write_bytes(good[: len(good) // 2])
    else:
        library.write_bytes(b"")
    assert not store.verified(library)
    assert cached_library([square_function(name)], name) == library   # rebuilt in place
    assert store.verified(library)
    f = ca.external(name, str(library))
    np.testing.assert_allclose(np.asarray(f([1, 2, 3])).ravel(), [2, 5, 10])


def test_a_library_that_does_not_load_falls_back_with_one_warning(tmp_path, monkeypatch):
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(ca, "external", _refuse)
    with pytest.warns(CacheWarning, match="does not load"):
        f = jit(square_function("square_refused"))
    np.testing.assert_allclose(np.asarray(f([1, 2, 3])).ravel(), [2, 5, 10])  # interpreted


def _refuse(name, path):
    raise RuntimeError(f"cannot load {path}")


@pytest.mark.parametrize("problem", ["world_writable", "foreign_owner"])
def test_an_unsafe_cache_directory_is_refused_with_a_warning(tmp_path, monkeypatch, problem):
    shared = tmp_path / f"shared_{problem}"
    shared.mkdir()
    if problem == "world_writable":
        shared.chmod(0o777)
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(shared))
    with pytest.warns(CacheWarning, match="not using the compile cache"):
        if problem == "foreign_owner":   # seen as another user's: the check compares uids
            with monkeypatch.context() as as_someone_else:
                as_someone_else.setattr(os, "getuid", lambda: shared.stat().st_uid + 1)
                store.root()
        f = jit(square_function(f"square_{problem}"))
    np.testing.assert_allclose(np.asarray(f([0, 1, 2])).ravel(), [1, 2, 5])
    assert list(shared.iterdir()) == []      # nothing was written there
    assert store.root() != shared


def test_new_cache_directories_are_private(tmp_path, monkeypatch):
    os.umask(0o000)
    try:
        monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path / "fresh"))
        jit(square_function("square_private"))
    finally:
        os.umask(0o022)
    assert (tmp_path / "fresh").stat().st_mode & 0o777 == 0o700
    assert library_of(tmp_path / "fresh", "square_private").parent.stat().st_mode & 0o777 == 0o700


@pytest.mark.parametrize("where", ["file", "proc"])
def test_every_cli_command_works_with_an_unusable_cache(tmp_path, where):
    path = tmp_path / "a_file" if where == "file" else "/proc/optarm_cache"
    if where == "file":
        path.write_text("not a directory")
    env = {**os.environ, "OPTARM_CACHE_DIR": str(path)}
    for command in (["info", "ur4"], ["cache", "info"],
                    ["solve", "problems/lab_2_4_elbow_down.toml"]):
        proc = subprocess.run([sys.executable, "-m", "optarm", *command], capture_output=True,
                              text=True, env=env, cwd=os.path.dirname(os.path.dirname(__file__)))
        assert proc.returncode == 0, (command, proc.stderr)
        warnings_seen = [line for line in proc.stderr.splitlines()
                         if "not using the compile cache" in line]
        assert len(warnings_seen) == 1, proc.stderr


def test_two_processes_building_one_library_at_once(tmp_path):
    code = ("import casadi as ca, numpy as np\nfrom optarm.compile import jit\n"
            "x = ca.SX.sym('x', 3)\nf = jit(ca.Function('square_race', [x], [x * x + 1.0]))\n"
            "print(np.asarray(f([1, 2, 3])).ravel().tolist())\n")
    env = {**os.environ, "OPTARM_CACHE_DIR": str(tmp_path)}
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for _ in range(2)]
    outputs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs
    assert [o[0].strip() for o in outputs] == ["[2.0, 5.0, 10.0]"] * 2
    library = library_of(tmp_path, "square_race")
    assert store.verified(library)
    assert [p.name for p in library.parent.glob("*.so")] == ["square_race.so"]  # one file


def test_cache_info_and_clear(tmp_path, monkeypatch, capsys):
    from optarm.cli import main

    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    jit(square_function("square_listed"), robot="ur5")
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert "1 compiled libraries" in out and "square_listed [ur5]" in out  # function, robot
    assert main(["cache", "clear"]) == 0
    assert "removed 1 compiled libraries" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f = jit(square_function("square_listed"))   # and it builds again, quietly
    np.testing.assert_allclose(np.asarray(f([1, 1, 1])).ravel(), [2, 2, 2])


# -- builds in the background (optarm.compile.background) ---------------------------------


@pytest.fixture
def everything_in_background(tmp_path, monkeypatch):
    """A fresh cache in which every function is large enough to build in the background."""
    from optarm.compile import background

    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(background, "SYNC_LIMIT", 0)
    yield background
    for built_here in ("square_", "_background"):   # (its own builds, not other tests')
        background.wait_for_builds(matching=built_here)


def test_a_large_function_answers_at_once_and_switches_to_compiled(everything_in_background):
    from optarm.compile import fast_evaluator, wait_for_builds

    f = square_function("square_later")
    ev = fast_evaluator(f)
    assert not ev.compiled
    np.testing.assert_allclose(ev(np.array([1.0, 2, 3])), [2, 5, 10])  # virtual machine
    assert wait_for_builds(timeout=600, matching="square_later")
    np.testing.assert_allclose(ev(np.array([1.0, 2, 3])), [2, 5, 10])  # this call switched
    assert ev.compiled
    np.testing.assert_allclose(ev(np.array([2.0, 0, 1])), [5, 1, 2])


def test_a_failed_background_build_warns_once_and_stays_interpreted(
        everything_in_background, tmp_path, monkeypatch):
    from optarm.compile import fast_evaluator, wait_for_builds

    broken = tmp_path / "broken-cc"
    broken.write_text("#!/bin/sh\necho 'no such compiler' >&2\nexit 1\n")
    broken.chmod(0o755)
    monkeypatch.setenv("CC", str(broken))
    ev = fast_evaluator(square_function("square_broken_cc"))
    assert wait_for_builds(timeout=600, matching="square_broken_cc")
    with pytest.warns(CacheWarning, match="background build of square_broken_cc failed"):
        np.testing.assert_allclose(ev(np.array([1.0, 2, 3])), [2, 5, 10])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(ev(np.array([1.0, 2, 3])), [2, 5, 10])   # warned once
    assert not ev.compiled


def test_a_background_build_lands_in_the_store_it_was_submitted_under(
        everything_in_background, tmp_path, monkeypatch):
    # The build thread reaches a build later; by then the environment may name another store.
    from optarm.compile import fast_evaluator, wait_for_builds

    first, second = tmp_path / "first", tmp_path / "second"
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(first))
    gate = threading.Event()
    background = everything_in_background
    background.submit(("blocker", str(tmp_path)), "square_blocker",   # holds the thread
                      lambda: gate.wait(600))
    ev = fast_evaluator(square_function("square_submitted_here"))
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(second))
    gate.set()
    assert wait_for_builds(timeout=600, matching="square_submitted_here")
    np.testing.assert_allclose(ev(np.array([1.0, 2, 3])), [2, 5, 10])
    assert ev.compiled
    assert library_of(first, "square_submitted_here").exists()
    assert not second.exists() or not any(second.iterdir())


def test_robot_calls_and_ik_answer_while_building_then_run_compiled(everything_in_background):
    import optarm
    from optarm import ik
    from optarm.compile import wait_for_builds
    from optarm.ik.problem import lower
    from optarm.ik.solvers.qp import c_solver

    robot = optarm.Robot.from_urdf(optarm.robot.registry.URDF_DIR / "ur5.urdf",
                                   ee_frame="ee_link", name="ur5_background")
    rng = np.random.default_rng(3)
    q = rng.uniform(-2, 2, 6)
    reference = np.asarray(robot.functions["mass_matrix"](q))
    first = robot.mass_matrix(q)
    np.testing.assert_allclose(first, reference, rtol=0, atol=1e-12)
    target = ik.Pose(robot.fk(q))
    guess = q + 0.3
    before = ik.solve(robot, target, guess, method="qp")
    assert before.converged
    assert wait_for_builds(timeout=600, matching="ur5_background")   # its solver, extensions
    assert c_solver(robot, lower(robot, (target,)), wait=False) is not None
    after = ik.solve(robot, target, guess, method="qp")   # now one call of the C solver
    assert after.converged
    np.testing.assert_allclose(after.q, before.q, rtol=0, atol=1e-6)
    np.testing.assert_allclose(robot.mass_matrix(q), reference, rtol=0, atol=1e-12)
    entries = store.entries()
    assert any(e["entry"].startswith("_optarm_mass_matrix_") for e in entries)  # extension
    assert any("IK solver of ee_link_pose for ur5_background" in e.get("function", "")
               for e in entries)


def test_a_build_asked_for_runs_at_once_not_behind_the_queue():
    """The build thread busy with a build nobody waits for, a caller that needs another
    build's result builds it itself, at once."""
    import threading
    import uuid

    from optarm.compile import background

    gate, tag = threading.Event(), uuid.uuid4().hex
    slow = background.submit(("test", "slow", tag), "a slow build",
                             lambda: "slow" if gate.wait(60) else "timed out")
    needed = background.submit(("test", "needed", tag), "a needed build",
                               lambda: threading.current_thread().name)
    try:
        assert not needed.done()   # (queued behind the slow one)
        assert needed.result() == threading.current_thread().name   # built here, now
        assert not slow.done()
    finally:
        gate.set()
    assert slow.result() == "slow"


def test_a_held_solver_waits_for_its_own_build_and_then_runs_compiled(
        everything_in_background):
    import optarm
    from optarm import ik

    robot = optarm.Robot.from_urdf(optarm.robot.registry.URDF_DIR / "ur5.urdf",
                                   ee_frame="ee_link", name="ur5_held_background")
    q = np.random.default_rng(4).uniform(-2, 2, 6)
    solver = ik.Solver(robot, ik.Pose(robot.fk(q)), options=ik.QPOptions(max_iter=30))
    keywords = ik.Solver(robot, ik.Pose(robot.fk(q)), max_iter=30)
    for side in ("lower", "upper"):   # an options object without limits: the robot's
        np.testing.assert_array_equal(getattr(solver.options, side),
                                      getattr(keywords.options, side))
    assert solver.compiled(wait=True)
    assert solver.compiled(wait=False)   # (and stays so)
    result = solver.solve(q + 0.3)
    assert result.converged and result.solve_time > 0
    assert not ik.Solver(robot, ik.Pose(robot.fk(q)), method="nlp").compiled()


def test_a_build_running_at_exit_does_not_hold_the_process(tmp_path):
    """The compiler child of an unfinished background build is stopped when Python exits."""
    slow = tmp_path / "slow-cc"
    pid_file = tmp_path / "cc.pid"
    slow.write_text(f"#!/bin/sh\necho $$ > {pid_file}\nexec sleep 120\n")
    slow.chmod(0o755)
    script = (
        "import time, numpy as np, casadi as ca\n"
        "from optarm.compile import background, fast_evaluator\n"
        "background.SYNC_LIMIT = 0\n"
        "x = ca.SX.sym('x', 3)\n"
        "ev = fast_evaluator(ca.Function('square_at_exit', [x], [x * x]))\n"
        f"while not __import__('os').path.exists({str(pid_file)!r}): time.sleep(0.05)\n"
        "print(ev(np.array([1.0, 2, 3])))\n")
    env = {**os.environ, "OPTARM_CACHE_DIR": str(tmp_path / "cache"), "CC": str(slow)}
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "[1. 4. 9.]" in proc.stdout
    pid = int(pid_file.read_text())
    assert not _running(pid), "the compiler child outlived its process"


def _running(pid: int) -> bool:
    """Whether a process runs (a zombie waiting for its reaper does not)."""
    for _ in range(50):
        try:
            state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
        except OSError:
            return False
        if state in ("Z", "X"):
            return False
        __import__("time").sleep(0.1)
    return True


@pytest.mark.parametrize("damage", ["manifest list", "manifest deep", "manifest folder",
                                    "library folder", "entry file", "lock folder"])
def test_entries_of_any_shape_are_rebuilt_never_a_raw_error(tmp_path, monkeypatch, damage):
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    name = f"square_{damage.replace(' ', '_')}"
    library = cached_library([square_function(name)], name)
    entry = library.parent
    if damage == "manifest list":
        (entry / store.MANIFEST).write_text("[1, 2]")
    elif damage == "manifest deep":
        (entry / store.MANIFEST).write_text("[" * 100_000 + "]" * 100_000)
    elif damage == "manifest folder":
        (entry / store.MANIFEST).unlink()
        (entry / store.MANIFEST).mkdir()
    elif damage == "library folder":
        library.unlink()
        library.mkdir()
    elif damage == "entry file":
        shutil.rmtree(entry)
        entry.write_text("not a folder")
    else:
        (entry / ".lock").unlink(missing_ok=True)
        (entry / ".lock").mkdir()
    store.entries()   # (never raises)
    again = cached_library([square_function(name)], name)
    assert again == library and store.verified(library)
    f = ca.external(name, str(library))
    np.testing.assert_allclose(np.asarray(f([1, 2, 3])).ravel(), [2, 5, 10])


def test_the_store_never_follows_a_link(tmp_path, monkeypatch):
    """A .lock that links to a file leaves the file whole; an entry that links elsewhere is
    replaced by a real directory, and nothing is written into the link's target."""
    cache, outside = tmp_path / "cache", tmp_path / "outside"
    outside.mkdir()
    precious = outside / "precious.txt"
    precious.write_text("keep me")
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(cache))
    library = cached_library([square_function("square_link")], "square_link")
    entry = library.parent
    (entry / ".lock").unlink(missing_ok=True)
    (entry / ".lock").symlink_to(precious)
    garbage = tmp_path / "garbage.so"   # (a rebuild takes the lock)
    garbage.write_bytes(b"garbage")
    os.replace(garbage, library)
    cached_library([square_function("square_link")], "square_link")
    assert precious.read_text() == "keep me" and not (entry / ".lock").is_symlink()
    shutil.rmtree(entry)
    entry.symlink_to(outside, target_is_directory=True)
    cached_library([square_function("square_link")], "square_link")
    assert not entry.is_symlink() and entry.is_dir() and store.verified(library)
    assert sorted(p.name for p in outside.iterdir()) == ["precious.txt"]


def test_codegen_compile_keeps_its_libraries_in_the_verified_store(tmp_path, monkeypatch,
                                                                   capsys):
    """With a manifest, mode 0700 and verification before loading: a garbage library there is
    rebuilt, not loaded; `optarm cache info` lists it with its name under a header."""
    import stat

    from conftest import cached_robot

    from optarm import codegen
    from optarm.cli import main

    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    robot = cached_robot("ur4")
    lib = codegen.compile(robot, ("fk",), prefix="ur4g")
    assert store.verified(lib.path) and not lib.reused
    assert stat.S_IMODE(lib.path.parent.stat().st_mode) == 0o700
    garbage = tmp_path / "garbage.so"   # (a new file: this process has the library mapped)
    garbage.write_bytes(b"garbage")
    os.replace(garbage, lib.path)
    again = codegen.compile(robot, ("fk",), prefix="ur4g")
    assert not again.reused and store.verified(again.path)
    q = np.array([0.1, -0.2, 0.3, 0.4])
    np.testing.assert_allclose(again.fk(q), robot.fk(q), rtol=0, atol=1e-12)
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert "what [robot]" in out and "codegen.compile ur4g of ur4" in out
    assert "no manifest" not in out


def test_an_ik_solver_that_does_not_load_warns_once_and_solves_in_python(tmp_path, monkeypatch):
    """Rebuilt once, still not loading (here: every load refused): one CacheWarning, and the
    solve runs its Python path to the same answer."""
    import optarm
    from optarm import ik
    from optarm.robot.registry import URDF_DIR

    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(store, "loads", lambda library, symbols=(): "refused by the test")
    robot = optarm.Robot.from_urdf(URDF_DIR / "ur4.urdf", ee_frame="ee_link", name="ur4_vm")
    target = ik.PositionRoll([0.3, 0.1, 0.2, 0.4])
    q0 = np.array([0.1, -0.3, 0.5, 0.2])
    with pytest.warns(CacheWarning, match="did not build or load .*refused by the test"):
        first = ik.solve(robot, target, q0, method="qp")
    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheWarning)
        second = ik.solve(robot, target, q0, method="qp")   # (warned once)
    assert first.converged and second.converged
    np.testing.assert_allclose(first.q, second.q, rtol=0, atol=1e-12)


def test_a_lock_that_is_a_fifo_is_replaced_not_waited_on(tmp_path, monkeypatch):
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    library = cached_library([square_function("square_fifo")], "square_fifo")
    (library.parent / store.MANIFEST).unlink()
    (library.parent / ".lock").unlink(missing_ok=True)
    os.mkfifo(library.parent / ".lock")
    assert cached_library([square_function("square_fifo")], "square_fifo") == library
    assert store.verified(library) and (library.parent / ".lock").is_file()


def test_clear_removes_the_stores_entries_and_nothing_else(tmp_path, monkeypatch):
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    mine = tmp_path / "Documents" / "important"
    mine.mkdir(parents=True)
    (mine / "a.txt").write_text("keep")
    lookalike = tmp_path / "notes_0123456789abcdef0123"   # an entry's name, not its contents
    lookalike.mkdir()
    (lookalike / "plan.txt").write_text("keep too")
    library = cached_library([square_function("square_clear")], "square_clear")
    count, _ = store.clear()
    assert count == 1 and not library.exists()
    assert (mine / "a.txt").read_text() == "keep" and (lookalike / "plan.txt").exists()


def test_a_foreign_library_under_a_matching_manifest_is_rebuilt(tmp_path, monkeypatch):
    """Another library's code with a manifest recording its own digest verifies, but has none
    of the symbols: it is found by loading and rebuilt once."""
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    library = cached_library([square_function("square_foreign")], "square_foreign")
    other = cached_library([square_function("square_stranger")], "square_stranger")
    copy = tmp_path / "copy.so"
    copy.write_bytes(other.read_bytes())
    os.replace(copy, library)
    store.record(library, function="square_foreign")   # its manifest matches the stranger
    assert store.verified(library)
    assert cached_library([square_function("square_foreign")], "square_foreign") == library
    f = ca.external("square_foreign", str(library))
    np.testing.assert_allclose(np.asarray(f([1, 2, 3])).ravel(), [2, 5, 10])


def test_entries_of_one_structure_are_replaced_not_piled_up(tmp_path, monkeypatch):
    """A library whose name is one structure's keeps its `store.KEEP` newest entries; other
    names (a robot's `fk` of another robot, say) are never touched."""
    monkeypatch.setenv("OPTARM_CACHE_DIR", str(tmp_path))
    old = time.time() - 3600
    texts = [f"/* version {k} */" for k in range(4)]
    built = []
    for k, text in enumerate(texts):
        library = cached_library([square_function("square_one")], "square_one", source=text,
                                 replaces=True)
        os.utime(library.parent, (old + k, old + k))   # settled builds, oldest first
        built.append(library.parent)
    other = cached_library([square_function("square_two")], "square_two")
    os.utime(other.parent, (old, old))
    cached_library([square_function("square_one")], "square_one", source="/* new */",
                   replaces=True)
    left = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("square_one_"))
    assert len(left) == store.KEEP and built[-1].name in left
    assert other.parent.exists() and store.verified(other)


_SOLVE_ONE = """
import sys, numpy as np, optarm
from optarm import ik
from optarm.compile.store import entries
robot = optarm.load_robot("ur4")
k = int(sys.argv[1])
target = robot.fk(robot.mid_limits + 0.1 * k)[:3, 3]
task = ik.Position(target, weight=[1.0, 1.0, 1.0 + k], tolerance=1e-4 * k)
solver = ik.Solver(robot, [task], method="qp")
assert solver.compiled(wait=True)
assert solver.solve(robot.mid_limits).converged
print(sorted(e["entry"] for e in entries() if e["entry"].startswith("ik_")))
"""


def test_one_structure_is_built_once_across_processes(tmp_path):
    """(Issue 31: the C source carried the first target, so every process rebuilt.) Three
    processes, three targets, weights and tolerances of one structure: one build."""
    env = {**os.environ, "OPTARM_CACHE_DIR": str(tmp_path)}
    seen = []
    for k in range(3):
        proc = subprocess.run([sys.executable, "-c", _SOLVE_ONE, str(k)], capture_output=True,
                              text=True, env=env, timeout=600)
        assert proc.returncode == 0, proc.stderr
        seen.append(proc.stdout.strip())
    assert len(set(seen)) == 1 and seen[0].count("ik_") == 1, seen
