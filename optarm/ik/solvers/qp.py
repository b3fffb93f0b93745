"""IK by sequential quadratic programming, within the limits and constraints, clear of collisions.

Each iteration solves the Gauss-Newton model of the problem's cost,

    min_Δx ½ΔxᵀHΔx + gᵀΔx   s.t.  lower − x ≤ Δx ≤ upper − x   (and the problem's rows),

H = J_rᵀJ_r + (w² + λ + μ‖ē‖²)I, g = J_rᵀr from `optarm.ik.kernels.eval_function`, over the
problem's active joints x. Without rows, optarm's box-QP solver (`solver="box"`, the default,
`optarm.ik.boxqp`) or a qpsolvers backend solves it, with an optional backtracking line
search, and the iteration stops on the first-order optimality of the bounded problem (the
projected gradient ‖x − clip(x − g, lower, upper)‖ < tol). With constraint rows (the
linearised tolerance bands) or collision rows, optarm's dual active-set QP (in C) or a
qpsolvers backend solves it, and the iteration stops when the step is shorter than tol with
every constraint within `CONSTRAINT_TOLERANCE` (`qp_rows`). With the box solver and a C
compiler the whole solve is one call of C (`native`); otherwise it iterates in Python.
"""

from __future__ import annotations

import ctypes
import dataclasses
import time
import warnings
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from optarm.collision import CollisionModel
from optarm.errors import InputError, SolverNotFound
from optarm.ik.limits import Box, clip_guess
from optarm.ik.options import ConstrainedOptions
from optarm.ik.problem import Lowered
from optarm.ik.restarts import Attempt, clear, polished, solve_with_restarts
from optarm.ik.result import BatchResult, IKResult, IKWarning
from optarm.ik.solvers import native
from optarm.ik.solvers.base import Method
from optarm.ik.solvers.qp_loop import BOX, PythonLoop, available_solvers
from optarm.ik.solvers.qp_rows import RowsLoop

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["SequentialQP", "QPOptions", "available_solvers", "c_solver", "BOX", "DEFAULT_SOLVER",
           "QP_MAX_ITER", "QP_RESTARTS", "C_DEFAULTS", "from_outcome", "batch_from_c",
           "Prepared"]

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

    @classmethod
    def like(cls, options: ConstrainedOptions) -> QPOptions:
        """These options with another constrained method's common fields (the box solver)."""
        common = {f.name: getattr(options, f.name) for f in dataclasses.fields(
            ConstrainedOptions)}
        return cls(**{**common, "solver": None})


def python_attempts(robot: Robot, problem: Lowered, options: QPOptions, deadline: float,
                    q_init: np.ndarray):
    """``attempt_with(parameters)`` of the Python loops (`restarts.polished`).

    With rows (constraints, a collision model), `RowsLoop`; else `PythonLoop` (the box
    solver's stands in for the C solver: no compiler, or it is compiled in the background).
    Clear of collisions without constraints (nor secondary tasks), each attempt is first the
    plain one: its solution stands when it is clear and a failure to converge ends the
    attempt; of its solutions in collision, the first, third, ... end the attempt too (the
    next guess) unless no attempt follows, the others make the attempt with the collision rows
    run from the same guess (as in C).
    """
    solver = options.solver or DEFAULT_SOLVER
    box = Box.of(robot, options.lower, options.upper)
    cm = options.collision if options.collision is not None and options.collision.pairs \
        else None
    q_fixed = np.clip(q_init, options.lower, options.upper)

    def plain(p: np.ndarray):
        return PythonLoop(robot, problem, p, options, box, solver, deadline,
                          compiled=solver != BOX).attempt

    def rows(p: np.ndarray):
        return RowsLoop(robot, problem, p, options, box, solver, deadline, q_fixed).attempt

    if cm is None:
        return rows if problem.constrained else plain
    if problem.constrained or problem.polish:
        return rows
    attempts = tries = 0   # attempts so far; plain solutions in collision so far

    def plain_first(p: np.ndarray):
        def attempt(guess: np.ndarray) -> Attempt:
            nonlocal attempts, tries
            last = attempts >= options.restarts or time.perf_counter() >= deadline
            attempts += 1
            first = plain(p)(guess)
            if first.status != "converged" or clear(cm, problem.full(first.q, q_fixed),
                                                    options.min_distance):
                return first
            if not last:
                skip = tries % 2 == 0   # every other time the next guess, not the rows
                tries += 1
                if skip:
                    first.status = "in_collision"
                    return first
            out = rows(p)(guess)
            out.iterations += first.iterations
            return out
        return attempt
    return plain_first


C_DEFAULTS = tuple(sorted(native.option_defaults(QPOptions).items()))
"""The defaults of the C options (``<prefix>_ik_default_options``): "qp"'s."""


def c_solver(robot: Robot, lowered: Lowered, wait: bool = True,
             collision: CollisionModel | None = None) -> native.NativeSolver | None:
    """The compiled whole-solve C solver of a lowered problem, with "qp"'s defaults.

    With ``wait=False``: None while it is compiled in the background (a large robot) or if
    that build failed; the solve then runs the Python path. With a collision model: the
    solver that also solves clear of its collisions.
    """
    return native.native_solver(robot, lowered, C_DEFAULTS, wait, collision)


