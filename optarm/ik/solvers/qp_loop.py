"""The sequential QP's Python loop: qpsolvers backends, and the path without a C compiler.

The iterations whose Gauss-Newton step stays within the box run compiled,
`INSIDE_STEPS_PER_CALL` at a time (`chunk_function`); the others solve the box QP with
optarm's box QP (`optarm.ik.boxqp`, as a CasADi function) or a qpsolvers backend. With a C
compiler and `solver="box"` the whole solve runs in C instead (`native`), the same method.
Problems with constraint or collision rows iterate in `qp_rows`.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.compile import Evaluator, fast_evaluator
from optarm.errors import MissingDependency
from optarm.ik.boxqp import INFINITE_BOUND, box_qp
from optarm.ik.kernels import EVAL_INPUTS, cost_function, eval_function
from optarm.ik.limits import Box
from optarm.ik.line_search import line_search
from optarm.ik.problem import Lowered
from optarm.ik.restarts import Attempt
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
"""The qpsolvers backend of the QPs the Python path's box solver leaves unsolved."""

# Tolerances handed to the backends: the QP must be solved accurately, or the outer
# iteration stalls short of the projected-gradient test.
_SOLVER_OPTIONS = {
    "proxqp": {"eps_abs": 1e-12, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 20000, "verbose": False},
}

SPARSE = {"osqp"}  # backends that want a scipy.sparse matrix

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


def _symbols(f: ca.Function) -> list[ca.SX]:
    return [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]


@built_once(key=lambda robot, lowered: lowered.digest)
def box_step_function(robot: Robot, lowered: Lowered) -> ca.Function:
    """The QP step by optarm's compiled box-QP solver (`boxqp.box_qp`), cached.

    Inputs as `kernels.eval_function`; outputs ``step`` and ``optimal`` (1 when solved
    exactly).
    """
    qp = eval_function(robot, lowered)
    args = _symbols(qp)
    named = dict(zip(qp.name_in(), args, strict=True))
    out = dict(zip(qp.name_out(), qp.call(args), strict=True))
    x = named["x"]
    step, optimal = box_qp(out["H"], out["g"], named["lb"] - x, named["ub"] - x)
    return ca.Function(f"{qp.name()}_box", args, [step, optimal], qp.name_in(),
                       ["step", "optimal"])


@built_once(key=lambda robot, lowered, line_search: (lowered.digest, line_search))
def chunk_function(robot: Robot, lowered: Lowered, line_search: bool) -> ca.Function:
    """Up to `INSIDE_STEPS_PER_CALL` iterations whose step stays within the box, in one call.

    While the step is inside the box it is the QP's solution, so these iterations need no QP
    solver: the loop (with the line search over `LINE_SEARCH_TRIALS` step sizes) runs compiled.
    It stops at the first iterate that converged (projected gradient < tol), whose step leaves
    the box, whose trials all fail to decrease the cost, or when `budget` steps were taken;
    Python then takes that iteration (QP backend, further backtracking) and calls it again.

    Inputs those of `kernels.eval_function` and ``tol, budget, beta``; outputs ``x_next``,
    ``taken`` and the ``error`` and ``projected`` norms at the iterates visited.
    """
    qp = eval_function(robot, lowered)
    cost_of = cost_function(robot, lowered)
    args = _symbols(qp)
    named = dict(zip(qp.name_in(), args, strict=True))
    tol, budget, beta = ca.SX.sym("tol"), ca.SX.sym("budget"), ca.SX.sym("beta")
    x, taken, active = named["x"], ca.SX(0), ca.SX(1)
    errors, projected = [], []
    for _ in range(INSIDE_STEPS_PER_CALL):
        out = qp.call({**named, "x": x})
        errors.append(out["error"])
        projected.append(out["projected"])
        can = active * (out["projected"] >= tol) * out["inside"] * (taken < budget)
        if line_search:
            alpha, found = ca.SX(0), ca.SX(0)
            for j in range(LINE_SEARCH_TRIALS):
                trial = cost_of.call({"x": x + beta**j * out["step"], "p": named["p"],
                                      "q_posture": named["q_posture"],
                                      "weight": named["weight"]})["cost"]
                ok = (trial < out["cost"]) * (1 - found)
                alpha = alpha + ok * beta**j
                found = found + ok
        else:
            alpha, found = ca.SX(1), ca.SX(1)
        move = can * found
        x = x + move * alpha * out["step"]
        taken = taken + move
        active = move
    return ca.Function(
        f"{qp.name()}_chunk{'_ls' if line_search else ''}",
        [*args, tol, budget, beta], [x, taken, ca.vertcat(*errors), ca.vertcat(*projected)],
        [*qp.name_in(), "tol", "budget", "beta"], ["x_next", "taken", "error", "projected"])


