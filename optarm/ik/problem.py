"""The IK problem on the symbolic model, shared by every method.

For a robot and a task: the error e(q, target), its Jacobian, the postural error and the cost
½‖ē‖² = ½(‖e‖² + w²‖q − q_p‖²) as CasADi expressions (`expressions`), the Gauss-Newton step
and the cost as CasADi functions (`step_function`, `cost_function`), and the backtracking line
search on that cost (`LineSearch`). Each is built once per robot, task kind and frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.compile import c_name, fast_evaluator
from optarm.ik.tasks import Task
from optarm.robot import built_once
from optarm.symbolic import cholesky_solve

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["IKExpressions", "expressions", "function_name", "step_function", "cost_function",
           "qp_function", "LineSearch", "line_search", "ALPHA_MIN"]

ALPHA_MIN = 1e-8
"""Floor of the line-search step size; below it the search fails."""


def function_name(robot: Robot, task: Task) -> str:
    """The task's part of CasADi function names: its kind, and its frame unless the ee frame.

    It is also the key under which what is built for a task is cached on the robot: one
    build per task kind and frame, whatever the target.
    """
    frame = robot.frame(task.frame).name
    suffix = "" if frame == robot.ee_frame else "_" + c_name(frame)
    return f"{task.kind}{suffix}"


@dataclass(frozen=True)
class IKExpressions:
    """The IK problem's symbols and expressions (CasADi SX).

    Attributes:
        q: (nq,) joint positions; target: the task's parameters; q_posture: (nq,) posture;
            weight: the posture weight w (scalar).
        error: (m,) task error e; jacobian: (m, nq) ∂e/∂q; posture_error: (nq,) q − q_p.
        cost: ½(‖e‖² + w²‖q − q_p‖²).
    """

    q: ca.SX
    target: ca.SX
    q_posture: ca.SX
    weight: ca.SX
    error: ca.SX
    jacobian: ca.SX
    posture_error: ca.SX
    cost: ca.SX

    @property
    def parameters(self) -> list[ca.SX]:
        """The inputs after q: target, q_posture, weight."""
        return [self.target, self.q_posture, self.weight]

    @property
    def gradient(self) -> ca.SX:
        """J̄ᵀē = Jᵀe + w²(q − q_p), the cost's gradient in the Gauss-Newton model."""
        return self.jacobian.T @ self.error + self.weight**2 * self.posture_error

    def hessian(self, damping: ca.SX) -> ca.SX:
        """J̄ᵀJ̄ + λI = JᵀJ + (w² + λ)I, the damped Gauss-Newton Hessian."""
        n = self.q.shape[0]
        return self.jacobian.T @ self.jacobian + (self.weight**2 + damping) * ca.SX.eye(n)


@built_once(key=function_name)
def expressions(robot: Robot, task: Task) -> IKExpressions:
    """The IK expressions of a task kind and frame on the robot's symbolic model."""
    model = robot.symbolic
    q = model.q
    target = ca.SX.sym("target", task.target_size)
    q_posture = ca.SX.sym("q_posture", robot.nq)
    weight = ca.SX.sym("weight")
    e, J = task.expressions(model, robot.frame(task.frame), target)
    e_q = q - q_posture
    cost = 0.5 * (ca.dot(e, e) + weight**2 * ca.dot(e_q, e_q))
    return IKExpressions(q, target, q_posture, weight, e, J, e_q, cost)


@built_once(key=function_name)
def step_function(robot: Robot, task: Task) -> ca.Function:
    """One Gauss-Newton iteration as a CasADi function.

    Inputs ``q (nq), target, q_posture (nq), weight, damping``; outputs ``error`` (‖e‖),
    ``gradient`` (J̄ᵀē = Jᵀe + w²(q − q_p)), ``step`` (−(JᵀJ + (w² + λ)I)⁻¹ J̄ᵀē) and ``cost``
    (½‖ē‖²). Built once per robot, task kind and frame.
    """
    x = expressions(robot, task)
    damping = ca.SX.sym("damping")
    gradient = x.gradient
    step = -cholesky_solve(x.hessian(damping), gradient)
    return ca.Function(
        f"ik_step_{function_name(robot, task)}", [x.q, *x.parameters, damping],
        [ca.norm_2(x.error), ca.densify(gradient), ca.densify(step), x.cost],
        ["q", "target", "q_posture", "weight", "damping"],
        ["error", "gradient", "step", "cost"],
    )


