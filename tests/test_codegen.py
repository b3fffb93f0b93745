"""C code generation: compiled equals symbolic, standalone builds, cache, refusals, batches."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import cached_robot, random_q

import optarm
from optarm import codegen
from optarm.cli import main
from optarm.compile import compiler, jit_enabled

TOL_COMPILED = 1e-12
EXAMPLE_C = Path(__file__).parents[1] / "examples" / "c" / "main.c"


def _inputs(f, rng, q):
    """Random inputs of a function, q within the limits where it takes q."""
    out = []
    for i in range(f.n_in()):
        name, shape = f.name_in(i), (f.size1_in(i), f.size2_in(i))
        if name == "q":
            out.append(q.reshape(shape))
        elif name in ("weight", "damping", "dt"):
            out.append(np.full(shape, 0.01))
        elif name == "lower":
            out.append(np.full(shape, -1.0))
        elif name == "upper":
            out.append(np.full(shape, 1.0))
        elif name == "target" and f.size1_in(i) == 12:
            out.append(np.r_[rng.uniform(-0.5, 0.5, 3), np.eye(3).ravel()].reshape(shape))
        else:
            out.append(rng.uniform(-1, 1, shape))
    return out


@pytest.mark.parametrize("name", ["ur5", "odd"])
def test_every_exportable_function_compiled_equals_symbolic(name, tmp_path):
    robot = cached_robot(name)
    functions = list(codegen.EXPORTABLE)
    lib = codegen.compile(robot, functions, directory=tmp_path)
    rng = np.random.default_rng(0)
    worst = 0.0
    for q in random_q(robot, rng, 10):
        for fname in functions:
            symbolic = codegen.EXPORTABLE.build(robot, fname)
            args = _inputs(symbolic, rng, q)
            ours = lib.call(fname, *args)
            ref = [np.array(v) for v in symbolic.call(args)]
            ours = ours if isinstance(ours, tuple) else (ours,)
            for a, b in zip(ours, ref, strict=True):
                worst = max(worst, float(np.abs(a.reshape(b.shape) - b).max()))
    assert worst < TOL_COMPILED, worst
    # the Robot-like methods
    q = random_q(robot, rng)
    assert np.abs(lib.fk(q) - robot.fk(q)).max() < TOL_COMPILED
    assert np.abs(lib.rnea(q, q, q) - robot.rnea(q, q, q)).max() < TOL_COMPILED
    assert np.abs(lib.mass_matrix(q) - robot.mass_matrix(q)).max() < TOL_COMPILED


def test_batched_variant_equals_single_calls(tmp_path):
    robot = cached_robot("ur5")
    lib = codegen.compile(robot, ("fk_batch", "rnea_batch"), directory=tmp_path, batch=50)
    rng = np.random.default_rng(1)
    qs = random_q(robot, rng, 50)
    T = lib.call("fk_batch", qs.T)
    assert T.shape == (4, 200)
    for k in (0, 17, 49):
        assert np.abs(T[:, 4 * k:4 * k + 4] - robot.fk(qs[k])).max() < TOL_COMPILED
    tau = lib.call("rnea_batch", qs.T, qs.T, qs.T, np.tile([[0], [0], [-9.81]], 50),
                   np.zeros((6, 50)))
    assert np.abs(tau[:, 3] - robot.rnea(qs[3], qs[3], qs[3])).max() < TOL_COMPILED


def test_robot_batch_equals_single_calls():
    robot = cached_robot("panda")
    rng = np.random.default_rng(2)
    qs = random_q(robot, rng, 600)  # more than one mapped chunk, and a padded last one
    T = robot.batch("fk", qs)
    J = robot.batch("jacobian", qs, frame="panda_link5")
    tau = robot.batch("rnea", qs, qs, qs)
    qdd = robot.batch("forward_dynamics", qs, qs, qs)
    for k in (0, 255, 256, 599):
        assert np.abs(T[k] - robot.fk(qs[k])).max() < TOL_COMPILED
        assert np.abs(J[k] - robot.jacobian(qs[k], "panda_link5")).max() < TOL_COMPILED
        assert np.abs(tau[k] - robot.rnea(qs[k], qs[k], qs[k])).max() < TOL_COMPILED
        assert np.abs(qdd[k] - robot.forward_dynamics(qs[k], qs[k], qs[k])).max() < 1e-10
    with pytest.raises(optarm.InputError, match=r"must have shape \(N, 7\)"):
        robot.batch("fk", qs[:, :3])
    with pytest.raises(optarm.InputError, match="takes 3 arrays"):
        robot.batch("rnea", qs)


def test_generated_c_builds_standalone_and_the_example_prints_the_same_numbers(tmp_path):
    robot = cached_robot("ur5")
    code = codegen.generate(robot, ("fk", "rnea", "jacobian_batch"), tmp_path, prefix="ur5")
    assert code.symbols == ["ur5_fk", "ur5_rnea", "ur5_jacobian_batch"]
    header = code.header.read_text()
    assert "int ur5_fk(const casadi_real** arg" in header and "ur5_rnea_work" in header
    assert "casadi.h" not in code.source.read_text()  # no CasADi needed
    cc = compiler()
    subprocess.run([cc, "-O3", "-c", str(code.source), "-o", str(tmp_path / "ur5.o")],
                   check=True)
    exe = tmp_path / "demo"
    subprocess.run([cc, "-O3", "-I", str(tmp_path), str(EXAMPLE_C), str(code.source), "-lm",
                    "-o", str(exe)], check=True)
    q = np.array([0.3, -1.1, 0.7, 0.2, -0.4, 1.0])
    out = subprocess.run([str(exe), *(f"{v:.17g}" for v in q)], check=True, capture_output=True,
                         text=True).stdout.splitlines()
    position = np.array(out[0].split()[1:], dtype=float)
    torques = np.array(out[1].split()[2:], dtype=float)
    assert np.abs(position - robot.fk(q)[:3, 3]).max() < 1e-11
    assert np.abs(torques - robot.gravity(q)).max() < 1e-11
    assert "ur5_fk" in code.readme.read_text()


def test_compiled_libraries_are_cached(tmp_path):
    robot = cached_robot("ur4")
    first = codegen.compile(robot, ("fk", "gravity"), directory=tmp_path)
    stamp = first.path.stat().st_mtime_ns
    second = codegen.compile(robot, ("fk", "gravity"), directory=tmp_path)
    assert not first.reused and second.reused
    assert second.path == first.path and second.path.stat().st_mtime_ns == stamp
    other = codegen.compile(robot, ("fk",), directory=tmp_path)
    assert other.path != first.path  # another function set, another library


@pytest.mark.parametrize("kwargs, message", [
    ({"prefix": "my-robot"}, "The prefix 'my-robot' is not a C identifier"),
    ({"prefix": "1robot"}, "The prefix '1robot' is not a C identifier"),
    ({"functions": ("fk", "rnea;rm")}, "The function name 'rnea;rm' is not a C identifier"),
    ({"functions": ("fk", "inverse")}, "Cannot export 'inverse'. Exportable functions: fk,"),
    ({"functions": ()}, "Name at least one function"),
])
def test_bad_names_are_refused_before_any_file_is_written(tmp_path, kwargs, message):
    out = tmp_path / "out"
    with pytest.raises(optarm.InputError, match=message):
        codegen.generate(cached_robot("ur4"), **{"functions": ("fk",), **kwargs}, directory=out)
    with pytest.raises(optarm.InputError, match=message):
        codegen.compile(cached_robot("ur4"), **{"functions": ("fk",), **kwargs}, directory=out)
    assert not out.exists()


def test_missing_compiler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-cc")
    assert not jit_enabled()
    with pytest.raises(optarm.errors.CompilerError, match="'no-such-cc' is not on the PATH"):
        codegen.compile(cached_robot("ur4"), ("fk",), directory=tmp_path)
    # the solvers fall back to CasADi's virtual machine
    robot = optarm.load_robot("ur4")
    assert np.isfinite(robot.fk(np.zeros(4))).all()


def test_failing_compiler_reports_its_output(tmp_path, monkeypatch):
    fake = tmp_path / "fakecc"
    fake.write_text("#!/bin/sh\necho 'fakecc: broken' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    with pytest.raises(optarm.errors.CompilerError, match="fakecc: broken"):
        codegen.compile(cached_robot("ur4"), ("fk",), directory=tmp_path / "lib")


def test_cli_codegen(tmp_path, capsys):
    assert main(["codegen", "ur4", "--functions", "fk,rnea", "--out", str(tmp_path),
                 "--compile"]) == 0
    out = capsys.readouterr().out
    assert "functions: ur4_fk, ur4_rnea" in out and "compiled" in out
    assert (tmp_path / "ur4.c").exists() and (tmp_path / "README.md").exists()
    proc = subprocess.run([sys.executable, "-m", "optarm", "codegen", "ur4", "--functions",
                           "fk,x y", "--out", str(tmp_path / "no")], capture_output=True,
                          text=True)
    assert proc.returncode == 2 and "not a C identifier" in proc.stderr
    assert not (tmp_path / "no").exists()


def test_huge_generated_units_compile_unoptimized_others_as_asked(monkeypatch):
    """(Issue 32, item 8: a 300-constraint problem's C took 14 GB in the compiler at -O3.)
    OPTARM_OPT lowers every build's level (the suite's -O0) and keys the builds apart."""
    from optarm.compile.background import HUGE_SOURCE, sized_flags
    from optarm.compile.cache import FLAGS, cache_key

    def source(*sizes):   # C functions of about these many bytes each
        return "".join("int f(void) {\n" + "x;" * (size // 2) + "\n}\n" for size in sizes)

    monkeypatch.delenv("OPTARM_OPT", raising=False)
    assert sized_flags(FLAGS, source(HUGE_SOURCE - 100)) == FLAGS
    assert sized_flags(FLAGS, source(HUGE_SOURCE + 100)) == ("-O0", "-fPIC", "-shared")
    assert sized_flags(("-O1", "-fPIC"), source(10 * HUGE_SOURCE)) == ("-O0", "-fPIC")
    # many functions of moderate size keep their level (GCC's cost grows per function)
    assert sized_flags(FLAGS, source(*[HUGE_SOURCE // 3] * 5)) == FLAGS
    plain = cache_key("a function")
    monkeypatch.setenv("OPTARM_OPT", "-O1")
    assert sized_flags(FLAGS, source(10)) == ("-O1", "-fPIC", "-shared")
    assert sized_flags(FLAGS, source(HUGE_SOURCE + 100)) == ("-O0", "-fPIC", "-shared")  # lower
    assert sized_flags(("-O0", "-fPIC"), source(10)) == ("-O0", "-fPIC")
    assert cache_key("a function") != plain
    monkeypatch.setenv("OPTARM_OPT", "-Ofast")
    with pytest.raises(optarm.OptarmError, match="OPTARM_OPT must be one of -O0, -O1"):
        sized_flags(FLAGS, source(10))
