"""One solver call of a trajectory optimization and its outcome, from the solver's status.

Statuses come from each solver's own return status (IPOPT's `ApplicationReturnStatus` names,
fatrop's return flag), never from message text; a converged point is then checked against
every bound and row, so that a solver's own tolerance cannot pass a broken limit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from optarm.status import Status

__all__ = ["Outcome", "run", "status_of", "violation", "CONSTRAINT_TOL"]

CONSTRAINT_TOL = 1e-6
"""The largest constraint violation of a converged result (relative above 1)."""

_IPOPT = {"Solve_Succeeded": Status.CONVERGED, "Solved_To_Acceptable_Level": Status.CONVERGED,
          "Infeasible_Problem_Detected": Status.INFEASIBLE,
          "Maximum_Iterations_Exceeded": Status.MAX_ITER,
          "Maximum_CpuTime_Exceeded": Status.MAX_ITER,
          "Maximum_WallTime_Exceeded": Status.MAX_ITER}
_FATROP = {0: Status.CONVERGED, 1: Status.MAX_ITER}


@dataclass
class Outcome:
    """One solver call: status, primal point, multipliers, cost, time [s], iterations."""

    status: Status
    w: np.ndarray
    lam_x: np.ndarray | None
    lam_g: np.ndarray | None
    cost: float
    time: float
    iterations: int


def status_of(solver: str, stats: dict) -> Status:
    """"converged", "infeasible", "max_iter" or "solver_failed" from a solver's stats.

    Args:
        solver: "fatrop" or "ipopt".
        stats: the nlpsol's ``stats()``.

    Returns:
        The status its return status maps to (anything unknown: "solver_failed").
    """
    table = _FATROP if solver == "fatrop" else _IPOPT
    status = table.get(stats.get("return_status"), Status.SOLVER_FAILED)
    if status == Status.CONVERGED and not stats.get("success", False):
        return Status.SOLVER_FAILED
    return status


def violation(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest violation of lo <= values <= hi, relative to the bound where it is above 1.

    Args:
        values: (n,) values.
        lo: (n,) lower bounds (-inf allowed).
        hi: (n,) upper bounds (inf allowed).

    Returns:
        0 when every value is within its bounds; inf when a value is not a number.
    """
    if np.isnan(values).any():
        return float("inf")
    excess = np.maximum(lo - values, values - hi)
    bound = np.where(values > hi, hi, lo)
    scale = np.maximum(1.0, np.abs(np.where(np.isfinite(bound), bound, 1.0)))
    return float(np.max(excess / scale, initial=0.0))


def run(nlpsol, solver: str, arguments: dict[str, np.ndarray]) -> Outcome:
    """One call of `nlpsol` (x0, lbx, ubx, lbg, ubg, p, and lam_x0, lam_g0 when given).

    A RuntimeError of the solver (e.g. fatrop's assertion on a stage with more equalities than
    tangent variables) is the status "solver_error"; a "converged" point that breaks a bound or
    a row by more than `CONSTRAINT_TOL` is "constraint_violation".
    """
    start = time.perf_counter()
    try:
        out = nlpsol(**arguments)
    except RuntimeError:
        return Outcome(Status.SOLVER_ERROR, np.asarray(arguments["x0"], dtype=float).ravel(), None,
                       None, float("nan"), time.perf_counter() - start, 0)
    elapsed = time.perf_counter() - start
    stats = nlpsol.stats()
    status = status_of(solver, stats)
    w, g = np.asarray(out["x"]).ravel(), np.asarray(out["g"]).ravel()
    if status == Status.CONVERGED and max(violation(w, arguments["lbx"], arguments["ubx"]),
                                     violation(g, arguments["lbg"], arguments["ubg"])) \
            > CONSTRAINT_TOL:
        status = Status.CONSTRAINT_VIOLATION
    return Outcome(status, w, np.asarray(out["lam_x"]).ravel(), np.asarray(out["lam_g"]).ravel(),
                   float(out["f"]), elapsed, int(stats.get("iter_count", 0)))
