"""A problem solved by its compiled program: `CompiledSolve`, and the results it makes.

What a held `ik.Solver` (and every `ik.solve` of one structure and options) reuses for "qp"
and "gauss-newton": the compiled program of `native`, its C options struct filled once, its
call bound once; the outcome of a call becomes the `IKResult` by name.
"""

from __future__ import annotations

import time
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from optarm.collision import CollisionModel
from optarm.errors import InputError, caller_level
from optarm.ik.limits import clip_guess
from optarm.ik.options import c_options
from optarm.ik.problem import Lowered
from optarm.ik.result import IK_STATUSES, BatchResult, IKResult, IKWarning
from optarm.ik.solvers.base import Prepared
from optarm.ik.solvers.native import REFUSED, SQP, NativeSolver, native_solver
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["CompiledSolve", "result_of", "batch_result"]


def result_of(out: dict[str, Any], start: float) -> IKResult:
    """The `IKResult` of a C solve's outcome (`NativeSolver.bound`) started at `start`.

    The outcome's dict becomes the result's fields (a frozen record made without a copy).

    Raises:
        InputError: the C solver refused the inputs (bad_input, bad_options).
    """
    if not out["converged"] and out["status"] in REFUSED:
        raise InputError(f"ik.solve ({out['method']}): the C solver refused the inputs "
                         f"({out['status']}); check the targets, the limits (finite lower < "
                         "+inf, upper > -inf) and the guess.")
    del out["clipped"]
    out["solve_time"] = time.perf_counter() - start
    result = object.__new__(IKResult)
    object.__setattr__(result, "__dict__", out)
    return result


def batch_result(out: dict[str, Any], method: str, start: float) -> BatchResult:
    """The `BatchResult` of a C batch (`NativeSolver.batch`) started at `start`.

    Raises:
        InputError: the C solver refused the inputs of some problems.
    """
    status = np.array([IK_STATUSES.status(k) for k in out["code"]])
    refused = int(np.isin(status, REFUSED).sum())
    if refused:
        raise InputError(f"ik.solve_batch ({method}): the C solver refused the inputs of "
                         f"{refused} tasks; check the targets, the limits and the guesses.")
    return BatchResult(q=out["q"], converged=status == Status.CONVERGED, status=status,
                       iterations=out["iterations"], error=out["error"],
                       solve_time=out["solve_time"], restarts=out["restarts"], method=method,
                       wall_time=time.perf_counter() - start)


class CompiledSolve(Prepared):
    """A problem and options object solved by its compiled program, made once.

    The C options struct is filled once, from the options (`optarm.ik.options.c_options`) and
    the method's `overrides`; while the program is compiled in the background (a large robot),
    or if its build failed, the method's own `solve` (the Python reference) answers.

    Args:
        method, robot, problem, options: as `Prepared`.
        code: `SQP` or `GAUSS_NEWTON`.
        overrides: C option values by member that the method sets itself.
        collision: the collision model whose pairs it keeps clear (None: none).
    """

    def __init__(self, method, robot: Robot, problem: Lowered, options, code: int,
                 overrides: dict[str, Any], collision: CollisionModel | None = None):
        super().__init__(method, robot, problem, options)
        self.code, self.collision = code, collision
        self.values = c_options(options, **overrides)
        self.obstacles = () if collision is None else (collision.parameters,
                                                       options.min_distance)
        self._c: NativeSolver | None = None
        self._struct = None
        self._call = None
        self.checks_numbers = False
        """Whether the compiled program answers (it checks the parameter vector in C)."""

    def compiled(self, wait: bool) -> bool:
        """Whether the compiled program answers (`wait`: for its background build first)."""
        return (self._c or self.program(wait)) is not None

    def program(self, wait: bool = False) -> NativeSolver | None:
        """The compiled program (None while it is built in the background, or if it failed)."""
        if self._c is None:
            c = native_solver(self.robot, self.problem, wait=wait, collision=self.collision)
            if c is not None:
                self._struct = c.options(self.values)
                self._call = c.bound(self._struct, self.code, c.log_capacity(
                    self.options.max_iter), self.method.name, self.problem, *self.obstacles)
                self._c, self.checks_numbers = c, True
        return self._c

    def solve(self, parameters: np.ndarray, q_init: np.ndarray) -> IKResult:
        """One compiled solve: the `IKResult` made of the C's outcome (its dict, by name).

        The C clips a guess outside the limits and says so; the warning names the joints.
        """
        start = time.perf_counter()
        if self._call is None and self.program() is None:
            return super().solve(parameters, q_init)
        out = self._call(parameters, q_init)
        if out["clipped"] and out["status"] not in REFUSED:
            clip_guess(self.robot, q_init, self.options.lower, self.options.upper, "ik.solve")
        return result_of(out, start)

    def solve_batch(self, parameters: np.ndarray, q_inits: np.ndarray,
                    seeds: np.ndarray | None, workers: int) -> BatchResult:
        """All problems in C across threads (without a collision model), else one by one."""
        start = time.perf_counter()
        c = self._c or self.program()
        if c is None or self.collision is not None:
            return super().solve_batch(parameters, q_inits, seeds, workers)
        if self.code == SQP:
            outside = ((q_inits < self.options.lower) | (q_inits > self.options.upper)).any(1)
            if outside.any():
                warnings.warn(IKWarning(
                    f"ik.solve_batch: {int(outside.sum())} of {len(q_inits)} initial guesses "
                    "are outside the limits; they were clipped into them."),
                    stacklevel=caller_level())
        out = c.batch(parameters, q_inits, self._struct, self.code, workers, seeds)
        return batch_result(out, self.method.name, start)