@built_once(key=function_name)
def cost_function(robot: Robot, task: Task) -> ca.Function:
    """The line search's objective: ``(q, target, q_posture, weight) -> (cost, error)``."""
    x = expressions(robot, task)
    return ca.Function(
        f"ik_cost_{function_name(robot, task)}", [x.q, *x.parameters],
        [x.cost, ca.norm_2(x.error)], ["q", "target", "q_posture", "weight"], ["cost", "error"],
    )


@built_once(key=function_name)
def qp_function(robot: Robot, task: Task) -> ca.Function:
    """One sequential-QP iteration's data, as a CasADi function (cached on the robot).

    Inputs ``q, target, q_posture, weight, damping, lb, ub`` (±inf allowed) and
    ``error_damping`` μ; outputs ``H`` (J̄ᵀJ̄ + (w² + λ + μ‖ē‖²)I: damping that grows with the
    squared error, Sugihara's Levenberg-Marquardt rule, and vanishes at a solution),
    ``gradient`` (J̄ᵀē), ``error`` (‖e‖), ``projected`` (the projected
    gradient norm ‖q − clip(q − J̄ᵀē, lb, ub)‖), ``step`` (the unconstrained Gauss-Newton step
    −H⁻¹J̄ᵀē), ``inside`` (1 when q + step is within [lb, ub]: then it is the QP's solution),
    ``cost`` (½‖ē‖² at q) and ``cost_step`` (at q + step). One call per iteration, so the
    Python loop only reads scalars unless a bound is active.
    """
    x = expressions(robot, task)
    q = x.q
    damping, error_damping = ca.SX.sym("damping"), ca.SX.sym("error_damping")
    lb, ub = ca.SX.sym("lb", robot.nq), ca.SX.sym("ub", robot.nq)
    H = x.hessian(damping + error_damping * 2 * x.cost)
    gradient = x.gradient
    step = -cholesky_solve(H, gradient)
    projected = ca.norm_2(q - ca.fmin(ca.fmax(q - gradient, lb), ub))
    trial = q + step
    inside = ca.mmin(ca.vertcat(trial >= lb, trial <= ub))
    cost_of = ca.Function("cost", [q, *x.parameters], [x.cost])
    return ca.Function(
        f"ik_qp_{function_name(robot, task)}",
        [q, *x.parameters, damping, lb, ub, error_damping],
        [ca.densify(H), ca.densify(gradient), ca.norm_2(x.error), projected, ca.densify(step),
         inside, x.cost, cost_of(trial, *x.parameters)],
        ["q", "target", "q_posture", "weight", "damping", "lb", "ub", "error_damping"],
        ["H", "gradient", "error", "projected", "step", "inside", "cost", "cost_step"])



class LineSearch:
    """Backtracking on the cost ½‖ē‖² through a compiled evaluator of `cost_function`.

    `bind` sets the task's parameters; `backtrack` tries α, βα, β²α, ... down to `ALPHA_MIN`.
    Not thread-safe (one per robot and task kind, like the robot).
    """

    def __init__(self, robot: Robot, task: Task, compiled: bool = True):
        self.cost = fast_evaluator(cost_function(robot, task), compiled)

    def bind(self, task: Task, q_posture: np.ndarray, weight: float) -> None:
        """Set the target, posture and weight of the next evaluations."""
        self.cost.inputs[1][:] = task.parameters()
        self.cost.inputs[2][:] = q_posture
        self.cost.inputs[3][...] = weight

    def error(self, q: np.ndarray) -> float:
        """The task-error norm ‖e(q)‖."""
        self.cost.inputs[0][:] = q
        self.cost.evaluate()
        return float(self.cost.outputs[1][0])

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


@built_once(key=lambda robot, task, compiled=True: (function_name(robot, task), compiled))
def line_search(robot: Robot, task: Task, compiled: bool = True) -> LineSearch:
    """The robot's `LineSearch` for a task kind and frame (built once).

    `compiled=False`: evaluated by CasADi's virtual machine (`compile.fast_evaluator`).
    """
    return LineSearch(robot, task, compiled)
