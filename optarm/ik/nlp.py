"""Joint-limit-constrained IK as a nonlinear program (CasADi nlpsol; IPOPT by default).

    min_q  ½‖e(q)‖² + ½w²‖q − q_p‖²   s.t.  lower ≤ q ≤ upper

The NLP is built once per robot, task kind, solver and options (cached on the robot) with the
target and posture as parameters, and reused by every call.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from optarm.errors import SolverNotFound
from optarm.ik import gauss_newton
from optarm.ik.limits import Attempt, Box, resolve_limits, solve_with_restarts
from optarm.ik.result import IKResult
from optarm.ik.tasks import Task

__all__ = ["SOLVERS", "build_nlp", "solve"]


def _ipopt(tol: float, max_iter: int) -> dict:
    return {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.tol": tol, "ipopt.max_iter": max_iter,
            # keep the iterates, and so the result, exactly within the bounds
            "ipopt.bound_relax_factor": 0.0, "ipopt.honor_original_bounds": "yes",
            "ipopt.mu_strategy": "adaptive"}


def _sqpmethod(tol: float, max_iter: int) -> dict:
    return {"print_time": False, "print_header": False, "print_iteration": False,
            "print_status": False, "max_iter": max_iter, "tol_du": tol, "tol_pr": tol,
            "error_on_fail": False, "qpsol": "qrqp",
            # the exact Hessian of ½‖e‖² is indefinite away from a solution: reflect its negative
            # eigenvalues (clipping or regularising them stalls on the UR5)
            "convexify_strategy": "eigen-reflect",
            "qpsol_options": {"print_iter": False, "print_header": False,
                              "error_on_fail": False}}


def _fatrop(tol: float, max_iter: int) -> dict:
    return {"print_time": False, "structure_detection": "none", "fatrop.print_level": 0,
            "fatrop.tol": tol, "fatrop.max_iter": max_iter, "error_on_fail": False}


SOLVERS = {"ipopt": _ipopt, "sqpmethod": _sqpmethod, "fatrop": _fatrop}
"""nlpsol plugins that work here, with the options that keep them silent."""


def build_nlp(robot, task: Task, solver: str = "ipopt", tol: float = 1e-10,
              max_iter: int = 200) -> ca.Function:
    """The IK NLP as a `casadi.nlpsol` (cached on the robot).

    Parameters ``p = [target, q_posture, weight]``; decision variable q.
    """
    if solver not in SOLVERS:
        raise SolverNotFound("NLP solver", solver, sorted(SOLVERS))

    def build():
        q, target, q_posture, weight, _, _, _, cost = gauss_newton._expressions(robot, task)
        nlp = {"x": q, "p": ca.vertcat(target, q_posture, weight), "f": cost}
        return ca.nlpsol(f"ik_nlp_{task.kind}", solver, nlp, SOLVERS[solver](tol, max_iter))
    return robot.cached(("ik_nlp", gauss_newton._name(robot, task), solver, tol, max_iter),
                        build)


def solve(robot, task: Task, q_init: np.ndarray, *, limits, solver: str | None,
          line_search: bool, damping: float, tol: float, max_iter: int, beta: float,
          q_posture: np.ndarray, weight: float, error_tol: float, restarts: int,
          time_budget: float | None, seed: int) -> IKResult:
    """Constrained IK by an NLP solver, with restarts (inputs validated by `ik.solve`)."""
    start = time.perf_counter()
    solver = solver or "ipopt"
    lower, upper = resolve_limits(robot, limits, "ik.solve")
    # The NLP's optimality tolerance is on its gradient Jᵀe like `tol`, but tighter: near a
    # singular configuration a gradient of 1e-6 can leave a task error above error_tol.
    nlp = build_nlp(robot, task, solver, tol**2, max_iter)
    s = gauss_newton.stepper(robot, task)
    s.bind(task, q_posture, weight, damping, tol)
    p = np.concatenate([task.parameters(), q_posture, [weight]])
    box = Box.of(robot, lower, upper)
    lbx, ubx = box.solver_lower, box.solver_upper

    def measure(q):
        s.step.inputs[0][:] = q
        s.step.evaluate()
        gradient = s.step.outputs[1]
        projected = q - np.clip(q - gradient, lbx, ubx)
        return float(s.step.outputs[0][0]), float(np.linalg.norm(projected))

    def attempt(guess: np.ndarray) -> Attempt:
        e0, g0 = measure(guess)
        out = nlp(x0=guess, p=p, lbx=lbx, ubx=ubx)
        q = box.into_range(np.array(out["x"]).ravel())
        stats = nlp.stats()
        error, gnorm = measure(q)
        if error <= error_tol and np.isfinite(error):
            status = "converged"
        elif stats.get("success", False):
            status = "local_minimum"
        elif "Maximum_Iterations" in str(stats.get("return_status", "")):
            status = "max_iter"
        else:
            status = "solver_failed"
        return Attempt(q, error if np.isfinite(error) else np.inf, status,
                       int(stats.get("iter_count", 0)), [e0, error], [g0, gnorm])

    return solve_with_restarts(robot, attempt, q_init, lower, upper, restarts, time_budget,
                               seed, "nlp", start)
