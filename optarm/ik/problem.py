"""An IK problem — tasks (soft), constraints (hard) — lowered onto the robot's symbolic model.

`Problem` is what the user composes. `lower` turns it, once per robot and structure, into a
`Lowered` problem: the stacked residual r = w ⊙ dz(e) of the tasks (dz the dead zone of their
tolerances) and its Jacobian, the goal error, the constraint rows with their tolerances, the
joints that matter, and the `Layout` of the parameter vector (targets, weights, tolerances).
Every solver consumes a `Lowered` problem; none knows a task class.

Keys: a problem is looked up by the fingerprints of its tasks (their classes and structural
attributes, `Task.fingerprint`); what is compiled from it is keyed by `Lowered.digest`, a hash
of its serialised expressions, so two problems share compiled code exactly when their
expressions are the same.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.compile import c_name
from optarm.compile.constants import CONSTRAINT_TOLERANCE
from optarm.errors import InputError, OptarmError
from optarm.ik.layout import Field, Layout
from optarm.ik.lowered import Item, Lowered, Part, problem_function
from optarm.ik.tasks import Task, symbolic_robot
from optarm.ik.tasks.directions import Axis
from optarm.ik.tasks.frames import Orientation, Pose, RelativePose

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Problem", "Lowered", "Item", "lower", "structure", "as_problem",
           "CONSTRAINT_TOLERANCE"]


_TINY = 1e-24   # keeps |e| / |e| defined at e = 0 in a residual vector's dead zone

_CHECK_OF = {Pose: "pose", RelativePose: "pose", Orientation: "rotation", Axis: "direction"}


class Problem:
    """An IK problem: tasks to minimise (weighted least squares) and constraints to hold.

    Args:
        tasks: one `ik.Task` or a list (soft: ½Σ‖w ⊙ dz(e)‖²).
        constraints: tasks that must hold, each row within ±its tolerance (hard).

    `ik.solve` and `ik.solve_batch` take the same two arguments; a `Problem` is also what
    `codegen.generate` exports as one C solver.
    """

    def __init__(self, tasks: Task | Sequence[Task] = (), constraints: Sequence[Task] = ()):
        self.tasks = _task_tuple(tasks, "tasks", "ik.Problem")
        self.constraints = _task_tuple(constraints, "constraints", "ik.Problem")
        if not self.tasks and not self.constraints:
            raise InputError("An ik.Problem needs at least one task or constraint.")

    def __repr__(self) -> str:
        return f"Problem(tasks={list(self.tasks)}, constraints={list(self.constraints)})"

    def lowered(self, robot: Robot) -> Lowered:
        """The problem on a robot's symbolic model (built once per structure)."""
        return lower(robot, self.tasks, self.constraints)


def _task_tuple(value, name: str, where: str) -> tuple[Task, ...]:
    if isinstance(value, Task):
        return (value,)
    if isinstance(value, (str, bytes)) or value is None:
        raise InputError(f"The '{name}' argument of {where} must be an ik task or a list of "
                         f"them. Got {value!r}.")
    try:
        items = tuple(value)
    except TypeError:
        raise InputError(f"The '{name}' argument of {where} must be an ik task or a list of "
                         f"them. Got {value!r}.") from None
    bad = [x for x in items if not isinstance(x, Task)]
    if bad:
        raise InputError(f"The '{name}' argument of {where} must hold ik tasks (Position, Pose, "
                         f"Axis, ... or an ik.Task subclass). Got {bad[0]!r}.")
    return items


def as_problem(tasks, constraints, where: str) -> tuple[tuple[Task, ...], tuple[Task, ...]]:
    """(tasks, constraints) as tuples of tasks (`InputError` naming what is wrong)."""
    if isinstance(tasks, Problem):
        if constraints:
            raise InputError(f"{where}: give the constraints inside the ik.Problem, not both.")
        return tasks.tasks, tasks.constraints
    out = _task_tuple(tasks, "task", where), _task_tuple(constraints, "constraints", where)
    if not out[0] and not out[1]:
        raise InputError(f"{where} needs at least one task or constraint.")
    return out


def lower(robot: Robot, tasks: Sequence[Task], constraints: Sequence[Task] = ()) -> Lowered:
    """The `Lowered` problem of tasks and constraints on a robot (built once per structure).

    Raises:
        FrameNotFound: a task names a frame the robot does not have.
        InputError: a task whose error or Jacobian cannot be built (names it and why), or
            weights or tolerances that do not match its rows.
    """
    key = structure(tasks, constraints)
    return robot.build_cache.get(lower, key, lambda: _lower(robot, tuple(tasks),
                                                            tuple(constraints)))


