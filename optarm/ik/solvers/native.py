"""Whole IK solves in C: the iterations, line search, box QP, restarts and time budget in one call.

For a robot and a task kind (and frame), two CasADi kernels of the symbolic model — the
iteration's data (`problem.qp_function`) and the cost (`problem.cost_function`) — are
generated as C, and a C driver written once for every robot (``c/ik_common.c.in``,
``c/ik_task.c.in``: the iteration, optarm's box QP (the active-set method of
`optarm.ik.boxqp`), the line search, restarts, time budget) runs the sequential QP within the
joint limits (or the unconstrained Gauss-Newton iteration) around them. It uses only the C
standard library and libm, keeps no mutable global state, and is the same code that
`optarm.codegen` exports (``ik_pose``, ``ik_position``, ``ik_position_roll``).

Restart guesses come from SplitMix64 seeded with `seed`: guess k is, joint by joint, ``lo + (hi
− lo)·u`` with u the next number of the generator (its top 53 bits over 2⁵³) and [lo, hi] the
limits (an unbounded side spans a full turn); `optarm.ik.restarts.restart_guesses` is the same
sequence in Python, used by the methods that restart in Python.
"""

from __future__ import annotations

import ctypes
import dataclasses
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.compile import c_name, cached_library, jit_enabled, renamed
from optarm.compile.background import Build, in_background, submit
from optarm.ik.options import IKOptions
from optarm.ik.problem import cost_function, function_name, qp_function
from optarm.ik.tasks import Pose, Position, PositionRoll, Task
from optarm.robot import built_once

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["NativeSolver", "native_solver", "available", "kernels", "c_source", "C_STATUSES",
           "SQP", "GAUSS_NEWTON", "EXPORTED_TASKS", "TEMPLATES", "LOG_CAP"]

TEMPLATES = Path(__file__).parent / "c"
"""The C driver's templates."""

SQP, GAUSS_NEWTON = 0, 1
"""The `method` argument of the C solve: sequential QP in the limits, or Gauss-Newton."""

C_STATUSES = {0: "converged", 1: "local_minimum", 2: "max_iter", 3: "line_search_failed",
              4: "diverged", 5: "solver_failed", -1: "bad_input", -2: "bad_options"}
"""The C status codes and the `IKResult` statuses they stand for."""

EXPORTED_TASKS = {"position": Position(np.zeros(3)), "position_roll": PositionRoll(np.zeros(4)),
                  "pose": Pose(np.eye(4))}
"""The task kinds with an exported C solver, at the ee frame."""

LOG_CAP = 100_000
"""At most this many iterates of the returned attempt are logged (errors, gradients)."""


_TARGET_INPUT = {"position": 3, "position_roll": 4, "pose": 16}
_TARGET_DOC = {
    "position": "Reach a position: target = (x, y, z) of the frame in the world [m].",
    "position_roll": "Reach a position and a roll angle: target = (x, y, z [m], roll [rad]).",
    "pose": "Reach a pose: target = the 4x4 homogeneous transform, column-major (16 numbers).",
}



def kernels(robot: Robot, task: Task, prefix: str, kind: str) -> list[ca.Function]:
    """The C solver's CasADi kernels of the symbolic model.

    ``<prefix>_ik_<kind>_eval`` (`problem.qp_function`: the iteration's QP data, step and
    costs) and ``<prefix>_ik_<kind>_cost`` (`problem.cost_function`, for the line search).
    The box QP is the driver's own C (``c/ik_common.c.in``), the active-set method of
    `optarm.ik.boxqp` with an early exit.
    """
    return [renamed(qp_function(robot, task), f"{prefix}_ik_{kind}_eval"),
            renamed(cost_function(robot, task), f"{prefix}_ik_{kind}_cost")]


def _literal(x: float) -> str:
    return "HUGE_VAL" if x == np.inf else "-HUGE_VAL" if x == -np.inf else repr(float(x))


def _fill(template: str, values: dict[str, object]) -> str:
    for key, value in values.items():
        template = template.replace(f"@{key}@", str(value))
    return template


_NOT_IN_C = {"collision", "min_distance"}   # the C solvers have no collision rows (yet)


def option_defaults(options_type: type[IKOptions]) -> dict[str, object]:
    """The plain defaults of an options class (e.g. `QPOptions`): those of the C options."""
    return {f.name: f.default for f in dataclasses.fields(options_type)
            if f.default is not dataclasses.MISSING and f.name not in _NOT_IN_C}


