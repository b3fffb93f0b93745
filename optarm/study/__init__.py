"""Comparison studies: solvers × robots × target sets, with peers side by side.

A study file (TOML, documented in ``problems/README.md``) names robots, methods (optarm's and
peers'), a target set (seeded random configurations within the limits → FK, or a listed set)
and the protocol (regime, tolerance, time budget). `run_study` solves every sample with every
method and writes ``results.csv`` (one row per robot × method × sample), ``summary.csv`` and
``summary.md`` (success rate and time statistics per robot × method) and plots. `config`
reads study files, `runner` runs them (in this process, worker processes or on Dask), `report`
writes the results.
"""

from optarm.study.config import METHODS, OPTARM_METHODS, Study, load_study
from optarm.study.report import COLUMNS, summarize, summary_markdown, write_results
from optarm.study.runner import run_chunk, run_study

__all__ = ["Study", "load_study", "run_study", "run_chunk", "summarize", "summary_markdown",
           "write_results", "COLUMNS", "METHODS", "OPTARM_METHODS"]
