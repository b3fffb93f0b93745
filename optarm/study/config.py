"""Study files: what a comparison study runs (robots, methods, targets, protocol)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from optarm.errors import ProblemError
from optarm.experiments import Reader, read_toml
from optarm.peers import PEERS

__all__ = ["Study", "load_study", "METHODS", "OPTARM_METHODS", "STUDY_KEYS", "METHOD_KEYS"]

OPTARM_METHODS = ("gauss-newton", "nlp", "qp")
METHODS = (*OPTARM_METHODS, *PEERS)
"""Method names a study may list."""

STUDY_KEYS = ("name", "seed", "samples", "regime", "tolerance", "time_budget", "robots",
              "methods", "task", "restarts", "targets", "description", "task_tolerance",
              "scene", "min_distance")
MAX_STUDY_SAMPLES = 10_000_000
"""The most samples per robot a study may ask for (the result rows stay in memory)."""
MAX_STUDY_RESTARTS = 10_000
"""The most restarts of optarm's methods per sample (restarts are not cut off by time)."""

METHOD_KEYS = ("solver", "line_search", "damping", "max_iter", "restarts", "wrap", "tol",
               "error_damping", "error_tol")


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
    task_tolerance: list[float] | None = None
    """Per-row tolerances of the sample task (its target frame's axes; inf frees a row): the
    optarm methods solve with them, and every solver is judged beyond them."""
    tasks: list[dict[str, Any]] = field(default_factory=list)
    """``[[tasks]]`` tables: tasks every optarm method solves with each sample's (a posture, a
    centring), in the problem files' format; peers solve the sample task alone."""
    scene: str | None = None
    """A scene file (`optarm.experiments.scene`, its path relative to the study's): random
    targets come from configurations clear of it (and of self-collision) by `min_distance`,
    optarm's "qp" and "nlp" solve clear of it, and every method's solution closer than
    `min_distance` to a collision fails ("collision"): one test for every solver."""
    min_distance: float = 0.01
    """The clearance [m] of a study with a scene."""


def load_study(path: str | Path) -> Study:
    """Read and check a study file (clear `ProblemError` messages, as for problem files).

    Args:
        path: the study's TOML file ([study], optional [methods.<name>] and [[tasks]]).

    Returns:
        The `Study`, with its defaults filled in (seed 0, 100 samples, regime "tracik",
        task "pose", tolerance 1e-5, time budget 0.005 s, 20 restarts, no scene, a 1 cm
        clearance with one).

    Raises:
        ProblemError: an unreadable file, unknown tables or keys, or invalid values.
    """
    path = Path(path)
    data = read_toml(path)
    unknown = sorted(set(data) - {"study", "methods", "tasks"})
    if unknown:
        raise ProblemError(f"{path}: unknown table(s) {unknown}; allowed: study, methods, "
                           "tasks.")
    extra = data.get("tasks", [])
    if not isinstance(extra, list) or not all(isinstance(t, dict) for t in extra):
        raise ProblemError(f"{path}: 'tasks' must be an array of tables ([[tasks]]).")
    if "study" not in data:
        raise ProblemError(f"{path}: a study file needs a [study] table.")
    s = Reader(str(path), "study", data["study"], STUDY_KEYS)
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
        reader = Reader(str(path), f"methods.{name}", table, METHOD_KEYS)
        options[name] = dict(reader.values)
    targets = s.values.get("targets")
    task = s.string("task", "pose", choices=("pose", "position", "position_roll"))
    if targets is not None:
        size = {"pose": 6, "position": 3, "position_roll": 4}[task]
        rows = [s.to_number("targets", v) for row in targets for v in row] \
            if isinstance(targets, list) and all(isinstance(r, list) for r in targets) else None
        if rows is None or not targets or any(len(r) != size for r in targets):
            raise ProblemError(f"{path}: [study] targets must be a non-empty list of "
                               f"{size}-number lists for task '{task}'.")
        targets = np.array(rows).reshape(len(targets), size).tolist()
    samples = len(targets) if targets is not None else s.integer("samples", 100, 1,
                                                                   MAX_STUDY_SAMPLES)
    tolerance = None
    if s.has("task_tolerance"):
        tolerance = s.vector("task_tolerance").tolist()
        rows = {"pose": 6, "position": 3, "position_roll": 4}[task]
        if len(tolerance) != rows or min(tolerance) < 0:
            raise ProblemError(f"{path}: [study] task_tolerance must be {rows} numbers >= 0 "
                               f"(inf frees a row) for task '{task}'. Got {tolerance}.")
    return Study(
        path=str(path), name=s.string("name", path.stem),
        seed=s.integer("seed", 0, 0, 2**63 - 1), samples=samples,
        regime=s.string("regime", "tracik", choices=("tracik", "random")),
        tolerance=s.number("tolerance", 1e-5, positive=True),
        time_budget=s.number("time_budget", 0.005, positive=True),
        robots=robots, methods=methods, task=task,
        restarts=s.integer("restarts", 20, 0, MAX_STUDY_RESTARTS),
        targets=targets, options=options, task_tolerance=tolerance, tasks=extra,
        scene=str(path.parent / s.string("scene")) if s.has("scene") else None,
        min_distance=s.number("min_distance", 0.01, positive=True))
