"""Differential IK at control rate: one QP per tick over the composed tasks, within limits.

`VelocityController` is built once — its tasks lowered, its tick compiled — and `step(q)` then
returns, per control tick, the joint velocity that best moves every task towards its target
within the configuration, velocity and acceleration limits (`optarm.ik.velocity.limits`) and,
with a collision model, clear of collisions. New targets, weights and tolerances are numbers
of the tasks: set them between ticks, nothing is rebuilt. The tick is one call of C
(`optarm.ik.velocity.native`); without a compiler it runs in CasADi's virtual machine with a
qpsolvers backend (the ``qp`` extra).
"""

from __future__ import annotations

import ctypes
import inspect
import warnings
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import all_finite, as_vector
from optarm.collision import CollisionModel
from optarm.errors import CompilerError, InputError, brief
from optarm.ik.problem import Lowered, as_problem, lower
from optarm.ik.result import IKWarning
from optarm.ik.solvers import native as ik_native
from optarm.ik.tasks import Task
from optarm.ik.velocity.limits import Limits, ResolvedLimits
from optarm.ik.velocity.native import NativeTick, native_tick, options_type
from optarm.ik.velocity.options import (
    TICK_OPTIONS,
    TICK_STATUS_TABLE,
    TICK_STATUSES,
    default,
)
from optarm.ik.velocity.reference import ReferenceTick
from optarm.robot import Robot, as_robot
from optarm.status import Status

__all__ = ["VelocityController", "TickInfo", "velocity", "TICK_STATUSES"]

MIN_DT, MAX_DT = 1e-9, 10.0
"""The control ticks a controller takes [s]."""

_FROZEN = frozenset({"robot", "tasks", "lowered", "dt", "limits", "collision", "min_distance",
                     "margin", "damping", "collision_gain", "gains"})

_WHERE = "ik.VelocityController"


@dataclass(frozen=True)
class TickInfo:
    """What the last tick did.

    Attributes:
        status: one of `TICK_STATUSES` (a `optarm.status.Status`).
        rows: collision rows in its QP.
        error: the tasks' goal-error norm at q, before the step.
        solve_time: its time in C [s] (0 on the Python path).
    """

    status: Status
    rows: int
    error: float
    solve_time: float


