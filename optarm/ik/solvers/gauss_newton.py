"""Gauss-Newton IK (the lab's Fig. 3): damping, backtracking line search, postural task.

One iteration — error, gradient and step — is a CasADi function of the lowered problem
(`optarm.ik.kernels.step_function`); with a C compiler the whole solve is one C call (the
driver of `native`, without bounds or restarts). Without one, constant-step iterations run
`STEPS_PER_CALL` at a time in one CasADi call (`chunk_function`) and the Python loop only does
the bookkeeping, through low-overhead function buffers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.compile import fast_evaluator, register_exportable
from optarm.errors import InputError
from optarm.ik.kernels import step_function
from optarm.ik.line_search import line_search
from optarm.ik.options import IKOptions
from optarm.ik.problem import Lowered, lower
from optarm.ik.result import BatchResult, IKResult
from optarm.ik.solvers import native
from optarm.ik.solvers.base import Method
from optarm.ik.solvers.c_source import READY_MADE, ready_made
from optarm.ik.solvers.qp import batch_from_c, c_solver, from_outcome
from optarm.robot import built_once

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["GaussNewton", "GaussNewtonOptions", "chunk_function", "stepper", "Stepper",
           "STEPS_PER_CALL"]

STEPS_PER_CALL = 4
"""Gauss-Newton iterations per call of the chunked step function (constant step size)."""


@dataclass(frozen=True, kw_only=True)
class GaussNewtonOptions(IKOptions):
    """Options of "gauss-newton".

    Attributes:
        line_search: backtracking line search on ½‖ē‖² (α ← βα while it does not decrease).
        damping: λ >= 0 added to the Gauss-Newton Hessian.
        beta: line-search reduction factor in (0, 1).
    """

    line_search: bool = False
    damping: float = 1e-8
    beta: float = 0.5

    method = "gauss-newton"


@built_once(key=lambda robot, lowered, steps=STEPS_PER_CALL: (lowered.digest, steps))
def chunk_function(robot: Robot, lowered: Lowered, steps: int = STEPS_PER_CALL) -> ca.Function:
    """`steps` constant-step Gauss-Newton iterations in one CasADi function.

    Inputs ``x, p, q_posture, weight, damping, tol, budget``; the iteration stops (and x
    freezes) once ‖J̄ᵀē‖ < tol or `budget` steps were taken. Outputs ``x_next`` (the last
    iterate), ``taken`` (steps taken), and ``error`` and ``gradient`` norms at each of the
    `steps` iterates visited (entry k belongs to the k-th iterate of the call).
    """
    step = step_function(robot, lowered)
    args = {step.name_in(i): ca.SX.sym(step.name_in(i), step.sparsity_in(i))
            for i in range(step.n_in())}
    tol, budget = ca.SX.sym("tol"), ca.SX.sym("budget")
    x, taken, active = args["x"], ca.SX(0), ca.SX(1)
    errors, gradients = [], []
    for _ in range(steps):
        out = step.call({**args, "x": x})
        gnorm = ca.norm_2(out["gradient"])
        errors.append(out["error"])
        gradients.append(gnorm)
        active = active * (gnorm >= tol) * (taken < budget)
        x = x + active * out["step"]
        taken = taken + active
    return ca.Function(f"{step.name()}_chunk{steps}", [*args.values(), tol, budget],
                       [x, taken, ca.vertcat(*errors), ca.vertcat(*gradients)],
                       [*args, "tol", "budget"], ["x_next", "taken", "error", "gradient"])


class Stepper:
    """Evaluators of the step and chunk functions and the line search; `bind` sets them.

    CasADi's virtual machine evaluates them: this path only runs where the whole solve cannot
    run in C (no compiler, OPTARM_JIT=0), or while the C solver is compiled in the background.
    """

    def __init__(self, robot: Robot, lowered: Lowered):
        self.step = fast_evaluator(step_function(robot, lowered), compiled=False)
        self.chunk = fast_evaluator(chunk_function(robot, lowered), compiled=False)
        self.search = line_search(robot, lowered, False)

    def bind(self, parameters: np.ndarray, q_posture: np.ndarray, weight: float,
             damping: float, tol: float) -> None:
        """Set the parameters, posture, weight, damping and tolerance of the evaluations."""
        for ev in (self.step, self.chunk):
            for name, value in (("p", parameters), ("q_posture", q_posture), ("weight", weight),
                                ("damping", damping)):
                ev.input[name][...] = value
        self.search.bind(parameters, q_posture, weight)
        self.chunk.input["tol"][...] = tol


@built_once(key=lambda robot, lowered: lowered.digest)
def stepper(robot: Robot, lowered: Lowered) -> Stepper:
    """The robot's `Stepper` for a problem (not thread-safe)."""
    return Stepper(robot, lowered)


