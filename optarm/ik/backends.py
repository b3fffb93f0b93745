"""The QPs of the Python references (the IK solve's and the tick's): one backend interface.

`QP` solves min ½dᵀHd + gᵀd within bounds and general rows with the qpsolvers backend a caller
names, else with daqp (an exact dual active set, as the compiled QPs: through qpsolvers where
it is installed, else through CasADi's own interface); `convexified` shifts an indefinite
Hessian as the compiled driver does.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from optarm.ik.options import BOX

__all__ = ["QP", "convexified", "qp_backends"]

_DAQP = {"primal_tol": 1e-12, "dual_tol": 1e-12}


def qp_backends() -> list[str]:
    """The qpsolvers backends installed here (none without the "qp" extra)."""
    try:
        import qpsolvers
    except ImportError:
        return []
    return list(qpsolvers.available_solvers)


class QP:
    """min ½dᵀHd + gᵀd  s.t.  lb ≤ d ≤ ub, lo ≤ Ad ≤ hi: (d, multipliers of the rows) or None.

    By the backend named, else daqp (through qpsolvers where it is installed, else through
    CasADi's own interface), at tolerances near those of the C QPs.
    """

    def __init__(self, backend: str):
        self.backend = backend
        self._casadi: dict[tuple[int, int], ca.Function] = {}

    def __call__(self, H, g, lb, ub, A, lo, hi):   # noqa: D102
        if self.backend == BOX and not qp_backends():   # CasADi's daqp interface
            key = A.shape
            if key not in self._casadi:
                self._casadi[key] = ca.conic("reference_qp", "daqp", {
                    "h": ca.Sparsity.dense(*H.shape), "a": ca.Sparsity.dense(*A.shape)},
                    {"error_on_fail": False})
            solver = self._casadi[key]
            out = solver(h=H, g=g, a=A, lbx=lb, ubx=ub, lba=lo, uba=hi)
            if not solver.stats()["success"]:
                return None
            return np.array(out["x"]).ravel(), np.array(out["lam_a"]).ravel()
        import qpsolvers  # (the "qp" extra: it is installed, qp_backends says so)

        finite_lo, finite_hi = np.isfinite(lo), np.isfinite(hi)
        G = np.vstack([A[finite_hi], -A[finite_lo]])
        h = np.concatenate([hi[finite_hi], -lo[finite_lo]])
        backend = "daqp" if self.backend == BOX else self.backend
        options = _DAQP if backend == "daqp" else {}
        problem = qpsolvers.Problem(H, g, G if len(h) else None, h if len(h) else None,
                                    lb=np.maximum(lb, -1e20), ub=np.minimum(ub, 1e20))
        solution = qpsolvers.solve_problem(problem, solver=backend, **options)
        if not solution.found or solution.x is None:
            return None
        z = solution.z if solution.z is not None else np.zeros(len(h))
        multipliers = np.zeros(len(lo))   # CasADi's sign: + where the upper side is active
        multipliers[finite_hi] += z[:int(finite_hi.sum())]
        multipliers[finite_lo] -= z[int(finite_hi.sum()):]
        return solution.x, multipliers


def convexified(H: np.ndarray) -> np.ndarray | None:
    """H made positive definite as the C driver does (shifts of 1e-8·(1 + max H_jj)·10^k)."""
    H = H.copy()
    scale, shift = float(np.abs(np.diag(H)).max(initial=0.0)), 0.0
    for _ in range(21):
        try:
            np.linalg.cholesky(H)
            return H
        except np.linalg.LinAlgError:
            step = 1e-8 * (1 + scale) if shift == 0 else 9 * shift
            shift += step
            H[np.diag_indices_from(H)] += step
    return None