class VelocityController:
    """Per-tick differential IK: ``qd = ctrl.step(q)``, then q ← q + qd·dt.

    Each tick minimises ½Σ‖W_k(J_k q̇·dt + g_k e_k)‖² + ½λ‖q̇·dt‖² over the tasks k (weights W,
    gains g, tolerances as dead zones; `optarm.ik.velocity.kernel`) within the `limits`, and,
    with `collision`, keeps every pair within `detection` of its clearance from closing faster
    than J_d q̇·dt ≥ −ξ(d − min_distance − margin).

    Args:
        robot: the robot.
        tasks: one `ik.Task` or a list (soft; ``secondary`` tasks have no meaning in one QP).
        dt: the control tick [s] (> 0).
        limits: an `ik.Limits` (default: configuration limits at gain 0.5 and the robot
            file's velocity limits).
        collision: a `CollisionModel` whose pairs the ticks keep clear (None: none).
        min_distance: the clearance [m] (>= 0).
        damping: λ >= 0 (1e-12: numerical stability only).
        gains: one gain in [0, 1] for every task, or one per task (default 1: each tick closes
            its whole error where nothing stands in the way).
        margin: a safety margin d_s [m] of the collision rows (>= 0).
        collision_gain: ξ in (0, 1].

    Attributes:
        tasks: the tasks (set their targets, weights and tolerances between ticks); robot, dt,
            limits, collision, min_distance, margin, damping, collision_gain, gains and
            lowered (the problem) are fixed at construction (a new controller for others).
    """

    def __init__(self, robot: Robot, tasks: Task | Sequence[Task], dt: float,
                 limits: Limits | None = None, collision: CollisionModel | None = None,
                 min_distance: float = default("min_distance"),
                 damping: float = default("damping"), gains: float | ArrayLike = 1.0,
                 margin: float = default("margin"),
                 collision_gain: float = default("collision_gain")):
        self.robot = robot = as_robot(robot, _WHERE)
        soft, hard = as_problem(tasks, (), _WHERE)
        if hard:
            raise InputError(f"{_WHERE} takes tasks only (each tick is one least-squares QP); "
                             f"the ik.Problem's constraints ({brief(hard[0])}"
                             f"{', ...' if len(hard) > 1 else ''}) are not imposed per tick: "
                             "give them as tasks, with a large weight.")
        if not soft:
            raise InputError(f"{_WHERE} needs at least one task.")
        for task in soft:
            if getattr(task, "secondary", False):
                raise InputError(f"{_WHERE}: {task!r} is secondary; one tick is one QP, where "
                                 "a secondary task is a weighted one: give it a weight instead.")
        self.tasks = soft
        self.lowered: Lowered = lower(robot, soft, hard)
        checked = {name: TICK_OPTIONS.member(name).check.python(name, value, _WHERE)
                   for name, value in (("dt", dt), ("min_distance", min_distance),
                                       ("margin", margin), ("damping", damping),
                                       ("collision_gain", collision_gain))}
        self.dt = checked["dt"]
        if not MIN_DT <= self.dt <= MAX_DT:   # (a denormal tick loses the velocity's digits)
            raise InputError(f"The 'dt' of {_WHERE} must be a control tick in "
                             f"[{MIN_DT:g}, {MAX_DT:g}] s. Got {self.dt!r}.")
        if limits is not None and not isinstance(limits, Limits):
            raise InputError(f"The 'limits' of {_WHERE} must be an ik.Limits. Got {limits!r}.")
        self.limits: ResolvedLimits = (limits or Limits()).resolve(robot)
        if collision is not None and not isinstance(collision, CollisionModel):
            raise InputError(f"The 'collision' of {_WHERE} must be a CollisionModel. "
                             f"Got {collision!r}.")
        if collision is not None and collision.robot is not robot:
            raise InputError(f"The collision model of {_WHERE} is of another robot "
                             f"({collision.robot.name}), not of {robot.name}.")
        self.collision = collision if collision is not None and collision.pairs else None
        self.min_distance, self.margin = checked["min_distance"], checked["margin"]
        self.damping, self.collision_gain = checked["damping"], checked["collision_gain"]
        self.gains = _gains(gains, len(soft))
        if self.collision is not None and self.min_distance + self.margin > self.collision.near:
            never = [p for p, why in self.collision.disabled.items() if why == "never"]
            if never:
                warnings.warn(f"{_WHERE}: min_distance + margin ({self.min_distance + self.margin}"
                              f" m) is beyond the collision model's near ({self.collision.near} "
                              f"m): its pairs left out as never near ({len(never)}) may come "
                              "closer than that; build the model with a larger near.",
                              IKWarning, stacklevel=2)
        self.parameters = self.lowered.parameters(soft, ()).copy()
        """The tasks' numbers, in the layout of the tick (the tasks write into it)."""
        owner = weakref.ref(self)
        for task, binding in zip(soft, self.lowered.layout.bindings(self.parameters, owner),
                                 strict=True):
            task.bind(binding)
        self._options = self.c_options()
        self._native = self._build()
        self._python = None if self._native is not None else ReferenceTick(
            robot, self.lowered, self.option_values(), self.collision)
        # its own record of the C tick (the tick is shared by controllers of one structure)
        self._record = None if self._native is None else self._native.new_info()
        self._addresses = None if self._native is None else (
            ctypes.addressof(self._options), ctypes.addressof(self._record))
        self._obstacles = None if self.collision is None or not self.collision.parameters.size \
            else self.collision.parameters
        self._qd = np.zeros(robot.nq)
        self._info = TickInfo(Status.OK, 0, float("nan"), 0.0)   # (the Python path's)

    def option_values(self) -> dict[str, object]:
        """Its options by C member (`optarm.ik.velocity.options.TICK_OPTIONS`)."""
        lim = self.limits
        return {"dt": self.dt, "damping": self.damping, "gains": self.gains,
                "configuration_gain": lim.configuration_gain, "lower": lim.lower,
                "upper": lim.upper, "velocity": lim.velocity, "acceleration": lim.acceleration,
                "min_distance": self.min_distance, "collision_gain": self.collision_gain,
                "detection": default("detection"), "margin": self.margin}

    def c_options(self) -> ctypes.Structure:
        """Its options as the C tick's ``<prefix>_options`` (a ctypes structure, new each call)."""
        return TICK_OPTIONS.fill(options_type(self.robot, self.robot.nq, len(self.tasks))(),
                                 self.option_values())

    def _build(self) -> NativeTick | None:
        if not ik_native.available_for(self.robot):
            return None
        try:
            return native_tick(self.robot, self.lowered, self.collision)
        except CompilerError as error:
            warnings.warn(f"{_WHERE}: the C tick did not build ({error}); the ticks run in "
                          "CasADi's virtual machine.", IKWarning, stacklevel=3)
            return None

    @property
    def obstacles(self) -> np.ndarray | None:
        """The collision model's obstacle parameters (None without one, or without obstacles)."""
        return self._obstacles

    def reset(self) -> None:
        """Start afresh: the acceleration limits from rest, the QP from a cold start."""
        self._qd = np.zeros(self.robot.nq)
        if self._record is not None:
            ctypes.memset(ctypes.addressof(self._record), 0, ctypes.sizeof(self._record))

    def step(self, q: ArrayLike, qd_prev: ArrayLike | None = None) -> np.ndarray:
        """One tick: the joint velocity (nq,) [rad/s, m/s] to apply for `dt` from q (nq,).

        `qd_prev` (default: what the last tick returned) anchors the acceleration limits.

        Raises:
            InputError: q or qd_prev not (nq,) finite numbers.
        """
        if type(q) is not np.ndarray or q.shape != self._qd.shape or q.dtype != float:
            q = as_vector("q", q, self.robot.nq, _WHERE)
        if qd_prev is None:
            qd_prev = self._qd
        elif (type(qd_prev) is not np.ndarray or qd_prev.shape != self._qd.shape
              or qd_prev.dtype != float):
            qd_prev = as_vector("qd_prev", qd_prev, self.robot.nq, _WHERE)
        if self._native is None:
            if not (all_finite(q) and all_finite(qd_prev)):
                self._raise(q, qd_prev)
            self._check_numbers()
            qd, *record = self._python.step(self.parameters, q, qd_prev)
            self._info = TickInfo(*record)
        else:
            qd = self._native.step(self.parameters, q, qd_prev, self._addresses,
                                   self._obstacles)
            if self._record.status < 0:
                self._raise(q, qd_prev)
        self._qd = qd
        return qd

    def end_error(self, q: ArrayLike) -> float:
        """The tasks' goal-error norm at q, as a tick would report it.

        Nothing is kept: the next tick's acceleration limit and working set are as before.
        """
        qd, record, addresses, info = self._qd, self._record, self._addresses, self._info
        if record is not None:
            self._record = type(record).from_buffer_copy(record)
            self._addresses = (addresses[0], ctypes.addressof(self._record))
        try:
            self.step(q)
            return self.info.error
        finally:
            self._qd, self._record, self._addresses, self._info = qd, record, addresses, info

    def loop_in_c(self, q0: np.ndarray, ticks: int) -> tuple[np.ndarray, ...] | None:
        """`ticks` ticks from q0 with the current targets as one call of C, or None (no C).

        Returns (q (ticks + 1, nq), qd (ticks, nq), errors (ticks + 1), statuses (ticks,)
        indices into `TICK_STATUSES`); see `optarm.ik.velocity.servo`.
        """
        if self._native is None:
            return None
        code, q, qd, errors, statuses = self._native.servo(self.parameters, q0, ticks,
                                                          self._options, self.obstacles)
        if code < 0:
            self._raise(q0, np.zeros(self.robot.nq))
        self._qd = qd[-1].copy() if ticks else np.zeros(self.robot.nq)
        return q, qd, errors, statuses

    def _check_numbers(self) -> None:
        for task in self.tasks:   # (names a target a fast assignment left unusable)
            task.check_target(np.array(task.target))

    def _raise(self, q: np.ndarray, qd_prev: np.ndarray) -> None:
        for name, value in (("q", q), ("qd_prev", qd_prev)):
            if not all_finite(value):
                raise InputError(f"The '{name}' argument of {_WHERE}.step must be finite. "
                                 f"Got {value.tolist()}.")
        self._check_numbers()
        raise InputError(f"{_WHERE}.step: the C tick refused its inputs "
                         f"({TICK_STATUS_TABLE.status(self._record.status)}).")

    @property
    def info(self) -> TickInfo:
        """The last tick's `TickInfo` (read from C on demand)."""
        if self._native is None:
            return self._info
        i = self._record
        return TickInfo(TICK_STATUS_TABLE.status(i.status), i.rows, i.error, i.solve_time)


