"""The CasADi kernel of a differential-IK tick: the QP's objective at q.

For the tasks' weighted residual r = w ⊙ dz(e) with Jacobian J_r (`optarm.ik.problem`), gains
g (one per task, repeated over its residual rows) and damping λ, one tick minimises

    ½‖J_r Δq + g ⊙ r‖² + ½λ‖Δq‖²  =  ½ΔqᵀHΔq + cᵀΔq + const,
    H = J_rᵀJ_r + λI,   c = J_rᵀ(g ⊙ r),

over Δq = v·dt within the limits' bounds (`limits.tick_bounds`): each task's error shrinks by
the fraction g of itself per tick where nothing else stands in the way (pink's and mink's
first-order task dynamics, J Δq = −g e).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca

from optarm.ik.problem import Lowered
from optarm.robot import built_once
from optarm.symbolic import gram

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["TICK_INPUTS", "TICK_OUTPUTS", "tick_function", "gain_rows"]

TICK_INPUTS = ("x", "p", "gain", "damping")
"""The tick kernel's inputs: the active joints, the parameter vector, the gain of every
residual row, λ."""
TICK_OUTPUTS = ("H", "c", "error", "rows")
"""Its outputs: the QP's Hessian (n, n) and linear term (n,), the goal error, the raw rows."""


def gain_rows(lowered: Lowered) -> list[int]:
    """The start of each task's residual rows, and their end: task k has rows [s_k, s_k+1)."""
    starts = [0]
    for item in lowered.items:
        if not item.hard:
            starts.append(starts[-1] + item.residual_rows)
    return starts


@built_once(key=lambda robot, lowered: lowered.digest)
def tick_function(robot: Robot, lowered: Lowered) -> ca.Function:
    """``(x, p, gain, damping) -> (H, c, error, rows)`` of one tick (the module docstring)."""
    r, Jr = lowered.residual, lowered.residual_jacobian
    n, m = lowered.n, r.shape[0]
    gain = ca.SX.sym("gain", m)
    damping = ca.SX.sym("damping")
    H = gram(Jr) + damping * ca.SX.eye(n)   # (each entry of JᵀJ once)
    c = Jr.T @ (gain * r)
    return ca.Function(f"ik_tick_{lowered.digest[:16]}", [lowered.x, lowered.p, gain, damping],
                       [ca.densify(H), ca.densify(c), lowered.error, ca.densify(lowered.rows)],
                       list(TICK_INPUTS), list(TICK_OUTPUTS))
