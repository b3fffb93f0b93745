"""The differential-IK tick in C: its source from the templates of ``c/``, built and called.

A tick's C file holds the shared helpers (``optarm/ik/solvers/c/base.c.in``: the clock and
checks; ``qp.c.in``: the box QP and the dual active-set QP for collision rows), the tick kernel
and, with a collision model, its distance kernel (CasADi's C), then ``c/tick.c.in``:
``<prefix>_default_options``, ``<prefix>_step_vector`` (bounds, QP, status). The in-process
library adds the CPython call of ``c/tick_python.c.in``; an export adds the parameter struct
and ``<prefix>_step`` (``c/tick_params.c.in``).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.collision import CollisionModel
from optarm.compile import cached_library, renamed
from optarm.compile.constants import constant_values
from optarm.compile.native import load_module, python_flags
from optarm.compile.templates import fill, helper_flags, slots, template
from optarm.ik.problem import Lowered
from optarm.ik.velocity.kernel import gain_rows, tick_function
from optarm.ik.velocity.options import TICK_INFO, TICK_OPTIONS, TICK_STATUS_TABLE
from optarm.robot import built_once

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["TickCode", "tick_code", "tick_source", "params_source", "python_source",
           "options_type", "info_type", "NativeTick", "native_tick", "robot_defaults",
           "PREFIX"]

PREFIX = "optarm_tick"
"""The C prefix of the in-process tick libraries."""


@dataclass(frozen=True)
class TickCode:
    """One tick's part of a generated file: its prefix, problem, kernels and collision model."""

    prefix: str
    lowered: Lowered
    kernels: dict[str, ca.Function]
    collision: CollisionModel | None
    description: str

    @property
    def functions(self) -> list[ca.Function]:
        """The kernels, in the order they are generated."""
        return list(self.kernels.values())


def tick_code(robot: Robot, lowered: Lowered, prefix: str,
              collision: CollisionModel | None) -> TickCode:
    """The kernels of a tick named for `prefix` (and the collision model's distances)."""
    kernels = {"TICK": renamed(tick_function(robot, lowered), f"{prefix}_kernel")}
    if collision is not None:
        kernels["CLEAR"] = renamed(collision.with_jacobian, f"{prefix}_clear")
    description = ", ".join(item.name for item in lowered.items)
    return TickCode(prefix, lowered, kernels, collision, description)


def _sizes(robot: Robot, lowered: Lowered) -> dict[str, int]:
    return {"nq": robot.nq, "tasks": _tasks(lowered)}


def _values(robot: Robot, code: TickCode, defaults: dict[str, object]) -> dict[str, object]:
    lowered, cm, p = code.lowered, code.collision, code.prefix
    tasks = _tasks(lowered)
    functions = code.functions
    sizes = _sizes(robot, lowered)
    values = {
        "P": p, "PU": p.upper(), "ROBOT": robot.name, "NQ": robot.nq, "NV": lowered.n,
        "NP": lowered.layout.size, "NP1": max(lowered.layout.size, 1),
        "NR": lowered.residual.shape[0], "NR1": max(lowered.residual.shape[0], 1),
        "NROWS1": max(lowered.rows.shape[0], 1), "NG": tasks, "NG1": max(tasks, 1),
        "GAIN_ROWS": ", ".join(str(k) for k in gain_rows(lowered)),
        "ACTIVE": ", ".join(str(k) for k in lowered.active), "DESCRIPTION": code.description,
        "WITH_CLEAR": int(cm is not None), "PAIRS": 1 if cm is None else len(cm.pairs),
        "ROWS": 1 if cm is None else max(len(cm.pairs), 1),
        "OBSTACLES": 0 if cm is None else len(cm.parameters),
        "OBSTACLES1": 1 if cm is None else max(len(cm.parameters), 1),
        "SZ_ARG": max(f.sz_arg() for f in functions), "SZ_RES": max(f.sz_res() for f in functions),
        "SZ_IW": max(f.sz_iw() for f in functions), "SZ_W": max(f.sz_w() for f in functions),
        "CHECK_PARAMETERS": lowered.layout.c_check("p", f"{p}_ik"),
        "STATUS_ENUM": TICK_STATUS_TABLE.c_enum(f"{p}_status", p.upper()),
        "OPTIONS_STRUCT": TICK_OPTIONS.c_typedef(f"{p}_options", sizes),
        "INFO_STRUCT": TICK_INFO.c_typedef(f"{p}_info", sizes),
        "OPTIONS_DEFAULTS": TICK_OPTIONS.c_defaults("o", sizes, defaults),
        **constant_values(),
        **helper_flags({f.check for f in lowered.layout.fields if f.size}, box=True,
                       box_cold=False, rows=cm is not None, convexify=False),
    }
    values["OPTIONS_CHECKS"] = fill(TICK_OPTIONS.c_checks("o", sizes), values)
    for alias, f in code.kernels.items():
        values.update(slots(alias, f))
    if cm is None:   # referenced only under #if CLEAR
        values.update({"CLEAR_FN": "0", "CLEAR_IN_q": 0, "CLEAR_IN_obstacles": 0,
                       "CLEAR_OUT_d": 0, "CLEAR_OUT_J": 0})
    else:
        values["CLEAR_FN"] = code.kernels["CLEAR"].name()
    return values