def c_source(robot: Robot, kinds: list[str], prefix: str, functions: list[ca.Function],
             defaults: dict[str, object]) -> tuple[str, str]:
    """The C driver for `kinds` (after the kernels in `functions`) and its header block.

    `defaults` (see `option_defaults`) are those of ``<prefix>_ik_default_options``.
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
    }
    source = _fill((TEMPLATES / "ik_common.c.in").read_text(), values)
    header = _fill((TEMPLATES / "ik_header.h.in").read_text(), values)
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
    return header + source, header  # the .c file declares what it defines, as the .h


class _Info(ctypes.Structure):
    _fields_ = [("iterations", ctypes.c_int), ("restarts", ctypes.c_int),
                ("error", ctypes.c_double), ("solve_time", ctypes.c_double)]


def options_type(nq: int) -> type[ctypes.Structure]:
    """The ctypes mirror of ``<prefix>_ik_options`` for nq joints."""
    vector = ctypes.c_double * nq
    return type(f"IKOptions{nq}", (ctypes.Structure,), {"_fields_": [
        ("tolerance", ctypes.c_double), ("error_tolerance", ctypes.c_double),
        ("max_iter", ctypes.c_int), ("restarts", ctypes.c_int),
        ("time_budget", ctypes.c_double), ("seed", ctypes.c_uint64),
        ("line_search", ctypes.c_int), ("damping", ctypes.c_double),
        ("error_damping", ctypes.c_double), ("beta", ctypes.c_double),
        ("weight", ctypes.c_double), ("q_posture", vector), ("lower", vector),
        ("upper", vector)]})


class NativeSolver:
    """The compiled solver of one task kind and frame, called through ctypes.

    `solve` is for one target (preallocated buffers: not thread-safe); `batch` runs many,
    across threads (each thread its own buffers; ctypes releases the GIL during the call).
    """

    def __init__(self, robot: Robot, task: Task, library: Path, prefix: str, kind: str):
        self.nq, self.nt = robot.nq, task.target_size
        self.library = library
        self._lib = ctypes.CDLL(str(library))
        self._solve = getattr(self._lib, f"{prefix}_ik_{kind}_solve")
        self._solve.restype = ctypes.c_int
        self._solve.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p]
        self._batch = getattr(self._lib, f"{prefix}_ik_{kind}_batch")
        self._batch.restype = None
        self._batch.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        self.Options = options_type(self.nq)
        self._parameters = np.zeros(self.nt)
        self._q_init = np.zeros(self.nq)
        self._q_out = np.zeros(self.nq)
        self._info = _Info()
        self._count = ctypes.c_int()
        self._recent: dict[tuple, tuple] = {}
        self._log_capacity = 0
        self._grow_log(256)

    def _grow_log(self, capacity: int) -> None:
        self._log_capacity = capacity
        self._errors = np.zeros(2 * capacity)
        self._gradients = np.zeros(2 * capacity)
        self._pointers = (self._parameters.ctypes.data, self._q_init.ctypes.data,
                          self._q_out.ctypes.data, ctypes.addressof(self._info),
                          self._errors.ctypes.data, self._gradients.ctypes.data,
                          ctypes.addressof(self._count))

    def options(self, o: IKOptions, lower: np.ndarray, upper: np.ndarray, restarts: int,
                time_budget: float | None, seed: int) -> ctypes.Structure:
        """The C options of validated `IKOptions` (and the limits and restart settings).

        The last few are kept: the same options object gives the same structure at once.
        """
        key = (id(o), restarts, time_budget, seed, id(lower), id(upper))
        hit = self._recent.get(key)
        if hit is not None and hit[0] is o:
            return hit[1]
        c = self._fill(o, lower, upper, restarts, time_budget, seed)
        if len(self._recent) > 8:
            self._recent.clear()
        self._recent[key] = (o, c, lower, upper)
        return c

    def _fill(self, o: IKOptions, lower: np.ndarray, upper: np.ndarray, restarts: int,
              time_budget: float | None, seed: int) -> ctypes.Structure:
        c = self.Options()
        c.tolerance, c.error_tolerance, c.max_iter = o.tol, o.error_tol, o.max_iter
        c.restarts = restarts
        c.time_budget = np.inf if time_budget is None else time_budget
        c.seed = seed
        c.line_search = int(getattr(o, "line_search", False))
        c.damping = getattr(o, "damping", 1e-8)
        c.error_damping = getattr(o, "error_damping", 0.0)
        c.beta = getattr(o, "beta", 0.5)
        c.weight = o.weight
        c.q_posture[:], c.lower[:], c.upper[:] = o.q_posture, lower, upper
        return c

    def solve(self, parameters: np.ndarray, q_init: np.ndarray, options: ctypes.Structure,
              method: int) -> tuple:
        """One solve, with the log of the returned attempt.

        Returns (status, q, iterations, restarts, error, solve_time, errors, gradients).
        """
        needed = min(options.max_iter + 2, LOG_CAP)
        if needed > self._log_capacity:
            self._grow_log(needed)
        self._parameters[:] = parameters
        self._q_init[:] = q_init
        p, q0, q_out, info, errors, gradients, count = self._pointers
        code = self._solve(p, q0, ctypes.addressof(options), method, q_out, info, errors,
                           gradients, self._log_capacity, count)
        count = self._count.value
        info = self._info
        return (C_STATUSES[code], self._q_out.copy(), info.iterations, info.restarts,
                info.error, info.solve_time, self._errors[:count].copy(),
                self._gradients[:count].copy())

    def batch(self, parameters: np.ndarray, q_init: np.ndarray, options: ctypes.Structure,
              method: int, workers: int,
              seeds: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """N solves: (codes (N,), q (N, nq), iterations, restarts, error, solve_time (N,)).

        `q_init` is (nq,) for all or (N, nq); `seeds` (N,) overrides the options' seed.
        """
        count = len(parameters)
        parameters = np.ascontiguousarray(parameters, dtype=float)
        q_init = np.ascontiguousarray(q_init, dtype=float)
        stride = 0 if q_init.ndim == 1 else self.nq
        seeds = None if seeds is None else np.ascontiguousarray(seeds, dtype=np.uint64)
        q_out = np.zeros((count, self.nq))
        infos = (_Info * max(count, 1))()
        codes = np.zeros(count, dtype=np.intc)
        size = ctypes.sizeof(_Info)

        def run(start: int, stop: int) -> None:
            start, stop = int(start), int(stop)
            self._batch(stop - start, parameters[start:].ctypes.data,
                        q_init[start:].ctypes.data if stride else q_init.ctypes.data, stride,
                        ctypes.addressof(options),
                        None if seeds is None else seeds[start:].ctypes.data, method,
                        q_out[start:].ctypes.data, ctypes.addressof(infos) + start * size,
                        codes[start:].ctypes.data)

        edges = np.linspace(0, count, max(1, min(workers, count)) + 1).astype(int)
        if len(edges) == 2:
            run(0, count)
        else:
            with ThreadPoolExecutor(len(edges) - 1) as pool:
                list(pool.map(run, edges[:-1], edges[1:]))
        fields = np.array([(i.iterations, i.restarts, i.error, i.solve_time)
                           for i in infos[:count]]).reshape(count, 4)
        return (codes, q_out, fields[:, 0].astype(int), fields[:, 1].astype(int), fields[:, 2],
                fields[:, 3])


def available() -> bool:
    """Whether the C solvers can be built here (a compiler, and OPTARM_JIT not "0")."""
    return jit_enabled()


@built_once(key=lambda robot: ())
def available_for(robot: Robot) -> bool:
    """`available()`, decided once per robot at its first solve.

    As the robot's functions decide whether they compile at their first call.
    """
    return available()


class _Slot:
    """A solver that is built, or being built in the background (`optarm.compile.background`)."""

    def __init__(self, robot: Robot, task: Task, library: Path | None, build: Build | None,
                 prefix: str):
        self.robot, self.task, self.prefix = robot, task, prefix
        self.build = build
        self.solver = None if library is None else NativeSolver(robot, task, library, prefix,
                                                                 task.kind)

    def get(self, wait: bool) -> NativeSolver | None:
        if self.solver is None and self.build is not None and (wait or self.build.done()):
            build, self.build = self.build, None
            library = build.result()   # None when it failed (it warned)
            if library is not None:
                self.solver = NativeSolver(self.robot, self.task, library, self.prefix,
                                           self.task.kind)
        return self.solver


@built_once(key=lambda robot, task, defaults: (function_name(robot, task), defaults))
def _slot(robot: Robot, task: Task, defaults: tuple[tuple[str, object], ...]) -> _Slot:
    kind = task.kind
    prefix = "optarm"
    name = f"ik_{c_name(function_name(robot, task))}"
    functions = kernels(robot, task, prefix, kind)
    source, header = c_source(robot, [kind], prefix, functions, dict(defaults))
    label = f"the {name} solver for {robot.name}"

    def build() -> Path:
        return cached_library(functions, name, source, header, label=label)

    if in_background(functions):
        return _Slot(robot, task, None, submit(("ik", id(robot), name, defaults), label, build),
                     prefix)
    return _Slot(robot, task, build(), None, prefix)


def native_solver(robot: Robot, task: Task, defaults: tuple[tuple[str, object], ...],
                  wait: bool = True) -> NativeSolver | None:
    """The robot's compiled solver of a task kind and frame (built once, cached on disk).

    `defaults` (the items of `option_defaults`) are written into its default options. A small
    solver is compiled at the first call; a large one (`optarm.compile.background`) in the
    background: with ``wait=False`` this returns None until that build is done (and for good
    if it failed), so the caller can run its Python path meanwhile. A build that takes longer
    than `optarm.compile.store.SLOW_BUILD` seconds says so on stderr.
    """
    return _slot(robot, task, defaults).get(wait)


def readme(robot: Robot, prefix: str, kinds: list[str], defaults: dict[str, object]) -> str:
    """The generated README's section on the whole IK solvers."""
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
"""
