"""Problem files and `optarm solve`: the shipped set, the output, and bad files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from optarm.cli import main
from optarm.errors import ProblemError
from optarm.experiments import load_problem, load_problems, run_problem

PROBLEMS = Path(__file__).parents[1] / "problems"

GOOD = """\
[problem]
robot = "ur4"

[task]
type = "position_roll"
target = [-0.5, -0.2, 0.5, "pi/3"]

[solver]
q_init = [0.5, -1.5, 1.0, "-pi"]
line_search = true

[expect]
converged = true
max_iterations = 12
"""


def _write(tmp_path, text, name="p.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_every_shipped_problem_meets_its_expectations():
    problems = load_problems(PROBLEMS)
    assert len(problems) >= 18
    failed = [(o.problem.name, [c for c in o.checks if not c.ok])
              for o in map(run_problem, problems) if not o.passed]
    assert not failed


def test_shipped_problems_all_have_expectations():
    for problem in load_problems(PROBLEMS):
        assert problem.tables.get("expect"), problem.name


def test_expectations_are_really_checked(tmp_path):
    path = _write(tmp_path, GOOD.replace("max_iterations = 12", "max_iterations = 3"))
    outcome = run_problem(load_problem(path))
    assert not outcome.passed
    failed = [c for c in outcome.checks if not c.ok]
    assert [c.key for c in failed] == ["max_iterations"] and failed[0].actual == 10


def test_pi_expressions():
    problem = load_problem(PROBLEMS / "lab_2_4_elbow_up.toml")
    import numpy as np

    assert problem.reader("task").vector("target", 4)[3] == np.pi / 3


def test_cli_table_and_exit_status(tmp_path, capsys):
    good = _write(tmp_path, GOOD, "good.toml")
    assert main(["solve", str(good)]) == 0
    out = capsys.readouterr().out
    assert "good" in out and "converged" in out and "ok" in out
    assert "1 of 1 problems met their expectations." in out
    bad = _write(tmp_path, GOOD.replace("max_iterations = 12", "max_iterations = 3"), "bad.toml")
    assert main(["solve", str(bad)]) == 1
    assert "FAIL max_iterations: expected 3.0, got 10" in capsys.readouterr().out


def test_a_log_sees_each_problem_start(tmp_path, capsys):
    """(Issue 32: off a terminal `optarm solve` printed nothing until the end.)"""
    for name in ("first", "second"):
        _write(tmp_path, GOOD, f"{name}.toml")
    assert main(["solve", str(tmp_path)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert [line for line in err if line.startswith("solving")] == [
        "solving 1/2: first", "solving 2/2: second"]


def test_cli_json(tmp_path, capsys):
    good = _write(tmp_path, GOOD, "good.toml")
    assert main(["solve", str(good), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc[0]["problem"] == "good" and doc[0]["status"] == "converged"
    assert doc[0]["iterations"] == 10 and doc[0]["passed"] is True
    assert len(doc[0]["q"]) == 4


BAD_FILES = [
    (GOOD.replace("line_search = true", "line_search = = true"),
     r"TOML syntax error: .*\(at line 10"),
    (GOOD.replace("line_search = true", "line_serch = true"),
     r"unknown key\(s\) \['line_serch'\] in \[solver\]; allowed: method, q_init, line_search"),
    (GOOD.replace('target = [-0.5, -0.2, 0.5, "pi/3"]', "target = [-0.5, -0.2, 0.5]"),
     r"\[task\] target must have 4 entries. Got 3."),
    (GOOD.replace("[solver]", '[solver]\nmethod = "newton"'),
     r"\[solver\] method must be one of gauss-newton"),
    (GOOD.replace('type = "position_roll"', 'type = "spin"'),
     r"\[task\] type must be one of position, orientation, pose, position_roll"),
    (GOOD.replace('type = "position_roll"', 'type = "orientation"'),
     r"\[task\] a 'orientation' task takes type, frame, weight, tolerance, name, rpy; not "
     r"\['target'\]"),
    (GOOD + "\n[extra]\nx = 1\n", r"unknown table\(s\) \['extra'\]"),
    (GOOD.replace('robot = "ur4"', 'robot = "ur9"'), "Unknown robot 'ur9'"),
    (GOOD.replace('"-pi"]', '"-tau"]'), "must be a number or an expression of pi"),
    (GOOD.replace('"-pi"]', '"(-1)**0.5"]'), "must be a number or an expression of pi"),
    (GOOD.replace("line_search = true", "line_search = 1"), "line_search must be true or false"),
    (GOOD.replace("[expect]", "[expect]\nmax_speed = 3"),
     r"unknown key\(s\) \['max_speed'\] in \[expect\]"),
    (GOOD.replace("[expect]", "[collision]\nspheres = [[0.4, 0, 0.3]]\n[expect]"),
     r"\[collision\] spheres must be a list of at least 1 lists of 4 numbers"),
    (GOOD.replace("[expect]", "[collision]\nspheres = [[0.4, 0, 0.3, -1]]\n[expect]"),
     r"\[collision\] spheres: The 'radius' option of collision.Sphere must be a float >= 0. "
     r"Got -1.0"),
    (GOOD.replace("[expect]", "[collision]\ncubes = [[0.4, 0, 0.3, 1]]\n[expect]"),
     r"unknown key\(s\) \['cubes'\] in \[collision\]"),
    (GOOD.replace("[expect]", "[collision]\nboxes = [[0.4, 0, 0.3, 1]]\n[expect]"),
     r"boxes must be a list of at least 1 lists of 9 numbers"),
    # fields validated for sense, not only type (issue 16's examples)
    (GOOD.replace("line_search = true", "line_search = true\ntol = nan"),
     r"\[solver\] tol must be a number, not nan"),
    (GOOD.replace("line_search = true", "line_search = true\ntol = -1"),
     "The 'tol' option of ik.solve must be a float > 0. Got -1.0"),
    (GOOD.replace("line_search = true", 'line_search = "abc"'),
     r"\[solver\] line_search must be true or false. Got 'abc'"),
    (GOOD.replace("line_search = true", "line_search = []"),
     r"\[solver\] line_search must be true or false. Got \[\]"),
    (GOOD.replace("line_search = true", 'method = "qp"\nrestarts = 1000000000000000000'),
     r"'restarts' option of ik.solve must be an integer in \[0, 2147483647\]"),
    (GOOD.replace("line_search = true", 'method = "qp"\ntime_budget = -1'),
     "'time_budget' option of ik.solve must be a float >= 0. Got -1.0"),
    (GOOD.replace('"pi/3"]', '"' + "-" * 5000 + '1"]'),
     r"\[task\] target must be a number or an expression of pi"),
    (GOOD.replace('"pi/3"]', str(10**400) + "]"), r"\[task\] target is beyond the float range"),
    (GOOD.replace('[problem]\nrobot = "ur4"', "problem = 5"),
     r"\[problem\] must be a table \(keys = values\). Got 5"),
]


@pytest.mark.parametrize("text, message", BAD_FILES)
def test_bad_files_give_one_clear_line_and_exit_2(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ProblemError, match=message):
        run_problem(load_problem(path))
    proc = subprocess.run([sys.executable, "-m", "optarm", "solve", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("optarm solve: error:"), proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_file_that_is_not_utf8_is_one_clear_line(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(GOOD.replace('robot = "ur4"', 'robot = "ur4"\nname = "r\xe9sum\xe9"')
                     .encode("latin-1"))
    with pytest.raises(ProblemError, match=r"not UTF-8 text \(byte \d+\); TOML files are UTF-8"):
        load_problem(path)
    proc = subprocess.run([sys.executable, "-m", "optarm", "solve", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_missing_path_and_empty_folder(tmp_path):
    with pytest.raises(ProblemError, match="no such file or folder"):
        load_problems(tmp_path / "nothing.toml")
    with pytest.raises(ProblemError, match="no \\*.toml problem files"):
        load_problems(tmp_path)
