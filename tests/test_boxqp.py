"""optarm's compiled box-QP solver against qpsolvers backends."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import qpsolvers

from optarm.ik.boxqp import box_qp


def _function(n: int) -> ca.Function:
    H, g = ca.SX.sym("H", n, n), ca.SX.sym("g", n)
    lb, ub = ca.SX.sym("lb", n), ca.SX.sym("ub", n)
    d, optimal = box_qp(H, g, lb, ub)
    return ca.Function("box_qp", [H, g, lb, ub], [d, optimal])


@pytest.mark.parametrize("n", [1, 4, 7])
def test_box_qp_matches_quadprog_on_random_problems(n):
    f = _function(n)
    rng = np.random.default_rng(n)
    worst, solved = 0.0, 0
    for trial in range(300):
        A = rng.normal(size=(max(1, n - 1), n))
        H = A.T @ A + rng.uniform(1e-8, 1e-1) * np.eye(n)  # nearly singular too
        g = rng.normal(size=n) * rng.uniform(0.1, 10)
        lb, ub = -rng.uniform(0, 1, n), rng.uniform(0, 1, n)
        if trial % 3 == 0:
            lb[rng.integers(n)], ub[rng.integers(n)] = -np.inf, np.inf
        d, optimal = (np.array(v).ravel() for v in f(H, g, lb, ub))
        assert (d >= lb - 1e-12).all() and (d <= ub + 1e-12).all()
        if optimal[0] != 1:
            continue
        solved += 1
        ref = qpsolvers.solve_qp(H, g, lb=np.maximum(lb, -1e20), ub=np.minimum(ub, 1e20),
                                 solver="quadprog")

        def objective(x, H=H, g=g):
            return 0.5 * x @ H @ x + g @ x
        worst = max(worst, (objective(d) - objective(ref)) / (1 + abs(objective(ref))))
    assert solved >= 295  # the rest falls back to a qpsolvers backend
    assert worst < 1e-9


def test_unconstrained_minimum_inside_the_box_is_the_newton_step():
    f = _function(3)
    H = np.diag([2.0, 3.0, 4.0])
    g = np.array([0.2, -0.3, 0.4])
    d, optimal = (np.array(v).ravel() for v in f(H, g, -np.ones(3), np.ones(3)))
    assert optimal[0] == 1 and np.abs(d + np.linalg.solve(H, g)).max() < 1e-15
    d, optimal = (np.array(v).ravel() for v in f(H, 10 * g, -np.ones(3), np.ones(3)))
    assert optimal[0] == 1 and np.allclose(d, [-1.0, 1.0, -1.0])  # every bound active