def robot_defaults(robot: Robot) -> dict[str, object]:
    """The C options' defaults the robot gives (`TICK_OPTIONS` has the others): its limits."""
    return {"lower": robot.lower, "upper": robot.upper,
            "velocity": np.where(robot.velocity_limit > 0, robot.velocity_limit, np.inf)}


def tick_source(robot: Robot, code: TickCode, defaults: dict[str, object]) -> tuple[str, str]:
    """The C (after the kernels') and header of a tick: helpers, options, the step.

    `defaults` (C members by name: at least those of `robot_defaults`) override the table's in
    ``<prefix>_default_options()``.
    """
    values = _values(robot, code, defaults)
    source = "".join(fill(template(name), values) for name in ("base.c.in", "qp.c.in"))
    return source + fill(template("tick.c.in"), values), fill(template("tick_header.h.in"),
                                                              values)


def params_source(robot: Robot, code: TickCode, parameters: np.ndarray) -> tuple[str, str]:
    """``<prefix>_params``, ``<prefix>_default_params`` and ``<prefix>_step`` (an export)."""
    layout = code.lowered.layout
    values = {"P": code.prefix, "PU": code.prefix.upper(), "NQ": robot.nq,
              "NP1": max(layout.size, 1), "STRUCT": layout.c_struct(f"{code.prefix}_params"),
              "DEFAULTS": layout.c_defaults("p", parameters), "PACK": layout.c_pack("params", "v"),
              "STRUCT_DOC": "\n".join(f"     {f.name}: {f.doc}" for f in layout.fields)
              or "     (none)"}
    return fill(template("tick_params.c.in"), values), fill(
        template("tick_params_header.h.in"), values)


def python_source(robot: Robot, code: TickCode, header: str, module: str) -> str:
    """The C of the CPython extension `module` calling ``<prefix>_step_vector``."""
    values = _values(robot, code, robot_defaults(robot))
    return fill(template("tick_python.c.in"), {**values, "HEADER": header, "MODULE": module})


def _tasks(lowered: Lowered) -> int:
    return sum(1 for item in lowered.items if not item.hard)


@built_once(key=lambda robot, nq, tasks: (nq, tasks))
def options_type(robot: Robot, nq: int, tasks: int) -> type[ctypes.Structure]:
    """The ctypes mirror of ``<prefix>_options`` for nq joints and `tasks` gains."""
    return TICK_OPTIONS.ctypes("TickOptions", {"nq": nq, "tasks": tasks})


@built_once(key=lambda robot, nq: nq)
def info_type(robot: Robot, nq: int) -> type[ctypes.Structure]:
    """The ctypes mirror of ``<prefix>_info`` for nq joints."""
    return TICK_INFO.ctypes("TickInfo", {"nq": nq})


_P = ctypes.c_void_p


