"""The sequential QP's Python loop: qpsolvers backends, and the path without a C compiler.

The iterations whose Gauss-Newton step stays within the box run compiled,
`INSIDE_STEPS_PER_CALL` at a time (`chunk_function`); the others solve the box QP with
optarm's box QP (`optarm.ik.boxqp`, as a CasADi function) or a qpsolvers backend. With a C
compiler and `solver="box"` the whole solve runs in C instead (`native`), the same method.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.compile import Evaluator, fast_evaluator
from optarm.errors import MissingDependency
from optarm.ik.boxqp import INFINITE_BOUND, box_qp
from optarm.ik.limits import Box
from optarm.ik.problem import cost_function, function_name, line_search, qp_function
from optarm.ik.restarts import Attempt
from optarm.ik.tasks import Task
from optarm.robot import built_once

if TYPE_CHECKING:
    from optarm.ik.solvers.qp import QPOptions
    from optarm.robot import Robot

__all__ = ["PythonLoop", "QPIteration", "available_solvers", "qpsolvers_module",
           "backend_options", "qp_evaluator", "box_step_function", "chunk_function", "BOX",
           "BACKEND", "STALL", "INSIDE_STEPS_PER_CALL", "LINE_SEARCH_TRIALS"]

BOX = "box"
"""optarm's own box-QP solver (`boxqp`): with a C compiler the whole solve runs in C."""

BACKEND = "proxqp"
"""The qpsolvers backend of the rare box QPs the Python path's box solver leaves unsolved."""

# Tolerances handed to the backends: the box QP must be solved accurately, or the outer
# iteration stalls short of the projected-gradient test.
_SOLVER_OPTIONS = {
    "proxqp": {"eps_abs": 1e-12, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 20000, "verbose": False},
}

_SPARSE = {"osqp"}  # backends that want a scipy.sparse matrix

STALL = 1e-14
"""A step shorter than this (‖αΔq‖) ends the iteration: the bounded problem is stationary."""

LINE_SEARCH_TRIALS = 6
"""Step sizes 1, β, ..., β⁵ tried inside the compiled loop (smaller ones in Python)."""


def qpsolvers_module():
    """The qpsolvers package (or `MissingDependency` naming the extra to install)."""
    try:
        import qpsolvers
    except ImportError:
        raise MissingDependency("qpsolvers", "qp", "The 'qp' IK method") from None
    return qpsolvers


def available_solvers() -> list[str]:
    """The QP solvers usable here: "box" and the qpsolvers backends installed."""
    try:
        backends = qpsolvers_module().available_solvers
    except MissingDependency:
        backends = []
    return sorted([BOX, *backends])


INSIDE_STEPS_PER_CALL = 8
"""Iterations per call of the compiled inner loop (`chunk_function`)."""

@built_once(key=function_name)
def box_step_function(robot: Robot, task: Task) -> ca.Function:
    """The QP step by optarm's compiled box-QP solver (`boxqp.box_qp`), cached.

    Inputs as `qp_function`; outputs ``step`` and ``optimal`` (1 when solved exactly).
    """
    qp = qp_function(robot, task)
    args = [ca.SX.sym(qp.name_in(i), qp.size1_in(i)) for i in range(qp.n_in())]
    H, g = qp(*args)[0:2]
    q, lb, ub = args[0], args[5], args[6]
    step, optimal = box_qp(H, g, lb - q, ub - q)
    return ca.Function(f"ik_box_step_{function_name(robot, task)}", args,
                       [step, optimal], qp.name_in(), ["step", "optimal"])


