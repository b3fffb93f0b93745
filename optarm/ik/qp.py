"""Joint-limit-constrained IK by sequential quadratic programming (qpsolvers backends).

Each iteration solves the Gauss-Newton model within the box of the limits,

    min_Δq ½‖J̄Δq + ē‖² + ½λ‖Δq‖²   s.t.  lower − q ≤ Δq ≤ upper − q,

through `qpsolvers.solve_qp` (ProxQP by default), with an optional backtracking line search,
and stops on the first-order optimality of the bounded problem: the projected gradient
‖q − clip(q − J̄ᵀē, lower, upper)‖ < tol. The QP data (H = J̄ᵀJ̄ + (w² + λ)I, J̄ᵀē) come from
one CasADi function built once per robot and task kind.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from optarm import codegen
from optarm._evaluate import Evaluator
from optarm.errors import MissingDependency, SolverNotFound
from optarm.ik import gauss_newton
from optarm.ik.boxqp import box_qp
from optarm.ik.limits import Attempt, Box, resolve_limits, solve_with_restarts
from optarm.ik.result import IKResult
from optarm.ik.tasks import Task
from optarm.symbolic import cholesky_solve

__all__ = ["available_solvers", "qp_function", "solve"]

DEFAULT_SOLVER = "proxqp"

# Tolerances handed to the backends: the box QP must be solved accurately, or the outer
# iteration stalls short of the projected-gradient test.
_SOLVER_OPTIONS = {
    "proxqp": {"eps_abs": 1e-12, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 20000, "verbose": False},
}

_SPARSE = {"osqp"}  # backends that want a scipy.sparse matrix

_BIG = 1e20  # stands for an infinite bound in the QP backends

STALL = 1e-14
"""A step shorter than this (‖αΔq‖) ends the iteration: the bounded problem is stationary."""


def _qpsolvers():
    try:
        import qpsolvers
    except ImportError:
        raise MissingDependency("qpsolvers", "qp", "The 'qp' IK method") from None
    return qpsolvers


BOX = "box"
"""optarm's own compiled box-QP solver (`boxqp`): no qpsolvers call in the hot loop."""


def available_solvers() -> list[str]:
    """The QP solvers usable here: "box" and the qpsolvers backends installed."""
    return sorted([BOX, *_qpsolvers().available_solvers])


def qp_function(robot, task: Task) -> ca.Function:
    """One sequential-QP iteration's data, as a CasADi function (cached on the robot).

    Inputs ``q, target, q_posture, weight, damping, lb, ub`` (±inf allowed); outputs ``H``
    (J̄ᵀJ̄ + (w² + λ)I), ``gradient`` (J̄ᵀē), ``error`` (‖e‖), ``projected`` (the projected
    gradient norm ‖q − clip(q − J̄ᵀē, lb, ub)‖), ``step`` (the unconstrained Gauss-Newton step
    −H⁻¹J̄ᵀē), ``inside`` (1 when q + step is within [lb, ub]: then it is the QP's solution),
    ``cost`` (½‖ē‖² at q) and ``cost_step`` (at q + step). One call per iteration, so the
    Python loop only reads scalars unless a bound is active.
    """
    def build():
        q, target, q_posture, weight, e, J, e_q, cost = gauss_newton._expressions(robot, task)
        damping = ca.SX.sym("damping")
        lb, ub = ca.SX.sym("lb", robot.nq), ca.SX.sym("ub", robot.nq)
        H = J.T @ J + (weight**2 + damping) * ca.SX.eye(robot.nq)
        gradient = J.T @ e + weight**2 * e_q
        step = -cholesky_solve(H, gradient)
        projected = ca.norm_2(q - ca.fmin(ca.fmax(q - gradient, lb), ub))
        trial = q + step
        inside = ca.mmin(ca.vertcat(trial >= lb, trial <= ub))
        cost_of = ca.Function("cost", [q, target, q_posture, weight], [cost])
        return ca.Function(
            f"ik_qp_{gauss_newton._name(robot, task)}",
            [q, target, q_posture, weight, damping, lb, ub],
            [ca.densify(H), ca.densify(gradient), ca.norm_2(e), projected, ca.densify(step),
             inside, cost, cost_of(trial, target, q_posture, weight)],
            ["q", "target", "q_posture", "weight", "damping", "lb", "ub"],
            ["H", "gradient", "error", "projected", "step", "inside", "cost", "cost_step"])
    return robot.cached(("ik_qp", gauss_newton._name(robot, task)), build)


CHUNK = 8
"""Iterations per call of the compiled inner loop (`chunk_function`)."""

LINE_SEARCH_TRIALS = 6
"""Step sizes 1, β, ..., β⁵ tried inside the compiled loop (smaller ones in Python)."""


