"""An exact solver of small box-constrained QPs, as CasADi expressions (so it compiles).

    min_d ½ dᵀH d + gᵀd   s.t.  lb ≤ d ≤ ub,    H symmetric positive definite, lb ≤ 0 ≤ ub

A primal active-set method (Nocedal & Wright, Algorithm 16.3, for bounds): start at d = 0
(feasible), solve the equality-constrained step on the free variables (a masked symbolic
Cholesky), take the longest feasible fraction of it and fix the blocking bound, or, at a zero
step, release the bound with the most negative multiplier, until the multipliers of the fixed
bounds are all >= 0. Each iteration adds or removes one bound; a fixed number of iterations is
unrolled and the iterate freezes once optimal. The ``optimal`` output says whether it got
there: when it did not (a degenerate case), the caller falls back to a qpsolvers backend.
"""

from __future__ import annotations

import casadi as ca

from optarm.symbolic import cholesky_solve

__all__ = ["box_qp", "iterations_for", "INFINITE_BOUND"]

INFINITE_BOUND = 1e20
"""Stands for an infinite bound (here and in the qpsolvers backends)."""
_STEP_TOL = 1e-13
_MULTIPLIER_TOL = 1e-12


def iterations_for(n: int) -> int:
    """Unrolled iterations: enough to fix and release every bound once, and to finish."""
    return 2 * n + 2


def _first(mask: ca.SX) -> ca.SX:
    """One-hot of the first 1 of a 0/1 vector (zeros if none)."""
    out, seen = ca.SX.zeros(mask.shape[0]), ca.SX(0)
    for i in range(mask.shape[0]):
        out[i] = mask[i] * (1 - seen)
        seen = seen + out[i]
    return out


def box_qp(H: ca.SX, g: ca.SX, lb: ca.SX, ub: ca.SX,
           iterations: int | None = None) -> tuple[ca.SX, ca.SX]:
    """The minimiser d (n,) and an ``optimal`` flag (1 when the KKT conditions hold)."""
    n = H.shape[0]
    iterations = iterations_for(n) if iterations is None else iterations
    lb = ca.fmax(lb, -INFINITE_BOUND)
    ub = ca.fmin(ub, INFINITE_BOUND)
    d = ca.SX.zeros(n)
    fixed = ca.SX.zeros(n)      # 1 where a bound is in the working set
    at_upper = ca.SX.zeros(n)   # which one: 1 upper, 0 lower
    done = ca.SX(0)
    for _ in range(iterations):
        grad = H @ d + g
        free = 1 - fixed
        M = (free @ free.T) * H + ca.diag(fixed)
        p = cholesky_solve(M, -free * grad)
        zero_step = ca.mmax(ca.fabs(p)) <= _STEP_TOL * (1 + ca.mmax(ca.fabs(d)))
        # multipliers of the fixed bounds (>= 0 at an optimum): grad at lower, −grad at upper
        lam = fixed * (grad - 2 * at_upper * grad) + free * INFINITE_BOUND
        optimal = zero_step * (ca.mmin(lam) >= -_MULTIPLIER_TOL)
        release = (1 - done) * zero_step * (1 - optimal) * _first(lam <= ca.mmin(lam))
        # ratio test along p for the free variables
        down = free * (p < -_STEP_TOL)
        up = free * (p > _STEP_TOL)
        ratio = (down * (lb - d) / ca.if_else(down, p, -1)
                 + up * (ub - d) / ca.if_else(up, p, 1) + (1 - down - up) * INFINITE_BOUND)
        alpha = ca.fmin(1, ca.mmin(ratio))
        move = (1 - done) * (1 - zero_step)
        block = move * (ca.mmin(ratio) < 1) * _first(ratio <= ca.mmin(ratio))
        d = d + move * alpha * p
        d = d + block * (down * lb + up * ub - d)  # exactly on the blocking bound
        at_upper = at_upper + block * (up - at_upper)
        fixed = fixed + block - release
        done = done + (1 - done) * optimal
    grad = H @ d + g
    lam = fixed * (grad - 2 * at_upper * grad) + (1 - fixed) * INFINITE_BOUND
    free_grad = (1 - fixed) * grad
    optimal = (ca.mmax(ca.fabs(free_grad)) <= 1e-9 * (1 + ca.mmax(ca.fabs(g)))) \
        * (ca.mmin(lam) >= -1e-9)
    return d, optimal
