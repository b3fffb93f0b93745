"""The interface of an IK method, and the registry `ik.solve` looks methods up in.

A method is a `Method` subclass with a `name`, an options class (a frozen `IKOptions`
subclass, validated once by `IKOptions.from_keywords`) and `solve`. A new method joins by one
file in `optarm/ik/solvers/` and one `register` entry in its ``__init__``.
"""

from __future__ import annotations

import dataclasses
import time
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from optarm.errors import SolverNotFound
from optarm.ik.options import IKOptions
from optarm.ik.problem import Lowered
from optarm.ik.result import BatchResult, IKResult

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Method", "METHODS", "register", "get_method", "PART_SEED_STEP"]

PART_SEED_STEP = 0x9E3779B97F4A7C15
"""Part k of a problem in parts restarts from the seed + k times this (mod 2⁶⁴), as in C."""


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

    def solve_parts(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
                    q_init: np.ndarray, options: IKOptions) -> IKResult:
        """Solve a problem in independent parts (`Lowered.parts`) one after the other.

        As its C solve does: part k from the joints the parts before it reached, with the
        seed advanced by `PART_SEED_STEP` per part and the time budget they left; converged
        when every part is; iterations and restarts add up, the error is the norm of all.
        """
        start = time.perf_counter()
        q, rows = q_init.copy(), np.zeros(sum(i.rows for i in problem.items))
        results = []
        for k, part in enumerate(problem.parts):
            changes = {}
            if hasattr(options, "seed"):
                changes["seed"] = (options.seed + k * PART_SEED_STEP) % 2**64
            if getattr(options, "time_budget", None) is not None and k:
                changes["time_budget"] = max(options.time_budget
                                             - (time.perf_counter() - start), 0.0)
            o = dataclasses.replace(options, **changes) if changes else options
            result = self.solve(robot, part.problem, parameters[part.parameters], q, o)
            rows[part.rows] = result.rows
            q = result.q
            results.append(result)
        failed = [r for r in results if not r.converged]
        status = failed[0].status if failed else "converged"
        return IKResult(q, not failed, status, sum(r.iterations for r in results),
                        float(np.sqrt(sum(r.error**2 for r in results))),
                        np.concatenate([r.errors for r in results]),
                        np.concatenate([r.gradients for r in results]),
                        time.perf_counter() - start, self.name,
                        sum(r.restarts for r in results), rows, problem)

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

    def hint(self, status: str, options: IKOptions) -> str:
        """What to tune when a solve ends with `status` (for the warning)."""
        if status == "local_minimum":
            return "the target may be out of reach; check it, or lower the posture weight"
        if status == "line_search_failed":
            return "try another q_init or a larger damping"
        if status == "diverged":
            return "try line_search=True or a larger damping"
        if status == "infeasible":
            return "check that the constraints can hold together within the limits, or try " \
                "more restarts"
        if getattr(options, "line_search", True):
            return "try a larger damping, more max_iter or another q_init"
        return "try line_search=True, a larger damping, more max_iter or another q_init"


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
