"""The sequential QP with rows — constraints and collision pairs — in Python (qpsolvers).

Each iteration solves, with a qpsolvers backend (proxqp unless another is named),

    min_Δx ½ΔxᵀHΔx + gᵀΔx   s.t.  lb − x ≤ Δx ≤ ub − x,
                                  −tol − c ≤ A Δx ≤ tol − c            (the constraints)
                                  ∇d_i·Δx ≥ −ξ (d_i − d_min)   for d_i < d_min + DETECTION

H and g those of "qp" (`kernels.eval_function`). The constraint rows are the linearised
tolerance bands; the collision rows are in the velocity-damper form of mink's
``CollisionAvoidanceLimit`` and the NEO controller: a pair may close the gap to its clearance
by the fraction ξ = `GAIN` per step. While x is inside the clearance (a guess in collision) the
step is instead the damped least-squares one that opens the violated pairs,
Δx = J_vᵀ(J_v J_vᵀ + εI)⁻¹ ξ(d_min − d_v). When the rows are inconsistent, the violated
constraint rows move into the cost with the weight `ELASTIC` (a restoration step). The step is
then shortened (α ← βα) until the true distances stay >= d_min (inside: until the smallest
grows) and, with constraints, until the ℓ1 merit function cost + ρ·Σ violation decreases
enough (Armijo; ρ twice the largest multiplier of a constraint row seen in the attempt), or
with ``line_search`` until the cost decreases. It stops when the step is shorter than `tol`
with the constraints within `CONSTRAINT_TOLERANCE`. The C solver (``ik_rows.c.in``, used by
"qp" with its default solver "box") is this loop with optarm's dual active-set QP; this one
runs with a qpsolvers backend, or while the C solver is compiled.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from optarm.ik.limits import Box
from optarm.ik.line_search import ALPHA_MIN
from optarm.ik.problem import CONSTRAINT_TOLERANCE, Lowered
from optarm.ik.restarts import CLEARANCE_TOL, Attempt
from optarm.ik.solvers.qp_loop import QPIteration

if TYPE_CHECKING:
    from optarm.ik.solvers.qp import QPOptions
    from optarm.robot import Robot

__all__ = ["RowsLoop", "GAIN", "DETECTION", "ESCAPE_DAMPING", "ELASTIC", "NOISE", "convexified"]

GAIN = 1.0
"""ξ: the fraction of the gap to the clearance a pair may close in one (linearised) step; 1,
the linearised constraint itself, took the fewest iterations on the TRAC-IK protocol (0.5:
2.7x as many on the Panda); the line search on the true distances keeps every step clear."""
DETECTION = 0.1
"""Pairs closer than min_distance + this [m] get a row in the QP."""
ESCAPE_DAMPING = 1e-6
"""ε of the damped least-squares step that opens the violated pairs (q inside the clearance)."""
ELASTIC = 1e3
"""The weight of the violated constraint rows in the restoration step (inconsistent rows)."""
NOISE = 1e-14
"""A predicted merit decrease below this, relative to the merit, is rounding: a step the line
search cannot accept then ends the attempt as stationary, not as a failed line search."""


def convexified(H: np.ndarray) -> np.ndarray | None:
    """H made positive definite as the C driver does: 1e-8·(1 + max abs(H_jj))·10^k I added.

    None when 20 such shifts do not make it so (the C driver then reports "solver_failed").
    """
    H = H.copy()
    scale, shift = float(np.abs(np.diag(H)).max(initial=0.0)), 0.0
    for _ in range(21):
        try:
            np.linalg.cholesky(H)
            return H
        except np.linalg.LinAlgError:
            step = 1e-8 * (1 + scale) if shift == 0 else 9 * shift
            shift += step
            H[np.diag_indices_from(H)] += step
    return None


class RowsLoop(QPIteration):
    """One solve with rows: the evaluators bound to the parameters and options, the attempts.

    Args:
        q_fixed: (nq,) the clipped guess; the joints the problem does not move keep these.
    """

    def __init__(self, robot: Robot, lowered: Lowered, parameters: np.ndarray,
                 options: QPOptions, box: Box, solver: str, deadline: float,
                 q_fixed: np.ndarray):
        super().__init__(robot, lowered, parameters, options, box, solver, compiled=True)
        self.options, self.deadline = options, deadline
        self.active = list(lowered.active)
        self.box = box.subset(self.active)
        self.q = q_fixed.copy()
        cm = options.collision
        self.cm = cm if cm is not None and cm.pairs else None
        self.constrained = lowered.constrained
        self.multipliers = np.zeros(lowered.c.shape[0])   # the last QP's, signed
        if self.constrained:
            self.ev.input["multipliers"][:] = 0.0

    def _distances(self, x: np.ndarray, jacobian: bool = False):
        self.q[self.active] = x
        if jacobian:
            d, J = self.cm.distances_and_jacobian(self.q)
            return d, J[:, self.active]
        return self.cm.distances(self.q)

    def _at(self, x: np.ndarray) -> dict[str, np.ndarray]:
        self.ev.input["x"][:] = x
        if self.constrained:
            self.ev.input["multipliers"][:] = self.multipliers
        self.ev.evaluate()
        return self.ev.output

    def _rows(self, out: dict, d: np.ndarray | None, J: np.ndarray | None,
              with_constraints: bool) -> tuple[dict, list, list]:
        """The QP rows, and which constraint row (and side: ±1) each G and A row is."""
        G, h, A, b, of_g, of_a = [], [], [], [], [], []
        o = self.options
        if with_constraints and self.constrained:
            for k, (lo, hi) in enumerate(zip(out["lo"], out["hi"], strict=True)):
                row = out["A"][k]
                if lo == hi:
                    A.append(row)
                    b.append(lo)
                    of_a.append((k, -1.0))   # σ = −y (qpsolvers' L = f + yᵀ(Ax − b))
                    continue
                if hi < np.inf:
                    G.append(row)
                    h.append(hi)
                    of_g.append((k, -1.0))   # the upper side: σ = −z
                if lo > -np.inf:
                    G.append(-row)
                    h.append(-lo)
                    of_g.append((k, 1.0))    # the lower side: σ = +z
        if d is not None:
            near = d < o.min_distance + DETECTION
            G += list(-J[near])
            h += list(GAIN * (d[near] - o.min_distance))
        rows = {}
        if G:
            rows.update(G=np.array(G), h=np.array(h))
        if A:
            rows.update(A=np.array(A), b=np.array(b))
        return rows, of_g, of_a

    def _step(self, x: np.ndarray, out: dict, d, J,
              inside: bool) -> tuple[np.ndarray | None, float]:
        """The step and the largest multiplier of a constraint row (0 without one)."""
        o = self.options
        if inside:   # open the violated pairs: Δx = J_vᵀ(J_v J_vᵀ + εI)⁻¹ ξ(d_min − d_v)
            v = d < o.min_distance
            Jv = J[v]
            gap = GAIN * (o.min_distance - d[v])
            return Jv.T @ np.linalg.solve(Jv @ Jv.T + ESCAPE_DAMPING * np.eye(len(gap)),
                                          gap), 0.0
        H, g = convexified(out["H"]), out["g"].copy()
        if H is None:
            return None, 0.0
        rows, of_g, of_a = self._rows(out, d, J, True)
        solution = self.solve_problem(H, g, x, **rows)
        self.multipliers[:] = 0.0
        if solution.found:
            for duals, rows_of in ((solution.z, of_g), (solution.y, of_a)):
                for value, (k, sign) in zip(duals if rows_of else [], rows_of, strict=False):
                    self.multipliers[k] += sign * value
            return solution.x, float(np.abs(self.multipliers).max(initial=0.0))
        if not self.constrained:
            return None, 0.0
        lo, hi, A = out["lo"], out["hi"], out["A"]   # restoration: violated bands, least squares
        target = np.where(lo > 0, lo, np.where(hi < 0, hi, 0.0))
        violated = (lo > 0) | (hi < 0)
        Av = A[violated]
        return self.solve_qp(H + ELASTIC * Av.T @ Av, g - ELASTIC * Av.T @ target[violated],
                             x, **self._rows(out, d, J, False)[0]), 0.0

    def _accept(self, x: np.ndarray, dx: np.ndarray, smallest: float, inside: bool,
                out: dict, rho: float) -> np.ndarray | str | None:
        """The shortened step's end: clear, and down the merit function (as the C driver).

        None when no step length works; "stationary" when the decrease the step predicts is
        below the merit's rounding (`NOISE`).
        """
        o = self.options
        cost = float(out["cost"][0])
        infeasibility = float(out["infeasibility"][0]) if self.constrained else 0.0
        merit = cost + rho * infeasibility
        slope = float(out["g"] @ dx) - rho * infeasibility
        alpha = 1.0
        while alpha >= ALPHA_MIN:
            trial = np.clip(x + alpha * dx, self.lb, self.ub)
            ok = True
            if self.cm is not None:
                d = self._distances(trial)
                reached = d.min() if d.size else np.inf
                ok = reached > smallest if inside else reached >= o.min_distance - CLEARANCE_TOL
            if ok and not inside and (self.constrained or o.line_search):
                final = self.search.evaluate(trial)
                if self.constrained:
                    value = float(final["cost"][0]) + rho * float(final["infeasibility"][0])
                    ok = value <= merit + 1e-4 * alpha * slope if slope < 0 else value < merit
                else:
                    ok = float(final["cost"][0]) < cost
            if ok:
                return trial
            alpha *= o.beta
        if -slope <= NOISE * (1 + abs(merit)) and (not self.constrained or float(
                out["violation"][0]) <= CONSTRAINT_TOLERANCE):
            return "stationary"
        return None

    def attempt(self, guess: np.ndarray) -> Attempt:
        """Iterate from `guess` (the active joints) until the step vanishes or a test holds."""
        o = self.options
        x = guess.copy()
        errors: list[float] = []
        gradients: list[float] = []
        iterations, status, rho = 0, None, 0.0
        self.multipliers[:] = 0.0
        while status is None:
            out = self._at(x)
            error = float(out["error"][0])
            violation = float(out["violation"][0]) if self.constrained else 0.0
            errors.append(error)
            gradients.append(float(out["projected"][0]))
            d = J = None
            smallest, rows = np.inf, True
            if self.cm is not None:   # the Jacobian only when a pair is near (as in C)
                d = self._distances(x)
                smallest = d.min() if d.size else np.inf
                rows = self.constrained or smallest < o.min_distance + DETECTION
                if smallest < o.min_distance + DETECTION:
                    d, J = self._distances(x, jacobian=True)
            if not (np.isfinite(error) and np.isfinite(violation)):
                status = "diverged"
                break
            inside = smallest < o.min_distance - CLEARANCE_TOL
            if iterations >= o.max_iter or time.perf_counter() > self.deadline:
                # out of iterations or time: converged if the goal is met (left: ties)
                met = error <= o.error_tol and violation <= CONSTRAINT_TOLERANCE and not inside
                status = "stationary" if met else "max_iter"
                break
            if not rows:   # every pair far: the iteration without rows (the box alone)
                if float(out["projected"][0]) < o.tol:
                    status = "stationary"
                    break
                dx = out["step"].copy() if out["inside"][0] == 1.0 else self.solve_qp(
                    out["H"].copy(), out["g"].copy(), x)
                multiplier = 0.0
            else:
                dx, multiplier = self._step(x, out, d, J, inside)
            if dx is None or not np.isfinite(dx).all():
                status = "solver_failed"
                break
            norm = float(np.linalg.norm(dx))
            if rows and not inside and norm < o.tol and violation <= CONSTRAINT_TOLERANCE:
                status = "stationary"
                break
            if not inside and norm < 1e-14:
                status = "infeasible" if rows and violation > CONSTRAINT_TOLERANCE \
                    else "stationary"
                break
            rho = max(rho, 2 * multiplier)
            x_next = self._accept(x, dx, smallest, inside, out, rho)
            if x_next is None or isinstance(x_next, str):
                status = "line_search_failed" if x_next is None else x_next
                break
            x = x_next
            iterations += 1
        x = self.box.into_range(x)
        final = self.search.evaluate(x)
        error = float(final["error"][0])
        violation = float(final["violation"][0])
        if status == "stationary":
            if self.cm is not None and (d := self._distances(x)).size \
                    and d.min() < o.min_distance - CLEARANCE_TOL:
                status = "in_collision"
            else:
                status = "converged" if error <= o.error_tol else "local_minimum"
        if violation > CONSTRAINT_TOLERANCE and status in ("converged", "local_minimum"):
            status = "infeasible"
        return Attempt(x, error if np.isfinite(error) else np.inf, status, iterations, errors,
                       gradients, violation=violation, rows=final["rows"].copy())
