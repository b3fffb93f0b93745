"""Comparison studies: files, summary recomputed from the rows, determinism, Dask, errors."""

from __future__ import annotations

import csv
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot

import optarm
from optarm import ik
from optarm.errors import ProblemError
from optarm.study import COLUMNS, load_study, run_study, summarize

STUDY = """\
[study]
name = "small"
seed = 7
samples = 12
regime = "{regime}"
tolerance = 1e-5
time_budget = 0.05
robots = ["ur4", "ur5"]
task = "{task}"
restarts = 5
methods = ["gauss-newton", "qp", "nlp"]

[methods.qp]
solver = "daqp"
line_search = true
"""


def _study(tmp_path, regime="random", task="position", text=None):
    path = tmp_path / "study.toml"
    path.write_text(text or STUDY.format(regime=regime, task=task))
    return load_study(path)


def _read(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_small_study_end_to_end(tmp_path):
    study = _study(tmp_path)
    rows = run_study(study, tmp_path / "out", progress=False)
    out = tmp_path / "out"
    results = _read(out / "results.csv")
    assert list(results[0]) == list(COLUMNS)
    assert len(results) == len(rows) == 2 * 3 * 12
    assert {(r["robot"], r["method"]) for r in results} == {
        (r, m) for r in ("ur4", "ur5") for m in ("gauss-newton", "qp", "nlp")}
    assert sorted(int(r["sample"]) for r in results if r["method"] == "qp"
                  and r["robot"] == "ur5") == list(range(12))
    summary = _read(out / "summary.csv")
    assert len(summary) == 6
    for s in summary:
        group = [r for r in results if (r["robot"], r["method"]) == (s["robot"], s["method"])]
        success = [r["success"] == "True" for r in group]
        assert float(s["success_rate"]) == pytest.approx(np.mean(success))
        charged = [float(r["charged_time_s"]) for r in group]
        assert float(s["mean_time_ms"]) == pytest.approx(1e3 * np.mean(charged))
        assert float(s["p95_time_ms"]) == pytest.approx(1e3 * np.percentile(charged, 95))
        position = [float(r["position_error"]) for r in group]
        assert float(s["p98_position_error_mm"]) == pytest.approx(1e3 * np.percentile(position, 98))
        for r in group:  # the success criterion and the failure reason, recomputed
            reached = (float(r["position_error"]) < 1e-5
                       and float(r["orientation_error"]) < 1e-5)
            ok = reached and r["within_limits"] == "True"
            assert (r["success"] == "True") == ok
            if ok:
                assert r["failure"] == "" and r["message"] == ""
            else:
                assert float(r["charged_time_s"]) >= 0.05
                late = float(r["time_s"]) >= 0.05
                assert r["failure"] == ("limits" if reached else "budget" if late
                                        else "tolerance")
            for reason in ("tolerance", "limits", "budget", "error"):
                assert int(s[f"failures_{reason}"]) == sum(r["failure"] == reason
                                                           for r in group)
    md = (out / "summary.md").read_text()
    assert "| ur5 | qp |" in md and "failures charged" in md
    assert "| robot | method | tolerance | limits | budget | error |" in md
    assert f"- qp: optarm {optarm.__version__}; " in md and "solver daqp" in md
    assert "line_search True" in md and "restarts 5" in md
    assert (out / "success_rates.png").stat().st_size > 0 and (out / "times.png").exists()
    # the constrained methods solve these reachable targets
    assert all(float(s["success_rate"]) >= 0.9 for s in summary if s["method"] != "gauss-newton")


def _outcomes(rows):
    return [(r["robot"], r["method"], r["sample"], r["success"], r["iterations"],
             round(r["position_error"], 12)) for r in rows]


def test_same_outcomes_with_any_number_of_workers(tmp_path):
    study = _study(tmp_path, regime="tracik", task="pose")
    one = run_study(study, tmp_path / "one", workers=1, chunk=5, progress=False)
    two = run_study(study, tmp_path / "two", workers=2, chunk=5, progress=False)
    assert _outcomes(one) == _outcomes(two)


def test_dask_local_cluster_gives_the_single_process_results(tmp_path):
    study = _study(tmp_path, task="position_roll")
    local = run_study(study, tmp_path / "local", chunk=6, progress=False)
    cluster = run_study(study, tmp_path / "dask", dask="local", chunk=6, progress=False)
    assert _outcomes(local) == _outcomes(cluster)


def test_peers_run_side_by_side(tmp_path):
    text = STUDY.format(regime="tracik", task="pose").replace(
        'methods = ["gauss-newton", "qp", "nlp"]',
        'methods = ["qp", "tracik", "rtb-lm", "pinocchio-dls", "pink"]')
    text = text.replace('robots = ["ur4", "ur5"]', 'robots = ["ur5"]')
    rows = run_study(_study(tmp_path, text=text), tmp_path / "out", progress=False)
    summary = {s["method"]: s for s in summarize(rows)}
    assert set(summary) == {"qp", "tracik", "rtb-lm", "pinocchio-dls", "pink"}
    assert summary["tracik"]["success_rate"] >= 0.75 and summary["qp"]["success_rate"] >= 0.9
    # told the study's tolerance, a solver that claims success has it (own verdict sound)
    for method in ("qp", "tracik", "rtb-lm"):
        assert summary[method]["claimed_not_solved"] == 0, method


def test_tracik_is_judged_as_its_own_check_judges_it(tmp_path):
    """On the TRAC-IK protocol (Panda, whose solutions often lie on a float32 limit), every
    solution TRAC-IK returns is a success of the study and every one it does not return is not:
    the study charges it no failure it did not make. TRAC-IK gets a generous budget (0.5 s), so
    that the outcome does not depend on the machine's load; its rate at 5 ms is a benchmark's."""
    pytest.importorskip("trac_ik")
    text = STUDY.format(regime="tracik", task="pose").replace(
        'methods = ["gauss-newton", "qp", "nlp"]', 'methods = ["tracik"]').replace(
        'robots = ["ur4", "ur5"]', 'robots = ["panda"]').replace(
        "samples = 12", "samples = 300").replace("time_budget = 0.05", "time_budget = 0.5")
    text = text.split("[methods.qp]")[0]
    rows = run_study(_study(tmp_path, text=text), tmp_path / "out", progress=False)
    assert len(rows) == 300 and sum(r["claimed"] for r in rows) >= 270
    for r in rows:
        assert r["success"] == r["claimed"], r
    s = summarize(rows)[0]
    assert s["claimed_not_solved"] == 0 and s["solved_not_claimed"] == 0
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "- tracik: pytracik " in summary and "solve_type Speed, timeout_s 0.5" in summary


def test_every_failure_has_its_reason(tmp_path, monkeypatch):
    """A peer that raises is "error" (with its message), one that gives up late is "budget", one
    that returns a q outside the limits at the target is "limits": the study goes on."""
    from optarm import peers

    def raising(robot, tolerance, budget):
        def solve(T, seed):
            raise RuntimeError("the peer broke\non two lines")
        return peers.Peer("tracik", "pytracik", {}, solve)

    def slow(robot, tolerance, budget):
        def solve(T, seed):
            time.sleep(budget * 1.2)
            return seed.copy(), False
        return peers.Peer("pink", "pin-pink", {}, solve)

    def outside(robot, tolerance, budget):
        def solve(T, seed):   # the target's own q, but one joint a full turn away
            q = ik.solve(robot, ik.Pose(T), seed, method="qp").q
            q[0] += 2 * np.pi if q[0] < 0 else -2 * np.pi
            return q, True
        return peers.Peer("rtb-lm", "roboticstoolbox-python", {}, solve)

    for name, make in (("tracik", raising), ("pink", slow), ("rtb-lm", outside)):
        monkeypatch.setitem(peers.PEERS, name, make)
    text = STUDY.format(regime="tracik", task="pose").replace(
        'methods = ["gauss-newton", "qp", "nlp"]', 'methods = ["tracik", "pink", "rtb-lm"]')
    text = text.replace('robots = ["ur4", "ur5"]', 'robots = ["panda"]').replace(
        "samples = 12", "samples = 4").replace("time_budget = 0.05", "time_budget = 0.01")
    text = text.split("[methods.qp]")[0]
    rows = run_study(_study(tmp_path, text=text), tmp_path / "out", progress=False)
    by = {m: [r for r in rows if r["method"] == m] for m in ("tracik", "pink", "rtb-lm")}
    assert {r["failure"] for r in by["tracik"]} == {"error"}
    assert by["tracik"][0]["message"] == "RuntimeError: the peer broke on two lines"
    assert {r["failure"] for r in by["pink"]} == {"budget"}
    assert {r["failure"] for r in by["rtb-lm"]} == {"limits"}
    assert all(r["claimed"] and not r["success"] for r in by["rtb-lm"])
    results = _read(tmp_path / "out" / "results.csv")
    assert [r["failure"] for r in results] == [r["failure"] for r in rows]
    md = (tmp_path / "out" / "summary.md").read_text()
    assert "| panda | tracik | 0 | 0 | 0 | 4 | 0 | 0 | 0 |" in md   # (no scene: no collision)
    assert "| panda | pink | 0 | 0 | 4 | 0 | 0 | 0 | 0 |" in md
    assert "| panda | rtb-lm | 0 | 4 | 0 | 0 | 0 | 4 | 0 |" in md


def test_cli_compare(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(STUDY.format(regime="random", task="position").replace("samples = 12",
                                                                           "samples = 3"))
    proc = subprocess.run([sys.executable, "-m", "optarm", "compare", str(path), "--out",
                           str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "| ur4 | gauss-newton |" in proc.stdout and "18 results" in proc.stdout


BAD = [
    ('robots = ["ur4", "ur5"]', 'robots = []', "robots must be a non-empty list"),
    ('methods = ["gauss-newton", "qp", "nlp"]', 'methods = ["newton"]',
     r"methods \['newton'\] are unknown; available: gauss-newton, nlp, qp, tracik"),
    ('regime = "random"', 'regime = "warm"', "regime must be one of tracik, random"),
    ('seed = 7', 'seed = 7\nsampels = 3', r"unknown key\(s\) \['sampels'\] in \[study\]"),
    ('[methods.qp]', '[methods.tracik]',
     r"\[methods.tracik\] configures a method the study does not list"),
    ('solver = "daqp"', 'solvr = "daqp"', r"unknown key\(s\) \['solvr'\] in \[methods.qp\]"),
    ('samples = 12', 'samples = 12\ntargets = [[1, 2]]',
     "targets must be a non-empty list of 3-number lists"),
    ('samples = 12', 'samples = 12\ntargets = []',
     "targets must be a non-empty list of 3-number lists"),
    ('tolerance = 1e-5', 'tolerance = = 1', "TOML syntax error"),
    # fields checked for sense, not only type (a study that never ends, a traceback at run time)
    ('seed = 7', 'seed = -1', r"seed must be an integer in \[0, "),
    ('samples = 12', 'samples = 1000000000000000000',
     r"samples must be an integer in \[1, 10,000,000\]"),
    ('samples = 12', 'samples = 0', r"samples must be an integer in \[1, 10,000,000\]"),
    ('restarts = 5', 'restarts = 1000000000000000000',
     r"restarts must be an integer in \[0, 10,000\]"),
    ('time_budget = 0.05', 'time_budget = -1', "time_budget must be a number > 0. Got -1.0"),
    ('tolerance = 1e-5', 'tolerance = -1', "tolerance must be a number > 0"),
    ('tolerance = 1e-5', 'tolerance = nan', "tolerance must be a number, not nan"),
    ('[methods.qp]\nsolver = "daqp"\nline_search = true\n', '[methods]\nqp = 0\n',
     r"\[methods.qp\] must be a table \(keys = values\). Got 0"),
]


@pytest.mark.parametrize("old, new, message", BAD)
def test_bad_study_files(tmp_path, old, new, message):
    text = STUDY.format(regime="random", task="position")
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new))
    with pytest.raises(ProblemError, match=message):
        load_study(path)
    proc = subprocess.run([sys.executable, "-m", "optarm", "compare", str(path), "--out",
                           str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("option, message", [
    ("tol = -1", r"\[methods.qp\] The 'tol' option of ik.solve must be a float > 0"),
    ("restarts = 100000000", r"\[methods.qp\] restarts must be <= 10,000"),
    ('solver = "nope"', r"\[methods.qp\] Unknown .*'nope'"),
])
def test_method_options_are_checked_before_any_sample(tmp_path, option, message):
    text = STUDY.format(regime="random", task="position").replace('solver = "daqp"', option)
    with pytest.raises(ProblemError, match=message):
        run_study(_study(tmp_path, text=text), tmp_path / "out", progress=False)
    assert not (tmp_path / "out" / "results.csv").exists()


def test_peers_need_pose_tasks(tmp_path):
    text = STUDY.format(regime="random", task="position").replace(
        'methods = ["gauss-newton", "qp", "nlp"]', 'methods = ["tracik"]').replace(
        '[methods.qp]\nsolver = "daqp"\nline_search = true\n', "")
    with pytest.raises(ProblemError, match="solves full poses only"):
        run_study(_study(tmp_path, text=text), tmp_path / "o", progress=False)


def test_bench_cli_prints_ratios():
    proc = subprocess.run([sys.executable, "-m", "optarm", "bench", "--robots", "ur4",
                           "--functions", "fk,rnea", "--batch", "1000"], capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stdout.splitlines() if line.startswith("| ur4 |")]
    assert len(lines) == 2
    ratios = [float(line.split("|")[6]) for line in lines]
    assert all(r > 0 for r in ratios)


def test_a_missing_peer_says_what_to_install(tmp_path, monkeypatch):
    from optarm import peers
    from optarm.errors import MissingDependency

    def missing(robot, tolerance, budget):
        raise MissingDependency("pytracik", "peers", "The 'tracik' peer")

    monkeypatch.setitem(peers.PEERS, "tracik", missing)
    text = STUDY.format(regime="tracik", task="pose").replace(
        'methods = ["gauss-newton", "qp", "nlp"]', 'methods = ["qp", "tracik"]')
    message = r"method 'tracik' cannot run: .*pip install 'optarm\[peers\]'"
    with pytest.raises(ProblemError, match=message):
        run_study(_study(tmp_path, text=text), tmp_path / "o", progress=False)


def test_an_unknown_peer_lists_the_known_ones_and_a_mismatch_is_a_peer_error():
    from optarm import peers

    with pytest.raises(optarm.SolverNotFound,
                       match="Unknown peer 'kdl'. Available: 'analytic', 'eaik', 'pink'"):
        peers.make_peer("kdl", cached_robot("ur5"), 1e-5, 0.005)
    error = optarm.PeerError("rtb-lm", "ur5", "rtb found 5 joints instead of 6")
    assert isinstance(error, optarm.OptarmError) and not isinstance(error, ImportError)
    assert str(error) == "The 'rtb-lm' peer cannot solve for ur5: rtb found 5 joints instead of 6."


def test_pose_errors_are_components_in_the_target_frame():
    """KDL's diffRelative: a 2e-5 m error along world y is along the target's x when the target
    is turned 90° about z; a rotation about world x is about the target's -y then."""
    from optarm.study.judge import pose_errors
    target = np.eye(4)
    target[:3, :3] = pin.utils.rotate("z", np.pi / 2)
    reached = target.copy()
    reached[:3, 3] += [0.0, 2e-5, 0.0]
    reached[:3, :3] = pin.utils.rotate("x", 3e-5) @ target[:3, :3]
    position, rotation = pose_errors(reached, target)
    relative = pin.SE3(target[:3, :3], target[:3, 3]).actInv(
        pin.SE3(reached[:3, :3], reached[:3, 3]))
    assert np.allclose(relative.translation, [2e-5, 0, 0], atol=1e-15)
    assert position == pytest.approx(2e-5, abs=1e-15)
    assert np.allclose(pin.log3(relative.rotation), [0, -3e-5, 0], atol=1e-15)
    assert rotation == pytest.approx(3e-5, abs=1e-15)


def test_an_unreachable_dask_scheduler_is_one_clear_error(tmp_path, monkeypatch):
    from optarm.study import runner
    monkeypatch.setattr(runner, "DASK_TIMEOUT", 1)
    # the message names the patched timeout: the connection was given up after it (no bound on
    # wall time is asserted, the machine may be saturated)
    with pytest.raises(optarm.InputError, match="Cannot reach the Dask scheduler at "
                                                "'tcp://127.0.0.1:1' within 1 s"):
        run_study(_study(tmp_path), tmp_path / "out", dask="tcp://127.0.0.1:1", progress=False)


COMPOSED = """\
[study]
name = "composed"
seed = 3
samples = 30
regime = "tracik"
tolerance = 1e-5
time_budget = 0.05
robots = ["ur5"]
task = "pose"
task_tolerance = [0, 0, 0, 0, 0, inf]
methods = ["qp", "nlp", "tracik"]

[[tasks]]
type = "posture"
q = [0, -1.57, 1.57, 0, 0, 0]
weight = 1e-3
secondary = true
"""


def test_studies_take_composed_problems(tmp_path):
    """A free-yaw pose and a posture for optarm's methods; the judge ignores the free row."""
    pytest.importorskip("trac_ik")
    study = _study(tmp_path, text=COMPOSED)
    assert study.task_tolerance[5] == np.inf and study.tasks[0]["type"] == "posture"
    rows = run_study(study, tmp_path / "out", progress=False)
    for method in ("qp", "nlp"):
        solved = [r for r in rows if r["method"] == method and r["success"]]
        assert len(solved) >= 28
    from optarm.study.judge import pose_errors

    T = np.eye(4)
    yawed = np.eye(4)
    yawed[:3, :3] = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])   # 90° about the target z
    assert pose_errors(yawed, T)[1] > 1.5
    assert pose_errors(yawed, T, np.array([0, 0, 0, 0, 0, np.inf])) == (0.0, 0.0)
    bad = COMPOSED.replace("task_tolerance = [0, 0, 0, 0, 0, inf]", "task_tolerance = [0, 1]")
    with pytest.raises(optarm.ProblemError, match=r"task_tolerance must be 6 numbers"):
        _study(tmp_path, text=bad)
    bad = COMPOSED.replace('type = "posture"', 'type = "spin"')
    with pytest.raises(optarm.ProblemError, match=r"\[tasks\[0\]\] type must be one of"):
        run_study(_study(tmp_path, text=bad), tmp_path / "bad", progress=False)


def test_the_closed_form_is_a_solver_of_studies_and_solves_every_reachable_pose(tmp_path):
    text = STUDY.format(regime="tracik", task="pose").replace(
        'methods = ["gauss-newton", "qp", "nlp"]', 'methods = ["qp", "analytic"]')
    text = text.replace('robots = ["ur4", "ur5"]', 'robots = ["ur5"]')
    rows = run_study(_study(tmp_path, text=text), tmp_path / "out", progress=False)
    summary = {s["method"]: s for s in summarize(rows)}
    # every target is the pose of a configuration within the limits: a branch is inside
    assert summary["analytic"]["success_rate"] == 1.0
    assert summary["analytic"]["claimed_not_solved"] == 0
    text = text.replace('robots = ["ur5"]', 'robots = ["ur4"]')   # refused before a sample
    with pytest.raises(ProblemError, match="'analytic' peer cannot solve for ur4: not "
                                           "decomposable: 4 joints move"):
        run_study(_study(tmp_path, text=text), tmp_path / "out4", progress=False)


def test_eaik_is_a_peer_with_the_closed_form_and_each_success_names_the_branch_it_reached(
        tmp_path):
    """eaik (given optarm's axes) solves every pose, on the branch nearest the seed, as
    optarm's closed form does; the numerical solvers' successes are judged by the branch they
    reached (from random seeds a local solver often lands on another)."""
    text = STUDY.format(regime="random", task="pose").replace(
        'methods = ["gauss-newton", "qp", "nlp"]', 'methods = ["qp", "analytic", "eaik"]'
    ).replace('robots = ["ur4", "ur5"]', 'robots = ["ur5"]').replace("samples = 12",
                                                                   "samples = 30")
    rows = run_study(_study(tmp_path, text=text), tmp_path / "out", progress=False)
    by = {m: [r for r in rows if r["method"] == m] for m in ("qp", "analytic", "eaik")}
    for method in ("analytic", "eaik"):
        assert all(r["success"] and r["branch"] == "nearest" for r in by[method]), method
    for a, b in zip(by["analytic"], by["eaik"], strict=True):
        assert a["position_error"] < 1e-9 and b["position_error"] < 1e-9
    from optarm import peers

    robot = cached_robot("ur5")   # the same pick, the same q
    closed, theirs = (peers.make_peer(m, robot, 1e-5, 0.005) for m in ("analytic", "eaik"))
    rng = np.random.default_rng(3)
    for _ in range(20):
        T = robot.fk(rng.uniform(robot.lower, robot.upper))
        seed = rng.uniform(robot.lower, robot.upper)
        (qa, ca), (qb, cb) = closed(T, seed), theirs(T, seed)
        assert ca and cb
        np.testing.assert_allclose(qa, qb, atol=1e-9)
    numerical = [r["branch"] for r in by["qp"] if r["success"]]
    assert numerical and set(numerical) <= {"nearest", "other"}
    assert "other" in numerical   # (a random seed is often nearer another branch's basin)
    assert all(r["branch"] == "" for r in by["qp"] if not r["success"])
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "| ur5 | eaik | 30 | 0 | 100.0 % |" in summary
    with pytest.raises(optarm.PeerError, match="4 joints move"):
        peers.make_peer("eaik", cached_robot("ur4"), 1e-5, 0.005)


def test_a_study_with_a_scene_judges_every_method_by_its_clearance(tmp_path):
    """Targets clear of the shelf; "qp" and "nlp" solve clear of it; a solution closer than
    the clearance fails as "collision", whatever the method (Gauss-Newton knows no obstacles).
    """
    from pathlib import Path

    from optarm.study.clearance import collision_model

    shelf = Path(__file__).parents[1] / "problems" / "scenes" / "shelf.toml"
    text = STUDY.format(regime="random", task="pose").replace(
        'robots = ["ur4", "ur5"]', f'robots = ["ur5"]\nscene = "{shelf}"\nmin_distance = 0.01')
    study = _study(tmp_path, text=text)
    assert study.scene == str(shelf) and study.min_distance == 0.01
    rows = run_study(study, tmp_path / "out", progress=False)
    robot = cached_robot("ur5")
    cm = collision_model(study, robot)
    assert len(cm.obstacles) == 3
    from optarm.study.runner import _task_and_target

    for index in range(study.samples):   # every target's configuration was clear
        T = _task_and_target(study, robot, index)[1]
        assert np.isfinite(T).all()
    solved = {m: [r for r in rows if r["method"] == m and r["success"]]
              for m in ("gauss-newton", "qp", "nlp")}
    assert len(solved["qp"]) >= 10 and len(solved["nlp"]) >= 10
    collided = [r for r in rows if r["failure"] == "collision"]
    assert all(r["method"] == "gauss-newton" for r in collided)
    md = (tmp_path / "out" / "summary.md").read_text()
    assert "| tolerance | limits | budget | error | collision |" in md
