"""Forward simulation of the arm: the lab's improved explicit Euler, damping, end-stops.

One step is a CasADi function (`step_function`) of the symbolic model:

    q̈ = M⁻¹(τ − c − g),  τ = τ_ext − b·q̇ + τ_stops
    q̇ ← q̇ + q̈·dt,       q ← q + q̇·dt + ½·q̈·dt²     (q̇ of the start of the step)

with end-stops as a spring-damper acting only beyond a limit (the lab's section 3.7). Without
a torque callback, steps run by chunks (`casadi.Function.mapaccum`) compiled to C, so a
simulation is a handful of calls, not one Python iteration per step.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import all_finite, as_float, as_vector, per_joint, sample_count
from optarm.compile import Evaluator, fast_evaluator, register_exportable
from optarm.errors import InputError, SolveWarning, brief
from optarm.robot import Robot, as_robot, built_once
from optarm.status import Status

__all__ = ["EndStops", "SimulationLog", "run", "step_function", "STEPS_PER_CALL"]

STEPS_PER_CALL = 100
"""Steps per call of the chunked simulation."""


@dataclass(frozen=True)
class EndStops:
    """Joint end-stops: a spring-damper torque active only beyond a limit.

    Beyond the upper limit the torque is ``−stiffness·(q − upper) − damping·q̇`` (and
    symmetrically below the lower one); zero within the range.

    Args:
        lower, upper: (nq,) limits [rad, m]; ±inf for a joint without end-stop.
        stiffness: N·m/rad (scalar or per joint).
        damping: N·m·s/rad (scalar or per joint).
    """

    lower: ArrayLike
    upper: ArrayLike
    stiffness: ArrayLike = 1e4
    damping: ArrayLike = 1e2


@dataclass(frozen=True)
class SimulationLog:
    """What `run` recorded at every sample.

    Attributes:
        t: (N+1,) times [s].
        q, qd, qdd: (N+1, nq) joint positions, velocities, accelerations.
        energy: (N+1,) kinetic + potential energy [J] (end-stop springs excluded).
        run_time: wall time of the simulation [s].
        status: "ok", or "diverged" when a state stopped being finite (the log then ends at
            the last finite sample); diverged_at: the time of the first non-finite sample [s].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    energy: np.ndarray
    run_time: float = field(default=0.0)
    status: Status = Status.OK
    diverged_at: float | None = None


@built_once()
def step_function(robot: Robot) -> ca.Function:
    """One simulation step as a CasADi function (built once per robot).

    Inputs ``q, qd, tau (external torque), dt, damping (nv), lower, upper, stiffness (nv),
    stop_damping (nv)``; outputs ``q_next, qd_next, qdd`` (at the start of the step) and
    ``energy`` (kinetic + potential at the start of the step).

    Beyond a limit, a joint stop adds −stiffness·(q − limit) − stop_damping·qd to the torque;
    the viscous damping adds −damping·qd. Then q_next = q + qd·dt + ½qdd·dt² and
    qd_next = qd + qdd·dt.

    Args:
        robot: the robot (its ``forward_dynamics`` and ``energy`` functions).

    Returns:
        The CasADi function ``simulation_step``, cached per robot.
    """
    n = robot.nq
    fd = robot.functions["forward_dynamics"]
    energy = robot.functions["energy"]
    q, qd, tau = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("tau", n)
    dt, b = ca.SX.sym("dt"), ca.SX.sym("damping", n)
    lower, upper = ca.SX.sym("lower", n), ca.SX.sym("upper", n)
    k_stop, d_stop = ca.SX.sym("stiffness", n), ca.SX.sym("stop_damping", n)
    above = ca.fmax(q - upper, 0)
    below = ca.fmin(q - lower, 0)
    beyond = ca.logic_or(above > 0, below < 0)
    tau_stops = -k_stop * (above + below) - beyond * d_stop * qd
    qdd = fd(q, qd, tau - b * qd + tau_stops)
    kinetic, potential = energy(q, qd)
    return ca.Function(
        "simulation_step", [q, qd, tau, dt, b, lower, upper, k_stop, d_stop],
        [q + qd * dt + 0.5 * qdd * dt**2, qd + qdd * dt, qdd, kinetic + potential],
        ["q", "qd", "tau", "dt", "damping", "lower", "upper", "stiffness", "stop_damping"],
        ["q_next", "qd_next", "qdd", "energy"],
    )


