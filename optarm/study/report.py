"""The files a study writes: results.csv, summary.csv, summary.md and plots."""

from __future__ import annotations

import csv
import math
import sys
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from optarm import plots
from optarm.benchmark import machine
from optarm.errors import MissingDependency
from optarm.study.config import Study

__all__ = ["COLUMNS", "summarize", "write_results", "summary_markdown", "progress_bar"]

COLUMNS = ("robot", "method", "sample", "success", "failure", "time_s", "charged_time_s",
           "iterations", "position_error", "orientation_error", "within_limits", "within_budget",
           "claimed", "branch", "message")
"""Columns of results.csv. success: within the tolerance and the limits (deterministic for
optarm's methods); failure: empty on success, else why (`FAILURES`: tolerance, limits, budget,
error, collision); within_budget: time_s <= time_budget (timing-dependent); charged_time_s:
time_s for a success, at least the budget for a failure; branch: for a solved plain pose
study, "nearest" when the solution is the closed-form branch nearest the seed, "other" when
another ("" not judged: the chain does not decompose); position_error, orientation_error: for
pose tasks the largest component of the error twist in the target's frame (`runner.pose_errors`,
TRAC-IK's own test), else the largest world-axis position error and the roll error
(position_roll) or 0; claimed: the solver's own verdict of success (optarm: status converged;
TRAC-IK: a solution returned; rtb: solution.success; the loops: their stopping test); message:
what a solver raised, if it did."""

FAILURES = ("tolerance", "limits", "budget", "error", "collision")
"""Why a sample failed, in this order of precedence: the solver raised ("error"); its q misses
the target by the tolerance, after at least the time budget ("budget") or sooner
("tolerance"); it reaches the target outside the joint limits ("limits"); in a study with a
scene, it reaches it closer than the clearance to a collision ("collision")."""


def _percentile(values: Iterable[float], q: float) -> float:
    values = list(values)
    return float(np.percentile(values, q)) if values else math.nan


def summarize(rows: list[dict]) -> list[dict]:
    """Per robot × method: success rate, time statistics, 98th-percentile errors.

    Args:
        rows: the result rows of `run_chunk`.

    Returns:
        One dict per (robot, method), in the order first seen: samples, success rates, mean,
        median, p95 and p99 times [ms] (failures charged the budget), p98 errors [mm, rad],
        failure counts per reason, the disagreements with the solvers' own verdicts, and the
        successes on the closed-form branch nearest the seed and on another.
    """
    groups: dict[tuple[str, str], list[dict]] = {}
    for row in rows:
        groups.setdefault((row["robot"], row["method"]), []).append(row)
    summary = []
    for (robot, method), group in groups.items():
        charged = [r["charged_time_s"] for r in group]
        good = [r["time_s"] for r in group if r["success"]]
        summary.append({
            "robot": robot, "method": method, "samples": len(group),
            "success_rate": sum(r["success"] for r in group) / len(group),
            "success_within_budget_rate": sum(r["success"] and r["within_budget"]
                                              for r in group) / len(group),
            "mean_time_ms": 1e3 * float(np.mean(charged)),
            "mean_success_time_ms": 1e3 * float(np.mean(good)) if good else math.nan,
            "median_time_ms": 1e3 * _percentile(charged, 50),
            "p95_time_ms": 1e3 * _percentile(charged, 95),
            "p99_time_ms": 1e3 * _percentile(charged, 99),
            "p98_position_error_mm": 1e3 * _percentile((r["position_error"] for r in group), 98),
            "p98_orientation_error_rad": _percentile((r["orientation_error"] for r in group), 98),
            **{f"failures_{reason}": sum(r["failure"] == reason for r in group)
               for reason in FAILURES},
            "claimed_not_solved": sum(r["claimed"] and not r["success"] for r in group),
            "solved_not_claimed": sum(r["success"] and not r["claimed"] for r in group),
            "nearest_branch": sum(r.get("branch") == "nearest" for r in group),
            "other_branch": sum(r.get("branch") == "other" for r in group),
        })
    return summary


