"""Comparison studies: solvers × robots × target sets, with peers side by side.

A study file (TOML, documented in ``problems/README.md``) names robots, methods (optarm's and
peers'), a target set (seeded random configurations within the limits → FK, or a listed set)
and the protocol (regime, tolerance, time budget). `run_study` solves every sample with every
method and writes ``results.csv`` (one row per robot × method × sample), ``summary.csv`` and
``summary.md`` (success rate and time statistics per robot × method) and plots.

Outcomes are reproducible: every sample's guess and restart seed derive from the study seed
and the sample index, optarm's methods restart a fixed number of times (no wall-clock
cut-off), so the same study gives the same outcomes with any number of workers, or on a Dask
cluster. (A peer with an internal timeout, such as TRAC-IK, can differ under load.)
"""

from __future__ import annotations

import csv
import math
import time
import tomllib
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from optarm.errors import MissingDependency, ProblemError
from optarm.problems import _Reader

__all__ = ["Study", "load_study", "run_study", "summarize", "COLUMNS", "METHODS"]

OPTARM_METHODS = ("gauss-newton", "nlp", "qp")
METHODS = (*OPTARM_METHODS, "tracik", "pinocchio-dls", "pink", "rtb-lm")
"""Method names a study may list."""

COLUMNS = ("robot", "method", "sample", "success", "time_s", "charged_time_s", "iterations",
           "position_error", "orientation_error", "within_limits", "within_budget")
"""Columns of results.csv. success: within the tolerance and the limits (deterministic for
optarm's methods); within_budget: time_s <= time_budget (timing-dependent); charged_time_s:
time_s for a success, at least the budget for a failure; orientation_error: the largest
log-map component, or the roll error for position_roll tasks, 0 for position tasks."""

STUDY_KEYS = ("name", "seed", "samples", "regime", "tolerance", "time_budget", "robots",
              "methods", "task", "restarts", "targets", "description")
METHOD_KEYS = ("solver", "line_search", "damping", "max_iter", "restarts", "wrap", "tol")


@dataclass
class Study:
    """A study as read from its file."""

    path: str
    name: str
    seed: int
    samples: int
    regime: str
    tolerance: float
    time_budget: float
    robots: list[str]
    methods: list[str]
    task: str
    restarts: int
    targets: list[list[float]] | None
    options: dict[str, dict[str, Any]] = field(default_factory=dict)


def load_study(path: str | Path) -> Study:
    """Read and check a study file (clear `ProblemError`s, as for problem files)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as error:
        raise ProblemError(f"{path}: cannot read: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        raise ProblemError(f"{path}: TOML syntax error: {error}") from None
    unknown = sorted(set(data) - {"study", "methods"})
    if unknown:
        raise ProblemError(f"{path}: unknown table(s) {unknown}; allowed: study, methods.")
    if "study" not in data:
        raise ProblemError(f"{path}: a study file needs a [study] table.")
    s = _Reader(str(path), "study", data["study"], STUDY_KEYS)
    methods = s.values.get("methods", ["gauss-newton"])
    robots = s.values.get("robots")
    if not isinstance(robots, list) or not robots or not all(isinstance(r, str) for r in robots):
        raise ProblemError(f"{path}: [study] robots must be a non-empty list of robot names.")
    if not isinstance(methods, list) or not methods:
        raise ProblemError(f"{path}: [study] methods must be a non-empty list.")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ProblemError(f"{path}: [study] methods {bad} are unknown; available: "
                           f"{', '.join(METHODS)}.")
    options_table = data.get("methods", {})
    if not isinstance(options_table, dict):
        raise ProblemError(f"{path}: [methods] must hold one table per method.")
    options = {}
    for name, table in options_table.items():
        if name not in methods:
            raise ProblemError(f"{path}: [methods.{name}] configures a method the study does "
                               f"not list ({', '.join(methods)}).")
        reader = _Reader(str(path), f"methods.{name}", table, METHOD_KEYS)
        options[name] = dict(reader.values)
    targets = s.values.get("targets")
    task = s.string("task", "pose", choices=("pose", "position", "position_roll"))
    if targets is not None:
        size = {"pose": 6, "position": 3, "position_roll": 4}[task]
        rows = [s._to_number("targets", v) for row in targets for v in row] \
            if isinstance(targets, list) and all(isinstance(r, list) for r in targets) else None
        if rows is None or any(len(r) != size for r in targets):
            raise ProblemError(f"{path}: [study] targets must be a list of {size}-number lists "
                               f"for task '{task}'.")
        targets = np.array(rows).reshape(len(targets), size).tolist()
    samples = len(targets) if targets is not None else s.integer("samples", 100)
    if samples < 1:
        raise ProblemError(f"{path}: [study] samples must be >= 1.")
    return Study(
        path=str(path), name=s.string("name", path.stem), seed=s.integer("seed", 0),
        samples=samples, regime=s.string("regime", "tracik", choices=("tracik", "random")),
        tolerance=s.number("tolerance", 1e-5), time_budget=s.number("time_budget", 0.005),
        robots=robots, methods=methods, task=task, restarts=s.integer("restarts", 20),
        targets=targets, options=options)


# -- one chunk of work (runs in a worker) -------------------------------------------------------

_ROBOTS: dict[str, Any] = {}
_SOLVERS: dict[tuple, Any] = {}


def _robot(name: str):
    from optarm.model import Robot, load_robot

    if name not in _ROBOTS:
        _ROBOTS[name] = Robot.from_urdf(name) if name.endswith(".urdf") else load_robot(name)
    return _ROBOTS[name]


def _task_and_target(study: Study, robot, index: int):
    """The sample's task object and its target pose (4, 4), reproducible from the seed."""
    from optarm import ik
    from optarm.rotations import matrix_from_rpy, rpy_from_matrix

    if study.targets is not None:
        value = np.array(study.targets[index])
        T = np.eye(4)
        T[:3, 3] = value[:3]
        if study.task == "pose":
            T[:3, :3] = matrix_from_rpy(value[3:6])
    else:
        rng = np.random.default_rng([study.seed, index])
        lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
        hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
        T = robot.fk(rng.uniform(lo, hi))
        value = None
    if study.task == "pose":
        return ik.Pose(T), T
    if study.task == "position":
        return ik.Position(T[:3, 3]), T
    roll = value[3] if value is not None else rpy_from_matrix(T[:3, :3])[0]
    return ik.PositionRoll(np.r_[T[:3, 3], roll]), T


