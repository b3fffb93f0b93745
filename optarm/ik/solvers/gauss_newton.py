"""Gauss-Newton IK (the lab's Fig. 3): damping, backtracking line search, postural task.

One iteration — error, gradient and step — is a CasADi function built once per robot, task
kind and frame from the symbolic model (`optarm.ik.problem.step_function`); constant-step
iterations run `STEPS_PER_CALL` at a time in one compiled call (`chunk_function`); the Python
loop only does the bookkeeping, through low-overhead function buffers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.compile import fast_evaluator, register_exportable
from optarm.ik.options import IKOptions
from optarm.ik.problem import function_name, line_search, step_function
from optarm.ik.result import BatchResult, IKResult
from optarm.ik.solvers import native
from optarm.ik.solvers.base import Method
from optarm.ik.solvers.qp import batch_from_c, c_solver, from_outcome
from optarm.ik.tasks import Task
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


@built_once(key=lambda robot, task, steps=STEPS_PER_CALL: (function_name(robot, task), steps))
def chunk_function(robot: Robot, task: Task, steps: int = STEPS_PER_CALL) -> ca.Function:
    """`steps` constant-step Gauss-Newton iterations in one CasADi function.

    Inputs ``q, target, q_posture, weight, damping, tol, budget``; the iteration stops (and q
    freezes) once ‖J̄ᵀē‖ < tol or `budget` steps were taken. Outputs ``q`` (the last iterate),
    ``taken`` (steps taken), and ``error`` and ``gradient`` norms at each of the `steps`
    iterates visited (entry k belongs to the k-th iterate of the call). The Python loop calls
    it until it stops: one call per `steps` iterations instead of one per iteration.
    """
    step = step_function(robot, task)
    q = ca.SX.sym("q", robot.nq)
    target = ca.SX.sym("target", task.target_size)
    q_posture = ca.SX.sym("q_posture", robot.nq)
    weight, damping = ca.SX.sym("weight"), ca.SX.sym("damping")
    tol, budget = ca.SX.sym("tol"), ca.SX.sym("budget")
    x, taken, active = q, ca.SX(0), ca.SX(1)
    errors, gradients = [], []
    for _ in range(steps):
        error, gradient, dq, _ = step(x, target, q_posture, weight, damping)
        gnorm = ca.norm_2(gradient)
        errors.append(error)
        gradients.append(gnorm)
        active = active * (gnorm >= tol) * (taken < budget)
        x = x + active * dq
        taken = taken + active
    return ca.Function(
        f"ik_chunk_{function_name(robot, task)}",
        [q, target, q_posture, weight, damping, tol, budget],
        [x, taken, ca.vertcat(*errors), ca.vertcat(*gradients)],
        ["q", "target", "q_posture", "weight", "damping", "tol", "budget"],
        ["q_next", "taken", "error", "gradient"],
    )


class Stepper:
    """Evaluators of the step and chunk functions and the line search; `bind` sets the task.

    CasADi's virtual machine evaluates them: this path only runs where the whole solve cannot
    run in C (no compiler, OPTARM_JIT=0), or while the C solver is compiled in the background.
    """

    def __init__(self, robot: Robot, task: Task):
        self.step = fast_evaluator(step_function(robot, task), compiled=False)
        self.chunk = fast_evaluator(chunk_function(robot, task), compiled=False)
        self.search = line_search(robot, task, False)

    def bind(self, task: Task, q_posture: np.ndarray, weight: float, damping: float,
             tol: float) -> None:
        """Set the target, posture, weight, damping and tolerance of the next evaluations."""
        target = task.parameters()
        for ev in (self.step, self.chunk):
            ev.inputs[1][:] = target
            ev.inputs[2][:] = q_posture
            ev.inputs[3][...] = weight
        self.search.bind(task, q_posture, weight)
        self.step.inputs[4][...] = damping
        self.chunk.inputs[4][...] = damping
        self.chunk.inputs[5][...] = tol


@built_once(key=function_name)
def stepper(robot: Robot, task: Task) -> Stepper:
    """The robot's `Stepper` for this task kind (not thread-safe)."""
    return Stepper(robot, task)


def _constant_step(s: Stepper, q: np.ndarray, max_iter: int, tol: float, errors: list,
                   gradients: list) -> tuple[np.ndarray, int, bool]:
    """Constant-step iterations by chunks; returns (q, iterations, stopped on the gradient)."""
    chunk = s.chunk
    q_in, budget_in = chunk.inputs[0], chunk.inputs[6]
    q_out, taken_out, error_out, gradient_out = chunk.outputs
    iterations = 0
    while True:
        q_in[:] = q
        budget_in[...] = max_iter - iterations
        chunk.evaluate()
        taken = int(taken_out[0])
        q = q_out.copy()
        iterations += taken
        if taken < STEPS_PER_CALL:  # stopped inside this call, at iterate `taken`
            errors.extend(error_out[:taken + 1].tolist())
            gradients.extend(gradient_out[:taken + 1].tolist())
            return q, iterations, bool(gradient_out[taken] < tol)
        errors.extend(error_out.tolist())
        gradients.extend(gradient_out.tolist())
        if not np.isfinite(q).all():
            return q, iterations, False


