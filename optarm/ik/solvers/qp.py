"""Joint-limit-constrained IK by sequential quadratic programming.

Each iteration solves the Gauss-Newton model within the box of the limits,

    min_Δq ½‖J̄Δq + ē‖² + ½λ‖Δq‖²   s.t.  lower − q ≤ Δq ≤ upper − q,

by optarm's box-QP solver (`solver="box"`, the default, `optarm.ik.boxqp`) or a qpsolvers
backend, with an optional backtracking line search, and stops on the first-order optimality of
the bounded problem: the projected gradient ‖q − clip(q − J̄ᵀē, lower, upper)‖ < tol. The QP
data (H = J̄ᵀJ̄ + (w² + λ + μ‖ē‖²)I, J̄ᵀē) come from one CasADi function built once per robot and
task kind (`optarm.ik.problem.qp_function`). With the box solver and a C compiler the whole
solve is one call of C (`native`); otherwise it iterates in Python (`qp_loop`).
"""

from __future__ import annotations

import ctypes
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_vector
from optarm.collision import CollisionModel
from optarm.compile import GeneratedSource, SourceExport, register_source_export
from optarm.errors import InputError, SolverNotFound
from optarm.ik.limits import Box, clip_guess
from optarm.ik.options import ConstrainedOptions
from optarm.ik.restarts import solve_with_restarts
from optarm.ik.result import BatchResult, IKResult, IKWarning
from optarm.ik.solvers import native
from optarm.ik.solvers.base import Method
from optarm.ik.solvers.qp_collision import CollisionLoop
from optarm.ik.solvers.qp_loop import BOX, PythonLoop, available_solvers
from optarm.ik.tasks import Task

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["SequentialQP", "QPOptions", "available_solvers", "c_solver", "BOX", "DEFAULT_SOLVER",
           "QP_MAX_ITER", "QP_RESTARTS"]

DEFAULT_SOLVER = BOX

QP_MAX_ITER = 20
"""Default iterations of one "qp" attempt: a solve that needs more is better restarted."""

QP_RESTARTS = 20
"""Default restarts of "qp" (each cheap; `time_budget` bounds them in time)."""

@dataclass(frozen=True, kw_only=True)
class QPOptions(ConstrainedOptions):
    """Options of "qp": those of every constrained method, and the Gauss-Newton model's.

    Its defaults (tuned on the TRAC-IK protocol, see the README) differ from the other
    methods': `QP_MAX_ITER` iterations per attempt and `QP_RESTARTS` restarts.

    Attributes:
        line_search: backtracking line search on ½‖ē‖² along each QP step.
        damping: λ >= 0 added to the Gauss-Newton Hessian.
        error_damping: μ >= 0: μ‖ē‖² more damping, large far from a solution and vanishing at
            one (Sugihara's Levenberg-Marquardt rule); fewer iterations from far guesses.
        beta: line-search reduction factor in (0, 1).
    """

    max_iter: int = QP_MAX_ITER
    restarts: int = QP_RESTARTS
    line_search: bool = False
    damping: float = 1e-8
    error_damping: float = 0.01
    beta: float = 0.5

    method = "qp"


_C_DEFAULTS = tuple(sorted(native.option_defaults(QPOptions).items()))


def c_solver(robot: Robot, task: Task, wait: bool = True,
             collision: CollisionModel | None = None) -> native.NativeSolver | None:
    """The compiled whole-solve C solver of a task kind and frame, with "qp"'s defaults.

    With ``wait=False``: None while it is compiled in the background (a large robot) or if
    that build failed; the solve then runs the Python path. With a collision model: the
    solver that also solves clear of its collisions.
    """
    return native.native_solver(robot, task, _C_DEFAULTS, wait, collision)


def batch_from_c(c: native.NativeSolver, tasks: list[Task], q_inits: np.ndarray,
                 options: ctypes.Structure, seeds: np.ndarray | None, method_code: int,
                 workers: int, method: str) -> BatchResult:
    """Solve every task with the C solver `c`, across `workers` threads."""
    start = time.perf_counter()
    parameters = np.array([t.parameters() for t in tasks]).reshape(len(tasks), -1)
    codes, q, iterations, restarts, error, solve_time = c.batch(
        parameters, q_inits, options, method_code, workers, seeds)
    status = np.array([native.C_STATUSES[int(k)] for k in codes])
    if np.isin(status, ("bad_input", "bad_options")).any():
        raise InputError(f"ik.solve_batch ({method}): the C solver refused the inputs of "
                         f"{int(np.isin(status, ('bad_input', 'bad_options')).sum())} tasks; "
                         "check the limits and the guesses.")
    return BatchResult(q=q, converged=status == "converged", status=status,
                       iterations=iterations, error=error, solve_time=solve_time,
                       restarts=restarts, method=method, wall_time=time.perf_counter() - start)


def from_outcome(out: tuple, method: str, start: float) -> IKResult:
    """The `IKResult` of a C solve (`NativeSolver.solve`'s tuple) started at `start`."""
    status, q, iterations, restarts, error, _, errors, gradients = out
    if status in ("bad_input", "bad_options"):
        raise InputError(f"ik.solve ({method}): the C solver refused the inputs ({status}); "
                         "check the limits (finite lower < +inf, upper > -inf) and the guess.")
    return IKResult(q=q, converged=status == "converged", status=status, iterations=iterations,
                    error=error, errors=errors, gradients=gradients,
                    solve_time=time.perf_counter() - start, method=method, restarts=restarts)


