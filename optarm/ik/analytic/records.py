"""The records of every IK branch: `AnalyticSolutions` (one pose), `AnalyticBatch` (many)."""

from __future__ import annotations

import functools
import itertools
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from optarm.ik.analytic.chains import Decomposition
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["AnalyticSolutions", "AnalyticBatch", "finish", "MAX_EQUIVALENTS"]

MAX_EQUIVALENTS = 4096
"""At most this many 2π-equivalents per branch (wide revolute ranges multiply)."""


@dataclass(frozen=True)
class AnalyticSolutions:
    """Every branch of a pose.

    Attributes:
        q: (n, nq) the branches, each revolute angle wrapped into [−π, π) where that stays
            within its limits [rad]; the free joints at their values, joints outside the
            chain at 0.
        residual: (n,) FK error of each: ‖Δp‖ / size + angle.
        status: "ok" (every branch, isolated), "singular" (a family, sampled), "unreachable"
            (no branch reaches the pose).
        decomposition: the class used (`Decomposition`; its `str` says which).
        solve_time: [s] (the limit flags and 2π-equivalents, computed when first read, not
            included).
        robot: the robot (its limits give the equivalents).
    """

    q: np.ndarray
    residual: np.ndarray
    status: Status
    decomposition: Decomposition
    solve_time: float
    robot: Robot = field(repr=False)

    def __len__(self) -> int:
        return len(self.q)

    @classmethod
    def made(cls, q: np.ndarray, residual: np.ndarray, status: Status,
             decomposition: Decomposition, solve_time: float,
             robot: Robot) -> AnalyticSolutions:
        """The same record as the constructor's, made faster.

        Without the frozen dataclass's checked setattr per field (1.8 -> 1.0 us a record:
        the hot path of `all_solutions`).
        """
        out = object.__new__(cls)
        out.__dict__.update(q=q, residual=residual, status=status, decomposition=decomposition,
                            solve_time=solve_time, robot=robot)
        return out

    @functools.cached_property
    def within(self) -> np.ndarray:
        """(n,) whether each branch is inside the joint limits.

        Modulo 2π for revolute joints: see `equivalents`.
        """
        return ((self.q >= self.robot.lower) & (self.q <= self.robot.upper)).all(axis=1)

    @functools.cached_property
    def equivalents(self) -> tuple[np.ndarray, ...]:
        """Per branch, (m, nq) every 2π-equivalent inside the limits (m = 0 when none is)."""
        return tuple(_equivalents(self.robot, x) for x in self.q)

    def inside(self) -> np.ndarray:
        """(m, nq) every solution inside the limits, 2π-equivalents included."""
        rows = [e for e in self.equivalents if len(e)]
        return np.vstack(rows) if rows else np.zeros((0, self.q.shape[1]))


@dataclass(frozen=True)
class AnalyticBatch:
    """Every branch of each of N poses, packed (`all_solutions_batch`).

    Attributes:
        q: (M, nq) the branches of every pose, pose by pose [rad].
        residual: (M,) FK error of each (as `AnalyticSolutions.residual`).
        first: (N + 1,) pose k's branches are rows ``first[k]:first[k + 1]``.
        status: (N,) each pose's status ("ok", "singular", "unreachable"), as
            `all_solutions` gives it.
        decomposition: the class used.
        solve_time: [s] for all N.
        robot: the robot.
    """

    q: np.ndarray
    residual: np.ndarray
    first: np.ndarray
    status: tuple[Status, ...]
    decomposition: Decomposition
    solve_time: float
    robot: Robot = field(repr=False)

    def __len__(self) -> int:
        return len(self.status)

    def __getitem__(self, k: int) -> AnalyticSolutions:
        """The `AnalyticSolutions` of pose k (negative: from the end).

        Raises:
            IndexError: k outside the batch.
        """
        count = len(self)
        if not -count <= k < count:
            raise IndexError(f"pose {k} of an AnalyticBatch of {count} poses")
        k %= count
        a, b = int(self.first[k]), int(self.first[k + 1])
        return AnalyticSolutions(q=self.q[a:b], residual=self.residual[a:b],
                                 status=self.status[k], decomposition=self.decomposition,
                                 solve_time=self.solve_time / max(len(self), 1),
                                 robot=self.robot)

    @property
    def counts(self) -> np.ndarray:
        """(N,) the branches of each pose."""
        return np.diff(self.first)

    @functools.cached_property
    def pose(self) -> np.ndarray:
        """(M,) the index of each branch's pose."""
        return np.repeat(np.arange(len(self)), self.counts)

    @functools.cached_property
    def within(self) -> np.ndarray:
        """(M,) whether each branch is inside the joint limits (see `AnalyticSolutions`)."""
        return ((self.q >= self.robot.lower) & (self.q <= self.robot.upper)).all(axis=1)


def _equivalents(robot: Robot, q: np.ndarray) -> np.ndarray:
    """(m, nq) every 2π-equivalent of q inside the limits (continuous joints: q's value)."""
    options = []
    for k, kind in enumerate(robot.joint_types):
        lo, hi = robot.lower[k], robot.upper[k]
        if kind != "revolute" or not (math.isfinite(lo) and math.isfinite(hi)):
            ok = kind == "continuous" or lo <= q[k] <= hi
            options.append([q[k]] if ok else [])
            continue
        first = math.ceil((lo - q[k]) / (2 * math.pi) - 1e-12)
        last = math.floor((hi - q[k]) / (2 * math.pi) + 1e-12)
        options.append([min(max(q[k] + 2 * math.pi * n, lo), hi)
                        for n in range(first, last + 1)])
    count = math.prod(len(o) for o in options)
    if count == 0:
        return np.zeros((0, robot.nq))
    rows = itertools.islice(itertools.product(*options), MAX_EQUIVALENTS)
    return np.array(list(rows))


def finish(robot: Robot, q: np.ndarray, residual: np.ndarray, status: Status,
           d: Decomposition, start: float) -> AnalyticSolutions:
    """The `AnalyticSolutions` of branches q (n, nq).

    (Its limit flags and 2π-equivalents are computed when first read.)
    """
    q = q.reshape(-1, robot.nq)
    return AnalyticSolutions(q=q, residual=residual,
                             status=Status.UNREACHABLE if not len(q) else status,
                             decomposition=d, solve_time=time.perf_counter() - start,
                             robot=robot)