@built_once(key=lambda robot, task, line_search: (function_name(robot, task), line_search))
def chunk_function(robot: Robot, task: Task, line_search: bool) -> ca.Function:
    """Up to `INSIDE_STEPS_PER_CALL` iterations whose step stays within the box, in one call.

    While the step is inside the box it is the QP's solution, so these iterations need no QP
    solver: the loop (with the line search over `LINE_SEARCH_TRIALS` step sizes) runs compiled.
    It stops at the first iterate that converged (projected gradient < tol), whose step leaves
    the box, whose trials all fail to decrease the cost, or when `budget` steps were taken;
    Python then takes that iteration (QP backend, further backtracking) and calls it again.

    Inputs ``q, target, q_posture, weight, damping, lb, ub, error_damping, tol, budget,
    beta``; outputs
    ``q_next``, ``taken`` and the ``error`` and ``projected`` norms at the iterates visited.
    """
    qp = qp_function(robot, task)
    cost_of = cost_function(robot, task)
    names = ["q", "target", "q_posture", "weight", "damping", "lb", "ub", "error_damping"]
    args = [ca.SX.sym(n, qp.size1_in(i)) for i, n in enumerate(names)]
    tol, budget, beta = ca.SX.sym("tol"), ca.SX.sym("budget"), ca.SX.sym("beta")
    x, taken, active = args[0], ca.SX(0), ca.SX(1)
    errors, projected = [], []
    for _ in range(INSIDE_STEPS_PER_CALL):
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
        f"ik_qp_chunk_{function_name(robot, task)}{'_ls' if line_search else ''}",
        [*args, tol, budget, beta], [x, taken, ca.vertcat(*errors), ca.vertcat(*projected)],
        [*names, "tol", "budget", "beta"], ["q_next", "taken", "error", "projected"])


BOX_UNROLLED_MAX = 20
"""Robots with more joints than this use the backend, not the unrolled box QP, in Python (the
unrolled solver grows as n⁴: 11.7 million instructions at 60 joints)."""


def backend_options(backend: str) -> dict:
    """The options a qpsolvers backend is called with (tight tolerances, silent)."""
    return _SOLVER_OPTIONS.get(backend, {})


@built_once(key=lambda robot, task, compiled: (function_name(robot, task), compiled))
def qp_evaluator(robot: Robot, task: Task, compiled: bool) -> Evaluator:
    """The evaluator of `problem.qp_function` (compiled unless `compiled` is False)."""
    return fast_evaluator(qp_function(robot, task), compiled)


class QPIteration:
    """What every Python loop of "qp" shares: the backend, the bounds, the bound evaluator.

    Attributes:
        qpsolvers: the qpsolvers module; backend, backend_options: the backend of the QPs the
            box solver leaves unsolved (or the one named) and its options.
        lb, ub: the solver's bounds; ev: `qp_evaluator` with the task's and options' inputs set.
    """

    def __init__(self, robot: Robot, task: Task, options: QPOptions, box: Box, solver: str,
                 compiled: bool):
        self.qpsolvers = qpsolvers_module()
        self.backend = BACKEND if solver == BOX else solver
        self.backend_options = backend_options(self.backend)
        self.lb, self.ub = box.solver_lower, box.solver_upper
        self.ev = qp_evaluator(robot, task, compiled)
        parameters = (task.parameters(), options.q_posture, options.weight, options.damping,
                      self.lb, self.ub, options.error_damping)
        for i, value in enumerate(parameters):
            self.ev.inputs[1 + i][...] = value


@built_once(key=lambda robot, task, line_search, compiled: (function_name(robot, task),
                                                            line_search, compiled))
def _chunk_evaluator(robot: Robot, task: Task, line_search: bool, compiled: bool) -> Evaluator:
    return fast_evaluator(chunk_function(robot, task, line_search), compiled)


@built_once(key=lambda robot, task, compiled: (function_name(robot, task), compiled))
def _box_evaluator(robot: Robot, task: Task, compiled: bool) -> Evaluator:
    return fast_evaluator(box_step_function(robot, task), compiled)