class SequentialQP(Method):
    """Constrained IK by sequential QP within the joint limits, with restarts.

    With `solver="box"` (the default) and a C compiler, the whole solve — iterations, box QPs,
    line search, restarts, time budget — is one call of compiled C (`native`); otherwise the
    iteration runs in Python around compiled pieces, with a qpsolvers backend when named.
    """

    name = "qp"
    options_type = QPOptions

    def solve(self, robot: Robot, task: Task, q_init: np.ndarray,
              options: QPOptions) -> IKResult:
        """Iterate from the clipped guess, then restart while it fails."""
        start = time.perf_counter()
        solver = options.solver or DEFAULT_SOLVER
        if solver != BOX and solver not in available_solvers():
            raise SolverNotFound("QP solver", solver, available_solvers())
        cm = options.collision if options.collision is not None and options.collision.pairs \
            else None   # a model without pairs constrains nothing
        c = c_solver(robot, task, wait=False, collision=cm) if (
            solver == BOX and native.available_for(robot)) else None
        if c is not None:   # the whole solve in C (clear of the collisions with a model)
            clip_guess(robot, q_init, options.lower, options.upper, "ik.solve")
            clear = () if cm is None else (cm.parameters, options.min_distance)
            out = c.solve(task.parameters(), q_init, c.options(
                options, options.lower, options.upper, options.restarts, options.time_budget,
                options.seed), native.SQP, *clear)
            return from_outcome(out, self.name, start)
        box = Box.of(robot, options.lower, options.upper)
        deadline = np.inf if options.time_budget is None else start + options.time_budget
        if cm is not None:   # collision rows in Python, with a qpsolvers backend
            run = CollisionLoop(robot, task, options, box, solver, deadline)
        else:   # the box solver's Python path stands in for the C solver (no compiler, or
            # it is compiled in the background): it is not worth compiling itself
            run = PythonLoop(robot, task, options, box, solver, deadline,
                             compiled=solver != BOX)
        return solve_with_restarts(robot, run.attempt, q_init, options, self.name, start)

    def solve_batch(self, robot: Robot, tasks: list[Task], q_inits: np.ndarray,
                    options: QPOptions, seeds: np.ndarray | None,
                    workers: int) -> BatchResult:
        """All tasks in C across threads when the solve runs in C, else one after the other."""
        c = c_solver(robot, tasks[0], wait=False) if (
            (options.solver or DEFAULT_SOLVER) == BOX and native.available_for(robot)
            and options.collision is None) else None
        if c is None:
            return super().solve_batch(robot, tasks, q_inits, options, seeds, workers)
        outside = ((q_inits < options.lower) | (q_inits > options.upper)).any(axis=1)
        if outside.any():
            warnings.warn(IKWarning(
                f"ik.solve_batch: {int(outside.sum())} of {len(q_inits)} initial guesses are "
                "outside the limits; they were clipped into them."), stacklevel=3)
        return batch_from_c(c, tasks, q_inits, c.options(
            options, options.lower, options.upper, options.restarts, options.time_budget,
            options.seed), seeds, native.SQP, workers, self.name)


def _generate_solvers(robot: Robot, prefix: str, kinds: list[str],
                      collision: CollisionModel | None = None) -> GeneratedSource:
    functions: list[ca.Function] = []
    for kind in kinds:
        for f in native.kernels(robot, native.EXPORTED_TASKS[kind], prefix, kind, collision):
            if f.name() not in {g.name() for g in functions}:
                functions.append(f)
    defaults = dict(_C_DEFAULTS)
    source, header = native.c_source(robot, kinds, prefix, functions, defaults, collision)
    return GeneratedSource(functions, source, header,
                           native.readme(robot, prefix, kinds, defaults, collision))


def _bind_solver(robot: Robot, library: Path, prefix: str, kind: str,
                 collision: CollisionModel | None = None) -> Callable[..., IKResult]:
    solver = native.NativeSolver(robot, native.EXPORTED_TASKS[kind], library, prefix, kind)
    where = f"CompiledLibrary.ik_{kind}"

    def solve(target: ArrayLike, q_init: ArrayLike, obstacles: ArrayLike | None = None,
              min_distance: float | None = None, **options: object) -> IKResult:
        start = time.perf_counter()
        task = type(native.EXPORTED_TASKS[kind])(target)
        q0 = as_vector("q_init", q_init, robot.nq, where)
        o = QPOptions.from_keywords(robot, where,
                                    **{k: v for k, v in options.items() if v is not None})
        clear: tuple = ()
        if collision is not None:   # the library's collision model; obstacles an input
            params = collision.parameters if obstacles is None else as_vector(
                "obstacles", obstacles, len(collision.parameters), where)
            clear = (params, as_float("min_distance", 0.0 if min_distance is None
                                      else min_distance, where, 0.0))
        elif obstacles is not None or min_distance is not None:
            raise InputError(f"{where}: this library was generated without a collision model; "
                             "pass collision= to codegen.compile to take obstacles.")
        out = solver.solve(task.parameters(), q0, solver.options(
            o, o.lower, o.upper, o.restarts, o.time_budget, o.seed), native.SQP, *clear)
        return from_outcome(out, "qp", start)
    return solve


for _kind in native.EXPORTED_TASKS:
    register_source_export(f"ik_{_kind}", SourceExport("ik", _kind, _generate_solvers,
                                                       _bind_solver))