def structure(tasks: Sequence[Task], constraints: Sequence[Task] = ()) -> tuple:
    """The key of a problem's structure: its tasks' and constraints' fingerprints."""
    return (tuple([t.fingerprint() for t in tasks]),
            tuple([c.fingerprint() for c in constraints]))


def _expressions(model, task: Task, target: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX | None]:
    """(e (m,), J (m, nq), residual or None) of a task, as SX.

    `InputError` names a task that fails.
    """
    nq = model.q.shape[0]
    try:
        e = ca.SX(task.error(model, target))
        e = ca.vec(e)
        J = ca.SX(task.jacobian(model, target, e))
        v = task.residual(model, target, e)
        v = None if v is None else ca.vec(ca.SX(v))
    except OptarmError:
        raise
    except Exception as error:   # a user task's own code
        raise InputError(f"The task {task!r} could not build its error and Jacobian: "
                         f"{type(error).__name__}: {error}") from None
    if J.shape != (e.shape[0], nq):
        raise InputError(f"The Jacobian of {task!r} has shape {J.shape}; its error has "
                         f"{e.shape[0]} rows and the robot {nq} joints, so it must be "
                         f"({e.shape[0]}, {nq}).")
    if e.shape[0] == 0:
        raise InputError(f"The task {task!r} has no error rows.")
    if v is not None and e.shape[0] != 1:
        raise InputError(f"The task {task!r} has a residual vector; its error must then be one "
                         f"row (the vector's length). Got {e.shape[0]} rows.")
    free = [s for s in ca.symvar(ca.vertcat(e, ca.vec(J)))
            if not (ca.depends_on(s, model.q) or ca.depends_on(s, ca.vec(target)))]
    if free:
        raise InputError(f"The error of {task!r} depends on symbols other than the joint "
                         f"positions and its target: {[str(s) for s in free][:5]}.")
    return e, J, v


def _fields_of(name: str) -> tuple[str, str, str]:
    return name, f"{name}_weight", f"{name}_tolerance"


def _names(tasks: list[Task], robot: Robot) -> list[str]:
    """Each item's C name: the one it was given, else its default made unique (_2, _3, ...).

    Its fields are named <name>, <name>_weight and <name>_tolerance, and no two items' fields
    may share a name: given names are kept (two that clash are an `InputError` naming both
    tasks), defaults step aside.
    """
    taken: dict[str, Task] = {}
    for task in tasks:
        if task.name is None:
            continue
        name = c_name(task.name)
        clash = [taken[f] for f in _fields_of(name) if f in taken]
        if clash:
            raise InputError(f"The name {task.name!r} of {task!r} gives fields of the same "
                             f"names as those of {clash[0]!r} in one problem; give it another.")
        taken.update(dict.fromkeys(_fields_of(name), task))
    out = []
    for task in tasks:
        if task.name is not None:
            out.append(c_name(task.name))
            continue
        base = c_name(task.default_name(robot))
        name, k = base, 1
        while any(f in taken for f in _fields_of(name)):
            k += 1
            name = f"{base}_{k}"
        out.append(name)
        taken.update(dict.fromkeys(_fields_of(name), task))
    return out


@dataclass(frozen=True)
class Built:
    """One item's symbols and expressions on the symbolic model.

    Attributes:
        task: the task; hard: a constraint.
        weight, tolerance: its symbols (a constraint's weight has no rows).
        e: (m,) its error rows; J: (m, nq) their Jacobian; v: its residual vector or None.
    """

    task: Task
    hard: bool
    weight: ca.SX
    tolerance: ca.SX
    e: ca.SX
    J: ca.SX
    v: ca.SX | None