def _constant_step(s: Stepper, x: np.ndarray, max_iter: int, tol: float, errors: list,
                   gradients: list) -> tuple[np.ndarray, int, bool]:
    """Constant-step iterations by chunks; returns (x, iterations, stopped on the gradient)."""
    chunk = s.chunk
    x_in, budget_in = chunk.input["x"], chunk.input["budget"]
    x_out, taken_out = chunk.output["x_next"], chunk.output["taken"]
    error_out, gradient_out = chunk.output["error"], chunk.output["gradient"]
    iterations = 0
    while True:
        x_in[:] = x
        budget_in[...] = max_iter - iterations
        chunk.evaluate()
        taken = int(taken_out[0])
        x = x_out.copy()
        iterations += taken
        if taken < STEPS_PER_CALL:  # stopped inside this call, at iterate `taken`
            errors.extend(error_out[:taken + 1].tolist())
            gradients.extend(gradient_out[:taken + 1].tolist())
            return x, iterations, bool(gradient_out[taken] < tol)
        errors.extend(error_out.tolist())
        gradients.extend(gradient_out.tolist())
        if not np.isfinite(x).all():
            return x, iterations, False


def _line_search(s: Stepper, x: np.ndarray, max_iter: int, tol: float, beta: float,
                 errors: list, gradients: list) -> tuple[np.ndarray, int, str]:
    """Iterations with backtracking (α ← βα while ½‖ē‖² does not decrease, α >= ALPHA_MIN)."""
    out = s.step.output
    iterations = 0
    while True:
        s.step.input["x"][:] = x
        s.step.evaluate()
        gnorm = float(np.sqrt(out["gradient"] @ out["gradient"]))
        errors.append(float(out["error"][0]))
        gradients.append(gnorm)
        if not np.isfinite(gnorm):
            return x, iterations, "diverged"
        if gnorm < tol:
            return x, iterations, "stationary"
        if iterations >= max_iter:
            return x, iterations, "max_iter"
        alpha = s.search.backtrack(x, out["step"], float(out["cost"][0]), 1.0, beta)
        if alpha is None:
            return x, iterations, "line_search_failed"
        x = x + alpha * out["step"]
        iterations += 1


def _iterate(s: Stepper, x: np.ndarray, options: GaussNewtonOptions, errors: list,
             gradients: list) -> tuple[np.ndarray, int, str]:
    """One run of the iterations (line search or constant step): (x, iterations, status)."""
    if options.line_search:
        return _line_search(s, x, options.max_iter, options.tol, options.beta, errors,
                            gradients)
    x, iterations, stationary = _constant_step(s, x, options.max_iter, options.tol, errors,
                                               gradients)
    if not (np.isfinite(errors[-1]) and np.isfinite(x).all()):
        return x, iterations, "diverged"
    return x, iterations, "stationary" if stationary else "max_iter"


