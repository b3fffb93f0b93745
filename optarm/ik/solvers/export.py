"""IK solvers exported as C: the ready-made problems (``ik_pose``, ...) and composed ones.

`optarm.codegen` finds them in the tables of `optarm.compile.exports`, where this module
registers them: the three ready-made problems as source exports by name, and `ik.Problem` as a
problem export (``codegen.generate(robot, problem, directory, prefix)``). Both are the very C
that "qp" runs in-process (`native`), and their Python bindings call it through ctypes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import casadi as ca
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_vector
from optarm.collision import CollisionModel
from optarm.compile import (
    GeneratedSource,
    ProblemExport,
    SourceExport,
    register_problem_export,
    register_source_export,
)
from optarm.errors import InputError
from optarm.ik.options import IK_OPTIONS, QPOptions, c_options
from optarm.ik.problem import Lowered, Problem, as_problem, lower
from optarm.ik.result import IK_STATUSES, IKResult
from optarm.ik.solvers import native
from optarm.ik.solvers.c_source import (
    READY_MADE,
    ProblemCode,
    common_source,
    composed_source,
    problem_code,
    problem_source,
    ready_code,
    ready_made,
    ready_source,
)
from optarm.ik.solvers.compiled import result_of
from optarm.robot import Robot  # (at run time: the API reference resolves the annotations)

__all__ = ["generate_ready", "bind_ready", "generate_problem", "bind_problem", "readme"]


def _functions(codes: list[ProblemCode]) -> list[ca.Function]:
    out, seen = [], set()
    for code in codes:
        for f in code.functions:
            if f.name() not in seen:
                out.append(f)
                seen.add(f.name())
    return out


def generate_ready(robot: Robot, prefix: str, kinds: list[str],
                   collision: CollisionModel | None = None) -> GeneratedSource:
    """The C of the ready-made solvers `kinds` ("pose", ...) for a robot."""
    codes = [ready_code(robot, prefix, kind, collision) for kind in kinds]
    source, header = common_source(robot, prefix, codes)
    for kind, code in zip(kinds, codes, strict=True):
        for s, h in (problem_source(robot, prefix, code), ready_source(robot, prefix, kind,
                                                                       code)):
            source += s
            header += h
    return GeneratedSource(_functions(codes), header + source, header,
                           readme(robot, prefix, kinds, codes, collision))


def _solve(solver: native.NativeSolver, robot: Robot, where: str, parameters, q_init,
           clear: tuple, options: dict, lowered: Lowered) -> IKResult:
    """One solve of an exported library's problem with the options of ``ik.solve(method="qp")``."""
    start = time.perf_counter()
    q0 = as_vector("q_init", q_init, robot.nq, where)
    o = QPOptions.from_keywords(robot, where, **{k: v for k, v in options.items()
                                                 if v is not None})
    call = solver.bound(solver.options(c_options(o)), native.SQP,
                        solver.log_capacity(o.max_iter), "qp", lowered, *clear)
    return result_of(call(parameters, q0), start)


def _clear(collision: CollisionModel | None, obstacles, min_distance, where: str) -> tuple:
    if collision is not None:   # the library's collision model; obstacles an input
        params = collision.parameters if obstacles is None else as_vector(
            "obstacles", obstacles, len(collision.parameters), where)
        return params, as_float("min_distance", 0.0 if min_distance is None else min_distance,
                                where, 0.0)
    if obstacles is not None or min_distance is not None:
        raise InputError(f"{where}: this library was generated without a collision model; "
                         "pass collision= to codegen.compile to take obstacles.")
    return ()


def bind_ready(robot: Robot, library: Path, prefix: str, kind: str,
               collision: CollisionModel | None = None) -> Callable[..., IKResult]:
    """``solve(target, q_init, obstacles=None, min_distance=None, **options)`` on a library."""
    lowered = lower(robot, (ready_made(kind),), ())
    solver = native.NativeSolver(robot, lowered, library, f"{prefix}_ik_{kind}")
    where = f"CompiledLibrary.ik_{kind}"
    make = READY_MADE[kind][0]

    def solve(target: ArrayLike, q_init: ArrayLike, obstacles: ArrayLike | None = None,
              min_distance: float | None = None, **options: object) -> IKResult:
        task = make()
        task.target = target
        return _solve(solver, robot, where, lowered.parameters((task,), ()), q_init,
                      _clear(collision, obstacles, min_distance, where), options, lowered)
    return solve