BOX_UNROLLED_MAX = 20
"""Problems with more joints than this use the backend, not the unrolled box QP, in Python
(the unrolled solver grows as n⁴: 11.7 million instructions at 60 joints)."""


def backend_options(backend: str) -> dict:
    """The options a qpsolvers backend is called with (tight tolerances, silent)."""
    return _SOLVER_OPTIONS.get(backend, {})


@built_once(key=lambda robot, lowered, compiled: (lowered.digest, compiled))
def qp_evaluator(robot: Robot, lowered: Lowered, compiled: bool) -> Evaluator:
    """The evaluator of `kernels.eval_function` (compiled unless `compiled` is False)."""
    return fast_evaluator(eval_function(robot, lowered), compiled)


class QPIteration:
    """What every Python loop of "qp" shares: the backend, the bounds, the bound evaluator.

    Attributes:
        backend, backend_options: the backend of the QPs the box solver leaves unsolved (or
            the one named) and its options (qpsolvers is imported when one is solved).
        lb, ub: the solver's bounds of the active joints; ev: `qp_evaluator` with the
            parameters' and options' inputs set.
    """

    def __init__(self, robot: Robot, lowered: Lowered, parameters: np.ndarray,
                 options: QPOptions, box: Box, solver: str, compiled: bool):
        self.backend = BACKEND if solver == BOX else solver
        self.backend_options = backend_options(self.backend)
        active = list(lowered.active)
        self.lb, self.ub = box.solver_lower[active], box.solver_upper[active]
        self.ev = qp_evaluator(robot, lowered, compiled)
        self.values = {"p": parameters, "q_posture": np.zeros(lowered.n),   # postures: tasks
                       "weight": 0.0, "damping": options.damping, "lb": self.lb,
                       "ub": self.ub, "error_damping": options.error_damping}
        for name, value in self.values.items():
            self.ev.input[name][...] = value
        self.search = line_search(robot, lowered, compiled)
        self.search.bind(parameters, self.values["q_posture"], 0.0)

    def solve_qp(self, H: np.ndarray, g: np.ndarray, x: np.ndarray, **rows) -> np.ndarray | None:
        """The backend's solution of min ½dᵀHd + gᵀd within the bounds (and `rows`)."""
        solution = self.solve_problem(H, g, x, **rows)
        return solution.x if solution.found else None

    def solve_problem(self, H: np.ndarray, g: np.ndarray, x: np.ndarray, **rows):
        """The backend's `qpsolvers.Solution` (primal and dual) of that QP."""
        if self.backend in SPARSE:
            from scipy.sparse import csc_matrix

            H = csc_matrix(H)
        qpsolvers = qpsolvers_module()   # needed only here (the box solver's fallback)
        problem = qpsolvers.Problem(
            H, g, lb=np.maximum(self.lb - x, -INFINITE_BOUND),
            ub=np.minimum(self.ub - x, INFINITE_BOUND), **rows)
        return qpsolvers.solve_problem(problem, solver=self.backend, **self.backend_options)


@built_once(key=lambda robot, lowered, line_search, compiled: (lowered.digest, line_search,
                                                               compiled))
def _chunk_evaluator(robot: Robot, lowered: Lowered, line_search: bool,
                     compiled: bool) -> Evaluator:
    return fast_evaluator(chunk_function(robot, lowered, line_search), compiled)


@built_once(key=lambda robot, lowered, compiled: (lowered.digest, compiled))
def _box_evaluator(robot: Robot, lowered: Lowered, compiled: bool) -> Evaluator:
    return fast_evaluator(box_step_function(robot, lowered), compiled)


