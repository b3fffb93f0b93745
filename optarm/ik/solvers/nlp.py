"""Joint-limit-constrained IK as a nonlinear program (CasADi nlpsol; IPOPT by default).

    min_q  ½‖e(q)‖² + ½w²‖q − q_p‖²   s.t.  lower ≤ q ≤ upper,  d(q) ≥ min_distance

The distances d are those of a `CollisionModel` when one is given (hard constraints, every
pair). The NLP is built once per robot, task kind, solver, options and collision model (cached
on the robot) with the target, posture and obstacles as parameters, and reused by every call.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.collision import CollisionModel
from optarm.compile import Evaluator, fast_evaluator
from optarm.errors import SolverNotFound
from optarm.ik.limits import Box
from optarm.ik.options import ConstrainedOptions
from optarm.ik.problem import expressions, function_name, step_function
from optarm.ik.restarts import Attempt, clear, solve_with_restarts
from optarm.ik.result import IKResult
from optarm.ik.solvers.base import Method
from optarm.ik.tasks import Task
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


def build_nlp(robot: Robot, task: Task, solver: str = DEFAULT_SOLVER, tol: float = 1e-10,
              max_iter: int = 200, collision: CollisionModel | None = None) -> ca.Function:
    """The IK NLP as a `casadi.nlpsol` (cached on the robot).

    Parameters ``p = [target, q_posture, weight]`` (and the obstacles' parameters with a
    collision model, whose distances are the constraints g); decision variable q.

    Raises:
        SolverNotFound: `solver` is not a key of `SOLVERS`.
    """
    if solver not in SOLVERS:
        raise SolverNotFound("NLP solver", solver, sorted(SOLVERS))
    return _nlp(robot, task, solver, tol, max_iter, None if collision is None else
                collision.function)


def _nlp_key(robot, task, solver, tol, max_iter, distances):
    return (function_name(robot, task), solver, tol, max_iter,
            None if distances is None else id(distances))   # the cache keeps it alive


@built_once(key=_nlp_key)
def _nlp(robot: Robot, task: Task, solver: str, tol: float, max_iter: int,
         distances: ca.Function | None) -> ca.Function:
    x = expressions(robot, task)
    nlp = {"x": x.q, "p": ca.vertcat(*x.parameters), "f": x.cost}
    if distances is not None:
        obstacles = ca.SX.sym("obstacles", distances.size1_in(1))
        nlp["p"] = ca.vertcat(nlp["p"], obstacles)
        nlp["g"] = distances(x.q, obstacles)
    return ca.nlpsol(f"ik_nlp_{task.kind}", solver, nlp, SOLVERS[solver](tol, max_iter))


@built_once(key=function_name)
def _measure(robot: Robot, task: Task) -> Evaluator:
    """The error and gradient of the Gauss-Newton model, to judge an NLP's answer."""
    return fast_evaluator(step_function(robot, task))


class NLP(Method):
    """Constrained IK by an NLP solver, with restarts."""

    name = "nlp"
    options_type = NLPOptions

    def solve(self, robot: Robot, task: Task, q_init: np.ndarray,
              options: NLPOptions) -> IKResult:
        """Solve the NLP from the clipped guess, then restart while it fails."""
        start = time.perf_counter()
        # The NLP's optimality tolerance is on its gradient Jᵀe like `tol`, but tighter: near
        # a singular configuration a gradient of 1e-6 can leave a task error above error_tol.
        cm = options.collision
        nlp = build_nlp(robot, task, options.solver or DEFAULT_SOLVER, options.tol**2,
                        options.max_iter, cm)
        measure = _measure(robot, task)
        for i, value in enumerate((task.parameters(), options.q_posture, options.weight, 0.0)):
            measure.inputs[1 + i][...] = value
        p = np.concatenate([task.parameters(), options.q_posture, [options.weight],
                            [] if cm is None else cm.parameters])
        bounds = {} if cm is None else {"lbg": options.min_distance, "ubg": np.inf}
        box = Box.of(robot, options.lower, options.upper)
        lbx, ubx = box.solver_lower, box.solver_upper

        def judge(q):
            measure.inputs[0][:] = q
            measure.evaluate()
            projected = q - np.clip(q - measure.outputs[1], lbx, ubx)
            return float(measure.outputs[0][0]), float(np.linalg.norm(projected))

        def attempt(guess: np.ndarray) -> Attempt:
            e0, g0 = judge(guess)
            out = nlp(x0=guess, p=p, lbx=lbx, ubx=ubx, **bounds)
            q = box.into_range(np.array(out["x"]).ravel())
            stats = nlp.stats()
            error, gnorm = judge(q)
            if cm is not None and not clear(cm, q, options.min_distance):
                status = "in_collision"
            elif error <= options.error_tol and np.isfinite(error):
                status = "converged"
            elif stats.get("success", False):
                status = "local_minimum"
            elif "Maximum_Iterations" in str(stats.get("return_status", "")):
                status = "max_iter"
            else:
                status = "solver_failed"
            return Attempt(q, error if np.isfinite(error) else np.inf, status,
                           int(stats.get("iter_count", 0)), [e0, error], [g0, gnorm])

        return solve_with_restarts(robot, attempt, q_init, options, self.name, start)

    def hint(self, status: str, options: NLPOptions) -> str:
        """What to tune when a solve ends with `status`."""
        if status == "local_minimum":
            return "the target may be out of reach; check it, or lower the posture weight"
        return "try more max_iter, more restarts, another solver or another q_init"
