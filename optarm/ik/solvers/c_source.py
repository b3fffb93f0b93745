"""The C source of the whole IK solvers: the kernels, the templates filled in, the README.

`kernels` are the CasADi functions the C driver calls (the iteration's data, the cost, and
with a collision model the distances and their Jacobian); `c_source` fills the templates of
``c/`` (the shared driver, each task kind, the collision rows) for a robot, and `readme` is
the generated README's section. `optarm.ik.solvers.native` compiles and calls them.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.collision import CollisionModel
from optarm.compile import renamed
from optarm.ik.options import IKOptions
from optarm.ik.problem import cost_function, qp_function
from optarm.ik.tasks import Pose, Position, PositionRoll, Task

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["kernels", "c_source", "readme", "option_defaults", "TEMPLATES", "EXPORTED_TASKS"]

TEMPLATES = Path(__file__).parent / "c"
"""The C driver's templates."""

EXPORTED_TASKS = {"position": Position(np.zeros(3)), "position_roll": PositionRoll(np.zeros(4)),
                  "pose": Pose(np.eye(4))}
"""The task kinds with an exported C solver, at the ee frame."""


_TARGET_INPUT = {"position": 3, "position_roll": 4, "pose": 16}
_TARGET_DOC = {
    "position": "Reach a position: target = (x, y, z) of the frame in the world [m].",
    "position_roll": "Reach a position and a roll angle: target = (x, y, z [m], roll [rad]).",
    "pose": "Reach a pose: target = the 4x4 homogeneous transform, column-major (16 numbers).",
}



def kernels(robot: Robot, task: Task, prefix: str, kind: str,
            collision: CollisionModel | None = None) -> list[ca.Function]:
    """The C solver's CasADi kernels of the symbolic model.

    ``<prefix>_ik_<kind>_eval`` (`problem.qp_function`: the iteration's QP data, step and
    costs) and ``<prefix>_ik_<kind>_cost`` (`problem.cost_function`, for the line search).
    The box QP is the driver's own C (``c/ik_common.c.in``), the active-set method of
    `optarm.ik.boxqp` with an early exit.
    """
    out = [renamed(qp_function(robot, task), f"{prefix}_ik_{kind}_eval"),
           renamed(cost_function(robot, task), f"{prefix}_ik_{kind}_cost")]
    if collision is not None:   # (q, obstacles) -> (d, J), and -> d for the line search
        out.append(renamed(collision.with_jacobian, f"{prefix}_ik_clear"))
        out.append(renamed(collision.function, f"{prefix}_ik_clear_d"))
    return out


def _literal(x: float) -> str:
    return "HUGE_VAL" if x == np.inf else "-HUGE_VAL" if x == -np.inf else repr(float(x))


def _fill(template: str, values: dict[str, object]) -> str:
    for key, value in values.items():
        template = template.replace(f"@{key}@", str(value))
    return template


_NOT_IN_C = {"collision", "min_distance"}   # inputs of *_solve_clear, not C options


def option_defaults(options_type: type[IKOptions]) -> dict[str, object]:
    """The plain defaults of an options class (e.g. `QPOptions`): those of the C options."""
    return {f.name: f.default for f in dataclasses.fields(options_type)
            if f.default is not dataclasses.MISSING and f.name not in _NOT_IN_C}


def c_source(robot: Robot, kinds: list[str], prefix: str, functions: list[ca.Function],
             defaults: dict[str, object],
             collision: CollisionModel | None = None) -> tuple[str, str]:
    """The C driver for `kinds` (after the kernels in `functions`) and its header block.

    `defaults` (see `option_defaults`) are those of ``<prefix>_ik_default_options``. With a
    collision model (and its ``_ik_clear`` kernel in `functions`), each kind also gets
    ``<prefix>_ik_<kind>_solve_clear``, which takes the obstacles and min_distance.
    """
    values = {
        "P": prefix, "PU": prefix.upper(), "ROBOT": robot.name, "NQ": robot.nq,
        "SZ_ARG": max(f.sz_arg() for f in functions), "SZ_RES": max(f.sz_res() for f in functions),
        "SZ_IW": max(f.sz_iw() for f in functions), "SZ_W": max(f.sz_w() for f in functions),
        "ANGULAR": ", ".join("0" if k == "prismatic" else "1" for k in robot.joint_types),
        "LOWER": ", ".join(_literal(x) for x in robot.lower),
        "UPPER": ", ".join(_literal(x) for x in robot.upper),
        "TOLERANCE": repr(float(defaults["tol"])),
        "ERROR_TOLERANCE": repr(float(defaults["error_tol"])),
        "MAX_ITER": int(defaults["max_iter"]), "RESTARTS": int(defaults.get("restarts", 0)),
        "LINE_SEARCH": int(bool(defaults.get("line_search", False))),
        "DAMPING": repr(float(defaults.get("damping", 1e-8))),
        "ERROR_DAMPING": repr(float(defaults.get("error_damping", 0.0))),
        "BETA": repr(float(defaults.get("beta", 0.5))),
        "NP": 0 if collision is None else len(collision.pairs),
        "NO": 0 if collision is None else len(collision.parameters),
    }
    source = _fill((TEMPLATES / "ik_common.c.in").read_text(), values)
    header = _fill((TEMPLATES / "ik_header.h.in").read_text(), values)
    if collision is not None:
        source += _fill((TEMPLATES / "ik_clear.c.in").read_text(), values)
    for kind in kinds:
        size = EXPORTED_TASKS[kind].target_size
        if kind == "pose":
            convert = ("  if (@P@_ik_pose_parameters(target, parameters) != 0) "
                       "return @PU@_IK_BAD_INPUT;")
        else:
            convert = f"  int k;\n  for (k = 0; k < {size}; ++k) parameters[k] = target[k];"
        task_values = {**values, "KIND": kind, "NT": size, "TARGET_INPUT": _TARGET_INPUT[kind],
                       "TASK_DOC": _TARGET_DOC[kind]}
        source += _fill(_fill((TEMPLATES / "ik_task.c.in").read_text(),
                              {"TARGET_TO_PARAMETERS": convert}), task_values)
        header += _fill((TEMPLATES / "ik_task_header.h.in").read_text(), task_values)
        if collision is not None:
            source += _fill((TEMPLATES / "ik_task_clear.c.in").read_text(), task_values)
            header += _fill((TEMPLATES / "ik_task_clear_header.h.in").read_text(),
                            task_values)
    return header + source, header  # the .c file declares what it defines, as the .h