class PythonLoop(QPIteration):
    """One solve of a problem without rows: the evaluators bound, and the attempt loop.

    `compiled=False` evaluates in CasADi's virtual machine (a stand-in for the C solver).
    """

    def __init__(self, robot: Robot, lowered: Lowered, parameters: np.ndarray,
                 options: QPOptions, box: Box, solver: str, deadline: float,
                 compiled: bool = True):
        super().__init__(robot, lowered, parameters, options, box, solver, compiled)
        self.options, self.deadline = options, deadline
        self.active = list(lowered.active)
        self.box = box.subset(self.active)
        unrolled = solver == BOX and lowered.n <= BOX_UNROLLED_MAX
        self.box_ev = _box_evaluator(robot, lowered, compiled) if unrolled else None
        self.chunk = _chunk_evaluator(robot, lowered, options.line_search, compiled)
        for ev in (self.box_ev, self.chunk):
            if ev is not None:
                for name in EVAL_INPUTS[1:]:
                    ev.input[name][...] = self.ev.input[name]
        self.chunk.input["tol"][...] = options.tol
        self.chunk.input["beta"][...] = options.beta

    def qp_step(self, x: np.ndarray) -> np.ndarray | None:
        """The box QP's solution at x: the compiled solver's, else the backend's."""
        if self.box_ev is not None:
            self.box_ev.input["x"][:] = x
            self.box_ev.evaluate()
            if self.box_ev.output["optimal"][0] == 1.0:
                return self.box_ev.output["step"].copy()
        return self.solve_qp(self.ev.output["H"].copy(), self.ev.output["g"].copy(), x)

    def inside_steps(self, x: np.ndarray, budget: int, errors: list,
                     gradients: list) -> tuple[np.ndarray, int]:
        """Compiled iterations while the Gauss-Newton step stays in the box: (x, taken)."""
        chunk = self.chunk
        chunk.input["x"][:] = x
        chunk.input["budget"][...] = budget
        chunk.evaluate()
        taken = int(chunk.output["taken"][0])
        if not taken:
            return x, 0
        errors.extend(chunk.output["error"][:taken].tolist())
        gradients.extend(chunk.output["projected"][:taken].tolist())
        return chunk.output["x_next"].copy(), taken

    def iteration(self, x: np.ndarray, iterations: int, errors: list,
                  gradients: list) -> tuple[np.ndarray, str | None, bool]:
        """One iteration at x: (next x, the final status or None to go on, step inside box)."""
        o = self.options
        out = self.ev.output
        self.ev.input["x"][:] = x
        self.ev.evaluate()
        error, projected = float(out["error"][0]), float(out["projected"][0])
        errors.append(error)
        gradients.append(projected)
        if not np.isfinite(error):
            return x, "diverged", False
        if projected < o.tol:
            return x, "converged" if error <= o.error_tol else "local_minimum", False
        if iterations >= o.max_iter or time.perf_counter() > self.deadline:
            # out of iterations or time: converged if the goal is met (what is left: ties)
            return x, "converged" if error <= o.error_tol else "max_iter", False
        inside = out["inside"][0] == 1.0
        if inside:  # the Gauss-Newton step is the QP's solution
            dx = out["step"].copy()
            full_ok = out["cost_step"][0] < out["cost"][0]
        else:
            dx = self.qp_step(x)
            if dx is None or not np.isfinite(dx).all():
                return x, "solver_failed", False
            full_ok = False
        alpha = 1.0
        if o.line_search and not full_ok:
            alpha = self.search.backtrack(x, dx, float(out["cost"][0]),
                                          o.beta if inside else 1.0, o.beta)
            if alpha is None:
                return x, "line_search_failed", False
        x_next = np.clip(x + alpha * dx, self.lb, self.ub)
        if np.abs(x_next - x).max() < STALL:
            return x_next, "converged" if error <= o.error_tol else "local_minimum", inside
        return x_next, None, inside

    def attempt(self, guess: np.ndarray) -> Attempt:
        """Iterate from `guess` (the active joints) until a stopping test holds."""
        x = guess.copy()
        errors: list[float] = []
        gradients: list[float] = []
        iterations = 0
        use_chunk = True  # off while bounds are active (the chunk would stop at once)
        while True:
            if use_chunk:
                x, taken = self.inside_steps(x, self.options.max_iter - iterations, errors,
                                             gradients)
                iterations += taken
                if (taken == INSIDE_STEPS_PER_CALL and np.isfinite(x).all()
                        and time.perf_counter() <= self.deadline):
                    continue
            x_next, status, use_chunk = self.iteration(x, iterations, errors, gradients)
            if x_next is not x:
                iterations += 1
            x = x_next
            if status is not None:
                break
        x = self.box.into_range(x)
        final = self.search.evaluate(x)
        error = float(final["error"][0])
        return Attempt(x, error if np.isfinite(error) else np.inf, status, iterations, errors,
                       gradients, rows=final["rows"].copy())
