"""The Python reference of "gauss-newton" and "qp": a short solver where the C one cannot run.

The compiled driver (``optarm/compile/c/ik_*.c.in``) is the implementation. This reference
runs where it cannot: without a C compiler, while a large robot's C solver is compiled in the
background, and with a qpsolvers backend the caller names (``solver="proxqp"``, ...). It is
tested to reach the same solutions and statuses on fixed problems, not the same iterates.

One attempt from x, on the problem's kernels (`optarm.ik.kernels.eval_function`, cost)::

    repeat: H, g, [A, lo, hi] at x;  stop when the (projected) gradient or the step vanishes
            Δx = argmin ½ΔxᵀHΔx + gᵀΔx  s.t.  lb − x ≤ Δx ≤ ub − x,  lo ≤ AΔx ≤ hi,
                                              ∇d_i·Δx ≥ −ξ(d_i − d_min)  (pairs near contact)
            (Gauss-Newton: Δx = −H⁻¹g, no bounds);  x ← x + αΔx, α by backtracking on the
            cost, or on the ℓ1 merit cost + ρ·Σ violation with rows, keeping every distance
            >= d_min

then restarts from the seeded guesses within the limits (`guesses`, the C's sequence) while
it fails, within the time budget; problems with secondary tasks polish each attempt
without them. The QPs are solved by the backend named, else by daqp (through qpsolvers when it
is installed, else through CasADi's own interface).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

import numpy as np

from optarm.compile import Evaluator, fast_evaluator
from optarm.compile.constants import (
    ALPHA_MIN,
    CLEARANCE_TOL,
    CONSTRAINT_TOLERANCE,
    DETECTION,
    ELASTIC,
    ESCAPE_DAMPING,
    GAIN,
    NOISE,
    STALL,
)
from optarm.ik.backends import QP, convexified, qp_backends
from optarm.ik.kernels import cost_evaluator, eval_function
from optarm.ik.limits import Box, clip_guess
from optarm.ik.options import BOX, GaussNewtonOptions, QPOptions
from optarm.ik.problem import Lowered
from optarm.ik.result import IKResult
from optarm.robot import built_once
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["solve", "restarted", "better", "guesses", "qp_backends"]

_FATAL = (Status.DIVERGED, Status.SOLVER_FAILED)


@built_once(key=lambda robot, lowered: lowered.digest)
def _eval(robot: Robot, lowered: Lowered) -> Evaluator:
    return fast_evaluator(eval_function(robot, lowered))


class _Attempts:
    """The attempts of one solve: the kernels bound to its options, the collision model, QPs."""

    def __init__(self, robot: Robot, lowered: Lowered, options, q_fixed: np.ndarray,
                 deadline: float, lb: np.ndarray, ub: np.ndarray):
        self.o, self.lowered, self.deadline, self.lb, self.ub = options, lowered, deadline, lb, ub
        self.gauss_newton = isinstance(options, GaussNewtonOptions)
        self.ev, self.cost = _eval(robot, lowered), cost_evaluator(robot, lowered)
        self.active, self.q = list(lowered.active), q_fixed.copy()
        cm = getattr(options, "collision", None)
        self.cm = cm if cm is not None and cm.pairs else None
        self.min_distance = getattr(options, "min_distance", 0.0)
        self.qp = QP(getattr(options, "solver", None) or BOX)
        for name, value in (("q_posture", 0.0), ("weight", 0.0), ("damping", options.damping),
                            ("lb", lb), ("ub", ub),
                            ("error_damping", getattr(options, "error_damping", 0.0))):
            self.ev.input[name][...] = value

    def _distances(self, x: np.ndarray, jacobian: bool = False):
        self.q[self.active] = x
        if jacobian:
            d, J = self.cm.distances_and_jacobian(self.q)
            return d, J[:, self.active]
        return self.cm.distances(self.q)

    def _cost(self, x: np.ndarray) -> dict[str, np.ndarray]:
        self.cost.input["x"][:] = x
        self.cost.evaluate()
        return self.cost.output

    def run(self, x: np.ndarray, p: np.ndarray, clear: bool = True) -> dict:
        """One attempt from x (the active joints) with the parameter vector p.

        `clear`: with the collision model's rows (else the plain attempt, within the box).
        """
        o, ev, constrained = self.o, self.ev, self.lowered.constrained
        cm = self.cm if clear else None
        ev.input["p"][:] = self.cost.input["p"][:] = p
        multipliers = np.zeros(self.lowered.c.shape[0])
        errors, gradients, rho, iterations = [], [], 0.0, 0
        while True:
            ev.input["x"][:] = x
            if constrained:
                ev.input["multipliers"][:] = multipliers
            ev.evaluate()
            out = ev.output
            error, violation = float(out["error"][0]), float(out.get("violation", [0.0])[0])
            errors.append(error)
            gradients.append(float(out["projected"][0]))
            d = J = None
            smallest = math.inf
            if cm is not None:
                d = self._distances(x)
                smallest = d.min(initial=math.inf)
                if smallest < self.min_distance + DETECTION:
                    d, J = self._distances(x, jacobian=True)
            inside = smallest < self.min_distance - CLEARANCE_TOL
            rows = constrained or smallest < self.min_distance + DETECTION
            met = error <= o.error_tol
            if not (math.isfinite(error) and math.isfinite(violation)):
                status = Status.DIVERGED
                break
            if iterations >= o.max_iter or time.perf_counter() > self.deadline:
                status = Status.CONVERGED if met and violation <= CONSTRAINT_TOLERANCE and \
                    not inside else Status.MAX_ITER   # (what is left: ties)
                break
            if not rows and gradients[-1] < o.tol:
                status = Status.CONVERGED if met else Status.LOCAL_MINIMUM
                break
            full = not rows and out["inside"][0] == 1.0   # the Gauss-Newton step is the QP's
            if full or self.gauss_newton:
                dx, largest = out["step"].copy(), 0.0
            elif inside:   # open the violated pairs: J_vᵀ(J_v J_vᵀ + εI)⁻¹ ξ(d_min − d_v)
                v = d < self.min_distance
                dx = J[v].T @ np.linalg.solve(J[v] @ J[v].T + ESCAPE_DAMPING * np.eye(
                    int(v.sum())), GAIN * (self.min_distance - d[v]))
                largest = 0.0
            else:
                dx, largest = self._step(x, out, d, J, rows, multipliers)
            if dx is None or not np.all(np.isfinite(dx)):
                status = Status.SOLVER_FAILED
                break
            norm = float(np.linalg.norm(dx))
            if rows and not inside and (norm < STALL or (
                    norm < o.tol and violation <= CONSTRAINT_TOLERANCE)):
                stuck = violation > CONSTRAINT_TOLERANCE
                status = Status.INFEASIBLE if stuck else (
                    Status.CONVERGED if met else Status.LOCAL_MINIMUM)
                break
            rho = max(rho, 2 * largest)
            trial, status = self._accept(x, dx, out, cm, smallest, rho, rows, full)
            if status is not None:
                status = Status.CONVERGED if status == Status.CONVERGED and met else status
                if status == Status.CONVERGED and not met:
                    status = Status.LOCAL_MINIMUM
                break
            moved = float(np.abs(trial - x).max(initial=0.0))
            x, iterations = trial, iterations + 1
            if not rows and not self.gauss_newton and moved < STALL:
                ev.input["x"][:] = x
                ev.evaluate()
                status = Status.CONVERGED if float(ev.output["error"][0]) <= o.error_tol \
                    else Status.LOCAL_MINIMUM   # (as the C: judged at the last iterate)
                break
        if cm is not None and status in (Status.CONVERGED, Status.LOCAL_MINIMUM) and \
                self._distances(x).min(initial=math.inf) < self.min_distance - CLEARANCE_TOL:
            status = Status.IN_COLLISION
        return {"x": x, "status": status, "iterations": iterations, "errors": errors,
                "gradients": gradients}

    def _step(self, x, out, d, J, rows, multipliers):
        """The QP step (its largest constraint multiplier), or (None, 0) when none is found."""
        H = convexified(out["H"]) if rows else out["H"]
        if H is None:
            return None, 0.0
        n, mc = len(x), self.lowered.c.shape[0]
        A, lo, hi = np.zeros((0, n)), np.zeros(0), np.zeros(0)
        if self.lowered.constrained:
            A, lo, hi = out["A"], out["lo"], out["hi"]
        if J is not None:
            close = d < self.min_distance + DETECTION
            A = np.vstack([A, J[close]])
            lo = np.concatenate([lo, -GAIN * (d[close] - self.min_distance)])
            hi = np.concatenate([hi, np.full(int(close.sum()), math.inf)])
        solved = self.qp(H, out["g"], self.lb - x, self.ub - x, A, lo, hi)
        if solved is None and mc:   # restoration: the violated bands as heavy least squares
            violated = (out["lo"] > 0) | (out["hi"] < 0)
            target = np.where(out["lo"] > 0, out["lo"], out["hi"])[violated]
            Av = out["A"][violated]
            solved = self.qp(H + ELASTIC * Av.T @ Av, out["g"] - ELASTIC * Av.T @ target,
                             self.lb - x, self.ub - x, A[mc:], lo[mc:], hi[mc:])
            multipliers[:] = 0.0
            return (None, 0.0) if solved is None else (solved[0], 0.0)
        if solved is None:
            return None, 0.0
        multipliers[:] = -solved[1][:mc]   # σ of the curvature: + where the lower side holds
        return solved[0], float(np.abs(solved[1][:mc]).max(initial=0.0))

    def _accept(self, x, dx, out, cm, smallest, rho, rows, full):
        """(x + αdx, None) for the first α the line search takes, as the C's.

        α = 1, β, β², ... (a Gauss-Newton step that did not lower the cost: from β); the
        distances stay >= min_distance (inside the clearance: the smallest grows); with
        constraints the ℓ1 merit decreases (Armijo), with `line_search` the cost does. None
        found: (x, LINE_SEARCH_FAILED), or (x, CONVERGED) where the predicted decrease is below
        the merit's rounding (stationary).
        """
        o = self.o
        cost = float(out["cost"][0])
        infeasibility = float(out["infeasibility"][0]) if self.lowered.constrained else 0.0
        merit, slope = cost + rho * infeasibility, float(out["g"] @ dx) - rho * infeasibility
        inside = smallest < self.min_distance - CLEARANCE_TOL
        searching = self.lowered.constrained or o.line_search
        if cm is None and not self.lowered.constrained and not (
                o.line_search and not (full and out["cost_step"][0] < cost)):
            return np.clip(x + dx, self.lb, self.ub), None
        alpha = o.beta if full and not self.gauss_newton and cm is None else 1.0
        while alpha >= ALPHA_MIN:
            trial = np.clip(x + alpha * dx, self.lb, self.ub)
            ok = True
            if cm is not None:
                reached = self._distances(trial).min(initial=math.inf)
                ok = reached > smallest if inside else \
                    reached >= self.min_distance - CLEARANCE_TOL
            if ok and not inside and searching:
                final = self._cost(trial)
                value = float(final["cost"][0]) + rho * float(final["infeasibility"][0])
                ok = (value <= merit + 1e-4 * alpha * slope if slope < 0 else value < merit) \
                    if self.lowered.constrained else value < cost
            if ok:
                return trial, None
            alpha *= o.beta
        if rows and -slope <= NOISE * (1 + abs(merit)) and (
                not self.lowered.constrained or float(out["violation"][0])
                <= CONSTRAINT_TOLERANCE):
            return x, Status.CONVERGED
        return x, Status.LINE_SEARCH_FAILED

    def verdict(self, attempt: dict) -> dict:
        """The attempt with its rows, error and violation at its end (q within range)."""
        final = self._cost(attempt["x"])
        error, violation = float(final["error"][0]), float(final["violation"][0])
        status = attempt["status"]
        if violation > CONSTRAINT_TOLERANCE and status in (Status.CONVERGED,
                                                          Status.LOCAL_MINIMUM):
            status = Status.INFEASIBLE
        return {**attempt, "status": status, "rows": final["rows"].copy(),
                "excess": violation if violation > CONSTRAINT_TOLERANCE else 0.0,
                "error": error if math.isfinite(error) else math.inf}


def _full(q: np.ndarray, active: list[int], x: np.ndarray) -> np.ndarray:
    out = q.copy()
    out[active] = x
    return out


def better(attempt: dict, best: dict | None) -> bool:
    """Converged, else less violation beyond the tolerance, then less error (as the C)."""
    return best is None or attempt["status"] == Status.CONVERGED or attempt["excess"] < best[
        "excess"] or (attempt["excess"] == best["excess"] and attempt["error"] < best["error"])


def guesses(seed: int, lower: np.ndarray, upper: np.ndarray) -> Iterator[np.ndarray]:
    """The restart guesses of every constrained method, the compiled solves' too.

    SplitMix64 seeded with `seed`; guess k is, joint by joint, ``lo + (hi − lo)·u`` with u the
    generator's next number (its top 53 bits over 2⁵³) and [lo, hi] the limits (a side
    without one spans a full turn next to the other, or [−π, π)): the sequence the README
    documents, so that one seed gives every method the same guesses.
    """
    mask, state = (1 << 64) - 1, int(seed)
    lo = np.where(np.isfinite(lower), lower, np.where(np.isfinite(upper), upper - 2 * np.pi,
                                                      -np.pi))
    hi = np.where(np.isfinite(upper), upper, lo + 2 * np.pi)
    while True:
        u = []
        for _ in lo:
            state = (state + 0x9E3779B97F4A7C15) & mask
            z = ((state ^ (state >> 30)) * 0xBF58476D1CE4E5B9) & mask
            z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
            u.append(((z ^ (z >> 31)) >> 11) * 2.0**-53)
        yield lo + (hi - lo) * np.array(u)


def restarted(attempt: Callable[[np.ndarray, bool], dict], x0: np.ndarray, box: Box | None,
              options, deadline: float) -> tuple[dict, int, int]:
    """``attempt(x, last)`` from x0, then from the restart `guesses` while it fails.

    `last` says no attempt follows. It stops at the first converged attempt, after
    ``options.restarts`` restarts or at the deadline. Returns (the best attempt (`better`),
    restarts used, total iterations); without a box (Gauss-Newton) one attempt.
    """
    restarts = 0 if box is None else options.restarts

    def last(used: int) -> bool:
        return used >= restarts or time.perf_counter() >= deadline

    best, used = attempt(x0, last(0)), 0
    total = best["iterations"]
    if box is not None:
        draw = guesses(options.seed, box.lower, box.upper)
        while best["status"] != Status.CONVERGED and not last(used):
            used += 1
            trial = attempt(next(draw), last(used))
            total += trial["iterations"]
            if better(trial, best):
                best = trial
    return best, used, total


def solve(robot: Robot, lowered: Lowered, parameters: np.ndarray, q_init: np.ndarray,
          options: GaussNewtonOptions | QPOptions, method: str) -> IKResult:
    """The reference solve of a lowered problem (see the module docstring)."""
    start = time.perf_counter()
    active = list(lowered.active)
    if isinstance(options, GaussNewtonOptions):
        q0, box = q_init.copy(), None
        lb, ub = np.full(lowered.n, -math.inf), np.full(lowered.n, math.inf)
    else:
        q0 = clip_guess(robot, q_init, options.lower, options.upper, "ik.solve")
        box = Box.of(robot, options.lower, options.upper).subset(active)
        lb, ub = box.solver_lower, box.solver_upper
    attempts = _Attempts(robot, lowered, options, q0, math.inf, lb, ub)
    # the budget is the solve's, not the one-time preparation of the problem's evaluators
    deadline = attempts.deadline = time.perf_counter() + getattr(options, "time_budget",
                                                                 math.inf)
    stages = [parameters, lowered.primary(parameters)] if lowered.polish else [parameters]
    plain_first = attempts.cm is not None and not lowered.constrained and not lowered.polish
    tries = [0]   # attempts whose plain solution was in collision

    def run(x: np.ndarray, last: bool) -> dict:
        """One attempt; clear of collisions (without constraints), the plain one first.

        Its solution stands when clear; in collision, every other time the next guess follows
        (unless this is the last attempt), else the attempt with the rows from x (as the C).
        """
        if not plain_first:
            return attempts.run(x, stages[0])
        plain = attempts.run(x, stages[0], clear=False)
        if plain["status"] != Status.CONVERGED or attempts.cm.is_clear(
                _full(q0, active, plain["x"]), attempts.min_distance):
            return plain
        if not last:
            tries[0] += 1
            if tries[0] % 2 == 1:
                return {**plain, "status": Status.IN_COLLISION}
        out = attempts.run(x, stages[0])
        return {**out, "iterations": out["iterations"] + plain["iterations"]}

    def attempt(x: np.ndarray, last: bool) -> dict:
        out = run(x, last)
        errors, gradients, iterations = list(out["errors"]), list(out["gradients"]), \
            out["iterations"]
        for p in stages[1:]:   # the secondary tasks' polish: the problem without them
            if out["status"] in _FATAL:
                break
            if box is not None:
                out["x"] = box.into_range(out["x"])
            out = attempts.run(out["x"], p)
            errors += out["errors"]
            gradients += out["gradients"]
            iterations += out["iterations"]
        if box is not None:
            out["x"] = box.into_range(out["x"])
        return attempts.verdict({**out, "errors": errors, "gradients": gradients,
                                 "iterations": iterations})

    best, used, total = restarted(attempt, q0[active], box, options, deadline)
    q = q0.copy()
    q[active] = best["x"]
    return IKResult.of(q=q, status=best["status"], iterations=total, error=best["error"],
                       errors=np.array(best["errors"]), gradients=np.array(best["gradients"]),
                       solve_time=time.perf_counter() - start, method=method, restarts=used,
                       rows=best["rows"], problem=lowered)
