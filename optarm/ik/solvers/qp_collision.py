"""The sequential QP within the joint limits and clear of collisions (a `CollisionModel`).

Each iteration solves, with a qpsolvers backend (proxqp unless another is named),

    min_Δq ½ΔqᵀHΔq + gᵀΔq   s.t.  lb − q ≤ Δq ≤ ub − q,
                                  ∇d_i(q)·Δq ≥ −ξ (d_i(q) − d_min)   for d_i(q) < d_min + DETECTION

H and g those of "qp" (`problem.qp_function`): the collision rows are in the velocity-damper
form of mink's ``CollisionAvoidanceLimit`` and the NEO controller of the Robotics Toolbox: a
pair may close the gap to its clearance by the fraction ξ = `GAIN` per step. While q is inside
the clearance (a guess in collision), the step is instead the damped least-squares one that
opens the violated pairs by ξ of their deficit, Δq = J_vᵀ(J_v J_vᵀ + εI)⁻¹ ξ(d_min − d_v). The
step is then shortened (α ← βα) until the true distances, not their linearisation, stay
>= d_min (inside the clearance: until the smallest distance grows), and, with
``line_search``, until the cost decreases. It stops when the step is shorter than `tol`; the
result counts as converged only if the task error is within error_tol and every distance is
>= d_min − `restarts.CLEARANCE_TOL`. The C solver (``*_solve_clear``, used by "qp" with its
default solver "box") is this loop; this one runs with a qpsolvers backend, or while the C
solver is compiled.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from optarm.ik.limits import Box
from optarm.ik.problem import ALPHA_MIN
from optarm.ik.restarts import CLEARANCE_TOL, Attempt
from optarm.ik.solvers.qp_loop import INFINITE_BOUND, QPIteration
from optarm.ik.tasks import Task

if TYPE_CHECKING:
    from optarm.ik.solvers.qp import QPOptions
    from optarm.robot import Robot

__all__ = ["CollisionLoop", "GAIN", "DETECTION"]

GAIN = 1.0
"""ξ: the fraction of the gap to the clearance a pair may close in one (linearised) step; 1,
the linearised constraint itself, took the fewest iterations on the TRAC-IK protocol (0.5:
2.7x as many on the Panda); the line search on the true distances keeps every step clear."""
DETECTION = 0.1
"""Pairs closer than min_distance + this [m] get a row in the QP."""
ESCAPE_DAMPING = 1e-6
"""ε of the damped least-squares step that opens the violated pairs (q inside the clearance)."""


class CollisionLoop(QPIteration):
    """One collision-aware solve: the evaluators bound to the task and options, the attempts."""

    def __init__(self, robot: Robot, task: Task, options: QPOptions, box: Box, solver: str,
                 deadline: float):
        super().__init__(robot, task, options, box, solver, compiled=True)
        self.options, self.box, self.deadline = options, box, deadline
        self.cm = options.collision

    def _at(self, q: np.ndarray) -> tuple[float, float, float]:
        """Evaluate the iteration's data at q: (error, projected gradient, cost)."""
        self.ev.inputs[0][:] = q
        self.ev.evaluate()
        out = self.ev.outputs
        return float(out[2][0]), float(out[3][0]), float(out[6][0])

    def _step(self, q: np.ndarray, d: np.ndarray, J: np.ndarray,
              inside: bool) -> np.ndarray | None:
        o = self.options
        if inside:   # open the violated pairs: Δq = J_vᵀ(J_v J_vᵀ + εI)⁻¹ ξ(d_min − d_v)
            v = d < o.min_distance
            Jv = J[v]
            gap = GAIN * (o.min_distance - d[v])
            return Jv.T @ np.linalg.solve(Jv @ Jv.T + ESCAPE_DAMPING * np.eye(len(gap)), gap)
        near = d < o.min_distance + DETECTION
        G = -J[near] if near.any() else None
        h = GAIN * (d[near] - o.min_distance) if near.any() else None
        H, g = self.ev.outputs[0].copy(), self.ev.outputs[1].copy()
        return self.qpsolvers.solve_qp(
            H, g, G=G, h=h, lb=np.maximum(self.lb - q, -INFINITE_BOUND),
            ub=np.minimum(self.ub - q, INFINITE_BOUND), solver=self.backend,
            **self.backend_options)

    def _backtrack(self, q: np.ndarray, dq: np.ndarray, smallest: float,
                   cost: float) -> np.ndarray | None:
        o = self.options
        inside = smallest < o.min_distance - CLEARANCE_TOL
        alpha = 1.0
        while alpha >= ALPHA_MIN:
            trial = np.clip(q + alpha * dq, self.lb, self.ub)
            d = self.cm.distances(trial)
            reached = d.min() if d.size else np.inf
            if inside:
                ok = reached > smallest
            else:
                ok = reached >= o.min_distance - CLEARANCE_TOL and (
                    not o.line_search or self._at(trial)[2] < cost)
            if ok:
                return trial
            alpha *= o.beta
        return None

    def attempt(self, guess: np.ndarray) -> Attempt:
        """Iterate from `guess` until the step vanishes or a stopping test holds."""
        o = self.options
        q = guess.copy()
        errors: list[float] = []
        gradients: list[float] = []
        iterations, status = 0, None
        while status is None:
            error, projected, cost = self._at(q)
            errors.append(error)
            gradients.append(projected)
            d, J = self.cm.distances_and_jacobian(q)
            smallest = d.min() if d.size else np.inf
            if not np.isfinite(error):
                status = "diverged"
                break
            if iterations >= o.max_iter or time.perf_counter() > self.deadline:
                status = "max_iter"
                break
            inside = smallest < o.min_distance - CLEARANCE_TOL
            dq = self._step(q, d, J, inside)
            if dq is None or not np.isfinite(dq).all():
                status = "solver_failed"
                break
            if not inside and np.linalg.norm(dq) < o.tol:
                status = "stationary"
                break
            q_next = self._backtrack(q, dq, smallest, cost)
            if q_next is None:
                status = "line_search_failed"
                break
            q = q_next
            iterations += 1
        q = self.box.into_range(q)
        error = self._at(q)[0]
        if status == "stationary":
            d = self.cm.distances(q)
            if d.size and d.min() < o.min_distance - CLEARANCE_TOL:
                status = "in_collision"
            else:
                status = "converged" if error <= o.error_tol else "local_minimum"
        return Attempt(q, error if np.isfinite(error) else np.inf, status, iterations, errors,
                       gradients)