def _built(model, everything: list[Task], names: list[str],
           n_tasks: int) -> tuple[list[Built], list[ca.SX], list[Field]]:
    """Each item's `Built`, the parameter vector's symbols and the layout's fields."""
    built, symbols, fields, offset = [], [], [], 0
    for index, (task, name) in enumerate(zip(everything, names, strict=True)):
        hard = index >= n_tasks
        shape = task.target.shape
        r, c = shape if len(shape) == 2 else (shape[0], 1) if shape else (1, 1)
        target = ca.SX.sym(f"{name}_target", r, c)
        e, J, v = _expressions(model, task, target)
        rows = e.shape[0]
        for role in ("weight", "tolerance"):   # checked against the rows
            task.row_numbers(role, rows)
        weight = ca.SX.sym(f"{name}_weight", 0 if hard else rows)
        tolerance = ca.SX.sym(f"{name}_tolerance", rows)
        built.append(Built(task=task, hard=hard, weight=weight, tolerance=tolerance, e=e, J=J,
                           v=v))
        roles = [(target, Field(name=name, offset=0, size=0, shape=shape, item=index,
                                check=_CHECK_OF.get(type(task), "finite"), role="target",
                                doc=f"the target of the {type(task).__name__} task {name}"))]
        # (no numbers in the doc: the text of generated code is a cache key)
        if not hard:
            roles.append((weight, Field(name=f"{name}_weight", offset=0, size=0, shape=(rows,),
                                        check="weight", item=index, role="weight",
                                        doc="weight per error row")))
        roles.append((tolerance, Field(name=f"{name}_tolerance", offset=0, size=0,
                                       shape=(rows,), check="tolerance", item=index,
                                       role="tolerance", doc="tolerance per error row")))
        for symbol, field in roles:
            size = symbol.numel()
            symbols.append(ca.vec(symbol))
            fields.append(dataclasses.replace(field, offset=offset, size=size))
            offset += size
    return built, symbols, fields


