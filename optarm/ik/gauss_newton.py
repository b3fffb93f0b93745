"""Gauss-Newton IK (the lab's Fig. 3): damping, backtracking line search, postural task.

One iteration — error, gradient and step — is a CasADi function built once per robot, task
kind and frame from the symbolic model (`step_function`); the Python loop only does the
bookkeeping, through low-overhead function buffers.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from optarm import codegen
from optarm._evaluate import Evaluator
from optarm.ik.result import IKResult
from optarm.ik.tasks import Task
from optarm.symbolic import cholesky_solve

__all__ = ["step_function", "cost_function", "stepper", "solve", "ALPHA_MIN"]

ALPHA_MIN = 1e-8
"""Floor of the line-search step size; below it the search fails."""


def _expressions(robot, task: Task):
    model = robot.symbolic
    frame = robot._frame(task.frame)
    q = model.q
    target = ca.SX.sym("target", task.target_size)
    q_posture = ca.SX.sym("q_posture", robot.nq)
    weight = ca.SX.sym("weight")
    e, J = task.expressions(model, frame, target)
    e_q = q - q_posture
    cost = 0.5 * (ca.dot(e, e) + weight**2 * ca.dot(e_q, e_q))
    return q, target, q_posture, weight, e, J, e_q, cost


def _name(robot, task: Task) -> str:
    frame = robot._frame(task.frame).name
    suffix = "" if frame == robot.ee_frame else "_" + frame
    return f"{task.kind}{suffix}"


def step_function(robot, task: Task) -> ca.Function:
    """One Gauss-Newton iteration as a CasADi function.

    Inputs ``q (nq), target, q_posture (nq), weight, damping``; outputs ``error`` (‖e‖),
    ``gradient`` (J̄ᵀē = Jᵀe + w²(q − q_p)), ``step`` (−(JᵀJ + (w² + λ)I)⁻¹ J̄ᵀē) and ``cost``
    (½‖ē‖²). Built once per robot, task kind and frame (cached on the robot).
    """
    def build():
        q, target, q_posture, weight, e, J, e_q, cost = _expressions(robot, task)
        damping = ca.SX.sym("damping")
        gradient = J.T @ e + weight**2 * e_q
        H = J.T @ J + (weight**2 + damping) * ca.SX.eye(robot.nq)
        step = -cholesky_solve(H, gradient)
        return ca.Function(
            f"ik_step_{_name(robot, task)}", [q, target, q_posture, weight, damping],
            [ca.norm_2(e), ca.densify(gradient), ca.densify(step), cost],
            ["q", "target", "q_posture", "weight", "damping"],
            ["error", "gradient", "step", "cost"],
        )
    return robot.cached(("ik_step", _name(robot, task)), build)


def cost_function(robot, task: Task) -> ca.Function:
    """The line search's objective: ``(q, target, q_posture, weight) -> (cost, error)``."""
    def build():
        q, target, q_posture, weight, e, _, _, cost = _expressions(robot, task)
        return ca.Function(
            f"ik_cost_{_name(robot, task)}", [q, target, q_posture, weight],
            [cost, ca.norm_2(e)], ["q", "target", "q_posture", "weight"], ["cost", "error"],
        )
    return robot.cached(("ik_cost", _name(robot, task)), build)


CHUNK = 4
"""Gauss-Newton iterations per call of the chunked step function (constant step size)."""


def chunk_function(robot, task: Task, steps: int = CHUNK) -> ca.Function:
    """`steps` constant-step Gauss-Newton iterations in one CasADi function.

    Inputs ``q, target, q_posture, weight, damping, tol, budget``; the iteration stops (and q
    freezes) once ‖J̄ᵀē‖ < tol or `budget` steps were taken. Outputs ``q`` (the last iterate),
    ``taken`` (steps taken), and ``error`` and ``gradient`` norms at each of the `steps`
    iterates visited (entry k belongs to the k-th iterate of the call). The Python loop calls
    it until it stops: one call per `steps` iterations instead of one per iteration.
    """
    def build():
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
            f"ik_chunk_{_name(robot, task)}",
            [q, target, q_posture, weight, damping, tol, budget],
            [x, taken, ca.vertcat(*errors), ca.vertcat(*gradients)],
            ["q", "target", "q_posture", "weight", "damping", "tol", "budget"],
            ["q_next", "taken", "error", "gradient"],
        )
    return robot.cached(("ik_chunk", _name(robot, task), steps), build)