def write_results(study: Study, rows: list[dict], out: Path,
                  solvers: dict[str, str] | None = None) -> None:
    """results.csv, summary.csv, summary.md and (with matplotlib) the plots.

    Args:
        study: the `Study`.
        rows: its result rows (`COLUMNS`).
        out: the output folder (created).
        solvers: {method: its package version and settings} for the summary.
    """
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    summary = summarize(rows)
    with open(out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(summary[0]))
        writer.writeheader()
        for row in summary:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    (out / "summary.md").write_text(summary_markdown(study, summary, solvers))
    try:
        plots.study_summary(summary, rows, out)
    except MissingDependency:
        pass


def summary_markdown(study: Study, summary: list[dict],
                     solvers: dict[str, str] | None = None) -> str:
    """The summary as Markdown: the protocol, the table, failures by reason, the solvers.

    Args:
        study: the `Study` (its protocol: samples, seed, regime, task, tolerance, budget).
        summary: the rows of `summarize`.
        solvers: {method: package version and settings} (None: no solvers section).

    Returns:
        The Markdown text.
    """
    lines = [f"# Study {study.name}", "",
             f"{study.samples} samples per robot, seed {study.seed}, regime '{study.regime}', "
             f"task '{study.task}', tolerance {study.tolerance:g} per axis, budget "
             f"{study.time_budget * 1e3:g} ms (a failure is charged the budget), "
             f"success requires the joint limits (judged with one float32 ulp of slack, the "
             f"same for every method).", "", machine(), "",
             "| robot | method | solved | solved within budget | mean ms (failures charged) | "
             "mean ms (successes) | median ms | p95 ms | p99 ms | p98 position mm | "
             "p98 orientation rad |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        lines.append(
            f"| {s['robot']} | {s['method']} | {100 * s['success_rate']:.2f} % | "
            f"{100 * s['success_within_budget_rate']:.2f} % | "
            f"{s['mean_time_ms']:.3f} | {s['mean_success_time_ms']:.3f} | "
            f"{s['median_time_ms']:.3f} | {s['p95_time_ms']:.3f} | {s['p99_time_ms']:.3f} | "
            f"{s['p98_position_error_mm']:.2e} | {s['p98_orientation_error_rad']:.2e} |")
    lines += ["", "Failures by reason (tolerance: missed the target before the budget; budget: "
              "missed it after at least the budget; limits: reached it outside the joint "
              "limits; error: the solver raised; collision: reached it closer than the clearance "
              "to a collision, in a study with a scene), and where this study's test and the "
              "solver's "
              "own verdict differ:", "",
              "| robot | method | " + " | ".join(FAILURES)
              + " | claimed, not solved | solved, not claimed |",
              "|---|---|" + "---|" * (len(FAILURES) + 2)]
    for s in summary:
        counts = " | ".join(str(s[f"failures_{reason}"]) for reason in FAILURES)
        lines.append(f"| {s['robot']} | {s['method']} | {counts} | {s['claimed_not_solved']} | "
                     f"{s['solved_not_claimed']} |")
    judged = [s for s in summary if s["nearest_branch"] + s["other_branch"]]
    if judged:
        lines += ["", "Which closed-form branch each success reached (`ik.all_solutions` of the "
                  "target, each branch as its equivalent inside the limits nearest the seed): "
                  "the one nearest the seed, or another:", "",
                  "| robot | method | nearest the seed | another | share nearest |",
                  "|---|---|---|---|---|"]
        for s in judged:
            total = s["nearest_branch"] + s["other_branch"]
            lines.append(f"| {s['robot']} | {s['method']} | {s['nearest_branch']} | "
                         f"{s['other_branch']} | {100 * s['nearest_branch'] / total:.1f} % |")
    if solvers:
        lines += ["", "Solvers (package version; settings):", ""]
        lines += [f"- {method}: {text}" for method, text in solvers.items()]
    return "\n".join(lines) + "\n"


def progress_bar(done: int, total: int, start: float) -> None:
    """A progress bar of `done` of `total` chunks with its ETA, on a terminal (stderr)."""
    if sys.stderr.isatty():
        rate = done / max(time.perf_counter() - start, 1e-9)
        eta = (total - done) / rate if rate > 0 else float("inf")
        bar = "#" * int(30 * done / total)
        print(f"\r[{bar:<30}] {done}/{total} chunks, ETA {eta:5.0f} s", end="", file=sys.stderr,
              flush=True)
        if done == total:
            print(file=sys.stderr)