def _residual(soft: list[Built], x: ca.SX, columns: list[int],
              n: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(r, J_r, goal error) of the soft items: weighted dead zones of their tolerances.

    Secondary items are weighted rows like the others; the solvers drop them (`Lowered.polish`)
    for the last stage of every attempt.
    """
    residual, residual_jacobian, goal_rows = [], [], []
    for b in soft:
        e, weight, tolerance = b.e, b.weight, b.tolerance
        inside = e - ca.fmin(ca.fmax(e, -tolerance), tolerance)   # the dead zone
        if b.task.goal:
            goal_rows.append(ca.if_else(weight > 0, inside, 0))
        if b.v is None:
            counted = ca.fabs(e) >= tolerance
            residual.append(weight * inside)
            residual_jacobian.append(ca.diag(weight * counted) @ b.J[:, columns])
        else:   # the vector of length |e|, shortened by the tolerance (exactly 1 at t = 0)
            shrink = 1 - ca.fmin(ca.fabs(e), tolerance) / ca.sqrt(e**2 + _TINY)
            r = weight * shrink * b.v
            residual.append(r)
            residual_jacobian.append(ca.jacobian(r, x))
    r = ca.vertcat(*residual) if residual else ca.SX(0, 1)
    Jr = ca.vertcat(*residual_jacobian) if residual_jacobian else ca.SX(0, n)
    goal = ca.vertcat(*goal_rows)
    return r, Jr, ca.norm_2(goal) if goal.shape[0] else ca.SX(0)


def _constraint_rows(hard: list[Built], columns: list[int], n: int) -> tuple[ca.SX, ...]:
    """(c, J_c, tolerances, violation, infeasibility) of the constraint items."""
    if not hard:
        return ca.SX(0, 1), ca.SX(0, n), ca.SX(0, 1), ca.SX(0), ca.SX(0)
    c = ca.vertcat(*[b.e for b in hard])
    tc = ca.vertcat(*[b.tolerance for b in hard])
    excess = ca.fabs(c) - tc
    finite = ca.sum1(ca.fabs(c)) < ca.inf   # (fmax drops a NaN: a row not finite is not met)
    return (c, ca.vertcat(*[b.J[:, columns] for b in hard]), tc,
            ca.if_else(finite, ca.fmax(0, ca.mmax(excess)), ca.inf),
            ca.if_else(finite, ca.sum1(ca.fmax(0, excess)), ca.inf))


def _groups(built: list[Built], nq: int, q: ca.SX) -> list[list[int]]:
    """The items in groups that share no joint (items of no joint join the first group)."""
    joints = [frozenset(k for k, d in enumerate(ca.which_depends(
        ca.vertcat(b.e, ca.vec(b.J)), q, 1, False)) if d) for b in built]
    parent = list(range(len(built)))

    def find(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    owner: dict[int, int] = {}
    for i, used in enumerate(joints):
        for k in used:
            if k in owner:
                parent[find(i)] = find(owner[k])
            else:
                owner[k] = i
    groups: dict[int, list[int]] = {}
    for i in range(len(built)):
        groups.setdefault(find(i), []).append(i)
    moving = [g for g in groups.values() if any(joints[i] for i in g)]
    still = [i for g in groups.values() if not any(joints[i] for i in g) for i in g]
    if moving:
        moving[0] = sorted(moving[0] + still)
    return moving or [still]


def _parts(robot: Robot, tasks: tuple[Task, ...], constraints: tuple[Task, ...],
           built: list[Built], fields: list[Field], sizes: list[int]) -> tuple[Part, ...]:
    """The independent groups as `Part` s (none when there is one group)."""
    groups = _groups(built, robot.nq, robot.symbolic.q)
    if len(groups) < 2:
        return ()
    starts = {f.item: f.offset for f in reversed(fields)}
    row_starts = np.cumsum([0, *sizes])
    everything = [*tasks, *constraints]
    out = []
    for group in groups:
        sub = lower(robot, tuple(everything[i] for i in group if i < len(tasks)),
                    tuple(everything[i] for i in group if i >= len(tasks)))
        parameters = np.concatenate([np.arange(starts[i], starts[i] + item.size)
                                     for i, item in zip(group, sub.items, strict=True)])
        rows = np.concatenate([np.arange(row_starts[i], row_starts[i + 1]) for i in group])
        out.append(Part(problem=sub, parameters=parameters, rows=rows))
    return tuple(out)


def _lower(robot: Robot, tasks: tuple[Task, ...], constraints: tuple[Task, ...]) -> Lowered:
    model = symbolic_robot(robot)
    everything = [*tasks, *constraints]
    for task in everything:
        for frame in task.frames():
            robot.frame(frame)
    names = _names(everything, robot)
    built, symbols, fields = _built(model, everything, names, len(tasks))
    p = ca.vertcat(*symbols) if symbols else ca.SX(0, 1)
    everything_rows = ca.vertcat(*[b.e for b in built])
    jacobians = ca.vertcat(*[b.J for b in built])
    depends = ca.which_depends(ca.vertcat(everything_rows, ca.vec(jacobians)), model.q, 1,
                               False)
    active = tuple(k for k in range(robot.nq) if depends[k])   # may be none: nothing moves
    x = ca.vertcat(*[model.q[k] for k in active]) if active else ca.SX(0, 1)
    columns = list(active)
    r, Jr, error = _residual([b for b in built if not b.hard], x, columns, len(active))
    c, Jc, tc, violation, infeasibility = _constraint_rows([b for b in built if b.hard],
                                                          columns, len(active))
    items = tuple(Item(name=name, kind=b.task.kind(), hard=b.hard, rows=b.e.shape[0],
                       goal=bool(b.task.goal),
                       size=b.weight.numel() + b.tolerance.numel() + b.task.target.size,
                       frames=tuple(robot.frame(f).name for f in b.task.frames()),
                       residual_rows=0 if b.hard else b.e.shape[0] if b.v is None
                       else b.v.shape[0])
                  for name, b in zip(names, built, strict=True))
    parts = _parts(robot, tasks, constraints, built, fields, [i.rows for i in items])
    polish = tuple(k for f in fields if f.role == "weight"
                   and getattr(everything[f.item], "secondary", False)
                   for k in range(f.offset, f.offset + f.size))
    expressions = {"x": x, "p": p, "residual": r, "residual_jacobian": Jr, "error": error,
                   "rows": everything_rows, "c": c, "c_jacobian": Jc, "c_tolerance": tc,
                   "violation": violation, "infeasibility": infeasibility}
    digest = hashlib.sha256()
    digest.update(problem_function("ik_problem", expressions).serialize().encode())
    digest.update(repr((robot.nq, active, [(list(q.parameters), list(q.rows))
                                           for q in parts], polish)).encode())
    return Lowered(robot=robot, items=items, active=active, layout=Layout(fields),
                   digest=digest.hexdigest()[:24], parts=parts, polish=polish,
                   **_fixed(model, built, names, p), **expressions)


def _fixed(model, built: list[Built], names: list[str], p: ca.SX) -> dict:
    """The names and ``(p) -> violation`` of the constraints that depend on no joint."""
    fixed = [(b, name) for b, name in zip(built, names, strict=True)
             if b.hard and not ca.depends_on(b.e, model.q)]
    if not fixed:
        return {}
    violation = _constraint_rows([b for b, _ in fixed], [], 0)[3]
    return {"fixed": tuple(name for _, name in fixed),
            "fixed_violation": ca.Function("fixed_violation", [p], [violation])}
