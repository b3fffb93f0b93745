"""The CasADi kernel of a differential-IK tick: the QP's objective and its bounds at q.

For the tasks' weighted residual r = w ⊙ dz(e) with Jacobian J_r (`optarm.ik.problem`), gains
g (one per task, repeated over its residual rows) and damping λ, one tick minimises

    ½‖J_r Δq + g ⊙ r‖² + ½λ‖Δq‖²  =  ½ΔqᵀHΔq + cᵀΔq + const,
    H = J_rᵀJ_r + λI,   c = J_rᵀ(g ⊙ r),

over Δq = v·dt within per-joint bounds (`step_bounds`): each task's error shrinks by the
fraction g of itself per tick where nothing else stands in the way (pink's and mink's
first-order task dynamics, J Δq = −g e). The bounds are expressions of the kernel too, so the
compiled tick and the Python one share them, written once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca

from optarm.ik.problem import Lowered
from optarm.robot import built_once
from optarm.symbolic import gram

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["TICK_INPUTS", "TICK_OUTPUTS", "LIMIT_INPUTS", "tick_function", "gain_rows",
           "step_bounds"]

LIMIT_INPUTS = ("lower", "upper", "velocity", "acceleration")
"""The per-joint limits among the kernel's inputs (of the active joints)."""
TICK_INPUTS = ("x", "p", "gain", "damping", "v_prev", "dt", "configuration_gain", *LIMIT_INPUTS)
"""The tick kernel's inputs: the active joints, the parameter vector, the gain of every
residual row, λ, the last tick's velocity of the active joints, the tick, g_c, their limits."""
TICK_OUTPUTS = ("H", "c", "lo", "hi", "crossed", "outside", "error", "rows")
"""Its outputs: the QP's Hessian (n, n) and linear term (n,), the bounds of Δq (n,), whether
some joint's limits did not intersect (crossed: the tick is then clamped), whether some joint
is outside its configuration limits, the goal error, the raw rows."""


def gain_rows(lowered: Lowered) -> list[int]:
    """The start of each task's residual rows, and their end: task k has rows [s_k, s_k+1)."""
    starts = [0]
    for item in lowered.items:
        if not item.hard:
            starts.append(starts[-1] + item.residual_rows)
    return starts


def step_bounds(q: ca.SX, v_prev: ca.SX, dt: ca.SX, gain: ca.SX, lower: ca.SX, upper: ca.SX,
                velocity: ca.SX, acceleration: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The interval [lo, hi] of every joint's step Δq = v·dt, and whether one was clamped.

    pink's and mink's formulation, joint by joint:

    - configuration: g_c(q_min − q) ≤ Δq ≤ g_c(q_max − q), g_c in (0, 1]: at most that
      fraction of the distance to a limit is covered in one tick, so q nears it geometrically
      and never crosses it; with an acceleration limit also braking before it:
      |v| ≤ −a_max·dt + √((a_max·dt)² + 2·a_max·d), d the distance left (moving at v for one
      tick, then braking at a_max, it stops before the limit);
    - velocity: −v_max·dt ≤ Δq ≤ v_max·dt;
    - acceleration: (v_prev − a_max·dt)·dt ≤ Δq ≤ (v_prev + a_max·dt)·dt.

    When they do not intersect (a start outside the limits, a previous velocity beyond the
    velocity limit) the closest feasible interval is taken, and `clamped` says so: velocity and
    acceleration first (what the motors can do), then the configuration limits — a joint
    outside its range moves back towards it as fast as those allow. ±inf means no limit.

    Args:
        q: (n,) positions [rad, m].
        v_prev: (n,) the last tick's velocities [rad/s, m/s].
        dt: the tick [s].
        gain: g_c.
        lower: (n,) lower limits (−inf: none).
        upper: (n,) upper limits (inf: none).
        velocity: (n,) velocity limits (inf: none).
        acceleration: (n,) acceleration limits (inf: none).

    Returns:
        (lo (n,), hi (n,), clamped: 1 when some joint's limits did not intersect).
    """
    step = velocity * dt
    change = acceleration * dt
    lo = ca.fmax(-step, (v_prev - change) * dt)
    hi = ca.fmin(step, (v_prev + change) * dt)
    crossed = lo > hi
    nearest = ca.fmin(ca.fmax(v_prev * dt, -step), step)   # the motors' nearest velocity
    lo, hi = ca.if_else(crossed, nearest, lo), ca.if_else(crossed, nearest, hi)
    def brake(distance: ca.SX) -> ca.SX:
        # (−a·dt + √((a·dt)² + 2·a·d))·dt, rationalised: exact for a = inf (then d) and
        # free of cancellation; NaN for d = inf (no limit), which fmin/fmax then drop
        d = ca.fmax(distance, 0)
        return 2 * d * dt / (dt + ca.sqrt(dt**2 + 2 * d / acceleration))

    c_hi = ca.fmin(gain * (upper - q), brake(upper - q))
    c_lo = ca.fmax(gain * (lower - q), -brake(q - lower))
    out_lo, out_hi = ca.fmax(lo, c_lo), ca.fmin(hi, c_hi)
    empty = out_lo > out_hi
    toward = ca.if_else(c_lo > hi, hi, lo)   # outside its range: back, as fast as allowed
    clamped = ca.mmax(ca.vertcat(crossed, empty)) if q.shape[0] else ca.SX(0)
    return ca.if_else(empty, toward, out_lo), ca.if_else(empty, toward, out_hi), clamped


def _outside(s: dict[str, ca.SX]) -> ca.SX:
    """1 when some active joint is outside its configuration limits, else 0."""
    x = s["x"]
    if not x.shape[0]:
        return ca.SX(0)
    return ca.mmax(ca.vertcat(x < s["lower"], x > s["upper"]))


@built_once(key=lambda robot, lowered: lowered.digest)
def tick_function(robot: Robot, lowered: Lowered) -> ca.Function:
    """One tick's QP data, `TICK_INPUTS` -> `TICK_OUTPUTS` (the module docstring)."""
    r, Jr = lowered.residual, lowered.residual_jacobian
    n, m = lowered.n, r.shape[0]
    symbols = {"x": lowered.x, "p": lowered.p, "gain": ca.SX.sym("gain", m),
               "damping": ca.SX.sym("damping"), "v_prev": ca.SX.sym("v_prev", n),
               "dt": ca.SX.sym("dt"), "configuration_gain": ca.SX.sym("configuration_gain"),
               **{name: ca.SX.sym(name, n) for name in LIMIT_INPUTS}}
    s = symbols
    H = gram(Jr) + s["damping"] * ca.SX.eye(n)   # (each entry of JᵀJ once)
    c = Jr.T @ (s["gain"] * r)
    lo, hi, clamped = step_bounds(s["x"], s["v_prev"], s["dt"], s["configuration_gain"],
                                  s["lower"], s["upper"], s["velocity"], s["acceleration"])
    return ca.Function(f"ik_tick_{lowered.digest[:16]}", [s[k] for k in TICK_INPUTS],
                       [ca.densify(H), ca.densify(c), lo, hi, clamped, _outside(s),
                        lowered.error,
                        ca.densify(lowered.rows)], list(TICK_INPUTS), list(TICK_OUTPUTS))