def box_step_function(robot, task: Task) -> ca.Function:
    """The QP step by optarm's compiled box-QP solver (`boxqp.box_qp`), cached.

    Inputs as `qp_function`; outputs ``step`` and ``optimal`` (1 when solved exactly).
    """
    def build():
        qp = qp_function(robot, task)
        args = [ca.SX.sym(qp.name_in(i), qp.size1_in(i)) for i in range(qp.n_in())]
        H, g = qp(*args)[0:2]
        q, lb, ub = args[0], args[5], args[6]
        step, optimal = box_qp(H, g, lb - q, ub - q)
        return ca.Function(f"ik_box_step_{gauss_newton._name(robot, task)}", args,
                           [step, optimal], qp.name_in(), ["step", "optimal"])
    return robot.cached(("ik_box_step", gauss_newton._name(robot, task)), build)


def chunk_function(robot, task: Task, line_search: bool) -> ca.Function:
    """Up to `CHUNK` iterations whose Gauss-Newton step stays within the box, in one call.

    While the step is inside the box it is the QP's solution, so these iterations need no QP
    solver: the loop (with the line search over `LINE_SEARCH_TRIALS` step sizes) runs compiled.
    It stops at the first iterate that converged (projected gradient < tol), whose step leaves
    the box, whose trials all fail to decrease the cost, or when `budget` steps were taken;
    Python then takes that iteration (QP backend, further backtracking) and calls it again.

    Inputs ``q, target, q_posture, weight, damping, lb, ub, tol, budget, beta``; outputs
    ``q_next``, ``taken`` and the ``error`` and ``projected`` norms at the iterates visited.
    """
    def build():
        qp = qp_function(robot, task)
        cost_of = gauss_newton.cost_function(robot, task)
        names = ["q", "target", "q_posture", "weight", "damping", "lb", "ub"]
        args = [ca.SX.sym(n, qp.size1_in(i)) for i, n in enumerate(names)]
        tol, budget, beta = ca.SX.sym("tol"), ca.SX.sym("budget"), ca.SX.sym("beta")
        x, taken, active = args[0], ca.SX(0), ca.SX(1)
        errors, projected = [], []
        for _ in range(CHUNK):
            _, _, error, proj, step, inside, cost, _ = qp(x, *args[1:])
            errors.append(error)
            projected.append(proj)
            can = active * (proj >= tol) * inside * (taken < budget)
            if line_search:
                alpha, found = ca.SX(0), ca.SX(0)
                for j in range(LINE_SEARCH_TRIALS):
                    trial_cost, _ = cost_of(x + beta**j * step, args[1], args[2], args[3])
                    ok = (trial_cost < cost) * (1 - found)
                    alpha = alpha + ok * beta**j
                    found = found + ok
            else:
                alpha, found = ca.SX(1), ca.SX(1)
            move = can * found
            x = x + move * alpha * step
            taken = taken + move
            active = move
        return ca.Function(
            f"ik_qp_chunk_{gauss_newton._name(robot, task)}{'_ls' if line_search else ''}",
            [*args, tol, budget, beta], [x, taken, ca.vertcat(*errors), ca.vertcat(*projected)],
            [*names, "tol", "budget", "beta"], ["q_next", "taken", "error", "projected"])
    return robot.cached(("ik_qp_chunk", gauss_newton._name(robot, task), line_search), build)


def _evaluator(robot, task: Task) -> Evaluator:
    def build():
        f = qp_function(robot, task)
        return Evaluator(codegen.fast(f))
    return robot.cached(("ik_qp_evaluator", gauss_newton._name(robot, task)), build)


def _chunk_evaluator(robot, task: Task, line_search: bool) -> Evaluator:
    def build():
        return Evaluator(codegen.fast(chunk_function(robot, task, line_search)))
    return robot.cached(("ik_qp_chunk_evaluator", gauss_newton._name(robot, task), line_search),
                        build)


def _box_evaluator(robot, task: Task) -> Evaluator:
    return robot.cached(("ik_box_step_evaluator", gauss_newton._name(robot, task)),
                        lambda: Evaluator(codegen.fast(box_step_function(robot, task))))