def _line_search(s: Stepper, q: np.ndarray, max_iter: int, tol: float, beta: float,
                 errors: list, gradients: list) -> tuple[np.ndarray, int, str]:
    """Iterations with backtracking (α ← βα while ½‖ē‖² does not decrease, α >= ALPHA_MIN)."""
    step_in, (error_out, gradient_out, step_out, cost_out) = s.step.inputs[0], s.step.outputs
    iterations = 0
    while True:
        step_in[:] = q
        s.step.evaluate()
        gnorm = float(np.sqrt(gradient_out @ gradient_out))
        errors.append(float(error_out[0]))
        gradients.append(gnorm)
        if not np.isfinite(gnorm):
            return q, iterations, "diverged"
        if gnorm < tol:
            return q, iterations, "stationary"
        if iterations >= max_iter:
            return q, iterations, "max_iter"
        alpha = s.search.backtrack(q, step_out, float(cost_out[0]), 1.0, beta)
        if alpha is None:
            return q, iterations, "line_search_failed"
        q = q + alpha * step_out
        iterations += 1


class GaussNewton(Method):
    """The lab's Gauss-Newton: e = x(q) − x_d, Δq = −(J̄ᵀJ̄ + λI)⁻¹J̄ᵀē until ‖J̄ᵀē‖ < tol."""

    name = "gauss-newton"
    options_type = GaussNewtonOptions

    def solve(self, robot: Robot, task: Task, q_init: np.ndarray,
              options: GaussNewtonOptions) -> IKResult:
        """Run Gauss-Newton from `q_init` (one compiled call when a C compiler is there)."""
        start = time.perf_counter()
        c = c_solver(robot, task, wait=False) if native.available_for(robot) else None
        if c is not None:
            unbounded = np.full(robot.nq, np.inf)
            out = c.solve(task.parameters(), q_init,
                          c.options(options, -unbounded, unbounded, 0, None, 0),
                          native.GAUSS_NEWTON)
            return from_outcome(out, self.name, start)
        s = stepper(robot, task)
        s.bind(task, options.q_posture, options.weight, options.damping, options.tol)
        q = q_init.copy()
        errors: list[float] = []
        gradients: list[float] = []
        if options.line_search:
            q, iterations, status = _line_search(s, q, options.max_iter, options.tol,
                                                 options.beta, errors, gradients)
        else:
            q, iterations, stationary = _constant_step(s, q, options.max_iter, options.tol,
                                                       errors, gradients)
            status = "stationary" if stationary else "max_iter"
        if not (np.isfinite(errors[-1]) and np.isfinite(gradients[-1]) and np.isfinite(q).all()):
            status = "diverged"
        elif status == "stationary":
            status = "converged" if errors[-1] <= options.error_tol else "local_minimum"
        return IKResult(
            q=q, converged=status == "converged", status=status, iterations=iterations,
            error=errors[-1], errors=np.array(errors), gradients=np.array(gradients),
            solve_time=time.perf_counter() - start, method=self.name,
        )


    def solve_batch(self, robot: Robot, tasks: list[Task], q_inits: np.ndarray,
                    options: GaussNewtonOptions, seeds: np.ndarray | None,
                    workers: int) -> BatchResult:
        """All tasks in C across threads when a compiler is there, else one after the other."""
        c = c_solver(robot, tasks[0], wait=False) if native.available_for(robot) else None
        if c is None:
            return super().solve_batch(robot, tasks, q_inits, options, seeds, workers)
        unbounded = np.full(robot.nq, np.inf)
        return batch_from_c(c, tasks, q_inits, c.options(options, -unbounded, unbounded, 0,
                                                         None, 0),
                            None, native.GAUSS_NEWTON, workers, self.name)


# The Gauss-Newton step of each task kind at the ee frame is exportable as C.
def exported_step(robot: Robot, kind: str) -> ca.Function:
    """The ee frame's Gauss-Newton step function of a task kind (``ik_step_<kind>``)."""
    return step_function(robot, native.EXPORTED_TASKS[kind])


for _kind in native.EXPORTED_TASKS:
    register_exportable(f"ik_step_{_kind}",
                        lambda robot, kind=_kind: exported_step(robot, kind))
