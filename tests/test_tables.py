"""Each fact of a compiled program declared once: statuses, options, their C and Python forms.

The status names are written once (`optarm.status`); the C enums, the code maps and the docs
are generated from the programs' tables. The options' defaults and rules are declared once (the
options classes, the tick's table); the C structs, the ctypes mirrors, the C defaults and the C
checks are generated from them, and these tests compile the generated C and read it back.
"""

from __future__ import annotations

import ast
import ctypes
import dataclasses
import inspect
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import cached_robot

import optarm
from optarm import ik
from optarm.compile import compiler, jit_enabled
from optarm.compile.tables import Check
from optarm.ik.options import IK_INFO, IK_OPTIONS, GaussNewtonOptions, NLPOptions, QPOptions
from optarm.ik.result import IK_STATUSES
from optarm.ik.velocity.options import TICK_INFO, TICK_OPTIONS, TICK_STATUS_TABLE
from optarm.status import Status

PACKAGE = Path(optarm.__file__).parent

# String constants equal to a status name that name something else (checked by hand):
OTHER_MEANINGS = {
    ("ik/options.py", "max_iter"): "the option max_iter (its C member)",
    ("ik/solvers/nlp.py", "max_iter"): "sqpmethod's option max_iter",
    ("study/config.py", "max_iter"): "the option max_iter of a study",
    ("experiments/ik.py", "max_iter"): "the option max_iter of a problem file",
    ("experiments/ik.py", "converged"): "the expectation key 'converged' (a bool)",
    ("experiments/trajopt.py", "converged"): "the expectation key 'converged' (a bool)",
    ("cli.py", "ok"): "the key 'ok' of a check in the JSON report",
    ("trajectory/optimizer.py", "max_iter"): "the option max_iter of the trajectory solver",
    ("ik/solvers/native.py", "converged"): "the field converged (a bool) of an IKResult",
    ("ik/solvers/compiled.py", "converged"): "the field converged (a bool) of an IKResult",
}


def test_each_status_name_is_written_once():
    """No module but `optarm.status` writes a status name as a string: the others name the
    member (a comparison with "converged" elsewhere would drift from the table)."""
    names = {s.value for s in Status}
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE).as_posix()
        if relative == "status.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and node.value in names and isinstance(
                    node.value, str) and (relative, node.value) not in OTHER_MEANINGS:
                found.append(f"{relative}:{node.lineno} {node.value!r}")
    assert found == [], "\n".join(found)
    text = (PACKAGE / "status.py").read_text()
    assert all(text.count(f'"{name}"') == 1 for name in names)


def test_no_template_writes_a_status_enum_or_an_options_struct():
    """The C templates take the enums and structs from the tables (@STATUS_ENUM@, ...)."""
    for path in (PACKAGE / "compile" / "c").glob("*.in"):
        text = path.read_text()
        assert "typedef struct {\n  double tolerance;" not in text
        assert "typedef struct {\n  double dt;" not in text
        assert "@PU@_IK_SOLVED = 0" not in text and "@PU@_OK = 0" not in text


def test_the_status_tables_are_consistent():
    for table in (IK_STATUSES, TICK_STATUS_TABLE):
        codes = [row.code for row in table]
        assert len(set(codes)) == len(codes) and all(row.meaning for row in table)
        assert all(table.status(row.code) is row.status for row in table)
        assert {Status.BAD_INPUT, Status.BAD_OPTIONS} <= {r.status for r in table if r.code < 0}
    assert ik.TICK_STATUSES == tuple(r.status for r in TICK_STATUS_TABLE if r.code >= 0)
    assert set(ik.STATUSES) == {r.status for r in IK_STATUSES if r.code >= 0}


def test_option_rules_and_docs_come_from_one_declaration():
    """Every option of every method has a rule and a doc; the classes' docstrings list them
    with their defaults; `ik.solve`'s docstring lists every method's defaults."""
    from optarm.ik.options import rules

    for cls in (GaussNewtonOptions, QPOptions, NLPOptions):
        declared = rules(cls)
        assert set(declared) == {f.name for f in dataclasses.fields(cls)}
        for name, meta in declared.items():
            assert meta["doc"] and meta["check"] is not None
            assert f"``{name}``: " in cls.__doc__
            default = cls.__dataclass_fields__[name].default
            if default is not dataclasses.MISSING:
                assert f"{name}={default!r}" in ik.solve.__doc__
    assert QPOptions.__dataclass_fields__["max_iter"].default != \
        GaussNewtonOptions.__dataclass_fields__["max_iter"].default   # (its own default)