def solve(robot, task: Task, q_init: np.ndarray, *, limits, solver: str | None,
          line_search: bool, damping: float, tol: float, max_iter: int, beta: float,
          q_posture: np.ndarray, weight: float, error_tol: float, restarts: int,
          time_budget: float | None, seed: int) -> IKResult:
    """Constrained IK by sequential QP, with restarts (inputs validated by `ik.solve`)."""
    start = time.perf_counter()
    qpsolvers = _qpsolvers()
    solver = solver or DEFAULT_SOLVER
    if solver not in available_solvers():
        raise SolverNotFound("QP solver", solver, available_solvers())
    box_solver = solver == BOX
    # the backend of the rare box QPs the compiled solver leaves unsolved (degenerate cases)
    backend = DEFAULT_SOLVER if box_solver else solver
    options = _SOLVER_OPTIONS.get(backend, {})
    lower, upper = resolve_limits(robot, limits, "ik.solve")
    box = Box.of(robot, lower, upper)
    lb, ub = box.solver_lower, box.solver_upper
    ev = _evaluator(robot, task)
    q_in = ev.inputs[0]
    ev.inputs[1][:] = task.parameters()
    ev.inputs[2][:] = q_posture
    ev.inputs[3][...] = weight
    ev.inputs[4][...] = damping
    ev.inputs[5][:] = lb
    ev.inputs[6][:] = ub
    H_out, g_out, error_out, projected_out, step_out, inside_out, cost_out, cost_step_out = \
        ev.outputs
    s = gauss_newton.stepper(robot, task)
    s.bind(task, q_posture, weight, damping, tol)
    cost_in, error_value = s.cost.inputs[0], s.cost.outputs[1]
    chunk = _chunk_evaluator(robot, task, line_search)
    box_ev = _box_evaluator(robot, task) if box_solver else None
    if box_ev is not None:
        for i in range(1, 7):
            box_ev.inputs[i][...] = ev.inputs[i]
    for i in range(1, 7):
        chunk.inputs[i][...] = ev.inputs[i]
    chunk.inputs[7][...] = tol
    chunk.inputs[9][...] = beta
    chunk_q, chunk_budget = chunk.inputs[0], chunk.inputs[8]
    chunk_q_out, chunk_taken, chunk_errors, chunk_projected = chunk.outputs
    deadline = np.inf if time_budget is None else start + time_budget

    def qp_step(q: np.ndarray) -> np.ndarray | None:
        if box_ev is not None:
            box_ev.inputs[0][:] = q
            box_ev.evaluate()
            if box_ev.outputs[1][0] == 1.0:
                return box_ev.outputs[0].copy()
        if backend in _SPARSE:
            from scipy.sparse import csc_matrix

            H = csc_matrix(H_out)
        else:
            H = H_out.copy()
        return qpsolvers.solve_qp(H, g_out.copy(), lb=np.maximum(lb - q, -_BIG),
                                  ub=np.minimum(ub - q, _BIG), solver=backend, **options)

    def attempt(guess: np.ndarray) -> Attempt:
        q = guess.copy()
        errors, gradients = [], []
        status = "max_iter"
        iterations = 0
        use_chunk = True  # off while bounds are active (the chunk would stop at once)
        while True:
            # iterations whose step stays within the box: compiled, by chunks
            taken = 0
            if use_chunk:
                chunk_q[:] = q
                chunk_budget[...] = max_iter - iterations
                chunk.evaluate()
                taken = int(chunk_taken[0])
            if taken:
                errors.extend(chunk_errors[:taken].tolist())
                gradients.extend(chunk_projected[:taken].tolist())
                iterations += taken
                q = chunk_q_out.copy()
                if taken == CHUNK and np.isfinite(q).all() and time.perf_counter() <= deadline:
                    continue
            # the iteration the chunk stopped at: convergence, a QP step, more backtracking
            q_in[:] = q
            ev.evaluate()
            error, projected = float(error_out[0]), float(projected_out[0])
            errors.append(error)
            gradients.append(projected)
            if not np.isfinite(error):
                status = "diverged"
                break
            if projected < tol:
                status = "converged" if error <= error_tol else "local_minimum"
                break
            if iterations >= max_iter or time.perf_counter() > deadline:
                break
            use_chunk = inside_out[0] == 1.0
            if use_chunk:  # the Gauss-Newton step is the QP's solution
                dq = step_out.copy()
                full_ok = cost_step_out[0] < cost_out[0]
            else:
                dq = qp_step(q)
                if dq is None or not np.isfinite(dq).all():
                    status = "solver_failed"
                    break
                full_ok = False
            alpha = 1.0
            if line_search and not full_ok:
                alpha = s.backtrack(q, dq, float(cost_out[0]),
                                    1.0 if inside_out[0] != 1.0 else beta, beta)
                if alpha is None:
                    status = "line_search_failed"
                    break
            q_next = np.clip(q + alpha * dq, lb, ub)
            iterations += 1
            if np.abs(q_next - q).max() < STALL:
                q = q_next
                status = "converged" if error <= error_tol else "local_minimum"
                break
            q = q_next
        q = box.into_range(q)
        cost_in[:] = q
        s.cost.evaluate()
        error = float(error_value[0])
        return Attempt(q, error if np.isfinite(error) else np.inf, status, iterations, errors,
                       gradients)

    return solve_with_restarts(robot, attempt, q_init, lower, upper, restarts, time_budget,
                               seed, "qp", start)