def _fixed(name: str) -> property:
    """An attribute set once, in the constructor (the C tick's options are made from it)."""
    private = f"_fixed_{name}"

    def get(self: VelocityController) -> object:
        return self.__dict__[private]

    def set(self: VelocityController, value: object) -> None:
        if private in self.__dict__:
            raise InputError(f"The '{name}' of an {_WHERE} is fixed at construction (its C "
                             "tick was set up with it): build a new controller for another.")
        self.__dict__[private] = value
    return property(get, set, doc=f"The controller's {name} (fixed at construction).")


for _name in _FROZEN:
    setattr(VelocityController, _name, _fixed(_name))


def _gains(gains: float | ArrayLike, count: int) -> np.ndarray:
    try:
        array = np.array(gains, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"The 'gains' of {_WHERE} must be numbers. Got {gains!r}.") from None
    if array.ndim == 0:
        array = np.full(count, float(array))
    if array.shape != (count,) or not np.all((array >= 0) & (array <= 1)):
        raise InputError(f"The 'gains' of {_WHERE} must be one number in [0, 1] or one per "
                         f"task ({count}). Got {np.atleast_1d(gains).tolist()}.")
    return array


def velocity(robot: Robot, q: ArrayLike, tasks: Task | Sequence[Task], dt: float,
             qd_prev: ArrayLike | None = None, **options) -> np.ndarray:
    """One tick without keeping a controller: ``VelocityController(...).step(q, qd_prev)``.

    The lowered problem and the compiled tick are built once per robot and structure either
    way; a loop should keep a `VelocityController` (no options to check per tick).

    Args:
        robot: the robot.
        q: (nq,) joint positions [rad, m].
        tasks: one `ik.Task` or a list of them.
        dt: the control tick [s] (> 0).
        qd_prev: (nq,) the previous tick's velocity [rad/s, m/s], anchoring the acceleration
            limits (default zero).
        **options: keyword arguments of `VelocityController` (limits, collision,
            min_distance, damping, gains, margin, collision_gain).

    Returns:
        (nq,) the joint velocity [rad/s, m/s] to apply for `dt` from q.

    Raises:
        InputError: an option `VelocityController` does not take, or a malformed argument.
    """
    unknown = sorted(set(options) - _OPTIONS)
    if unknown:
        raise InputError(f"ik.velocity has no option {unknown[0]!r}; its options are those of "
                         f"ik.VelocityController: {sorted(_OPTIONS)}.")
    return VelocityController(robot, tasks, dt, **options).step(q, qd_prev)


_OPTIONS = frozenset(inspect.signature(VelocityController).parameters) - {"robot", "tasks", "dt"}