def generate_problem(robot: Robot, problem: Problem, prefix: str,
                     collision: CollisionModel | None = None) -> GeneratedSource:
    """The C of a composed problem: ``<prefix>_params`` and ``<prefix>_solve`` (and more)."""
    lowered = problem.lowered(robot)
    code = problem_code(robot, lowered, f"{prefix}_ik", collision, _describe(lowered))
    source, header = common_source(robot, prefix, [code])
    for s, h in (problem_source(robot, prefix, code),
                 composed_source(robot, prefix, code,
                                 lowered.parameters(problem.tasks, problem.constraints))):
        source += s
        header += h
    return GeneratedSource(code.functions, header + source, header,
                           _problem_readme(robot, prefix, lowered, collision))


def bind_problem(robot: Robot, library: Path, prefix: str, problem: Problem,
                 collision: CollisionModel | None = None) -> Callable[..., IKResult]:
    """The composed problem's solver on a library, as a Python callable.

    ``solve(q_init, tasks=None, constraints=None, obstacles=None, min_distance=None,
    **options)``; new tasks must have the problem's structure.
    """
    lowered = problem.lowered(robot)
    solver = native.NativeSolver(robot, lowered, library, f"{prefix}_ik")
    where = "CompiledLibrary.solve"

    def solve(q_init: ArrayLike, tasks=None, constraints=None,
              obstacles: ArrayLike | None = None, min_distance: float | None = None,
              **options: object) -> IKResult:
        given = problem if tasks is None else Problem(*as_problem(tasks, constraints or (),
                                                                   where))
        if given.lowered(robot).digest != lowered.digest:
            raise InputError(f"{where}: these tasks are not the problem the library was "
                             "generated for (another structure).")
        return _solve(solver, robot, where, lowered.parameters(given.tasks, given.constraints),
                      q_init, _clear(collision, obstacles, min_distance, where), options,
                      lowered)
    return solve


def _describe(lowered: Lowered) -> str:
    parts = [f"{i.name} ({'constraint' if i.hard else 'task'}, {i.rows} rows)"
             for i in lowered.items]
    return ", ".join(parts)


def _options_readme(prefix: str) -> str:
    return f"""- `options` NULL means `{prefix}_ik_default_options()` ("qp"'s defaults and the
  URDF's limits). Its members:

{IK_OPTIONS.describe()}

- Returns an `enum {prefix}_ik_status`; `info` may be NULL:

{IK_STATUSES.describe(prefix.upper() + "_IK")}

- Restarts: guess k is, joint by joint over the joints the problem moves, `lo + (hi - lo) * u`
  with u the next number of SplitMix64 seeded with `seed` (the top 53 bits of its output over
  2^53) and [lo, hi] the limits (an unbounded joint: [-pi, pi)). A revolute joint whose range
  spans a full turn is treated as periodic: its result is moved by whole turns into the range.

Build: `cc -std=c99 -O2 -Wall -Wextra -Werror my_program.c {prefix}.c -lm` (add
`-D_POSIX_C_SOURCE=199309L` only if your own file needs it; `{prefix}.c` defines it itself).
"""


def _clear_readme(symbol: str, cm: CollisionModel) -> str:
    layout = "; ".join(f"{i}: {type(o).__name__.lower()} ({o.layout})"
                       for i, o in enumerate(cm.obstacles)) or "none"
    return f"""
## Clear of collisions

`{symbol}_solve_clear(parameters, obstacles, min_distance, q_init, options, q_out, info,
errors, gradients, log_capacity, log_count, rows_out)` solves keeping the {len(cm.pairs)}
pairs of the collision model it was generated with (capsules on the links;
{len(cm.obstacles)} obstacles) at least `min_distance` [m] apart: the rows of the pairs near
contact in the velocity-damper form, a line search on the true distances, and `..._IK_IN_COLLISION`
(6) for a result that is not clear. `obstacles` holds {len(cm.parameters)} numbers, the
obstacles' parameters in order (world frame, m): {layout}. The obstacles may move between
calls; their kinds and number are those of the model.
"""