def test_the_tick_s_keyword_defaults_are_the_table_s():
    signature = inspect.signature(ik.VelocityController)
    for name in ("min_distance", "damping", "margin", "collision_gain"):
        assert signature.parameters[name].default == TICK_OPTIONS.member(name).default
    assert ik.Limits().configuration_gain == TICK_OPTIONS.member("configuration_gain").default


def _bad_values(check: Check) -> list[float]:
    if check.kind in ("bool", "any") or (check.kind == "int" and check.high >= 2**64 - 1):
        return []   # (a uint64_t takes every value)
    out = [math.nan]
    if check.low is not None:
        out.append(check.low - 1 if not check.open_low else check.low)
    if check.high is not None and check.high < 2**31:
        out.append(check.high + 1 if not check.open_high else check.high)
    if not check.infinite and check.kind == "float":
        out.append(math.inf)
    return out


_PROBE = r"""
#include <stddef.h>
#include <stdio.h>
#include "{header}"
int main(void) {{
  printf("%zu\n", sizeof({struct}));
{offsets}
  return 0;
}}
"""


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    if not jit_enabled():
        pytest.fail("no C compiler: the generated C cannot be checked here")
    robot = cached_robot("ur5")
    directory = tmp_path_factory.mktemp("tables")
    controller = ik.VelocityController(robot, [ik.Pose(robot.fk(robot.mid_limits))], 1e-3)
    optarm.codegen.generate(robot, ("ik_pose",), directory / "ik", prefix="t")
    optarm.codegen.generate(robot, controller, directory / "tick", prefix="k")
    return robot, directory


@pytest.mark.parametrize("kind", ["ik", "tick"])
def test_the_ctypes_mirrors_are_the_c_structs(exported, kind):
    """sizeof and every member's offset, printed by C from the generated header, equal the
    ctypes mirrors' (generated from the same table)."""
    robot, directory = exported
    sizes = {"nq": robot.nq, "tasks": 1}
    for table, struct in ((IK_OPTIONS, "t_ik_options"), (IK_INFO, "t_ik_info")) if kind == "ik" \
            else ((TICK_OPTIONS, "k_options"), (TICK_INFO, "k_info")):
        header = directory / kind / ("t.h" if kind == "ik" else "k.h")
        probe = directory / kind / f"probe_{struct}.c"
        probe.write_text(_PROBE.format(header=header, struct=struct, offsets="\n".join(
            f'  printf("%zu\\n", offsetof({struct}, {m.name}));' for m in table.members)))
        exe = probe.with_suffix("")
        subprocess.run([compiler(), "-std=c99", "-Wall", "-Werror", str(probe), "-o",
                        str(exe)], check=True)
        printed = [int(x) for x in subprocess.run([str(exe)], capture_output=True, text=True,
                                                   check=True).stdout.split()]
        mirror = table.ctypes("Mirror", sizes)
        assert printed == [ctypes.sizeof(mirror)] + [getattr(mirror, m.name).offset
                                                    for m in table.members], struct


def test_the_c_checks_refuse_what_the_python_rules_refuse(exported, tmp_path):
    """For every rule of the C options, a value Python refuses makes the generated C return
    BAD_OPTIONS, and the defaults pass both."""
    robot, directory = exported
    library = ctypes.CDLL(str(optarm.codegen.compile(robot, ("ik_pose",), directory=tmp_path,
                                                     prefix="c").path))
    Options = IK_OPTIONS.ctypes("Options", {"nq": robot.nq})
    make = library.c_ik_default_options
    make.restype = Options
    solve = library.c_ik_pose
    solve.restype = ctypes.c_int
    solve.argtypes = [ctypes.c_void_p] * 5
    T = robot.fk(robot.mid_limits).ravel("F").copy()
    q0, out = robot.mid_limits.copy(), np.zeros(robot.nq)

    def status(options) -> int:
        return solve(T.ctypes.data, q0.ctypes.data, ctypes.addressof(options), out.ctypes.data,
                     None)

    assert status(make()) == 0
    tried = 0
    for member in IK_OPTIONS.members:
        for bad in _bad_values(member.check):
            if member.c_type != "double" and not math.isfinite(bad):
                continue
            options = make()
            if member.size is None:
                setattr(options, member.name, int(bad) if member.c_type != "double" else bad)
            else:
                getattr(options, member.name)[0] = bad
            assert status(options) == IK_STATUSES.code[Status.BAD_OPTIONS], (member.name, bad)
            if member.python is not None and member.size is None:
                with pytest.raises(optarm.InputError, match=member.python):
                    member.check.python(member.python, bad, "ik.solve")
            tried += 1
    assert tried >= 15
