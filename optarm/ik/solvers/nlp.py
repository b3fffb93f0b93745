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

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.collision import CollisionModel
from optarm.errors import SolverNotFound
from optarm.ik.kernels import symbols
from optarm.ik.limits import Box
from optarm.ik.line_search import line_search
from optarm.ik.options import ConstrainedOptions
from optarm.ik.problem import CONSTRAINT_TOLERANCE, Lowered
from optarm.ik.restarts import Attempt, clear, polished, solve_with_restarts
from optarm.ik.result import IKResult
from optarm.ik.solvers.base import Method
from optarm.ik.solvers.qp import QPOptions, python_attempts
from optarm.ik.solvers.qp_loop import qp_evaluator
from optarm.robot import built_once

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["NLP", "NLPOptions", "SOLVERS", "DEFAULT_SOLVER", "build_nlp"]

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


@dataclass(frozen=True, kw_only=True)
class NLPOptions(ConstrainedOptions):
    """Options of "nlp": those of every constrained method; `solver` is a key of `SOLVERS`."""

    method = "nlp"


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
    return _nlp(robot, lowered, solver, tol, max_iter, None if collision is None else
                collision.function)


def _nlp_key(robot, lowered, solver, tol, max_iter, distances):
    return (lowered.digest, solver, tol, max_iter,
            None if distances is None else id(distances))   # the solver holds it (below)


@built_once(key=_nlp_key)
def _nlp(robot: Robot, lowered: Lowered, solver: str, tol: float, max_iter: int,
         distances: ca.Function | None) -> ca.Function:
    s = symbols(robot, lowered)
    q_fixed = ca.SX.sym("q_fixed", robot.nq)
    nlp = {"x": s.x, "p": ca.vertcat(s.p, s.q_posture, s.weight, q_fixed), "f": s.cost,
           "g": lowered.c}
    if distances is not None:
        obstacles = ca.SX.sym("obstacles", distances.size1_in(1))
        position = {k: i for i, k in enumerate(lowered.active)}
        q = ca.vertcat(*[s.x[position[k]] if k in position else q_fixed[k]
                         for k in range(robot.nq)])
        nlp["p"] = ca.vertcat(nlp["p"], obstacles)
        nlp["g"] = ca.vertcat(nlp["g"], distances(q, obstacles))
    out = ca.nlpsol(f"ik_nlp_{lowered.digest[:16]}", solver, nlp,
                    SOLVERS[solver](tol, max_iter))
    out.distances = distances   # keyed by its id: holding it keeps the id its own
    return out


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
        """Solve the NLP from the clipped guess, then restart while it fails."""
        start = time.perf_counter()
        # The NLP's optimality tolerance is on its gradient like `tol`, but tighter: near a
        # singular configuration a gradient of 1e-6 can leave a task error above error_tol.
        cm = options.collision if options.collision is not None and options.collision.pairs \
            else None
        if problem.parts and cm is None:   # independent groups, one after the other
            return self.solve_parts(robot, problem, parameters, q_init, options)
        nlp = build_nlp(robot, problem, options.solver or DEFAULT_SOLVER, options.tol**2,
                        options.max_iter, cm)
        active = list(problem.active)
        box = Box.of(robot, options.lower, options.upper)
        lbx, ubx = box.solver_lower[active], box.solver_upper[active]
        inner = box.subset(active)
        q_fixed = np.clip(q_init, options.lower, options.upper)
        q_posture = np.zeros(problem.n)   # postures are tasks
        measure = qp_evaluator(robot, problem, True)
        search = line_search(robot, problem)
        search.bind(parameters, q_posture, 0.0)
        for name, value in (("p", parameters), ("q_posture", q_posture),
                            ("weight", 0.0), ("damping", 0.0), ("lb", lbx),
                            ("ub", ubx), ("error_damping", 0.0)):
            measure.input[name][...] = value
        obstacles = [] if cm is None else cm.parameters
        lbg, ubg = constraint_bounds(problem, parameters)
        if cm is not None:
            lbg = np.concatenate([lbg, np.full(len(cm.pairs), options.min_distance)])
            ubg = np.concatenate([ubg, np.full(len(cm.pairs), np.inf)])
        bounds = {"lbg": lbg, "ubg": ubg} if lbg.size else {}

        def judge(x):
            measure.input["x"][:] = x
            measure.evaluate()
            return float(measure.output["error"][0]), float(measure.output["projected"][0])

        def attempt_with(values: np.ndarray):
            p = np.concatenate([values, q_posture, [0.0], q_fixed, obstacles])
            return lambda guess: attempt(guess, p)

        def attempt(guess: np.ndarray, p: np.ndarray) -> Attempt:
            e0, g0 = judge(guess)
            out = nlp(x0=guess, p=p, lbx=lbx, ubx=ubx, **bounds)
            x = inner.into_range(np.array(out["x"]).ravel())
            stats = nlp.stats()
            error, gnorm = judge(x)
            final = search.evaluate(x)
            violation = float(final["violation"][0])
            q = q_fixed.copy()
            q[active] = x
            if cm is not None and not clear(cm, q, options.min_distance):
                status = "in_collision"
            elif violation > CONSTRAINT_TOLERANCE:
                status = "infeasible"
            elif error <= options.error_tol and np.isfinite(error):
                status = "converged"
            elif stats.get("success", False):
                status = "local_minimum"
            elif "Maximum_Iterations" in str(stats.get("return_status", "")):
                status = "max_iter"
            else:
                status = "solver_failed"
            return Attempt(x, error if np.isfinite(error) else np.inf, status,
                           int(stats.get("iter_count", 0)), [e0, error], [g0, gnorm],
                           violation=violation, rows=final["rows"].copy())

        # The polish (secondary tasks) is qp's Gauss-Newton: an interior-point NLP without
        # them would drift along their free directions, away from the bounds.
        deadline = np.inf if options.time_budget is None else start + options.time_budget
        polish = python_attempts(robot, problem, QPOptions.like(options), deadline, q_init)
        return solve_with_restarts(robot, problem, polished(attempt_with, problem, parameters,
                                                            polish), q_init, options,
                                   self.name, start)

    def hint(self, status: str, options: NLPOptions) -> str:
        """What to tune when a solve ends with `status`."""
        if status == "local_minimum":
            return "the target may be out of reach; check it, or lower the posture weight"
        if status == "infeasible":
            return "check that the constraints can hold together within the limits"
        return "try more max_iter, more restarts, another solver or another q_init"