def _guess(study: Study, robot, index: int) -> np.ndarray:
    if study.regime == "tracik":
        return robot.mid_limits
    rng = np.random.default_rng([study.seed, index, 1])
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return rng.uniform(lo, hi)


def _errors(study: Study, robot, q: np.ndarray, task, T: np.ndarray) -> tuple[float, float]:
    import pinocchio as pin

    from optarm.rotations import rpy_from_matrix, wrap_angles

    T_q = robot.fk(q)
    position = float(np.abs(T_q[:3, 3] - T[:3, 3]).max())
    if study.task == "pose":
        return position, float(np.abs(pin.log3(T_q[:3, :3] @ T[:3, :3].T)).max())
    if study.task == "position_roll":
        roll = rpy_from_matrix(T_q[:3, :3])[0]
        return position, float(abs(wrap_angles(roll - task.parameters()[3])))
    return position, 0.0


def _solver(study: Study, robot_name: str, method: str):
    """A solve(task, T, guess, index) -> (q, iterations) for one method (cached per worker)."""
    key = (study.path, robot_name, method)
    if key in _SOLVERS:
        return _SOLVERS[key]
    robot = _robot(robot_name)
    options = dict(study.options.get(method, {}))
    if method in OPTARM_METHODS:
        from optarm import ik

        if method != "gauss-newton":
            options.setdefault("restarts", study.restarts)

        def solve(task, T, guess, index):
            seeded = dict(options, seed=index) if method != "gauss-newton" else options
            res = ik.solve(robot, task, guess, method=method, **seeded)
            return res.q, res.iterations
    else:
        from optarm.peers import make_peer

        if study.task != "pose":
            raise ProblemError(f"{study.path}: the peer '{method}' solves full poses only "
                               f"(task = \"pose\").")
        peer = make_peer(method, robot, study.tolerance, study.time_budget)

        def solve(task, T, guess, index):
            return peer(T, guess), -1
    # warm-up: what is built (and compiled) once is not charged to the first sample
    task, T = _task_and_target(study, robot, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solve(task, T, _guess(study, robot, 0), 0)
    _SOLVERS[key] = solve
    return solve


def run_chunk(study: Study, robot_name: str, method: str, indices: list[int]) -> list[dict]:
    """Solve samples `indices` of one robot with one method; one result row per sample."""
    robot = _robot(robot_name)
    solve = _solver(study, robot_name, method)
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for index in indices:
            task, T = _task_and_target(study, robot, index)
            guess = _guess(study, robot, index)
            start = time.perf_counter()
            q, iterations = solve(task, T, guess, index)
            elapsed = time.perf_counter() - start
            position, orientation = _errors(study, robot, q, task, T)
            inside = bool((q >= robot.lower - 1e-9).all() and (q <= robot.upper + 1e-9).all())
            success = position < study.tolerance and orientation < study.tolerance and inside
            rows.append({
                "robot": robot_name, "method": method, "sample": index,
                "success": bool(success), "time_s": elapsed,
                "charged_time_s": elapsed if success else max(elapsed, study.time_budget),
                "iterations": iterations, "position_error": position,
                "orientation_error": orientation, "within_limits": inside,
                "within_budget": elapsed <= study.time_budget,
            })
    return rows


# -- running a study ---------------------------------------------------------------------------

def _jobs(study: Study, chunk: int) -> list[tuple[str, str, list[int]]]:
    jobs = []
    for robot in study.robots:
        for method in study.methods:
            for start in range(0, study.samples, chunk):
                jobs.append((robot, method, list(range(start, min(start + chunk,
                                                                  study.samples)))))
    return jobs


def _check_available(study: Study) -> None:
    """Fail early, naming what to install, when a listed peer or robot is missing."""
    from optarm.peers import make_peer

    for robot in study.robots:
        r = _robot(robot)
        for method in study.methods:
            if method not in OPTARM_METHODS:
                try:
                    make_peer(method, r, study.tolerance, study.time_budget)
                except MissingDependency as error:
                    raise ProblemError(f"{study.path}: method '{method}' cannot run: {error}") \
                        from None


def _progress(done: int, total: int, start: float) -> None:
    import sys

    if sys.stderr.isatty():
        rate = done / max(time.perf_counter() - start, 1e-9)
        eta = (total - done) / rate if rate > 0 else float("inf")
        bar = "#" * int(30 * done / total)
        print(f"\r[{bar:<30}] {done}/{total} chunks, ETA {eta:5.0f} s", end="", file=sys.stderr,
              flush=True)
        if done == total:
            print(file=sys.stderr)


def run_study(study: Study, out: str | Path, workers: int = 1, dask: str | None = None,
              chunk: int = 50, progress: bool = True) -> list[dict]:
    """Run every sample with every method and write the result files into `out`.

    Args:
        study: the `Study`.
        out: output folder (created).
        workers: local worker processes (1: in this process).
        dask: a Dask scheduler address, or "local" for a LocalCluster on 127.0.0.1.
        chunk: samples per unit of work.
        progress: show a progress bar on a terminal.

    Returns:
        The result rows, sorted by robot, method, sample.
    """
    _check_available(study)
    jobs = _jobs(study, chunk)
    start = time.perf_counter()
    rows: list[dict] = []
    done = 0
    if dask is not None:
        results = _run_dask(study, jobs, dask)
    elif workers > 1:
        import multiprocessing

        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            results = pool.starmap(run_chunk, [(study, *job) for job in jobs])
    else:
        results = []
        for job in jobs:
            results.append(run_chunk(study, *job))
            done += 1
            if progress:
                _progress(done, len(jobs), start)
    for part in results:
        rows.extend(part)
    order = {(r, m): i for i, (r, m) in enumerate((r, m) for r in study.robots
                                                   for m in study.methods)}
    rows.sort(key=lambda row: (order[row["robot"], row["method"]], row["sample"]))
    write_results(study, rows, Path(out))
    return rows


def _run_dask(study: Study, jobs, address: str) -> list[list[dict]]:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise MissingDependency("dask[distributed]", "cluster", "Running a study on Dask") from None
    cluster = None
    if address == "local":
        cluster = LocalCluster(host="127.0.0.1", n_workers=2, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(address)
    try:
        futures = [client.submit(run_chunk, study, *job, pure=False) for job in jobs]
        return client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# -- results files ------------------------------------------------------------------------------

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
        _plot(summary, rows, out)
    except MissingDependency:
        pass


def summary_markdown(study: Study, summary: list[dict]) -> str:
    """The summary as a Markdown table, with the protocol."""
    from optarm.benchmark import machine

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


def _plot(summary: list[dict], rows: list[dict], out: Path) -> None:
    from optarm.plots import _pyplot, _save

    plt = _pyplot()
    labels = [f"{s['robot']}\n{s['method']}" for s in summary]
    fig, ax = plt.subplots(figsize=(max(5, 0.9 * len(labels)), 3.5))
    ax.bar(range(len(labels)), [100 * s["success_rate"] for s in summary])
    ax.set_xticks(range(len(labels)), labels, fontsize=7)
    ax.set_ylabel("solved [%]")
    ax.set_ylim(0, 100)
    _save(fig, out / "success_rates.png")
    fig, ax = plt.subplots(figsize=(max(5, 0.9 * len(labels)), 3.5))
    data = [[1e3 * r["charged_time_s"] for r in rows
             if (r["robot"], r["method"]) == (s["robot"], s["method"])] for s in summary]
    ax.boxplot(data, showfliers=False)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("time per solve [ms]")
    _save(fig, out / "times.png")