def batch_from_c(c: native.NativeSolver, lowered: Lowered, parameters: np.ndarray,
                 q_inits: np.ndarray, options: ctypes.Structure, seeds: np.ndarray | None,
                 method_code: int, workers: int, method: str) -> BatchResult:
    """Solve every parameter row with the C solver `c`, across `workers` threads."""
    start = time.perf_counter()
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


def from_outcome(out: tuple, method: str, start: float, lowered: Lowered) -> IKResult:
    """The `IKResult` of a C solve (`NativeSolver.solve`'s tuple) started at `start`."""
    status, q, iterations, restarts, error, _, errors, gradients, rows = out
    if status in ("bad_input", "bad_options"):
        raise InputError(f"ik.solve ({method}): the C solver refused the inputs ({status}); "
                         "check the limits (finite lower < +inf, upper > -inf) and the guess.")
    return IKResult.of(q, status, iterations, error, errors, gradients,
                       time.perf_counter() - start, method, restarts, rows, lowered)


class Prepared:
    """What every C solve of one problem with one options object reuses.

    Attributes:
        solver: the `NativeSolver`; options: its C options; lower, upper: the limits as
            lists (the guess's check); obstacles: () or the collision model's parameters and
            the clearance (`NativeSolver.solve`'s last arguments).
    """

    def __init__(self, solver: native.NativeSolver, options: QPOptions,
                 collision: CollisionModel | None):
        self.solver, self.source = solver, options
        self.options = solver.options(options, options.lower, options.upper, options.restarts,
                                      options.time_budget, options.seed)
        self.lower, self.upper = options.lower.tolist(), options.upper.tolist()
        self.obstacles = () if collision is None else (collision.parameters,
                                                       options.min_distance)

    def inside(self, q: np.ndarray) -> bool:
        """Whether q is within the limits (then no clipping warning is due)."""
        return all(lo <= x <= hi for lo, x, hi in zip(self.lower, q.tolist(), self.upper,
                                                       strict=True))


class SequentialQP(Method):
    """Constrained IK by sequential QP within the joint limits, with restarts.

    With `solver="box"` (the default) and a C compiler, the whole solve — iterations, QPs,
    line search, restarts, time budget — is one call of compiled C (`native`); otherwise the
    iteration runs in Python around compiled pieces, with a qpsolvers backend when named.
    """

    name = "qp"
    options_type = QPOptions

    def __init__(self) -> None:
        self._prepared: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        """problem -> the `Prepared` C solve of its last options (one per problem)."""

    def solve(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
              q_init: np.ndarray, options: QPOptions) -> IKResult:
        """Iterate from the clipped guess, then restart while it fails."""
        start = time.perf_counter()
        prepared = self._prepared.get(problem)
        if prepared is not None and prepared.source is options and (
                not prepared.obstacles   # (or the same obstacles: they may be replaced)
                or prepared.obstacles[0] is options.collision.parameters):   # the short way
            if not prepared.inside(q_init):
                clip_guess(robot, q_init, options.lower, options.upper, "ik.solve")
            out = prepared.solver.solve(parameters, q_init, prepared.options, native.SQP,
                                        *prepared.obstacles)
            return from_outcome(out, self.name, start, problem)
        solver = options.solver or DEFAULT_SOLVER
        if solver != BOX and solver not in available_solvers():
            raise SolverNotFound("QP solver", solver, available_solvers())
        cm = options.collision if options.collision is not None and options.collision.pairs \
            else None   # a model without pairs constrains nothing
        c = c_solver(robot, problem, wait=False, collision=cm) if (
            solver == BOX and native.available_for(robot)) else None
        if c is not None:   # the whole solve in C (clear of the collisions with a model)
            clip_guess(robot, q_init, options.lower, options.upper, "ik.solve")
            prepared = self._prepared[problem] = Prepared(c, options, cm)
            out = c.solve(parameters, q_init, prepared.options, native.SQP, *prepared.obstacles)
            return from_outcome(out, self.name, start, problem)
        if problem.parts and cm is None:   # independent groups, one after the other
            return self.solve_parts(robot, problem, parameters, q_init, options)
        deadline = np.inf if options.time_budget is None else start + options.time_budget
        attempt_with = python_attempts(robot, problem, options, deadline, q_init)
        return solve_with_restarts(robot, problem, polished(attempt_with, problem, parameters),
                                   q_init, options, self.name, start)

    def solve_batch(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
                    q_inits: np.ndarray, options: QPOptions, seeds: np.ndarray | None,
                    workers: int) -> BatchResult:
        """All problems in C across threads when the solve runs in C, else one after the other."""
        c = c_solver(robot, problem, wait=False) if (
            (options.solver or DEFAULT_SOLVER) == BOX and native.available_for(robot)
            and options.collision is None) else None
        if c is None:
            return super().solve_batch(robot, problem, parameters, q_inits, options, seeds,
                                       workers)
        outside = ((q_inits < options.lower) | (q_inits > options.upper)).any(axis=1)
        if outside.any():
            warnings.warn(IKWarning(
                f"ik.solve_batch: {int(outside.sum())} of {len(q_inits)} initial guesses are "
                "outside the limits; they were clipped into them."), stacklevel=3)
        return batch_from_c(c, problem, parameters, q_inits, c.options(
            options, options.lower, options.upper, options.restarts, options.time_budget,
            options.seed), seeds, native.SQP, workers, self.name)