@built_once()
def _chunk_function(robot: Robot) -> ca.Function:
    """`STEPS_PER_CALL` steps in one call: states accumulated, per-step outputs as columns."""
    n = robot.nq
    step = step_function(robot)
    state = ca.SX.sym("state", 2 * n)
    args = [ca.SX.sym(step.name_in(i), step.size1_in(i)) for i in range(2, step.n_in())]
    q_next, qd_next, qdd, energy = step(state[:n], state[n:], *args)
    flat = ca.Function("simulation_step_flat", [state, *args],
                       [ca.vertcat(q_next, qd_next), ca.vertcat(state, qdd, energy)])
    return flat.mapaccum("simulation_chunk", STEPS_PER_CALL)


@built_once()
def _evaluators(robot: Robot) -> tuple[Evaluator, Evaluator]:
    return tuple(fast_evaluator(f) for f in (step_function(robot), _chunk_function(robot)))


def _limit(name: str, value: ArrayLike, n: int, where: str) -> np.ndarray:
    """(n,) limits that may be ±inf (no end-stop) but not NaN."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"The '{name}' option of {where} must be numbers. "
                         f"Got {value!r}.") from None
    if array.shape != (n,) or np.isnan(array).any():
        raise InputError(f"The '{name}' option of {where} must have shape ({n},) without NaN. "
                         f"Got {array.tolist()}.")
    return array


def run(robot: Robot, q0: ArrayLike, qd0: ArrayLike, duration: float, dt: float = 1e-3,
        damping: ArrayLike = 0.0, end_stops: EndStops | None = None,
        torque: Callable[[float, np.ndarray, np.ndarray], ArrayLike] | None = None
        ) -> SimulationLog:
    """Simulate the arm from (q0, q̇0) for `duration` seconds.

    Args:
        robot: the `optarm.Robot`.
        q0: (nq,) initial joint positions [rad, m].
        qd0: (nq,) initial joint velocities [rad/s, m/s].
        duration: simulated time [s] (> 0); the number of steps is round(duration / dt).
        dt: time step [s] (> 0).
        damping: viscous joint damping b [N·m·s/rad], scalar or (nq,): τ = −b·q̇.
        end_stops: optional `EndStops`.
        torque: optional external torque τ(t, q, q̇) -> (nq,) [N·m], called every step.

    Returns:
        A `SimulationLog` with N + 1 samples.

    Raises:
        InputError: a malformed argument, a torque callback returning the wrong shape, or a
            start state whose dynamics are not finite (a velocity whose energy overflows).
    """
    where = "simulate.run"
    robot = as_robot(robot, where)
    n = robot.nq
    q = as_vector("q0", q0, n, where)
    qd = as_vector("qd0", qd0, n, where)
    duration = as_float("duration", duration, where, minimum=0.0, strict=True)
    dt = as_float("dt", dt, where, minimum=0.0, strict=True)
    b = per_joint("damping", damping, n, where)
    if end_stops is None:
        lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
        k_stop = d_stop = np.zeros(n)
    elif isinstance(end_stops, EndStops):
        lower = _limit("end_stops.lower", end_stops.lower, n, where)
        upper = _limit("end_stops.upper", end_stops.upper, n, where)
        if (lower > upper).any():
            raise InputError(f"The end_stops of {where} need lower <= upper for every joint. "
                             f"Got lower {lower.tolist()}, upper {upper.tolist()}.")
        k_stop = per_joint("end_stops.stiffness", end_stops.stiffness, n, where)
        d_stop = per_joint("end_stops.damping", end_stops.damping, n, where)
    else:
        raise InputError(f"The 'end_stops' option of {where} must be a simulate.EndStops or None.")
    if torque is not None and not callable(torque):
        raise InputError(f"The 'torque' option of {where} must be a callable tau(t, q, qd) -> "
                         f"({n},) or None. Got {torque!r}.")
    steps = sample_count(duration, dt, where)
    start = time.perf_counter()
    single, chunk = _evaluators(robot)
    # Parameters: inputs 3.. of the step, 2.. of the chunk (whose columns are the steps).
    for i, value in enumerate([dt, b, lower, upper, k_stop, d_stop]):
        single.inputs[3 + i][...] = value
        chunk.inputs[2 + i][...] = np.reshape(value, (-1, 1))
    q_log = np.empty((steps + 1, n))
    qd_log = np.empty((steps + 1, n))
    qdd_log = np.empty((steps + 1, n))
    energy = np.empty(steps + 1)
    k = 0
    if torque is None:
        chunk.inputs[1][...] = 0.0
        state_in, (state_out, record) = chunk.inputs[0], chunk.outputs
        state_in[:n], state_in[n:] = q, qd
        while steps - k >= STEPS_PER_CALL:
            chunk.evaluate()
            q_log[k:k + STEPS_PER_CALL] = record[:n].T
            qd_log[k:k + STEPS_PER_CALL] = record[n:2 * n].T
            qdd_log[k:k + STEPS_PER_CALL] = record[2 * n:3 * n].T
            energy[k:k + STEPS_PER_CALL] = record[3 * n]
            state_in[:] = state_out[:, -1]
            k += STEPS_PER_CALL
            if not np.isfinite(record).all() or not np.isfinite(state_in).all():
                break   # diverged: the log is cut below
        q, qd = state_in[:n].copy(), state_in[n:].copy()
    q_in, qd_in, tau_in = single.inputs[0], single.inputs[1], single.inputs[2]
    q_next, qd_next, qdd_out, energy_out = single.outputs
    tau_in[:] = 0.0
    filled = steps + 1
    for i in range(k, steps + 1):  # the remaining steps (all of them with a torque callback)
        if not (all_finite(q) and all_finite(qd)):
            filled = i
            break
        q_in[:], qd_in[:] = q, qd
        if torque is not None:
            returned = torque(i * dt, q.copy(), qd.copy())
            try:
                value = np.asarray(returned, dtype=float)
            except (TypeError, ValueError):
                raise InputError(f"The 'torque' callback of {where} must return {n} numbers. "
                                 f"Got {returned!r}.") from None
            if value.shape != (n,):
                raise InputError(f"The 'torque' callback of {where} must return shape ({n},). "
                                 f"Got {value.shape}.")
            tau_in[:] = value
        single.evaluate()
        q_log[i], qd_log[i], qdd_log[i], energy[i] = q, qd, qdd_out, energy_out[0]
        q, qd = q_next.copy(), qd_next.copy()
    return _finite_part(SimulationLog(t=np.arange(filled) * dt, q=q_log[:filled],
                                      qd=qd_log[:filled], qdd=qdd_log[:filled],
                                      energy=energy[:filled],
                                      run_time=time.perf_counter() - start),
                        dt, filled < steps + 1, where)


def _finite_part(log: SimulationLog, dt: float, cut: bool, where: str) -> SimulationLog:
    """The log up to its first non-finite sample, marked "diverged" (with a warning).

    `cut`: the run stopped early because the next state was not finite.
    """
    finite = (np.isfinite(log.q).all(axis=1) & np.isfinite(log.qd).all(axis=1)
              & np.isfinite(log.qdd).all(axis=1) & np.isfinite(log.energy))
    if finite.all() and not cut:
        return log
    m = len(finite) if finite.all() else int(np.argmin(finite))
    if m == 0:   # (not one finite sample: the start itself)
        raise InputError(f"The start state of {where} has no finite dynamics (its energy or "
                         f"acceleration overflows: q0 = {brief(log.q[0].tolist())}, qd0 = "
                         f"{brief(log.qd[0].tolist())}); give a smaller velocity.")
    at = m * dt
    warnings.warn(f"{where} diverged at t = {at:.6g} s (a state stopped being finite; a "
                  f"smaller dt, less damping or softer end-stops may help); the log ends there.",
                  SolveWarning, stacklevel=3)
    return SimulationLog(t=log.t[:m], q=log.q[:m], qd=log.qd[:m], qdd=log.qdd[:m],
                         energy=log.energy[:m], run_time=log.run_time, status=Status.DIVERGED,
                         diverged_at=at)


register_exportable("simulation_step", step_function)
