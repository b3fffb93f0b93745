"""The interface of an IK method, and the registry `ik.solve` looks methods up in.

A method is a `Method` subclass with a `name`, an options class (a frozen `IKOptions`
subclass, validated once by `IKOptions.from_keywords`) and `solve`. `prepare` makes what every
solve of one problem with one options object reuses (a `Prepared` solve: the compiled program
of "qp" and "gauss-newton", with its C options); the default prepares calls of `solve`. A new
method joins by one file in `optarm/ik/solvers/` and one `register` entry in its ``__init__``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from optarm.errors import SolverNotFound
from optarm.ik.options import IKOptions
from optarm.ik.problem import Lowered
from optarm.ik.result import IK_STATUSES, BatchResult, IKResult
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Method", "Prepared", "METHODS", "register", "get_method", "PART_SEED_STEP"]

PART_SEED_STEP = 0x9E3779B97F4A7C15
"""Part k of a problem in parts restarts from the seed + k times this (mod 2⁶⁴), as its C."""


class Prepared:
    """One problem and options object, ready to solve (what a held `ik.Solver` keeps).

    The default calls its method's `solve` and `solve_batch`; a compiled method returns its
    own, with the program and its C options made once.
    """

    checks_numbers = False
    """Whether its solves check the parameter vector themselves (the C does; else the holder
    checks its tasks' numbers first)."""

    def __init__(self, method: Method, robot: Robot, problem: Lowered, options: IKOptions):
        self.method, self.robot, self.problem, self.options = method, robot, problem, options

    def compiled(self, wait: bool) -> bool:
        """Whether a compiled program answers (`wait`: for its build first); here never."""
        return False

    def solve(self, parameters: np.ndarray, q_init: np.ndarray) -> IKResult:
        """One solve from `q_init` ((nq,), validated) with a parameter vector."""
        return self.method.solve(self.robot, self.problem, parameters, q_init, self.options)

    def solve_batch(self, parameters: np.ndarray, q_inits: np.ndarray,
                    seeds: np.ndarray | None, workers: int) -> BatchResult:
        """Solves of every row of `parameters` (N, P) from `q_inits` (N, nq)."""
        return self.method.solve_batch(self.robot, self.problem, parameters, q_inits,
                                       self.options, seeds, workers)


class Method(ABC):
    """An IK method: its name, its options class, and `solve`."""

    name: ClassVar[str]
    options_type: ClassVar[type[IKOptions]]

    @abstractmethod
    def solve(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
              q_init: np.ndarray, options: IKOptions) -> IKResult:
        """Solve a lowered problem with its parameter vector, from `q_init` (validated, (nq,)).

        `options` are validated too.
        """

    def prepare(self, robot: Robot, problem: Lowered, options: IKOptions) -> Prepared:
        """What every solve of `problem` with `options` reuses (default: calls of `solve`)."""
        return Prepared(self, robot, problem, options)

    def solve_parts(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
                    q_init: np.ndarray, options: IKOptions) -> IKResult:
        """Solve a problem in independent parts (`Lowered.parts`) one after the other.

        Part k from the joints the parts before it reached, with the seed advanced by
        `PART_SEED_STEP` per part and the time budget they left; converged when every part
        is; iterations and restarts add up, the error is the norm of all.
        """
        start = time.perf_counter()
        q, rows = q_init.copy(), np.zeros(sum(i.rows for i in problem.items))
        results = []
        for k, part in enumerate(problem.parts):
            changes = {}
            if hasattr(options, "seed"):
                changes["seed"] = (options.seed + k * PART_SEED_STEP) % 2**64
            if math.isfinite(getattr(options, "time_budget", math.inf)) and k:
                changes["time_budget"] = max(options.time_budget
                                             - (time.perf_counter() - start), 0.0)
            o = dataclasses.replace(options, **changes) if changes else options
            result = self.solve(robot, part.problem, parameters[part.parameters], q, o)
            rows[part.rows] = result.rows
            q = result.q
            results.append(result)
        failed = [r for r in results if not r.converged]
        return IKResult.of(q=q, status=failed[0].status if failed else Status.CONVERGED,
                           iterations=sum(r.iterations for r in results),
                           error=float(np.sqrt(sum(r.error**2 for r in results))),
                           errors=np.concatenate([r.errors for r in results]),
                           gradients=np.concatenate([r.gradients for r in results]),
                           solve_time=time.perf_counter() - start, method=self.name,
                           restarts=sum(r.restarts for r in results), rows=rows,
                           problem=problem)

    def check(self, problem: Lowered, tasks: tuple, options: IKOptions) -> None:  # noqa: B027
        """Refuse what this method cannot solve (`InputError` naming it); default: nothing."""

    def solve_batch(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
                    q_inits: np.ndarray, options: IKOptions, seeds: np.ndarray | None,
                    workers: int) -> BatchResult:
        """Solve every row of `parameters` (N, P) from q_inits (N, nq); `seeds` (N,) or None.

        The default solves one after the other in this thread; compiled methods override it.
        """
        start = time.perf_counter()
        results = []
        for k, (p, q0) in enumerate(zip(parameters, q_inits, strict=True)):
            seeded = seeds is not None and hasattr(options, "seed")
            o = dataclasses.replace(options, seed=int(seeds[k])) if seeded else options
            results.append(self.solve(robot, problem, p, q0, o))
        return BatchResult.of(results, self.name, time.perf_counter() - start)

    def hint(self, status: Status, options: IKOptions) -> str:
        """What to tune when a solve ends with `status` (for the warning)."""
        return IK_STATUSES.hint.get(status) or "try another q_init"


METHODS: dict[str, Method] = {}
"""Registered IK methods by name."""


def register(method: Method) -> Method:
    """Add a method to `METHODS` under its name."""
    METHODS[method.name] = method
    return method


def get_method(name: object) -> Method:
    """The registered method `name`.

    Raises:
        SolverNotFound: no such method (the message lists the registered ones).
    """
    method = METHODS.get(name) if isinstance(name, str) else None
    if method is None:
        raise SolverNotFound("IK method", str(name), sorted(METHODS))
    return method
