"""Comparison studies: files, summary recomputed from the rows, determinism, Dask, errors."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest
from conftest import cached_robot

import optarm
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
        for r in group:  # the success criterion, recomputed
            ok = (float(r["position_error"]) < 1e-5 and float(r["orientation_error"]) < 1e-5
                  and r["within_limits"] == "True")
            assert (r["success"] == "True") == ok
            if not ok:
                assert float(r["charged_time_s"]) >= 0.05
    md = (out / "summary.md").read_text()
    assert "| ur5 | qp |" in md and "failures charged" in md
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
     "targets must be a list of 3-number lists"),
    ('tolerance = 1e-5', 'tolerance = = 1', "TOML syntax error"),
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

    with pytest.raises(optarm.SolverNotFound, match="Unknown peer 'kdl'. Available: 'pink'"):
        peers.make_peer("kdl", cached_robot("ur5"), 1e-5, 0.005)
    error = optarm.PeerError("rtb-lm", "ur5", "rtb found 5 joints instead of 6")
    assert isinstance(error, optarm.OptarmError) and not isinstance(error, ImportError)
    assert str(error) == "The 'rtb-lm' peer cannot solve for ur5: rtb found 5 joints instead of 6."
