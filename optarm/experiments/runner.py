"""Running problem files: the registry of kinds, loading, running, plotting, showing.

`KINDS` maps each problem kind to its `Kind` (defined in its own module of this package).
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

from optarm._validate import output_directory
from optarm.errors import OptarmError, ProblemError
from optarm.experiments import ik, servo, simulation, trajectory, trajopt
from optarm.experiments.schema import Kind, Outcome, Problem, Reader, expect_checks, read_toml
from optarm.viz import Scene

__all__ = ["KINDS", "load_problem", "load_problems", "run_problem", "plot_outcome", "scene_of"]

KINDS: dict[str, Kind] = {"ik": ik.KIND, "servo": servo.KIND, "simulation": simulation.KIND,
                          "trajectory": trajectory.KIND, "trajopt": trajopt.TRAJOPT,
                          "retime": trajopt.RETIME}
"""Problem kinds by name; a new kind is one module here and one entry."""


def load_problem(path: str | Path) -> Problem:
    """Read and check a problem file.

    Args:
        path: the problem's TOML file.

    Returns:
        The `Problem`, every table's keys checked (its name defaults to the file's stem, its
        kind to "ik").

    Raises:
        ProblemError: unreadable file, TOML syntax (with its line), unknown tables or keys
            (listing the allowed ones), missing robot or kind.
    """
    path = Path(path)
    data = read_toml(path)
    head = Reader(str(path), "problem", data.get("problem", {}),
                   ("name", "description", "robot", "kind"))
    if "problem" not in data:
        raise ProblemError(f"{path}: a problem file needs a [problem] table with 'robot'.")
    kind_name = head.string("kind", "ik", choices=sorted(KINDS))
    kind = KINDS[kind_name]
    allowed = ("problem", *kind.tables)
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ProblemError(f"{path}: unknown table(s) {unknown}; allowed for kind "
                           f"'{kind_name}': {', '.join(allowed)}.")
    tables = {name: data[name] for name in kind.tables if name in data}
    for name, value in tables.items():
        if name in kind.arrays:
            if not isinstance(value, list):
                raise ProblemError(f"{path}: '{name}' must be an array of tables ([[{name}]]).")
        elif not isinstance(value, dict):
            raise ProblemError(f"{path}: '{name}' must be a table.")
    problem = Problem(path=str(path), name=head.string("name", path.stem),
                      kind=kind_name, robot_name=head.string("robot"),
                      description=head.string("description", ""), tables=tables,
                      allowed=kind.tables)
    for name in kind.tables:  # check every table's keys now, before anything runs
        if name in kind.arrays:
            problem.readers(name)
        else:
            problem.reader(name)
    return problem


def load_problems(path: str | Path) -> list[Problem]:
    """A problem file, or every ``*.toml`` problem of a folder (sorted by name).

    Args:
        path: a problem file or a folder of them.

    Returns:
        The problems, each read by `load_problem`.

    Raises:
        ProblemError: no such path, a folder without ``*.toml`` files, or a bad problem file.
    """
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.glob("*.toml"))
        if not files:
            raise ProblemError(f"{path}: no *.toml problem files in this folder.")
        return [load_problem(p) for p in files]
    if not path.exists():
        raise ProblemError(f"{path}: no such file or folder.")
    return [load_problem(path)]


def plot_outcome(outcome: Outcome, directory: str | Path) -> Path:
    """Write the outcome's plot as DIR/<problem name>.png.

    Args:
        outcome: an `Outcome` of `run_problem`.
        directory: the folder DIR (created).

    Returns:
        The path of the PNG file written.
    """
    kind = KINDS[outcome.problem.kind]
    folder = output_directory(directory, "plot_outcome", own={})
    return kind.plot(outcome, folder / f"{outcome.problem.name}.png")


def scene_of(outcome: Outcome) -> Scene:
    """A `viz.Scene` showing the outcome (the solution, or the motion animated).

    Args:
        outcome: an `Outcome` of `run_problem`.

    Returns:
        The scene, built by the problem kind.
    """
    return KINDS[outcome.problem.kind].scene(outcome)


def run_problem(problem: Problem) -> Outcome:
    """Run a problem and check its expectations (solver warnings are folded into the status).

    Args:
        problem: a `Problem` from `load_problem`.

    Returns:
        The `Outcome`: the result, its summary row, the expectations' checks and the run time
        [s].

    Raises:
        ProblemError: the problem cannot run (an optarm error, prefixed with the file).
    """
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            result, summary = KINDS[problem.kind].run(problem)
        except ProblemError:
            raise
        except OptarmError as error:
            raise ProblemError(f"{problem.path}: {error}") from None
    checks = expect_checks(problem, summary)
    return Outcome(problem, result, summary, checks, time.perf_counter() - start)
