"""A lowered IK problem: what the solvers consume, built by `optarm.ik.problem.lower`.

`Lowered` holds the problem's expressions on the robot's symbolic model (the residual of its
tasks and its Jacobian, the goal error, the constraint rows), the joints that matter, the
`~optarm.ik.layout.Layout` of its parameter vector, the digest that keys everything compiled
from it, and, for a problem whose items share no joint across groups, its `Part` s.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

import optarm.ik.layout
from optarm.ik.tasks import Task
from optarm.ik.tasks.numbers import ONE, ZERO

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Item", "Part", "Lowered", "EXPRESSIONS", "problem_function"]


@dataclass(frozen=True)
class Item:
    """One task or constraint of a lowered problem.

    Attributes:
        name: its C name (unique in the problem); kind: its task kind; hard: a constraint.
        rows: error rows; goal: whether its error counts towards convergence.
        size: its numbers in the parameter vector (target, weight unless hard, tolerance).
        frames: the frame names it is about (resolved).
        residual_rows: its rows in the residual r (0 for a constraint; a task with a residual
            vector has that vector's length, e.g. 3 for an angle).
    """

    name: str
    kind: str
    hard: bool
    rows: int
    goal: bool
    size: int
    frames: tuple[str, ...]
    residual_rows: int = 0


@dataclass(frozen=True, eq=False)
class Part:
    """A group of a problem's items that shares no joint with the others.

    Attributes:
        problem: the group as a `Lowered` problem of its own.
        parameters: (P_k,) indices of its parameter vector in the whole problem's.
        rows: (R_k,) indices of its error rows in the whole problem's.
    """

    problem: Lowered
    parameters: np.ndarray
    rows: np.ndarray


@dataclass(frozen=True, eq=False)
class Lowered:
    """An IK problem on one robot's symbolic model: what every solver consumes.

    Attributes:
        robot: the robot; items: the tasks, then the constraints (`Item`).
        active: (n,) indices of the joints that move any of the problem's frames (or that a
            joint task names), in q order; the others keep their given values (clipped into the
            limits by the constrained methods).
        layout: the parameter vector's `~optarm.ik.layout.Layout`.
        x: (n,) SX of the active joints (entries of robot.symbolic.q); p: the parameter vector.
        residual: (m,) r = w ⊙ dz(e) of the tasks; residual_jacobian: (m, n) ∂r/∂x.
        error: ‖dz(e)‖ over the goal tasks' rows of non-zero weight (the convergence test).
        rows: every raw error row (tasks, then constraints): res.task_errors.
        c, c_jacobian, c_tolerance: the constraints' rows (mc,), (mc, n) and tolerances.
        violation: max(0, abs(c) − tolerance) over the constraint rows.
        infeasibility: Σ max(0, abs(c) − tolerance): the constraints' part of the merit function.
        digest: a hash of the expressions (the key of everything compiled from them).
        parts: when its items fall into groups that share no joint (two arms of a tree), one
            `Part` per group, solved one after the other (each with its own restarts); empty
            otherwise.
        polish: indices in the parameter vector of the secondary tasks' weights
            (`Task.secondary`). When there are any, every attempt of every solver has two
            stages: the weighted problem, then, from where it stopped, the same problem with
            these weights at zero (`primary`), whose end decides the status.
        fixed: the names of the constraints no joint moves (met or not as they stand,
            whatever q: a solve checks them first); fixed_violation: ``(p) -> violation``
            of them (None without such ones).
    """

    robot: Robot
    items: tuple[Item, ...]
    active: tuple[int, ...]
    layout: optarm.ik.layout.Layout   # (qualified: the API reference has two Layouts)
    x: ca.SX
    p: ca.SX
    residual: ca.SX
    residual_jacobian: ca.SX
    error: ca.SX
    rows: ca.SX
    c: ca.SX
    c_jacobian: ca.SX
    c_tolerance: ca.SX
    violation: ca.SX
    infeasibility: ca.SX
    digest: str
    parts: tuple[Part, ...] = ()
    polish: tuple[int, ...] = ()
    fixed: tuple[str, ...] = ()
    fixed_violation: ca.Function | None = None

    def named(self, shown: int = 4) -> str:
        """Its items' names for a message: the first `shown`, then how many more."""
        names = [item.name for item in self.items]
        more = len(names) - shown
        return ", ".join(names[:shown]) + (f" and {more} more" if more > 0 else "")

    @property
    def n(self) -> int:
        """The number of active joints."""
        return len(self.active)

    @property
    def constrained(self) -> bool:
        """Whether it has constraint rows."""
        return self.c.shape[0] > 0

    @property
    def all_active(self) -> bool:
        """Whether every joint of the robot takes part."""
        return self.n == self.robot.nq

    def primary(self, parameters: np.ndarray) -> np.ndarray:
        """The parameter vector of the polishing stage: the secondary tasks' weights at 0."""
        out = np.array(parameters, dtype=float)
        out[list(self.polish)] = 0.0
        return out

    @functools.cached_property
    def default_numbers(self) -> tuple[np.ndarray, ...]:
        """Each item's weights and tolerances at their defaults (1 and 0).

        Its numbers after the target in the parameter vector, for the tasks that keep them.
        """
        return tuple(np.array(([] if item.hard else [1.0] * item.rows) + [0.0] * item.rows)
                     for item in self.items)

    def parameters(self, tasks: Sequence[Task], constraints: Sequence[Task]) -> np.ndarray:
        """The parameter vector of tasks and constraints of this problem's structure.

        [target (column-major), weight (rows), tolerance (rows)] per item, a constraint
        without weights.

        Raises:
            InputError: a task's weights or tolerances of another number than its rows.
        """
        if len(self.items) == 1 and len(tasks) + len(constraints) == 1:   # the usual one-shot
            task = tasks[0] if tasks else constraints[0]
            if task.weight is ONE and task.tolerance is ZERO:
                return np.concatenate((task.target.ravel(order="F"), self.default_numbers[0]))
        parts = []
        for task, item, default in zip((*tasks, *constraints), self.items,
                                       self.default_numbers, strict=True):
            parts.append(task.target.ravel(order="F"))
            if task.weight is ONE and task.tolerance is ZERO:
                parts.append(default)
            else:
                if not item.hard:
                    parts.append(task.row_numbers("weight", item.rows))
                parts.append(task.row_numbers("tolerance", item.rows))
        return np.concatenate(parts) if len(parts) > 1 else parts[0].copy()

    def split(self, rows: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """The stacked raw rows cut per item: (task errors, constraint errors)."""
        out, start = [], 0
        for item in self.items:
            out.append(rows[start:start + item.rows])
            start += item.rows
        soft = [r for r, i in zip(out, self.items, strict=True) if not i.hard]
        return soft, [r for r, i in zip(out, self.items, strict=True) if i.hard]

    def full(self, x: np.ndarray, q_fixed: np.ndarray) -> np.ndarray:
        """The full q: the active joints from x, the others from q_fixed."""
        q = q_fixed.copy()
        q[list(self.active)] = x
        return q

    def rows_function(self, name: str) -> ca.Function:
        """``(q, p) -> rows``: every raw error row as a function of the full q (nq)."""
        return ca.Function(name, [self.robot.symbolic.q, self.p], [ca.densify(self.rows)],
                           ["q", "p"], ["rows"])

    def function(self, name: str) -> ca.Function:
        """The problem's expressions as one function of (x, p)."""
        return problem_function(name, {k: getattr(self, k) for k in EXPRESSIONS})


EXPRESSIONS = ("x", "p", "residual", "residual_jacobian", "error", "rows", "c", "c_jacobian",
               "c_tolerance", "violation", "infeasibility")
"""The expressions of a lowered problem, by name (the fields of `Lowered` they are)."""


def problem_function(name: str, expressions: dict[str, ca.SX]) -> ca.Function:
    """``(x, p) -> (residual, ..., infeasibility)``: a lowered problem's expressions by name."""
    outputs = EXPRESSIONS[2:]
    return ca.Function(name, [expressions["x"], expressions["p"]],
                       [expressions[k] for k in outputs], ["x", "p"], list(outputs))