def readme(robot: Robot, prefix: str, kinds: list[str], codes: list[ProblemCode],
           collision: CollisionModel | None = None) -> str:
    """The generated README's section on the ready-made IK solvers (and clear of collisions)."""
    calls = "\n".join(f"int {prefix}_ik_{k}(const double target[{READY_MADE[k][1]}], "
                      f"const double q_init[{robot.nq}], const {prefix}_ik_options *options, "
                      f"double q_out[{robot.nq}], {prefix}_ik_info *info);" for k in kinds)
    first, code = kinds[0], codes[0]
    return f"""
## Whole IK solvers

{", ".join(f"`{prefix}_ik_{k}`" for k in kinds)}: constrained inverse kinematics of the
{robot.name} in one call — sequential QP within the joint limits (optarm's box QP), backtracking
line search, restarts from seeded random guesses and a time budget — exactly the solver behind
`ik.solve(robot, task, q_init, method="qp")`. C99, the C standard library and libm only, no
mutable global state (two threads may solve at once), and a q_out within [lower, upper].

```c
{calls}
```

```c
#include "{prefix}.h"

{prefix}_ik_options opt = {prefix}_ik_default_options();  /* tuned defaults, the URDF's limits */
opt.time_budget = 0.005;                                   /* seconds */
double q[{robot.nq}];
{prefix}_ik_info info;              /* iterations, restarts, error, solve_time */
/* {prefix.upper()}_IK_SOLVED (0): solved */
int status = {prefix}_ik_{first}(target, q_init, &opt, q, &info);
```

- `target`: {"; ".join(f"`{k}`: {READY_MADE[k][2]}" for k in kinds)}
{_options_readme(prefix)}
`{code.symbol}_solve` takes the whole parameter vector ({code.lowered.layout.size} numbers:
{", ".join(f"`{f.name}` [{f.offset}:{f.offset + f.size}]" for f in code.lowered.layout.fields)})
and can log the error and gradient norms per iteration; `{code.symbol}_batch` solves many
parameter vectors in a loop.
{"" if collision is None else _clear_readme(code.symbol, collision)}"""


def _problem_readme(robot: Robot, prefix: str, lowered: Lowered,
                    collision: CollisionModel | None) -> str:
    joints = ", ".join(robot.joint_names[k] for k in lowered.active)
    return f"""
## The IK problem

`{prefix}_solve(&params, q_init, &options, q_out, &info)` solves {_describe(lowered)} in one
call: the sequential QP within the joint limits{" and the constraints" if lowered.constrained
else ""}{" clear of collisions" if collision is not None else ""}, restarts from seeded random
guesses and a time budget — exactly `ik.solve(robot, tasks, q_init, method="qp",
constraints=...)`. It moves {lowered.n} of the {robot.nq} joints ({joints}); the others keep
their q_init values.

```c
#include "{prefix}.h"

{prefix}_params params = {prefix}_default_params();  /* the exported targets, weights, tolerances */
{prefix}_ik_options opt = {prefix}_ik_default_options();
double q[{robot.nq}];
{prefix}_ik_info info;
int status = {prefix}_solve(&params, q_init, &opt, q, &info);
```

The fields of `{prefix}_params` (one per target, weight and tolerance; matrices column-major):

{lowered.layout.describe()}

{_options_readme(prefix)}
`{prefix}_ik_solve` takes the same numbers as one vector and can log each iteration;
`{prefix}_ik_batch` solves many of them in a loop.
{"" if collision is None else _clear_readme(f"{prefix}_ik", collision)}"""


for _kind in READY_MADE:
    register_source_export(f"ik_{_kind}", SourceExport("ik", _kind, generate_ready, bind_ready))

register_problem_export(Problem, ProblemExport(generate_problem, bind_problem))