class GaussNewton(Method):
    """The lab's Gauss-Newton: e = x(q) − x_d, Δq = −(J̄ᵀJ̄ + λI)⁻¹J̄ᵀē until ‖J̄ᵀē‖ < tol."""

    name = "gauss-newton"
    options_type = GaussNewtonOptions

    def check(self, problem: Lowered, tasks: tuple, options: IKOptions) -> None:
        """Refuse constraints and tolerances (unconstrained least squares only)."""
        if problem.constrained:
            raise InputError("The 'gauss-newton' method of ik.solve takes no constraints; use "
                             "method='qp' or 'nlp'.")
        for task in tasks:
            if task.has_tolerance:
                raise InputError(f"The 'gauss-newton' method of ik.solve takes tasks without "
                                 f"tolerances; {task!r} has tolerance "
                                 f"{task.tolerance.tolist()}. Use method='qp' or 'nlp'.")

    def solve(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
              q_init: np.ndarray, options: GaussNewtonOptions) -> IKResult:
        """Run Gauss-Newton from `q_init` (one compiled call when a C compiler is there)."""
        start = time.perf_counter()
        c = c_solver(robot, problem, wait=False) if native.available_for(robot) else None
        if c is not None:
            unbounded = np.full(robot.nq, np.inf)
            out = c.solve(parameters, q_init, c.options(options, -unbounded, unbounded, 0,
                                                        None, 0), native.GAUSS_NEWTON)
            return from_outcome(out, self.name, start, problem)
        if problem.parts:   # independent groups, one after the other
            return self.solve_parts(robot, problem, parameters, q_init, options)
        s = stepper(robot, problem)
        active = list(problem.active)
        x = q_init[active].copy()
        errors: list[float] = []
        gradients: list[float] = []
        iterations = 0
        # with secondary tasks, a last stage without them (`Lowered.polish`), as in C
        stages = [parameters, problem.primary(parameters)] if problem.polish else [parameters]
        for values in stages:
            s.bind(values, np.zeros(problem.n), 0.0, options.damping, options.tol)
            x, taken, status = _iterate(s, x, options, errors, gradients)
            iterations += taken
            if status == "diverged":
                break
        if not (np.isfinite(errors[-1]) and np.isfinite(gradients[-1]) and np.isfinite(x).all()):
            status = "diverged"
        elif status == "stationary":
            status = "converged" if errors[-1] <= options.error_tol else "local_minimum"
        elif status == "max_iter" and errors[-1] <= options.error_tol:
            status = "converged"   # out of iterations with the goal met (what is left: ties)
        q = q_init.copy()
        q[active] = x
        rows = s.search.evaluate(x)["rows"].copy()
        return IKResult(q, status == "converged", status, iterations, errors[-1],
                        np.array(errors), np.array(gradients), time.perf_counter() - start,
                        self.name, 0, rows, problem)

    def solve_batch(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
                    q_inits: np.ndarray, options: GaussNewtonOptions, seeds: np.ndarray | None,
                    workers: int) -> BatchResult:
        """All problems in C across threads when a compiler is there, else one after another."""
        c = c_solver(robot, problem, wait=False) if native.available_for(robot) else None
        if c is None:
            return super().solve_batch(robot, problem, parameters, q_inits, options, seeds,
                                       workers)
        unbounded = np.full(robot.nq, np.inf)
        return batch_from_c(c, problem, parameters, q_inits,
                            c.options(options, -unbounded, unbounded, 0, None, 0),
                            None, native.GAUSS_NEWTON, workers, self.name)


# The Gauss-Newton step of each ready-made problem is exportable as C.
def exported_step(robot: Robot, kind: str) -> ca.Function:
    """The ee frame's Gauss-Newton step function of a ready-made problem (``ik_step_<kind>``)."""
    return step_function(robot, lower(robot, (ready_made(kind),), ()))


for _kind in READY_MADE:
    register_exportable(f"ik_step_{_kind}",
                        lambda robot, kind=_kind: exported_step(robot, kind))