class PythonLoop(QPIteration):
    """One solve: the evaluators bound to the task and options, and the attempt loop.

    `compiled=False` evaluates in CasADi's virtual machine (a stand-in for the C solver).
    """

    def __init__(self, robot: Robot, task: Task, options: QPOptions, box: Box, solver: str,
                 deadline: float, compiled: bool = True):
        super().__init__(robot, task, options, box, solver, compiled)
        self.options, self.box, self.deadline = options, box, deadline
        self.search = line_search(robot, task, compiled)
        self.search.bind(task, options.q_posture, options.weight)
        unrolled = solver == BOX and robot.nq <= BOX_UNROLLED_MAX
        self.box_ev = _box_evaluator(robot, task, compiled) if unrolled else None
        self.chunk = _chunk_evaluator(robot, task, options.line_search, compiled)
        for ev in (self.box_ev, self.chunk):
            if ev is not None:
                for i in range(1, 8):
                    ev.inputs[i][...] = self.ev.inputs[i]
        self.chunk.inputs[8][...] = options.tol
        self.chunk.inputs[10][...] = options.beta

    def qp_step(self, q: np.ndarray) -> np.ndarray | None:
        """The box QP's solution at q: the compiled solver's, else the backend's."""
        if self.box_ev is not None:
            self.box_ev.inputs[0][:] = q
            self.box_ev.evaluate()
            if self.box_ev.outputs[1][0] == 1.0:
                return self.box_ev.outputs[0].copy()
        H_out, g_out = self.ev.outputs[0], self.ev.outputs[1]
        if self.backend in _SPARSE:
            from scipy.sparse import csc_matrix

            H = csc_matrix(H_out)
        else:
            H = H_out.copy()
        return self.qpsolvers.solve_qp(
            H, g_out.copy(), lb=np.maximum(self.lb - q, -INFINITE_BOUND),
            ub=np.minimum(self.ub - q, INFINITE_BOUND), solver=self.backend,
            **self.backend_options)

    def inside_steps(self, q: np.ndarray, budget: int, errors: list,
                     gradients: list) -> tuple[np.ndarray, int]:
        """Compiled iterations while the Gauss-Newton step stays in the box: (q, taken)."""
        chunk = self.chunk
        chunk.inputs[0][:] = q
        chunk.inputs[9][...] = budget
        chunk.evaluate()
        taken = int(chunk.outputs[1][0])
        if not taken:
            return q, 0
        errors.extend(chunk.outputs[2][:taken].tolist())
        gradients.extend(chunk.outputs[3][:taken].tolist())
        return chunk.outputs[0].copy(), taken

    def iteration(self, q: np.ndarray, iterations: int, errors: list,
                  gradients: list) -> tuple[np.ndarray, str | None, bool]:
        """One iteration at q: (next q, the final status or None to go on, step inside box)."""
        o = self.options
        _, _, error_out, projected_out, step_out, inside_out, cost_out, cost_step_out = \
            self.ev.outputs
        self.ev.inputs[0][:] = q
        self.ev.evaluate()
        error, projected = float(error_out[0]), float(projected_out[0])
        errors.append(error)
        gradients.append(projected)
        if not np.isfinite(error):
            return q, "diverged", False
        if projected < o.tol:
            return q, "converged" if error <= o.error_tol else "local_minimum", False
        if iterations >= o.max_iter or time.perf_counter() > self.deadline:
            return q, "max_iter", False
        inside = inside_out[0] == 1.0
        if inside:  # the Gauss-Newton step is the QP's solution
            dq = step_out.copy()
            full_ok = cost_step_out[0] < cost_out[0]
        else:
            dq = self.qp_step(q)
            if dq is None or not np.isfinite(dq).all():
                return q, "solver_failed", False
            full_ok = False
        alpha = 1.0
        if o.line_search and not full_ok:
            alpha = self.search.backtrack(q, dq, float(cost_out[0]), o.beta if inside else 1.0,
                                          o.beta)
            if alpha is None:
                return q, "line_search_failed", False
        q_next = np.clip(q + alpha * dq, self.lb, self.ub)
        if np.abs(q_next - q).max() < STALL:
            return q_next, "converged" if error <= o.error_tol else "local_minimum", inside
        return q_next, None, inside

    def attempt(self, guess: np.ndarray) -> Attempt:
        """Iterate from `guess` until a stopping test holds."""
        q = guess.copy()
        errors: list[float] = []
        gradients: list[float] = []
        iterations = 0
        use_chunk = True  # off while bounds are active (the chunk would stop at once)
        while True:
            if use_chunk:
                q, taken = self.inside_steps(q, self.options.max_iter - iterations, errors,
                                             gradients)
                iterations += taken
                if (taken == INSIDE_STEPS_PER_CALL and np.isfinite(q).all()
                        and time.perf_counter() <= self.deadline):
                    continue
            q_next, status, use_chunk = self.iteration(q, iterations, errors, gradients)
            if q_next is not q:
                iterations += 1
            q = q_next
            if status is not None:
                break
        q = self.box.into_range(q)
        error = self.search.error(q)
        return Attempt(q, error if np.isfinite(error) else np.inf, status, iterations, errors,
                       gradients)
