"""Every outcome optarm's solvers report, named once.

A result's ``status`` is a `Status`: a `str` that equals its name and prints as it, so
callers compare with plain strings while the library's own code names the member. Each
compiled program (the IK solve, the control tick) has a table of the statuses it reports, with
their C codes, meanings and hints (`optarm.compile.tables.StatusTable`); the C enum, the
code-to-status map and the documentation are generated from it.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["Status"]


class Status(StrEnum):
    """The outcomes of optarm's solvers (IK, the tick, trajectories), by name."""

    CONVERGED = "converged"
    LOCAL_MINIMUM = "local_minimum"
    MAX_ITER = "max_iter"
    LINE_SEARCH_FAILED = "line_search_failed"
    DIVERGED = "diverged"
    SOLVER_FAILED = "solver_failed"
    IN_COLLISION = "in_collision"
    INFEASIBLE = "infeasible"
    BAD_INPUT = "bad_input"
    BAD_OPTIONS = "bad_options"
    OK = "ok"
    CLAMPED = "clamped"
    OUTSIDE_LIMITS = "outside_limits"
    SOLVER_ERROR = "solver_error"
    CONSTRAINT_VIOLATION = "constraint_violation"
    NOT_APPLICABLE = "not_applicable"
    SINGULAR = "singular"
    UNREACHABLE = "unreachable"

    def __repr__(self) -> str:
        return repr(self.value)