class Stepper:
    """Evaluators of the step, chunk and cost functions; `bind` sets the task's parameters.

    The functions are compiled to C (`codegen.jit`, cached on disk) when a C compiler is
    available and OPTARM_JIT is not "0"; otherwise CasADi's virtual machine evaluates them.
    """

    def __init__(self, robot, task: Task):
        self.compiled = codegen.jit_enabled()
        self.step, self.cost, self.chunk = (
            Evaluator(codegen.fast(f)) for f in (step_function(robot, task),
                                                cost_function(robot, task),
                                                chunk_function(robot, task)))

    def backtrack(self, q: np.ndarray, dq: np.ndarray, cost0: float, alpha: float,
                  beta: float) -> float | None:
        """The first α of alpha, βα, β²α, ... (>= ALPHA_MIN) with cost(q + α dq) < cost0."""
        cost_in, cost_value = self.cost.inputs[0], self.cost.outputs[0]
        while alpha >= ALPHA_MIN:
            cost_in[:] = q + alpha * dq
            self.cost.evaluate()
            if cost_value[0] < cost0:
                return alpha
            alpha *= beta
        return None

    def bind(self, task: Task, q_posture: np.ndarray, weight: float, damping: float,
             tol: float) -> None:
        target = task.parameters()
        for ev in (self.step, self.cost, self.chunk):
            ev.inputs[1][:] = target
            ev.inputs[2][:] = q_posture
            ev.inputs[3][...] = weight
        self.step.inputs[4][...] = damping
        self.chunk.inputs[4][...] = damping
        self.chunk.inputs[5][...] = tol


def stepper(robot, task: Task) -> Stepper:
    """The robot's cached `Stepper` for this task kind (not thread-safe)."""
    return robot.cached(("ik_stepper", _name(robot, task)), lambda: Stepper(robot, task))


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
        if taken < CHUNK:  # stopped inside this call, at iterate `taken`
            errors.extend(error_out[:taken + 1].tolist())
            gradients.extend(gradient_out[:taken + 1].tolist())
            return q, iterations, bool(gradient_out[taken] < tol)
        errors.extend(error_out.tolist())
        gradients.extend(gradient_out.tolist())
        if not np.isfinite(q).all():
            return q, iterations, False


def solve(robot, task: Task, q_init: np.ndarray, *, line_search: bool, damping: float,
          tol: float, max_iter: int, beta: float, q_posture: np.ndarray, weight: float,
          error_tol: float) -> IKResult:
    """Run Gauss-Newton from `q_init` (inputs already validated by `ik.solve`)."""
    start = time.perf_counter()
    s = stepper(robot, task)
    s.bind(task, q_posture, weight, damping, tol)
    q = q_init.copy()
    errors: list[float] = []
    gradients: list[float] = []
    if line_search:
        q, iterations, status = _line_search(s, q, max_iter, tol, beta, errors, gradients)
    else:
        q, iterations, stationary = _constant_step(s, q, max_iter, tol, errors, gradients)
        status = "stationary" if stationary else "max_iter"
    if not (np.isfinite(errors[-1]) and np.isfinite(gradients[-1]) and np.isfinite(q).all()):
        status = "diverged"
    elif status == "stationary":
        status = "converged" if errors[-1] <= error_tol else "local_minimum"
    return IKResult(
        q=q, converged=status == "converged", status=status, iterations=iterations,
        error=errors[-1], errors=np.array(errors), gradients=np.array(gradients),
        solve_time=time.perf_counter() - start, method="gauss-newton",
    )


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
        alpha = s.backtrack(q, step_out, float(cost_out[0]), 1.0, beta)
        if alpha is None:
            return q, iterations, "line_search_failed"
        q = q + alpha * step_out
        iterations += 1
