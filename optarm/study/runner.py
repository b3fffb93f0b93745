"""Running a comparison study: every sample of every robot with every method, side by side.

Outcomes are reproducible: every sample's guess and restart seed derive from the study seed
and the sample index, optarm's methods restart a fixed number of times (no wall-clock
cut-off), so the same study gives the same outcomes with any number of workers, or on a Dask
cluster. (A peer with an internal timeout, such as TRAC-IK, can differ under load.)
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from optarm import ik
from optarm._validate import as_int, output_directory
from optarm.errors import (
    InputError,
    MissingDependency,
    OptarmError,
    PeerError,
    ProblemError,
    SolveWarning,
)
from optarm.experiments import Reader
from optarm.experiments.tasks import TASK_KEYS, task_from
from optarm.peers import make_peer, package_version
from optarm.robot import Robot, random_configuration, shared_robot
from optarm.rotations import matrix_from_rpy, rpy_from_matrix, wrap_angles
from optarm.study.clearance import clear_configuration, collides, solver_options
from optarm.study.config import MAX_STUDY_RESTARTS, OPTARM_METHODS, Study
from optarm.study.judge import branch_reached, failure, pose_errors, within_limits
from optarm.study.report import progress_bar, write_results

__all__ = ["run_study", "run_chunk", "pose_errors", "within_limits", "failure", "extra_tasks"]

_SOLVERS: dict[tuple, Any] = {}


def _task_and_target(study: Study, robot: Robot, index: int) -> tuple[ik.Task, np.ndarray]:
    """The sample's task object and target pose (4, 4), from the seed (clear of a scene)."""
    if study.targets is not None:
        value = np.array(study.targets[index])
        T = np.eye(4)
        T[:3, 3] = value[:3]
        if study.task == "pose":
            T[:3, :3] = matrix_from_rpy(value[3:6])
    else:
        T = robot.fk(clear_configuration(study, robot, np.random.default_rng([study.seed, index])))
        value = None
    tolerance = 0.0 if study.task_tolerance is None else study.task_tolerance
    if study.task == "pose":
        return ik.Pose(T, tolerance=tolerance), T
    if study.task == "position":
        return ik.Position(T[:3, 3], tolerance=tolerance), T
    roll = value[3] if value is not None else rpy_from_matrix(T[:3, :3])[0]
    return ik.PositionRoll(np.r_[T[:3, 3], roll], tolerance=tolerance), T


def extra_tasks(study: Study, robot: Robot) -> list[ik.Task]:
    """The study's ``[[tasks]]``, solved with every sample's task by optarm's methods."""
    return [task_from(Reader(study.path, f"tasks[{k}]", table, TASK_KEYS), robot)
            for k, table in enumerate(study.tasks)]


def _guess(study: Study, robot: Robot, index: int) -> np.ndarray:
    if study.regime == "tracik":
        return robot.mid_limits
    return random_configuration(np.random.default_rng([study.seed, index, 1]), robot.lower,
                                robot.upper)


def _errors(study: Study, robot: Robot, q: np.ndarray, task: ik.Task,
            T: np.ndarray) -> tuple[float, float]:
    T_q = robot.fk(q)
    tolerance = task.row_numbers("tolerance", {"pose": 6, "position": 3,
                                               "position_roll": 4}[study.task])
    if study.task == "pose":
        return pose_errors(T_q, T, tolerance)
    rows = np.abs(T_q[:3, 3] - T[:3, 3])
    if study.task == "position_roll":
        roll = rpy_from_matrix(T_q[:3, :3])[0]
        rows = np.r_[rows, abs(wrap_angles(roll - task.parameters()[3]))]
    rows = np.maximum(rows - tolerance, 0.0)
    return float(rows[:3].max()), float(rows[3:].max(initial=0.0))


Sample = tuple[int, ik.Task, np.ndarray, np.ndarray]  # index, task, target pose, guess


Solved = tuple[np.ndarray, int, float, bool, str]
"""One sample's outcome: q, iterations (-1 for peers), time [s], the solver's own verdict of
success, and the error message when it raised (else "")."""


