"""Constrained IK as a nonlinear program (CasADi nlpsol; IPOPT by default).

    min_x  ½‖r(x)‖² + ½w²‖x − x_p‖²   s.t.  lower ≤ x ≤ upper,  −tol ≤ c(x) ≤ tol,
                                           d(q) ≥ min_distance

over the problem's active joints x, with r the tasks' weighted, dead-zoned residual and c the
constraint rows. The distances d are those of a `CollisionModel` when one is given (hard
constraints, every pair). The NLP is built once per robot, problem digest, solver, options and
collision model (cached on the robot) with the problem's parameters, posture and obstacles as
parameters, and reused by every call.
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.collision import CollisionModel
from optarm.compile.constants import CONSTRAINT_TOLERANCE
from optarm.errors import SolverNotFound
from optarm.ik.kernels import cost_evaluator, symbols
from optarm.ik.limits import Box, clip_guess
from optarm.ik.options import NLPOptions, QPOptions
from optarm.ik.problem import Lowered
from optarm.ik.result import IKResult
from optarm.ik.solvers.base import Method
from optarm.ik.solvers.qp import SequentialQP
from optarm.ik.solvers.reference import restarted
from optarm.robot import built_once
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["NLP", "SOLVERS", "DEFAULT_SOLVER", "build_nlp"]

DEFAULT_SOLVER = "ipopt"


def _ipopt(tol: float, max_iter: int) -> dict:
    return {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.tol": tol, "ipopt.max_iter": max_iter, "ipopt.constr_viol_tol": 1e-9,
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


def build_nlp(robot: Robot, lowered: Lowered, solver: str = DEFAULT_SOLVER,
              tol: float = 1e-10, max_iter: int = 200,
              collision: CollisionModel | None = None) -> ca.Function:
    """The IK NLP of a lowered problem as a `casadi.nlpsol` (cached on the robot).

        min_x  ½‖r(x)‖² + ½w²‖x − x_p‖²   s.t.  lbx ≤ x ≤ ubx,  −tol ≤ c(x) ≤ tol,
                                               d(q(x)) ≥ min_distance

    Parameters ``p = [problem parameters, q_posture (n), weight, q_fixed (nq)]`` (and the
    obstacles' parameters with a collision model); q(x) is q_fixed with the active joints x.
    The constraints g are the constraint rows, then the distances.

    Raises:
        SolverNotFound: `solver` is not a key of `SOLVERS`.
    """
    if solver not in SOLVERS:
        raise SolverNotFound("NLP solver", solver, sorted(SOLVERS))
    return _nlp(robot, lowered, solver, tol, max_iter, collision)


def _nlp_key(robot, lowered, solver, tol, max_iter, collision):
    return (lowered.digest, solver, tol, max_iter,
            None if collision is None else collision.digest)


@built_once(key=_nlp_key)
def _nlp(robot: Robot, lowered: Lowered, solver: str, tol: float, max_iter: int,
         collision: CollisionModel | None) -> ca.Function:
    s = symbols(robot, lowered)
    q_fixed = ca.SX.sym("q_fixed", robot.nq)
    nlp = {"x": s.x, "p": ca.vertcat(s.p, s.q_posture, s.weight, q_fixed), "f": s.cost,
           "g": lowered.c}
    if collision is not None:
        distances = collision.function
        obstacles = ca.SX.sym("obstacles", distances.size1_in(1))
        position = {k: i for i, k in enumerate(lowered.active)}
        q = ca.vertcat(*[s.x[position[k]] if k in position else q_fixed[k]
                         for k in range(robot.nq)])
        nlp["p"] = ca.vertcat(nlp["p"], obstacles)
        nlp["g"] = ca.vertcat(nlp["g"], distances(q, obstacles))
    return ca.nlpsol(f"ik_nlp_{lowered.digest[:16]}", solver, nlp,
                     SOLVERS[solver](tol, max_iter))


def constraint_bounds(lowered: Lowered, parameters: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(−tol, tol) of the constraint rows, from the tolerances in a parameter vector."""
    tolerances = [lowered.layout.get(parameters, f.name).ravel()
                  for f in lowered.layout.fields
                  if f.role == "tolerance" and lowered.items[f.item].hard]
    t = np.concatenate(tolerances) if tolerances else np.zeros(0)
    return -t, t


class NLP(Method):
    """Constrained IK by an NLP solver, with restarts."""

    name = "nlp"
    options_type = NLPOptions

    def solve(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
              q_init: np.ndarray, options: NLPOptions) -> IKResult:
        """Solve the NLP from the clipped guess, then restart while it fails.

        With secondary tasks, each attempt's second stage (the problem without them, from
        where the NLP stopped) is "qp"'s: an interior-point NLP without them would drift along
        their free directions, away from the bounds.
        """
        start = time.perf_counter()
        cm = options.collision if options.collision is not None and options.collision.pairs \
            else None
        if problem.parts and cm is None:   # independent groups, one after the other
            return self.solve_parts(robot, problem, parameters, q_init, options)
        # The NLP's optimality tolerance is on its gradient like `tol`, but tighter: near a
        # singular configuration a gradient of 1e-6 can leave a task error above error_tol.
        nlp = build_nlp(robot, problem, options.solver or DEFAULT_SOLVER, options.tol**2,
                        options.max_iter, cm)
        active = list(problem.active)
        box = Box.of(robot, options.lower, options.upper)
        lbx, ubx = box.solver_lower[active], box.solver_upper[active]
        inner = box.subset(active)
        q0 = clip_guess(robot, q_init, options.lower, options.upper, "ik.solve")
        measure = cost_evaluator(robot, problem)
        measure.input["p"][:] = parameters
        lbg, ubg = constraint_bounds(problem, parameters)
        if cm is not None:
            lbg = np.concatenate([lbg, np.full(len(cm.pairs), options.min_distance)])
            ubg = np.concatenate([ubg, np.full(len(cm.pairs), np.inf)])
        bounds = {"lbg": lbg, "ubg": ubg} if lbg.size else {}
        ready = time.perf_counter()   # (the budget is the solve's, not the preparation's)
        p = np.concatenate([parameters, np.zeros(problem.n), [0.0], q0,
                            [] if cm is None else cm.parameters])
        polish = None if not problem.polish else SequentialQP().prepare(
            robot, problem, dataclasses.replace(QPOptions.like(options), restarts=0))

        def attempt(x0: np.ndarray, last: bool) -> dict:
            measure.input["x"][:] = x0
            measure.evaluate()
            e0 = float(measure.output["error"][0])
            try:
                out = nlp(x0=x0, p=p, lbx=lbx, ubx=ubx, **bounds)
            except RuntimeError:   # (fatrop refuses more equality rows than the joints move)
                out = None
            raised = out is None
            x = x0.copy() if raised else inner.into_range(np.array(out["x"]).ravel())
            stats = {} if raised else nlp.stats()
            iterations = int(stats.get("iter_count", 0))
            if polish is not None and not raised:   # the second stage: without the secondaries
                q = q0.copy()
                q[active] = x
                second = polish.solve(problem.primary(parameters), q)
                x, iterations = second.q[active], iterations + second.iterations
            measure.input["x"][:] = x
            measure.evaluate()
            error, violation = (float(measure.output[k][0]) for k in ("error", "violation"))
            q = q0.copy()
            q[active] = x
            if raised:   # (the solver's own refusal: a failure of the solver, as IK_STATUSES says)
                status = Status.SOLVER_FAILED
            elif cm is not None and not cm.is_clear(q, options.min_distance):
                status = Status.IN_COLLISION
            elif violation > CONSTRAINT_TOLERANCE:
                status = Status.INFEASIBLE
            elif error <= options.error_tol and np.isfinite(error):
                status = Status.CONVERGED
            elif stats.get("success", False):
                status = Status.LOCAL_MINIMUM
            elif stats.get("return_status") in _MAX_ITER:
                status = Status.MAX_ITER
            else:
                status = Status.SOLVER_FAILED
            return {"x": x, "status": status, "iterations": iterations,
                    "error": error if np.isfinite(error) else np.inf,
                    "excess": violation if violation > CONSTRAINT_TOLERANCE else 0.0,
                    "errors": [e0, error], "gradients": [np.nan, np.nan],
                    "rows": measure.output["rows"].copy()}

        best, used, total = restarted(attempt, q0[active], inner, options,
                                      ready + options.time_budget)
        q = q0.copy()
        q[active] = best["x"]
        return IKResult.of(q=q, status=best["status"], iterations=total, error=best["error"],
                           errors=np.array(best["errors"]), gradients=np.array(best["gradients"]),
                           solve_time=time.perf_counter() - start, method=self.name,
                           restarts=used, rows=best["rows"], problem=problem)

    def hint(self, status: Status, options: NLPOptions) -> str:
        """What to tune when a solve ends with `status`."""
        if status in (Status.LOCAL_MINIMUM, Status.INFEASIBLE):
            return super().hint(status, options)
        return "try more max_iter, more restarts, another solver or another q_init"


_MAX_ITER = ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded")
"""IPOPT's return statuses of a solve out of iterations (or time)."""
