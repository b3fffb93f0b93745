"""A `VelocityController` as C99: ``<prefix>_step`` on a parameter struct, for a controller.

`optarm.codegen.generate(robot, controller, directory, prefix)` (and ``optarm codegen ROBOT
--controller FILE.toml``) write the controller's tick — its tasks' kernel, the limits, the QP
— as plain C with ``<prefix>_params`` (one named field per target, weight and tolerance),
``<prefix>_options`` (dt, gains, limits) and a README; `bind_controller` calls it from Python.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_vector
from optarm.collision import CollisionModel
from optarm.compile import GeneratedSource, ProblemExport, register_problem_export
from optarm.errors import InputError
from optarm.ik.velocity.controller import TickInfo, VelocityController
from optarm.ik.velocity.native import info_type, params_source, tick_code, tick_source
from optarm.ik.velocity.options import TICK_OPTIONS, TICK_STATUS_TABLE
from optarm.robot import Robot

__all__ = ["generate_controller", "bind_controller"]


def _collision(controller: VelocityController, collision: CollisionModel | None):
    if collision is not None and collision is not controller.collision:
        raise InputError("A VelocityController is exported with its own collision model; "
                         "pass none to codegen (or build the controller with this one).")
    return controller.collision


def generate_controller(robot: Robot, controller: VelocityController, prefix: str,
                        collision: CollisionModel | None = None) -> GeneratedSource:
    """The C of a controller's tick: ``<prefix>_params``, ``<prefix>_step`` (and more)."""
    if robot is not controller.robot:
        raise InputError(f"The controller is of {controller.robot.name}, not of {robot.name}.")
    cm = _collision(controller, collision)
    code = tick_code(robot, controller.lowered, prefix, cm)
    source, header = tick_source(robot, code, controller.option_values())
    s, h = params_source(robot, code, controller.parameters)
    return GeneratedSource(code.functions, header + h + source + s, header + h,
                           _readme(robot, prefix, controller))


def bind_controller(robot: Robot, library: Path, prefix: str, controller: VelocityController,
                    collision: CollisionModel | None = None) -> Callable[..., np.ndarray]:
    """The exported tick on a compiled library: ``step(q, qd_prev=None) -> (qd, TickInfo)``.

    It reads the controller's tasks (their current targets) and options, as its `step`, and
    `qd_prev` defaults to the velocity it last returned (zeros at first), as the controller's.
    """
    cm = _collision(controller, collision)
    lib = ctypes.CDLL(str(library))
    fn = getattr(lib, f"{prefix}_step_vector")
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_void_p] * 7
    options = controller.c_options()
    record = info_type(robot, robot.nq)()   # (kept: it warm-starts the next tick, as in C)
    last = [np.zeros(robot.nq)]   # the velocity it last returned, as the controller keeps it

    def step(q: ArrayLike, qd_prev: ArrayLike | None = None) -> tuple[np.ndarray, TickInfo]:
        q = np.ascontiguousarray(as_vector("q", q, robot.nq, "CompiledLibrary.step"))
        prev = last[0] if qd_prev is None else np.ascontiguousarray(
            as_vector("qd_prev", qd_prev, robot.nq, "CompiledLibrary.step"))
        p = controller.parameters
        out = np.zeros(robot.nq)
        obstacles = None if cm is None else np.ascontiguousarray(cm.parameters)
        code = fn(p.ctypes.data, q.ctypes.data, prev.ctypes.data, ctypes.addressof(options),
                  None if obstacles is None else obstacles.ctypes.data, out.ctypes.data,
                  ctypes.addressof(record))
        if code < 0:
            raise InputError(f"CompiledLibrary.step: the tick refused its inputs "
                             f"({TICK_STATUS_TABLE.status(code)}).")
        last[0] = out
        return out, TickInfo(TICK_STATUS_TABLE.status(record.status), record.rows,
                             record.error, record.solve_time)
    return step


def _readme(robot: Robot, prefix: str, controller: VelocityController) -> str:
    lowered = controller.lowered
    joints = ", ".join(robot.joint_names[k] for k in lowered.active)
    cm = controller.collision
    clear = "" if cm is None else f"""
With its collision model ({len(cm.pairs)} pairs; `obstacles`: {len(cm.parameters)} numbers,
the obstacles' parameters in order), every pair within `min_distance + margin + detection` of
contact
adds the row J_d qd dt >= -collision_gain (d - min_distance - margin) (the velocity damper).
"""
    return f"""
## The differential-IK tick `{prefix}_step`

One control tick of {", ".join(i.name for i in lowered.items)} on {robot.name}: the joint
velocity qd minimising sum_k |W_k (J_k qd dt + g_k e_k)|^2 + damping |qd dt|^2 (W the
weights, g the gains, e each task's error with its tolerances as dead zones) within, per joint,
the configuration limits `g_c (lower - q) <= qd dt <= g_c (upper - q)`, `|qd| <= velocity`,
`|qd - qd_prev| <= acceleration dt` and, with an acceleration limit, braking before the joint
limits. It moves {lowered.n} of the {robot.nq} joints ({joints}); the others get qd = 0.
{clear}
```c
#include "{prefix}.h"

{prefix}_params params = {prefix}_default_params();   /* the exported targets, weights */
{prefix}_options opt = {prefix}_default_options();   /* dt {controller.dt}, the limits */
double qd[{robot.nq}], qd_prev[{robot.nq}] = {{0}};
{prefix}_info info = {{0}};
for (;;) {{
  /* write the new targets into params, read q */
  int status = {prefix}_step(&params, q, qd_prev, &opt, NULL, qd, &info);
  /* send qd; keep it for the next tick's acceleration limit */
  memcpy(qd_prev, qd, sizeof qd);
}}
```

The fields of `{prefix}_params`:

{lowered.layout.describe()}

The options (`{prefix}_options`; `{prefix}_default_options()` gives those it was exported
with):

{TICK_OPTIONS.describe()}

Statuses (`enum {prefix}_status`; the negative ones leave qd_out untouched):

{TICK_STATUS_TABLE.describe(prefix.upper())}

`{prefix}_step_vector` takes the parameters as one vector; `{prefix}_servo_vector` runs a
closed loop with fixed targets (q += qd dt).

Build: `cc -std=c99 -O2 -Wall -Wextra -Werror my_program.c {prefix}.c -lm`.
"""


register_problem_export(VelocityController, ProblemExport(generate_controller, bind_controller,
                                                          "step"))
