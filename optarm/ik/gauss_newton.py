"""Gauss-Newton IK (the lab's Fig. 3): damping, backtracking line search, postural task.

One iteration — error, gradient and step — is a CasADi function built once per robot, task
kind and frame from the symbolic model (`step_function`); the Python loop only does the
bookkeeping, through low-overhead function buffers.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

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


class Stepper:
    """Evaluators of the step and cost functions with the task's parameters bound."""

    def __init__(self, robot, task: Task):
        self.step = Evaluator(step_function(robot, task))
        self.cost = Evaluator(cost_function(robot, task))

    def bind(self, task: Task, q_posture: np.ndarray, weight: float, damping: float) -> None:
        target = task.parameters()
        for ev in (self.step, self.cost):
            ev.inputs[1][:] = target
            ev.inputs[2][:] = q_posture
            ev.inputs[3][...] = weight
        self.step.inputs[4][...] = damping


def stepper(robot, task: Task) -> Stepper:
    """The robot's cached `Stepper` for this task kind (not thread-safe)."""
    return robot.cached(("ik_stepper", _name(robot, task)), lambda: Stepper(robot, task))


def solve(robot, task: Task, q_init: np.ndarray, *, line_search: bool, damping: float,
          tol: float, max_iter: int, beta: float, q_posture: np.ndarray, weight: float,
          error_tol: float) -> IKResult:
    """Run Gauss-Newton from `q_init` (inputs already validated by `ik.solve`)."""
    start = time.perf_counter()
    s = stepper(robot, task)
    s.bind(task, q_posture, weight, damping)
    step_in, (error_out, gradient_out, step_out, cost_out) = s.step.inputs[0], s.step.outputs
    cost_in = s.cost.inputs[0]
    cost_value = s.cost.outputs[0]
    q = q_init.copy()
    errors, gradients = [], []
    status = "max_iter"
    iterations = 0
    while True:
        step_in[:] = q
        s.step.evaluate()
        error = float(error_out[0])
        gradient = float(np.sqrt(gradient_out @ gradient_out))
        errors.append(error)
        gradients.append(gradient)
        if not (np.isfinite(error) and np.isfinite(gradient)):
            status = "diverged"
            break
        if gradient < tol:
            status = "converged" if error <= error_tol else "local_minimum"
            break
        if iterations >= max_iter:
            break
        if line_search:
            cost0 = float(cost_out[0])
            alpha = 1.0
            while True:
                cost_in[:] = q + alpha * step_out
                s.cost.evaluate()
                if cost_value[0] < cost0:
                    break
                alpha *= beta
                if alpha < ALPHA_MIN:
                    status = "line_search_failed"
                    break
            if status == "line_search_failed":
                break
            q = q + alpha * step_out
        else:
            q = q + step_out
        iterations += 1
    return IKResult(
        q=q, converged=status == "converged", status=status, iterations=iterations,
        error=errors[-1], errors=np.array(errors), gradients=np.array(gradients),
        solve_time=time.perf_counter() - start, method="gauss-newton",
    )
