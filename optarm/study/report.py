"""The files a study writes: results.csv, summary.csv, summary.md and plots."""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from optarm import plots
from optarm.benchmark import machine
from optarm.errors import MissingDependency
from optarm.study.config import Study

__all__ = ["COLUMNS", "summarize", "write_results", "summary_markdown"]

COLUMNS = ("robot", "method", "sample", "success", "time_s", "charged_time_s", "iterations",
           "position_error", "orientation_error", "within_limits", "within_budget")
"""Columns of results.csv. success: within the tolerance and the limits (deterministic for
optarm's methods); within_budget: time_s <= time_budget (timing-dependent); charged_time_s:
time_s for a success, at least the budget for a failure; orientation_error: the largest
log-map component, or the roll error for position_roll tasks, 0 for position tasks."""


def _percentile(values: Iterable[float], q: float) -> float:
    values = list(values)
    return float(np.percentile(values, q)) if values else math.nan


def summarize(rows: list[dict]) -> list[dict]:
    """Per robot × method: success rate, time statistics, 98th-percentile errors."""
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
        })
    return summary


def write_results(study: Study, rows: list[dict], out: Path) -> None:
    """results.csv, summary.csv, summary.md and (with matplotlib) the plots."""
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
    (out / "summary.md").write_text(summary_markdown(study, summary))
    try:
        plots.study_summary(summary, rows, out)
    except MissingDependency:
        pass


def summary_markdown(study: Study, summary: list[dict]) -> str:
    """The summary as a Markdown table, with the protocol."""
    lines = [f"# Study {study.name}", "",
             f"{study.samples} samples per robot, seed {study.seed}, regime '{study.regime}', "
             f"task '{study.task}', tolerance {study.tolerance:g} per axis, budget "
             f"{study.time_budget * 1e3:g} ms (a failure is charged the budget), "
             f"success requires the joint limits.", "", machine(), "",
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
    return "\n".join(lines) + "\n"