def _solver(study: Study, robot_name: str, method: str):
    """A solve(samples) -> [Solved] for one method (cached per worker).

    optarm's methods solve the samples with `ik.solve_batch` (per-solve times measured in C
    for the compiled solvers), each sample seeded with its index; peers one call at a time. A
    solver that raises is recorded (failure "error", its message), never the end of the study.
    """
    options = dict(study.options.get(method, {}))
    # everything that changes the solver: another study in this process gets its own
    key = (study.path, robot_name, method, repr(sorted(options.items())), study.restarts,
           study.task, study.tolerance, study.time_budget, study.scene, study.min_distance)
    if key in _SOLVERS:
        return _SOLVERS[key]
    robot = shared_robot(robot_name)
    if method in OPTARM_METHODS:
        _study_defaults(study, method, options)
        options.update(solver_options(study, robot, method))

        extra = extra_tasks(study, robot)

        def solve(samples: list[Sample]) -> list[Solved]:
            seeds = None if method == "gauss-newton" else np.array([s[0] for s in samples])
            try:
                batch = ik.solve_batch(robot, [[s[1], *extra] for s in samples],
                                       np.array([s[3] for s in samples]), method=method,
                                       workers=1, seeds=seeds, **options)
            except OptarmError as error:   # a configuration the option check cannot see
                raise ProblemError(f"{study.path}: [methods.{method}] {error}") from None
            except Exception as error:  # noqa: BLE001 - recorded per sample, reported
                return [(s[3].copy(), 0, 0.0, False, _message(error)) for s in samples]
            return list(zip(batch.q, batch.iterations.tolist(), batch.solve_time.tolist(),
                            batch.converged.tolist(), [""] * len(samples), strict=True))
    else:
        peer = make_peer(method, robot, study.tolerance, study.time_budget)

        def solve(samples: list[Sample]) -> list[Solved]:
            out = []
            for _, _, T, guess in samples:
                start = time.perf_counter()
                try:
                    q, claimed = peer(T, guess)
                    message = ""
                except Exception as error:  # noqa: BLE001 - a peer's own failure, recorded
                    q, claimed, message = guess.copy(), False, _message(error)
                out.append((q, -1, time.perf_counter() - start, bool(claimed), message))
            return out
    # warm-up: what is built (and compiled) once is not charged to the first sample
    task, T = _task_and_target(study, robot, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solve([(0, task, T, _guess(study, robot, 0))])
    _SOLVERS[key] = solve
    return solve


def _study_defaults(study: Study, method: str, options: dict[str, Any]) -> None:
    """Set what a study tells optarm's methods unless their table says otherwise.

    Its restarts, and its tolerance as the task-error norm a converged solve reaches (as
    TRAC-IK gets its epsilon and rtb its tol): a solve claims success only within it.
    """
    if method != "gauss-newton":
        options.setdefault("restarts", study.restarts)
    options.setdefault("error_tol", study.tolerance)


def _message(error: BaseException) -> str:
    """`error` in one line (for results.csv)."""
    return f"{type(error).__name__}: {' '.join(str(error).split())}"[:300]


def run_chunk(study: Study, robot_name: str, method: str, indices: list[int]) -> list[dict]:
    """Solve samples `indices` of one robot with one method; one result row per sample.

    Args:
        study: the `Study`.
        robot_name: one of the study's robots.
        method: one of the study's methods.
        indices: the sample indices to solve (each sample reproducible from the seed).

    Returns:
        One dict per sample: robot, method, sample, success, failure (a reason of `FAILURES`
        or ""), time_s, charged_time_s, iterations, position_error [m],
        orientation_error [rad], within_limits, within_budget, claimed, branch ("nearest"
        when a success is the closed-form branch nearest the seed, "other" when another, ""
        when not judged: `branch_reached`, for plain pose studies), message.
    """
    robot = shared_robot(robot_name)
    solve = _solver(study, robot_name, method)
    samples = [(index, *_task_and_target(study, robot, index), _guess(study, robot, index))
               for index in indices]
    branches = study.task == "pose" and study.task_tolerance is None and not study.tasks
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solved = solve(samples)
        for (index, task, T, seed), (q, iterations, elapsed, claimed, message) in zip(
                samples, solved, strict=True):
            position, orientation = _errors(study, robot, q, task, T)
            inside = within_limits(robot, q)
            reason = failure(position, orientation, inside, elapsed, study, message,
                             collides(study, robot, q))
            branch = branch_reached(robot, q, seed, T) if branches and not reason else ""
            rows.append({
                "robot": robot_name, "method": method, "sample": index,
                "success": not reason, "failure": reason, "time_s": elapsed,
                "charged_time_s": elapsed if not reason else max(elapsed, study.time_budget),
                "iterations": iterations, "position_error": position,
                "orientation_error": orientation, "within_limits": inside,
                "within_budget": elapsed <= study.time_budget, "claimed": claimed,
                "branch": branch, "message": message,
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


def _check_available(study: Study) -> dict[str, str]:
    """Each method's package version and settings.

    Fails early, naming what to install, when a listed peer or robot is missing or a peer
    cannot solve the study's task.
    """
    described = {method: _optarm_settings(study, method) for method in study.methods
                 if method in OPTARM_METHODS}
    for robot in study.robots:
        r = shared_robot(robot)
        try:
            _task_and_target(study, r, 0)
            extra_tasks(study, r)
        except InputError as error:
            raise ProblemError(f"{study.path}: {error}") from None
        for method in study.methods:
            if method in OPTARM_METHODS:
                _check_options(study, r, method)
                continue
            if study.task != "pose":
                raise ProblemError(f"{study.path}: the peer '{method}' solves full poses only "
                                   f"(task = \"pose\").")
            try:
                peer = make_peer(method, r, study.tolerance, study.time_budget)
            except (MissingDependency, PeerError) as error:
                raise ProblemError(f"{study.path}: method '{method}' cannot run: {error}") \
                    from None
            described.setdefault(method, f"{peer.package} {peer.version}; "
                                 + _settings_text(peer.settings))
    return described


def _check_options(study: Study, robot: Robot, method: str) -> None:
    """Validate a method's options (its table, the study's defaults) before any sample runs."""
    options = dict(study.options.get(method, {}))
    _study_defaults(study, method, options)
    options.pop("wrap", None)   # a solve_batch option, not one of the method's
    try:
        ik.METHODS[method].options_type.from_keywords(robot, "ik.solve", **options)
    except InputError as error:
        raise ProblemError(f"{study.path}: [methods.{method}] {error}") from None
    restarts = options.get("restarts", 0)
    if isinstance(restarts, int) and restarts > MAX_STUDY_RESTARTS:
        raise ProblemError(f"{study.path}: [methods.{method}] restarts must be <= "
                           f"{MAX_STUDY_RESTARTS:,} (restarts are not cut off by time). "
                           f"Got {restarts}.")


def _optarm_settings(study: Study, method: str) -> str:
    """The optarm version and the options a method runs with (the study's, else defaults)."""
    options_type = ik.METHODS[method].options_type
    values = {f.name: f.default for f in dataclasses.fields(options_type)
              if (isinstance(f.default, (bool, int, float, str)) or f.default is None)
              and f.name not in _NOT_SETTINGS}
    given = dict(study.options.get(method, {}))
    _study_defaults(study, method, given)
    values.update(given)
    return f"optarm {package_version('optarm')}; " + _settings_text(values)


_NOT_SETTINGS = ("weight", "seed", "time_budget", "collision", "min_distance")
"""Options a study does not set (no posture or obstacles; seeds are the sample indices)."""


def _settings_text(settings: dict[str, Any]) -> str:
    def text(value: Any) -> str:
        if value is None:
            return "default"
        return format(value, "g") if isinstance(value, float) else str(value)
    return ", ".join(f"{k} {text(v)}" for k, v in settings.items())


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
    workers = _workers(workers)
    if dask is not None and (not isinstance(dask, str) or not dask.strip()):
        raise InputError(f"The 'dask' option of run_study must be a scheduler address such as "
                         f"'tcp://host:8786', or 'local'. Got {dask!r}.")
    out = output_directory(out, "run_study", own={})
    solvers = _check_available(study)
    jobs = _jobs(study, chunk)
    start = time.perf_counter()
    rows: list[dict] = []
    done = 0
    if dask is not None:
        results = _run_dask(study, jobs, dask)
    elif workers > 1:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            results = pool.starmap(run_chunk, [(study, *job) for job in jobs])
    else:
        results = []
        for job in jobs:
            results.append(run_chunk(study, *job))
            done += 1
            if progress:
                progress_bar(done, len(jobs), start)
    for part in results:
        rows.extend(part)
    order = {(r, m): i for i, (r, m) in enumerate((r, m) for r in study.robots
                                                   for m in study.methods)}
    rows.sort(key=lambda row: (order[row["robot"], row["method"]], row["sample"]))
    write_results(study, rows, out, solvers)
    return rows


def _workers(workers: object) -> int:
    """The worker count, at least 1 and at most the machine's cores (a warning beyond)."""
    count = as_int("workers", workers, "run_study", 1)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)   # (the cores this process may use, in a container too)
    if count > cores:
        warnings.warn(f"run_study: {count} workers asked, {cores} cores here; running {cores} "
                      "(one process per worker).", SolveWarning, stacklevel=3)
        count = cores
    return count


DASK_TIMEOUT = 10
"""Seconds to wait for a Dask scheduler before giving up with a clear error."""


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
        try:
            client = Client(address, timeout=DASK_TIMEOUT)
        except ValueError as error:   # (an address Dask cannot parse)
            raise InputError(f"The Dask scheduler address {address!r} is not one: {error} "
                             "(e.g. 'tcp://127.0.0.1:8786', or 'local').") from None
        except (OSError, TimeoutError) as error:
            raise InputError(f"Cannot reach the Dask scheduler at {address!r} within "
                             f"{DASK_TIMEOUT} s ({type(error).__name__}); is it running? "
                             "(dask='local' starts a local cluster)") from None
    try:
        futures = [client.submit(run_chunk, study, *job, pure=False) for job in jobs]
        return client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
