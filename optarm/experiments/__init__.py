"""Problem files: TOML descriptions of experiments, run by `optarm solve`.

A problem names a robot, what to do (an IK task, a trajectory, a simulation), the solver
options, and an optional ``[expect]`` table that turns the problem set into a regression
suite. The format is documented in ``problems/README.md``. `schema` holds the typed tables
every kind reads, one module per kind (`ik`, `simulation`, `trajectory`) defines its tables
and how to run, plot and show it, and `runner` loads and runs problems.
"""

from optarm.experiments.runner import (
    KINDS,
    load_problem,
    load_problems,
    plot_outcome,
    run_problem,
    scene_of,
)
from optarm.experiments.schema import Check, Kind, Outcome, Problem, Reader, read_toml

__all__ = ["KINDS", "load_problem", "load_problems", "run_problem", "plot_outcome", "scene_of",
           "Problem", "Outcome", "Kind", "Check", "Reader", "read_toml"]
