"""The C source of whole IK solvers: kernels, the templates of ``c/`` filled in, the README.

A generated file holds what every problem shares once (``base.c.in``: the clock, checks of
numbers; ``ik_common.c.in``: options, restart guesses; ``qp.c.in``: the box QP, the dual
active-set QP with general rows), then one block per
problem (``ik_problem.c.in``, with ``ik_rows.c.in`` when it has constraints or collision
rows): its work struct, the attempts, restarts, and ``<symbol>_solve`` on the parameter vector.
The three ready-made problems (``ik_pose``, ``ik_position``, ``ik_position_roll``) add an entry
point that takes the target alone (``ik_ready.c.in``); an exported composed problem adds its
parameter struct and ``<prefix>_solve`` (``ik_composed.c.in``). Kernel inputs and outputs are
filled in by name (``@EVAL_IN_x@`` is the index of input "x" of the eval kernel), and every
constant the C shares with Python is filled in from the Python constant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.collision import CollisionModel
from optarm.compile import renamed
from optarm.compile.constants import constant_values
from optarm.compile.tables import c_literal
from optarm.compile.templates import fill, helper_flags, slots, template
from optarm.ik.kernels import cost_function, eval_function
from optarm.ik.options import IK_INFO, IK_OPTIONS
from optarm.ik.problem import Lowered, lower
from optarm.ik.result import IK_STATUSES
from optarm.ik.tasks import Pose, Position, PositionRoll, Task
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["ProblemCode", "problem_code", "ready_made", "common_source", "problem_source",
           "ready_source", "composed_source", "ready_code", "READY_MADE", "python_call"]

READY_MADE = {
    "position": (lambda: Position(np.zeros(3)), 3,
                 "Reach a position: target = (x, y, z) of the frame in the world [m]."),
    "position_roll": (lambda: PositionRoll(np.zeros(4)), 4,
                      "Reach a position and a roll angle: target = (x, y, z [m], roll [rad])."),
    "pose": (lambda: Pose(np.eye(4)), 16,
             "Reach a pose: target = the 4x4 homogeneous transform, column-major (16 numbers)."),
}
"""The ready-made problems (one task at the ee frame): (task factory, target size, doc)."""


def ready_made(kind: str) -> Task:
    """The task of a ready-made problem, at the ee frame (a zero target)."""
    return READY_MADE[kind][0]()


_VARIANT_OUTPUTS = ("A", "lo", "hi", "violation", "infeasibility", "step", "inside",
                    "cost_step")
"""Outputs of `kernels.eval_function` with constraints (A ... violation) or without."""


@dataclass(frozen=True)
class ProblemCode:
    """One problem's part of a generated file: its symbol, kernels and collision model.

    A problem in independent parts (`Lowered.parts`, without a collision model) has no
    kernels of its own: its `parts` have them, and its C solves them one after the other.
    """

    symbol: str
    lowered: Lowered
    kernels: dict[str, ca.Function]
    collision: CollisionModel | None
    description: str
    parts: tuple[ProblemCode, ...] = ()

    @property
    def leaves(self) -> list[ProblemCode]:
        """The problems whose C iterates: itself, or its parts."""
        return list(self.parts) or [self]

    @property
    def functions(self) -> list[ca.Function]:
        """The kernels, in the order they are generated."""
        return [f for leaf in self.leaves for f in leaf.kernels.values()]

    @property
    def rows(self) -> int:
        """The most rows a QP of it can have (constraints and pairs)."""
        pairs = 0 if self.collision is None else len(self.collision.pairs)
        return max(leaf.lowered.c.shape[0] + pairs for leaf in self.leaves)


def problem_code(robot: Robot, lowered: Lowered, symbol: str,
                 collision: CollisionModel | None, description: str) -> ProblemCode:
    """The kernels of a lowered problem named for `symbol` (and the collision model's)."""
    if lowered.parts and collision is None:
        parts = tuple(problem_code(robot, part.problem, f"{symbol}_{k}", None,
                                   f"part {k} of {symbol}")
                      for k, part in enumerate(lowered.parts))
        return ProblemCode(symbol, lowered, {}, None, description, parts)
    kernels = {"EVAL": renamed(eval_function(robot, lowered), f"{symbol}_eval"),
               "COST": renamed(cost_function(robot, lowered), f"{symbol}_cost")}
    if collision is not None:   # (q, obstacles) -> (d, J), and -> d for the line search
        kernels["CLEAR"] = renamed(collision.with_jacobian, f"{symbol}_clear")
        kernels["DIST"] = renamed(collision.function, f"{symbol}_clear_d")
    return ProblemCode(symbol, lowered, kernels, collision, description)


def common_source(robot: Robot, prefix: str, codes: list[ProblemCode]) -> tuple[str, str]:
    """What the problems `codes` of a file share: (source, header).

    The options struct, its defaults ("qp"'s, the robot's limits) and checks, the info struct
    and the status enum are written from their tables (`IK_OPTIONS`, `IK_INFO`,
    `IK_STATUSES`). Only the helpers the problems use are written (the exported C builds with
    -Wall -Wextra -Werror; so does the extension of `python_call`, with Python's headers).
    """
    codes = [leaf for c in codes for leaf in c.leaves]
    checks = {f.check for c in codes for f in c.lowered.layout.fields if f.size}
    rows = max(c.rows for c in codes)
    with_rows = any(c.lowered.constrained or c.collision is not None for c in codes)
    box = any(not c.lowered.constrained for c in codes)
    sizes = {"nq": robot.nq}
    values = {
        "P": prefix, "PU": prefix.upper(), "ROBOT": robot.name, "NQ": robot.nq,
        "ANGULAR": ", ".join("0" if k == "prismatic" else "1" for k in robot.joint_types),
        "ROWS": max(rows, 1), **constant_values(),
        **helper_flags(checks, box=box, box_cold=box, rows=with_rows, convexify=with_rows),
        "STATUS_ENUM": IK_STATUSES.c_enum(f"{prefix}_ik_status", f"{prefix.upper()}_IK"),
        "OPTIONS_STRUCT": IK_OPTIONS.c_typedef(f"{prefix}_ik_options", sizes),
        "INFO_STRUCT": IK_INFO.c_typedef(f"{prefix}_ik_info", sizes),
        "OPTIONS_DEFAULTS": IK_OPTIONS.c_defaults("o", sizes, {"lower": robot.lower,
                                                               "upper": robot.upper}),
    }
    values["OPTIONS_CHECKS"] = fill(IK_OPTIONS.c_checks("o", sizes), values)
    source = "".join(fill(template(name), values)
                     for name in ("base.c.in", "ik_common.c.in", "qp.c.in"))
    return source, fill(template("ik_header.h.in"), values)


def _parameter_doc(lowered: Lowered) -> str:
    return "\n".join(f"     [{f.offset}:{f.offset + f.size}] {f.name}: {f.doc}"
                     for f in lowered.layout.fields) or "     (none)"


def _parts_source(robot: Robot, prefix: str, code: ProblemCode,
                  values: dict[str, object]) -> str:
    """The C of a problem in parts: each part's, then the solve that runs them in turn."""
    source = "".join(problem_source(robot, prefix, part)[0] for part in code.parts)
    tables = []
    for k, part in enumerate(code.lowered.parts):
        for name, index in (("parameters", part.parameters), ("rows", part.rows)):
            tables.append(f"static const int {code.symbol}_{name}_{k}[{max(len(index), 1)}] "
                          f"= {{{', '.join(str(int(i)) for i in index) or '0'}}};")
    parts = code.lowered.parts
    return source + fill(template("ik_parts.c.in"), {
        **values, "PARTS": len(parts), "TABLES": "\n".join(tables),
        "SOLVERS": ", ".join(f"{p.symbol}_solve" for p in code.parts),
        "PARAMETER_TABLES": ", ".join(f"{code.symbol}_parameters_{k}"
                                      for k in range(len(parts))),
        "ROW_TABLES": ", ".join(f"{code.symbol}_rows_{k}" for k in range(len(parts))),
        "PART_NP": ", ".join(str(len(p.parameters)) for p in parts),
        "PART_NR": ", ".join(str(len(p.rows)) for p in parts),
        "PART_NP_MAX": max(max(len(p.parameters) for p in parts), 1),
        "PART_NR_MAX": max(max(len(p.rows) for p in parts), 1),
        "BATCH": fill(template("ik_batch.c.in"), values)})


def problem_source(robot: Robot, prefix: str, code: ProblemCode) -> tuple[str, str]:
    """The C of one problem (after `common_source`) and its header block."""
    lowered, s = code.lowered, code.symbol
    functions = code.functions
    cm = code.collision
    values = {
        "P": prefix, "PU": prefix.upper(), "S": s, "SU": s.upper(), "NQ": robot.nq,
        "NV": lowered.n, "NP": lowered.layout.size, "NP1": max(lowered.layout.size, 1),
        "NC": lowered.c.shape[0], "NC1": max(lowered.c.shape[0], 1),
        "NR": lowered.rows.shape[0], "CONSTRAINED": int(lowered.constrained),
        "WITH_CLEAR": int(cm is not None), "PAIRS": 1 if cm is None else len(cm.pairs),
        "OBSTACLES": 0 if cm is None else len(cm.parameters),
        "ACTIVE": ", ".join(str(k) for k in lowered.active), "DESCRIPTION": code.description,
        "SZ_ARG": max(f.sz_arg() for f in functions), "SZ_RES": max(f.sz_res() for f in functions),
        "SZ_IW": max(f.sz_iw() for f in functions), "SZ_W": max(f.sz_w() for f in functions),
        "CHECK_PARAMETERS": lowered.layout.c_check("p", f"{prefix}_ik"),
        "PARAMETER_DOC": _parameter_doc(lowered),
        **constant_values(),
        "SECONDARY": int(bool(lowered.polish)),
        "POLISH": "\n".join(f"  s.p_primary[{k}] = 0.0;" for k in lowered.polish),
    }
    # the outputs of one variant of the eval kernel, read only under #if in the other
    values.update({f"EVAL_OUT_{name}": 0 for name in _VARIANT_OUTPUTS})
    values["EVAL_IN_multipliers"] = 0
    for alias, f in code.kernels.items():
        values.update(slots(alias, f))
    for alias, names in (("CLEAR", (("IN", "q"), ("IN", "obstacles"), ("OUT", "d"),
                                    ("OUT", "J"))),
                         ("DIST", (("IN", "q"), ("IN", "obstacles"), ("OUT", "d")))):
        if alias not in code.kernels:   # referenced only under #if CLEAR
            values[alias + "_FN"] = "0"
            values.update({f"{alias}_{d}_{n}": 0 for d, n in names})
        else:
            values[alias + "_FN"] = code.kernels[alias].name()
    header = fill(template("ik_problem_header.h.in"), values)
    if code.parts:
        return _parts_source(robot, prefix, code, values), header
    rows = ""
    if lowered.constrained or cm is not None:
        rows = fill(template("ik_rows.c.in"), values)
    source = fill(template("ik_problem.c.in"), {**values, "ROWS_ATTEMPT": rows,
                                                 "BATCH": fill(template("ik_batch.c.in"),
                                                               values)})
    if cm is not None:
        header += fill(template("ik_problem_clear_header.h.in"), values)
    return source, header


def ready_source(robot: Robot, prefix: str, kind: str, code: ProblemCode) -> tuple[str, str]:
    """The entry point ``<prefix>_ik_<kind>(target, ...)`` of a ready-made problem."""
    _, size, doc = READY_MADE[kind]
    task = ready_made(kind)
    lowered = code.lowered
    defaults = lowered.parameters((task,), ())
    target = lowered.layout.fields[0]
    values = {"P": prefix, "PU": prefix.upper(), "S": code.symbol, "KIND": kind,
              "NQ": robot.nq, "NP1": max(lowered.layout.size, 1), "TARGET_SIZE": size,
              "TARGET_OFFSET": target.offset, "TASK_DOC": doc,
              "DEFAULTS": ", ".join(c_literal(x) for x in defaults)}
    return fill(template("ik_ready.c.in"), values), fill(template("ik_ready_header.h.in"),
                                                           values)


def composed_source(robot: Robot, prefix: str, code: ProblemCode,
                    parameters: np.ndarray) -> tuple[str, str]:
    """``<prefix>_params``, ``<prefix>_default_params`` and ``<prefix>_solve``.

    With a collision model the struct also holds ``obstacles`` and ``min_distance``.
    """
    layout = code.lowered.layout
    cm = code.collision
    struct = layout.c_struct(f"{prefix}_params")
    defaults = layout.c_defaults("p", parameters)
    args = "v, q_init, options"
    if cm is None:
        call = (f"  return {code.symbol}_solve({args}, {prefix.upper()}_IK_SQP, q_out, info, "
                "NULL, NULL, 0, NULL, NULL);")
    else:
        extra = (f"  double obstacles[{max(len(cm.parameters), 1)}];  /* the collision model's "
                 "obstacles (per sphere x, y, z, r; capsule a, b, r; plane n, offset) */\n"
                 "  double min_distance;  /* the clearance kept from collisions [m] */\n")
        struct = struct.replace(f"}} {prefix}_params;", f"{extra}}} {prefix}_params;")
        defaults += "".join(f"\n  p.obstacles[{k}] = {c_literal(x)};"
                            for k, x in enumerate(cm.parameters))
        defaults += f"\n  p.min_distance = {0.0!r};"
        call = (f"  return {code.symbol}_solve_clear(v, params->obstacles, params->min_distance, "
                "q_init, options, q_out, info, NULL, NULL, 0, NULL, NULL);")
    values = {"P": prefix, "PU": prefix.upper(), "NQ": robot.nq,
              "NP1": max(layout.size, 1), "DEFAULTS": defaults,
              "PACK": layout.c_pack("params", "v"), "CALL": call, "STRUCT": struct,
              "STRUCT_DOC": _parameter_doc(code.lowered), "DESCRIPTION": code.description}
    return fill(template("ik_composed.c.in"), values), fill(
        template("ik_composed_header.h.in"), values)


def python_call(prefix: str, code: ProblemCode, header: str, module: str) -> str:
    """The C of a Python extension module `module`: one call of the problem's solve.

    It calls ``<symbol>_solve``, and ``<symbol>_solve_clear`` when the problem has a collision
    model.
    """
    lowered, cm = code.lowered, code.collision
    return fill(template("ik_python.c.in"), {
        "MIN_CODE": min(IK_STATUSES.of_code),
        "FAILED_CODE": IK_STATUSES.code[Status.SOLVER_FAILED],
        "P": prefix, "S": code.symbol, "NQ": lowered.robot.nq, "NR": lowered.rows.shape[0],
        "NP1": max(lowered.layout.size, 1), "HEADER": header, "MODULE": module,
        "CLEAR": int(cm is not None), "OBSTACLES": 0 if cm is None else len(cm.parameters)})


def ready_code(robot: Robot, prefix: str, kind: str,
               collision: CollisionModel | None) -> ProblemCode:
    """The `ProblemCode` of a ready-made problem (symbol ``<prefix>_ik_<kind>``)."""
    task = ready_made(kind)
    return problem_code(robot, lower(robot, (task,), ()), f"{prefix}_ik_{kind}", collision,
                        f"{type(task).__name__} of the frame {robot.ee_frame}")
