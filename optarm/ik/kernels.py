"""The CasADi kernels of a lowered IK problem: what the solvers evaluate, in Python and in C.

For a `Lowered` problem with residual r(x; p) (x the active joints, p the parameters) and the
options' posture (weight ω, posture x_p) the cost is ½‖r‖² + ½ω²‖x − x_p‖², and one
Gauss-Newton / sequential-QP iteration needs

    H = J_rᵀJ_r + (ω² + λ + μ‖ē‖²)I,   g = J_rᵀr + ω²(x − x_p)

(λ the damping, μ the error damping: Sugihara's Levenberg-Marquardt rule). Every kernel has
named inputs and outputs; Python evaluators and the C templates read them by name. Each is
built once per robot and problem digest (`Lowered.digest`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca

from optarm.compile import Evaluator, fast_evaluator
from optarm.ik.problem import Lowered
from optarm.robot import built_once
from optarm.symbolic import cholesky_solve, gram

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Symbols", "symbols", "eval_function", "cost_function", "step_function",
           "gauss_newton_steps", "cost_evaluator", "EVAL_INPUTS", "COST_INPUTS",
           "GAUSS_NEWTON_STEPS"]

EVAL_INPUTS = ("x", "p", "q_posture", "weight", "damping", "lb", "ub", "error_damping")
"""The inputs of `eval_function` (x, the posture and the bounds over the active joints)."""
COST_INPUTS = ("x", "p", "q_posture", "weight")
"""The inputs of `cost_function`."""


class Symbols:
    """The kernels' symbols and the cost's expressions for a lowered problem."""

    def __init__(self, lowered: Lowered):
        n = lowered.n
        self.lowered = lowered
        self.x, self.p = lowered.x, lowered.p
        self.q_posture = ca.SX.sym("q_posture", n)
        self.weight = ca.SX.sym("weight")
        self.damping = ca.SX.sym("damping")
        self.error_damping = ca.SX.sym("error_damping")
        self.lb, self.ub = ca.SX.sym("lb", n), ca.SX.sym("ub", n)
        self.multipliers = ca.SX.sym("multipliers", lowered.c.shape[0])
        r, Jr = lowered.residual, lowered.residual_jacobian
        self.posture_error = self.x - self.q_posture
        self.cost = 0.5 * (ca.dot(r, r) + self.weight**2 * ca.dot(self.posture_error,
                                                                  self.posture_error))
        self.gradient = Jr.T @ r + self.weight**2 * self.posture_error

    def hessian(self, damping: ca.SX) -> ca.SX:
        """J_rᵀJ_r + (ω² + damping)I."""
        return gram(self.lowered.residual_jacobian) + (self.weight**2 + damping) * ca.SX.eye(
            self.lowered.n)

    def inputs(self, names: tuple[str, ...]) -> list[ca.SX]:
        """The symbols of `names` (a kernel's inputs)."""
        return [getattr(self, name) for name in names]


@built_once(key=lambda robot, lowered: lowered.digest)
def symbols(robot: Robot, lowered: Lowered) -> Symbols:
    """The `Symbols` of a lowered problem (one per digest)."""
    return Symbols(lowered)


def _name(kind: str, lowered: Lowered) -> str:
    return f"ik_{kind}_{lowered.digest[:16]}"


@built_once(key=lambda robot, lowered: lowered.digest)
def cost_function(robot: Robot, lowered: Lowered) -> ca.Function:
    """``(x, p, q_posture, weight) -> (cost, error, violation, infeasibility, rows)``.

    The cost ½‖ē‖², the goal error, the largest constraint violation, their sum (the merit
    function's part) and every raw error row (tasks, then constraints): the line search's
    objective and the final verdict.
    """
    s = symbols(robot, lowered)
    return ca.Function(_name("cost", lowered), s.inputs(COST_INPUTS),
                       [s.cost, lowered.error, lowered.violation, lowered.infeasibility,
                        ca.densify(lowered.rows)],
                       list(COST_INPUTS), ["cost", "error", "violation", "infeasibility", "rows"])


@built_once(key=lambda robot, lowered: lowered.digest)
def cost_evaluator(robot: Robot, lowered: Lowered) -> Evaluator:
    """An evaluator of `cost_function` without a posture (postures are tasks).

    Set ``x`` and ``p``, evaluate, read ``cost``, ``error``, ``violation``, ``infeasibility``,
    ``rows``.
    """
    evaluator = fast_evaluator(cost_function(robot, lowered))
    evaluator.input["q_posture"][...] = 0.0
    evaluator.input["weight"][...] = 0.0
    return evaluator


@built_once(key=lambda robot, lowered: lowered.digest)
def eval_function(robot: Robot, lowered: Lowered) -> ca.Function:
    """One sequential-QP iteration's data at x, as a CasADi function.

    Inputs `EVAL_INPUTS` (lb, ub: the bounds of x, ±inf allowed), and with constraints
    ``multipliers`` σ (one per constraint row: + where its lower side holds, − where its upper
    side does, the last QP's). Outputs ``H``, ``g``,
    ``error`` (the goal error), ``projected`` (‖x − clip(x − g, lb, ub)‖: the bounded
    problem's first-order test), ``cost``; without constraints also ``step`` (the
    unconstrained Gauss-Newton step −H⁻¹g), ``inside`` (1 when x + step is within [lb, ub]:
    then it is the box QP's solution) and ``cost_step`` (the cost at x + step); with
    constraints ``A`` (their Jacobian), ``lo`` and ``hi`` (the rows lo ≤ A Δx ≤ hi of the
    linearised band −tol ≤ c + A Δx ≤ tol), ``violation`` and ``infeasibility``; then H is
    the Hessian of the Lagrangian, J_rᵀJ_r + (...)I − Σσ_k∇²c_k (sequential QP with the
    constraints' curvature: without it the iteration can cycle along a curved constraint),
    which the QP convexifies when it is not positive definite.
    """
    s = symbols(robot, lowered)
    x = s.x
    H = s.hessian(s.damping + s.error_damping * 2 * s.cost)
    g = s.gradient
    projected = ca.norm_2(x - ca.fmin(ca.fmax(x - g, s.lb), s.ub))
    inputs = list(EVAL_INPUTS)
    if lowered.constrained:   # the constraints' curvature, weighed by the multipliers
        H = H - ca.hessian(ca.dot(s.multipliers, lowered.c), x)[0]
        inputs.append("multipliers")
    names = ["H", "g", "error", "projected", "cost"]
    outputs = [ca.densify(H), ca.densify(g), lowered.error, projected, s.cost]
    if lowered.constrained:
        c, tol = lowered.c, lowered.c_tolerance
        names += ["A", "lo", "hi", "violation", "infeasibility"]
        outputs += [ca.densify(lowered.c_jacobian), -tol - c, tol - c, lowered.violation,
                    lowered.infeasibility]
    else:
        step = -cholesky_solve(H, g)
        trial = x + step
        cost_of = ca.Function("cost", [x, s.p, s.q_posture, s.weight], [s.cost])
        names += ["step", "inside", "cost_step"]
        outputs += [ca.densify(step), ca.mmin(ca.vertcat(trial >= s.lb, trial <= s.ub)),
                    cost_of(trial, s.p, s.q_posture, s.weight)]
    return ca.Function(_name("eval", lowered), s.inputs(tuple(inputs)), outputs, inputs, names)


@built_once(key=lambda robot, lowered: lowered.digest)
def step_function(robot: Robot, lowered: Lowered) -> ca.Function:
    """One unconstrained Gauss-Newton iteration as a CasADi function.

    ``(x, p, q_posture, weight, damping) -> (error, gradient, step, cost)`` with step
    −(J_rᵀJ_r + (ω² + λ)I)⁻¹g.
    """
    s = symbols(robot, lowered)
    names = ("x", "p", "q_posture", "weight", "damping")
    step = -cholesky_solve(s.hessian(s.damping), s.gradient)
    return ca.Function(_name("step", lowered), s.inputs(names),
                       [lowered.error, ca.densify(s.gradient), ca.densify(step), s.cost],
                       list(names), ["error", "gradient", "step", "cost"])


GAUSS_NEWTON_STEPS = 4
"""Gauss-Newton iterations in one `gauss_newton_steps` kernel (a Cartesian line's samples)."""


@built_once(key=lambda robot, lowered, steps=GAUSS_NEWTON_STEPS: (lowered.digest, steps))
def gauss_newton_steps(robot: Robot, lowered: Lowered,
                       steps: int = GAUSS_NEWTON_STEPS) -> ca.Function:
    """`steps` constant-step Gauss-Newton iterations as one CasADi function.

    Inputs ``x, p, q_posture, weight, damping, tol, budget``; the iteration stops (and x
    freezes) once ‖J̄ᵀē‖ < tol or `budget` steps were taken. Outputs ``x_next`` (the last
    iterate), ``taken`` (steps taken), and ``error`` and ``gradient`` norms at each of the
    `steps` iterates visited. Mapped over the samples of a Cartesian line
    (`optarm.trajectory.cartesian`), it is that line's position-level IK in one call.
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
