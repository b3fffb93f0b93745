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
from optarm.ik.result import BatchResult, IKResult
from optarm.ik.tasks import Task

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Method", "METHODS", "register", "get_method"]


class Method(ABC):
    """An IK method: its name, its options class, and `solve`."""

    name: ClassVar[str]
    options_type: ClassVar[type[IKOptions]]

    @abstractmethod
    def solve(self, robot: Robot, task: Task, q_init: np.ndarray,
              options: IKOptions) -> IKResult:
        """Solve from `q_init` (validated, (nq,)) with validated `options`."""

    def solve_batch(self, robot: Robot, tasks: list[Task], q_inits: np.ndarray,
                    options: IKOptions, seeds: np.ndarray | None,
                    workers: int) -> BatchResult:
        """Solve every task (q_inits: (N, nq)); `seeds` (N,) per-task seeds or None.

        The default solves one after the other in this thread; compiled methods override it.
        """
        start = time.perf_counter()
        results = []
        for k, (task, q0) in enumerate(zip(tasks, q_inits, strict=True)):
            seeded = seeds is not None and hasattr(options, "seed")
            o = dataclasses.replace(options, seed=int(seeds[k])) if seeded else options
            results.append(self.solve(robot, task, q0, o))
        return BatchResult.of(results, self.name, time.perf_counter() - start)

    def hint(self, status: str, options: IKOptions) -> str:
        """What to tune when a solve ends with `status` (for the warning)."""
        if status == "local_minimum":
            return "the target may be out of reach; check it, or lower the posture weight"
        if status == "line_search_failed":
            return "try another q_init or a larger damping"
        if status == "diverged":
            return "try line_search=True or a larger damping"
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