class NativeTick:
    """A compiled tick: ``step(p, q, qd_prev, options, obstacles) -> qd``, info in `info`.

    One per robot, problem and collision model, shared by the controllers of that structure;
    each keeps its own `new_info()` record (status, working set) and passes it to `step`.
    """

    def __init__(self, robot: Robot, lowered: Lowered, library: Path, module: str | None):
        self.nq = robot.nq
        self.library = library
        self._lib = ctypes.CDLL(str(library))
        self._step = getattr(self._lib, f"{PREFIX}_step_vector")
        self._step.restype = ctypes.c_int
        self._step.argtypes = [_P, _P, _P, _P, _P, _P, _P]
        self._servo = getattr(self._lib, f"{PREFIX}_servo_vector")
        self._servo.restype = ctypes.c_int
        self._servo.argtypes = [_P, _P, ctypes.c_int, _P, _P, _P, _P, _P, _P]
        loaded = None if module is None else load_module(library, module)
        self._call = None if loaded is None else loaded.step
        self._info_type = info_type(robot, robot.nq)

    def new_info(self) -> ctypes.Structure:
        """A zeroed ``<prefix>_info`` (a cold start); each caller keeps its own, tick to tick."""
        return self._info_type()

    def step(self, parameters: np.ndarray, q: np.ndarray, qd_prev: np.ndarray,
             addresses: tuple[int, int], obstacles: np.ndarray | None) -> np.ndarray:
        """One tick (a negative status: qd is zeros).

        `addresses` are those of the caller's ``<prefix>_options`` and of its ``<prefix>_info``
        (`new_info`), which gets the status and the rest.
        """
        options, address = addresses
        if self._call is not None:
            out = self._call(parameters, q, qd_prev, options, obstacles, address)
            if out is not NotImplemented:
                return out
        parameters = np.ascontiguousarray(parameters, dtype=float)
        q = np.ascontiguousarray(q, dtype=float)
        qd_prev = np.ascontiguousarray(qd_prev, dtype=float)
        out = np.zeros(self.nq)
        self._step(parameters.ctypes.data, q.ctypes.data, qd_prev.ctypes.data, options,
                   None if obstacles is None else np.ascontiguousarray(
                       obstacles, dtype=float).ctypes.data,
                   out.ctypes.data, address)   # (a negative code goes into the record too)
        return out

    def servo(self, parameters: np.ndarray, q0: np.ndarray, ticks: int,
              options: ctypes.Structure, obstacles: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """A closed loop in C: (code, q (ticks + 1, nq), qd (ticks, nq), errors, statuses)."""
        parameters = np.ascontiguousarray(parameters, dtype=float)
        q0 = np.ascontiguousarray(q0, dtype=float)
        q = np.zeros((ticks + 1, self.nq))
        qd = np.zeros((ticks, self.nq))
        errors = np.zeros(ticks + 1)
        statuses = np.zeros(ticks, dtype=np.intc)
        if obstacles is not None:
            obstacles = np.ascontiguousarray(obstacles, dtype=float)
        code = self._servo(parameters.ctypes.data, q0.ctypes.data, ticks,
                           ctypes.addressof(options),
                           None if obstacles is None else obstacles.ctypes.data, q.ctypes.data,
                           qd.ctypes.data, errors.ctypes.data, statuses.ctypes.data)
        return code, q, qd, errors, statuses


def _key(robot, lowered, collision):
    return (lowered.digest, None if collision is None else collision.digest)


@built_once(key=_key)
def native_tick(robot: Robot, lowered: Lowered,
                collision: CollisionModel | None) -> NativeTick:
    """The compiled tick of a lowered problem (built once, cached on disk).

    Raises:
        CompilerError: no compiler, or the compilation failed.
    """
    code = tick_code(robot, lowered, PREFIX, collision)
    source, header = tick_source(robot, code, robot_defaults(robot))
    name = f"tick_{lowered.digest[:16]}" + ("" if collision is None
                                            else f"_clear_{collision.digest[:12]}")
    flags = python_flags()
    module = None if flags is None else f"_optarm_{name}"
    extra = {} if flags is None else {
        "flags": flags,
        "companions": ((f"{module}.c", python_source(robot, code, f"{name}.h", module)),)}
    library = cached_library(code.functions, name, header + source, header,
                             label=f"the differential-IK tick of {lowered.named()} for "
                                   f"{robot.name}", replaces=True, **extra)
    return NativeTick(robot, lowered, library, module)