def _clear_readme(prefix: str, kind: str, cm: CollisionModel) -> str:
    kinds = {"Sphere": "x, y, z, radius", "Capsule": "a (3), b (3), radius",
             "Plane": "normal (3), offset"}
    layout = "; ".join(f"{i}: {type(o).__name__.lower()} ({kinds[type(o).__name__]})"
                       for i, o in enumerate(cm.obstacles)) or "none"
    return f"""
## Clear of collisions

`{prefix}_ik_{kind}_solve_clear(parameters, obstacles, min_distance, q_init, options, q_out,
info, errors, gradients, log_capacity, log_count)` (and likewise for every kind) solves keeping
the {len(cm.pairs)} pairs of the collision model it was generated with (capsules on the links;
{len(cm.obstacles)} obstacles) at least `min_distance` [m] apart: the rows of the pairs near
contact in the velocity-damper form, a line search on the true distances, and
`{prefix.upper()}_IK_IN_COLLISION` (6) for a result that is not clear. `obstacles` holds
{len(cm.parameters)} numbers, the obstacles' parameters in order (world frame, m): {layout}.
The obstacles may move between calls; their kinds and number are those of the model.
"""


def readme(robot: Robot, prefix: str, kinds: list[str], defaults: dict[str, object],
           collision: CollisionModel | None = None) -> str:
    """The generated README's section on the whole IK solvers (and clear of collisions)."""
    calls = "\n".join(f"int {prefix}_ik_{k}(const double target[{_TARGET_INPUT[k]}], "
                      f"const double q_init[{robot.nq}], const {prefix}_ik_options *options, "
                      f"double q_out[{robot.nq}], {prefix}_ik_info *info);" for k in kinds)
    first = kinds[0]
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

Build: `cc -std=c99 -O2 -Wall -Wextra -Werror my_program.c {prefix}.c -lm` (add
`-D_POSIX_C_SOURCE=199309L` only if your own file needs it; `{prefix}.c` defines it itself).

- `target`: {"; ".join(f"`{k}`: {_TARGET_DOC[k]}" for k in kinds)}
- `options` NULL means `{prefix}_ik_default_options()`: tolerance {defaults["tol"]}, error_tolerance
  {defaults["error_tol"]}, max_iter {defaults["max_iter"]}, restarts {defaults.get("restarts", 0)},
  line_search {int(bool(defaults.get("line_search")))}, damping {defaults.get("damping")},
  error_damping {defaults.get("error_damping")},
  beta {defaults.get("beta")}, no time budget (`HUGE_VAL`), seed 0, no posture, the URDF's limits.
- Returns an `enum {prefix}_ik_status`: `{prefix.upper()}_IK_SOLVED` (0), `_LOCAL_MINIMUM`,
  `_MAX_ITER` (iterations or time budget used up), `_LINE_SEARCH_FAILED`, `_DIVERGED`,
  `_SOLVER_FAILED`; `_BAD_INPUT` (-1: a NaN/inf target or guess, a pose that is not a
  rotation) and `_BAD_OPTIONS` (-2: NaN or crossed limits, a negative budget, ...) leave q_out
  untouched. `info` may be NULL.
- Restarts: guess k is, joint by joint, `lo + (hi - lo) * u` with u the next number of
  SplitMix64 seeded with `seed` (the top 53 bits of its output over 2^53) and [lo, hi] the
  limits (an unbounded joint: [-pi, pi)). A revolute joint whose range spans a full turn is
  treated as periodic: its result is moved by whole turns into the range.
- `{prefix}_ik_{first}_solve` takes the task's parameter vector and can log the error and gradient
  norms per iteration; `{prefix}_ik_{first}_batch` solves many targets in a loop.
{"" if collision is None else _clear_readme(prefix, first, collision)}"""
