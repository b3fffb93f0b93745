"""A dense convex QP solved on the rows that may bind: daqp with constraint screening.

daqp's setup costs a triangular solve per row of A (on the whole condensed QP of a UR5 at 20
knots, 699 rows: 0.36 of its 0.39 ms), while few rows bind. `screened_qp` solves on the
equalities, the rows a previous solve had active and those x = 0 breaks; rows the solution
breaks are added and it solves again. A solution of fewer rows that keeps them all solves the
whole convex QP, so the answer is exact.
"""

from __future__ import annotations

import numpy as np

__all__ = ["screened_qp", "EQUALITY"]

EQUALITY, _ACTIVE, _LOWER = 5, 1, 2   # daqp's sense flags
_DAQP = {"primal_tol": 1e-10, "dual_tol": 1e-12, "iter_limit": 2000}
_ROUNDS = 20   # each adds the rows the last one broke
_ROW_TOL = 1e-10   # a row the screened solution breaks by more (relative above 1) is added


def screened_qp(H: np.ndarray, f: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              sense: np.ndarray, hint: np.ndarray | None
              ) -> tuple[np.ndarray, bool, int, np.ndarray | None]:
    """Min ½xᵀHx + fᵀx s.t. lo ≤ [x; Ax] ≤ hi by daqp on the rows of A that may bind.

    Args:
        H: (n, n) positive definite.
        f: (n,) the linear cost.
        A: (m, n) rows.
        lo: (n + m,) lower bounds of x (simple bounds, always in), then of Ax.
        hi: (n + m,) upper bounds, likewise.
        sense: (n + m,) daqp's flags (EQUALITY where lo = hi).
        hint: (m,) the rows active at a previous solution: −1 at the lower bound, +1 at the
            upper, 0 inactive (the returned one), or None.

    Returns:
        (x, solved, daqp's iterations (all rounds), the (m,) hint of the solution (None when
        not solved)).
    """
    import daqp

    nb = H.shape[0]
    rows_lo, rows_hi, rows_sense = lo[nb:], hi[nb:], sense[nb:]
    chosen = (rows_sense == EQUALITY) | (rows_lo > 0) | (rows_hi < 0)
    hinted = hint is not None and len(hint) == len(chosen)
    if hinted:
        chosen |= hint != 0
    tol = _ROW_TOL * (1.0 + np.minimum(np.abs(rows_lo), np.abs(rows_hi)))
    iterations, x = 0, np.zeros(nb)
    for _ in range(_ROUNDS):
        index = np.flatnonzero(chosen)
        sub_sense = np.concatenate([sense[:nb], rows_sense[index]])
        if hinted:   # (warm start: the rows active at the last solution, at their side)
            side, free = hint[index], rows_sense[index] != EQUALITY
            sub_sense[nb:][(side > 0) & free] = _ACTIVE
            sub_sense[nb:][(side < 0) & free] = _ACTIVE | _LOWER
        x, _, flag, info = daqp.solve(H, f, A[index], np.concatenate([hi[:nb], rows_hi[index]]),
                                      np.concatenate([lo[:nb], rows_lo[index]]), sub_sense,
                                      **_DAQP)
        iterations += int(info.get("iterations", 0))
        if flag != 1 or not np.isfinite(x).all():
            return x, False, iterations, None
        r = A @ x
        broken = ~chosen & ((r > rows_hi + tol) | (r < rows_lo - tol))
        if not broken.any():
            active = np.zeros(len(chosen), dtype=np.int8)
            active[index] = np.sign(info["lam"][nb:])
            return x, True, iterations, active
        chosen |= broken
    return x, False, iterations, None
