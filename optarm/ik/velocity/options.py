"""The control tick's tables: its C options, its info record and its statuses, declared once.

`TICK_OPTIONS` is ``<prefix>_options`` of the compiled tick (its declaration, ctypes mirror,
defaults and C checks are generated from it, `optarm.compile.tables`); its defaults are the
defaults of `VelocityController` and `ik.Limits` too, which read them from here.
"""

from __future__ import annotations

from optarm.compile.constants import COLLISION_GAIN, DETECTION
from optarm.compile.tables import (
    GAIN,
    NON_NEGATIVE,
    POSITIVE,
    POSITIVE_OR_INF,
    Check,
    Member,
    StatusRow,
    StatusTable,
    Struct,
)
from optarm.status import Status

__all__ = ["TICK_OPTIONS", "TICK_INFO", "TICK_STATUS_TABLE", "TICK_STATUSES", "default"]

_SHARE = Check("float", 0.0, 1.0)

TICK_OPTIONS = Struct((
    Member("dt", "double", "the tick [s] (> 0): qd_out * dt is the step", default=1e-3,
           check=POSITIVE),
    Member("damping", "double", "lambda >= 0: lambda |qd dt|^2 added to the cost",
           default=1e-12, check=NON_NEGATIVE),
    Member("gains", "double", "per task, in [0, 1]: the fraction of its error to close",
           "tasks", 1.0, _SHARE),
    Member("configuration_gain", "double", "g_c in (0, 1]: g_c (lower - q) <= qd dt <= g_c "
           "(upper - q)", default=0.5, check=GAIN),
    Member("lower", "double", "joint limits (-HUGE_VAL/HUGE_VAL for none)", "nq",
           check=Check("float", infinite=True)),
    Member("upper", "double", "the upper joint limits", "nq", check=Check("float",
                                                                          infinite=True)),
    Member("velocity", "double", "|qd| <= this (> 0; HUGE_VAL: none)", "nq",
           check=POSITIVE_OR_INF),
    Member("acceleration", "double", "|qd - qd_prev| <= this dt (> 0; HUGE_VAL: none)", "nq",
           float("inf"), POSITIVE_OR_INF),
    Member("min_distance", "double", "collision pairs keep d >= this [m] (>= 0)", default=0.0,
           check=NON_NEGATIVE),
    Member("collision_gain", "double", "xi in (0, 1]: J_d qd dt >= -xi (d - min_distance - "
           "margin)", default=COLLISION_GAIN, check=GAIN),
    Member("detection", "double", "pairs within min_distance + this [m] get a row (>= 0)",
           default=DETECTION, check=NON_NEGATIVE),
    Member("margin", "double", "safety margin d_s [m] (>= 0)", default=0.0,
           check=NON_NEGATIVE)),
    extra_checks=("for (j = 0; j < @NQ@; ++j) if (o->lower[j] > o->upper[j]) return -1;",))
"""``<prefix>_options`` of a tick (lower, upper and velocity: the robot's by default)."""

TICK_INFO = Struct((
    Member("status", "int", "as returned (the ticks that return a negative status set it too)"),
    Member("rows", "int", "collision rows in the QP"),
    Member("error", "double", "the tasks' goal-error norm at q (before the step)"),
    Member("solve_time", "double", "wall time [s] (monotonic clock)"),
    Member("active", "int", "in and out, per joint the tick moves: 0 free, 1 at its lower "
           "bound, 2 at its upper bound (the box QP's working set, warm-starting the next tick)",
           "nq")))
"""``<prefix>_info``: what a tick did (kept from tick to tick)."""

TICK_STATUS_TABLE = StatusTable([
    StatusRow(Status.OK, 0, "OK", "qd_out is the tick's QP solution within every limit"),
    StatusRow(Status.CLAMPED, 1, "CLAMPED", "some joint's limits did not intersect (a q outside "
              "its range, a qd_prev beyond its velocity limit): the closest feasible velocity"),
    StatusRow(Status.INFEASIBLE, 2, "INFEASIBLE", "the collision rows and the limits cannot "
              "hold together: the pairs inside their clearance are only kept from closing "
              "(J_d qd >= 0), or, if even that fails, qd_out stops (the limits' point nearest "
              "zero)"),
    StatusRow(Status.SOLVER_FAILED, 3, "SOLVER_FAILED", "the QP failed (e.g. damping 0 at a "
              "singularity): qd_out stops"),
    StatusRow(Status.OUTSIDE_LIMITS, 4, "OUTSIDE_LIMITS", "q is outside some joint's "
              "configuration limits (while its limits intersect): qd_out, the QP's solution "
              "within them, moves it back in"),
    StatusRow(Status.BAD_INPUT, -1, "BAD_INPUT", "a NaN/inf q or qd_prev, a target that is no "
              "rotation, a negative weight or tolerance, no obstacles for a collision model: "
              "qd_out untouched"),
    StatusRow(Status.BAD_OPTIONS, -2, "BAD_OPTIONS", "dt <= 0, a gain outside its range, lower "
              "> upper, a velocity or acceleration limit <= 0, ...: qd_out untouched"),
])
"""The statuses of a tick (``<prefix>_status``)."""

TICK_STATUSES = tuple(row.status for row in TICK_STATUS_TABLE if row.code >= 0)
"""What a tick reports, in code order (a `ServoLog`'s statuses index into it)."""


def default(name: str) -> float:
    """The default of the option `name` (`TICK_OPTIONS`)."""
    return TICK_OPTIONS.member(name).default
