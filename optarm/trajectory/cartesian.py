"""A straight Cartesian line tracked at position, velocity or acceleration level.

The end effector follows p_d(t) = p0 + s(t)·(p1 − p0), with s a rest-to-rest quintic time law
from 0 to 1 over the duration (the lab's section 2.5, "Cartesian trajectory"):

- ``level="position"``: IK at every sample (Gauss-Newton, warm-started from the previous
  sample); q̇ and q̈ by finite differences;
- ``level="velocity"``: q̇ = J⁺(ẋ_d − K_p e) + N·k_0(q_p − q), integrated;
- ``level="acceleration"``: q̈ = J⁺(ẍ_d − J̇q̇ − K_d ė − K_p e) + N·(k_0(q_p − q) − k_d q̇),
  integrated with the lab's improved Euler,

where e = x(q) − x_d is the task error, J⁺ the damped pseudo-inverse and N = I − J⁺J the
null-space projector that keeps a redundant arm near its posture q_p (default: the start
configuration). The task follows the robot: position only by default; ``task="position_roll"``
also holds the start's roll; ``task="pose"`` holds the start's orientation. The whole
trajectory is one call of a compiled CasADi function (`casadi.Function.mapaccum` over the
samples).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_vector, sample_count
from optarm.compile import Evaluator, fast_evaluator
from optarm.errors import InputError
from optarm.ik import IKWarning, Pose, Position, PositionRoll, Task, solve
from optarm.ik.kernels import GAUSS_NEWTON_STEPS, gauss_newton_steps
from optarm.ik.problem import lower
from optarm.ik.tasks import symbolic_robot
from optarm.robot import Robot, as_robot, built_once
from optarm.rotations import rpy_from_matrix
from optarm.status import Status
from optarm.symbolic import cholesky_solve
from optarm.trajectory.quintic import Quintic

__all__ = ["LineTracking", "track_line", "LEVELS", "TASKS", "DEFAULT_GAINS"]

LEVELS = ("position", "velocity", "acceleration")
TASKS = {"position": Position, "position_roll": PositionRoll, "pose": Pose}

DEFAULT_GAINS = {"kp_velocity": 50.0, "kp": 400.0, "kd": 40.0, "k_posture": 1.0,
                 "kd_posture": 2.0, "damping": 1e-10}
"""Default gains: K_p of the velocity level [1/s]; K_p [1/s²] and K_d [1/s] of the
acceleration level (critically damped at 20 rad/s); the null-space posture gains; the
pseudo-inverse damping."""

# A sample whose task error exceeds this is not on the line: the tracking failed there.
REACH_TOLERANCE = 1e-3


@dataclass(frozen=True)
class LineTracking:
    """The result of `track_line`.

    Attributes:
        t: (N,) times [s].
        q, qd, qdd: (N, nq) joint trajectories.
        positions: (N, 3) end-effector positions [m].
        desired: (N, 3) desired positions on the line [m].
        max_deviation: largest distance of the end effector from the segment [m].
        max_error: largest distance from the desired point at the same time [m].
        status: "tracked", or "unreachable" when the line leaves the arm's reach.
        failed_at: time of the first sample off the line (None when tracked).
        level: the level used.
        run_time: wall time [s].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    positions: np.ndarray
    desired: np.ndarray = field(repr=False)
    max_deviation: float = 0.0
    max_error: float = 0.0
    status: str = "tracked"
    failed_at: float | None = None
    level: str = "position"
    run_time: float = 0.0


def distance_to_segment(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(N,) distances of points (N, 3) from the segment start–end [m].

    Args:
        points: (N, 3) points [m].
        start: (3,) one end of the segment [m].
        end: (3,) the other end [m] (equal to `start`: distances to that point).

    Returns:
        (N,) distance of each point from its nearest point on the segment [m].
    """
    d = end - start
    length2 = float(d @ d)
    s = np.zeros(len(points)) if length2 == 0 else np.clip((points - start) @ d / length2, 0, 1)
    return np.linalg.norm(points - (start + s[:, None] * d), axis=1)


def _task_targets(kind: str, positions: np.ndarray, T_start: np.ndarray) -> np.ndarray:
    """(N, target size) task targets along the line (column-major), orientation held."""
    n = len(positions)
    if kind == "position":
        return positions
    if kind == "position_roll":
        roll = rpy_from_matrix(T_start[:3, :3])[0]
        return np.column_stack([positions, np.full(n, roll)])
    T = np.tile(T_start.ravel("F"), (n, 1))
    T[:, 12:15] = positions
    return T


@built_once(key=lambda robot, task, n_samples: (task.fingerprint(), n_samples))
def _position_evaluator(robot: Robot, task: Task, n_samples: int) -> Evaluator:
    chunk = gauss_newton_steps(robot, lower(robot, (task,), ()))
    return fast_evaluator(chunk.mapaccum(f"{chunk.name()}_track_{n_samples}", n_samples))


def _position_level(robot: Robot, task: Task, targets: np.ndarray, q0: np.ndarray,
                    tol: float) -> np.ndarray:
    """IK at every sample in one call: the chunked Gauss-Newton mapped over the samples."""
    lowered = lower(robot, (task,), ())
    active = list(lowered.active)
    rows = lowered.items[0].rows
    ev = _position_evaluator(robot, task, len(targets))
    ev.input["x"][:] = q0[active]
    ev.input["p"][...] = np.column_stack([targets, np.ones((len(targets), rows)),
                                          np.zeros((len(targets), rows))]).T
    for name, value in (("q_posture", q0[active]), ("weight", 0.0), ("damping", 1e-8),
                        ("tol", tol), ("budget", GAUSS_NEWTON_STEPS)):
        ev.input[name][...] = np.reshape(value, (-1, 1)) if np.ndim(value) else value
    ev.evaluate()
    q = np.tile(q0, (len(targets), 1))
    q[:, active] = ev.output["x_next"].T
    return q


@built_once(key=lambda robot, task, level, dt: (level, task.fingerprint(), dt))
def _rate_step(robot: Robot, task: Task, level: str, dt: float) -> ca.Function:
    """One velocity- or acceleration-level tracking step as a CasADi function (cached)."""
    model = robot.symbolic
    n = robot.nq
    q, qd = model.q, model.qd
    shape = task.target.shape
    target = ca.SX.sym("target", *(shape if len(shape) == 2 else (shape[0], 1)))
    view = symbolic_robot(robot)
    e = ca.vec(task.error(view, target))
    J = task.jacobian(view, target, e)
    target = ca.vec(target)
    m = e.shape[0]
    xd_dot, xd_ddot = ca.SX.sym("xd_dot", m), ca.SX.sym("xd_ddot", m)
    q_p = ca.SX.sym("q_posture", n)
    gains = ca.SX.sym("gains", 6)
    kp_v, kp, kd, k0, kd0, lam = (gains[i] for i in range(6))
    JJt = J @ J.T + lam * ca.SX.eye(m)

    def pinv(v):
        return J.T @ cholesky_solve(JJt, v)
    N = ca.SX.eye(n) - J.T @ cholesky_solve(JJt, J)
    if level == "velocity":
        qd_cmd = pinv(xd_dot - kp_v * e) + N @ (k0 * (q_p - q))
        outputs = [q + qd_cmd * dt, qd_cmd, ca.SX.zeros(n)]
    else:
        e_dot = J @ qd - xd_dot
        jdot_qdot = ca.jtimes(J @ qd, q, qd)
        qdd = pinv(xd_ddot - jdot_qdot - kd * e_dot - kp * e) + N @ (k0 * (q_p - q) - kd0 * qd)
        outputs = [q + qd * dt + 0.5 * qdd * dt**2, qd + qdd * dt, qdd]
    state = ca.vertcat(q, qd)
    return ca.Function(
        f"track_{level}_step", [state, target, xd_dot, xd_ddot, q_p, gains],
        [ca.vertcat(outputs[0], outputs[1]), ca.vertcat(q, qd, outputs[2], ca.norm_2(e))])


@built_once(key=lambda robot, task, level, dt, n_samples: (level, task.fingerprint(), dt,
                                                           n_samples))
def _rate_evaluator(robot: Robot, task: Task, level: str, dt: float, n_samples: int) -> Evaluator:
    f = _rate_step(robot, task, level, dt).mapaccum(
        f"track_{level}_{task.kind()}_{n_samples}", n_samples)
    return fast_evaluator(f)


def _rate_level(robot: Robot, task: Task, level: str, dt: float, targets: np.ndarray,
                rates: np.ndarray, accelerations: np.ndarray, q0: np.ndarray,
                gains: dict) -> tuple:
    ev = _rate_evaluator(robot, task, level, dt, len(targets))
    n = robot.nq
    ev.inputs[0][:] = np.concatenate([q0, np.zeros(n)])
    ev.inputs[1][...] = targets.T
    ev.inputs[2][...] = rates.T
    ev.inputs[3][...] = accelerations.T
    ev.inputs[4][...] = q0[:, None]
    ev.inputs[5][...] = np.array([gains[k] for k in ("kp_velocity", "kp", "kd", "k_posture",
                                                     "kd_posture", "damping")])[:, None]
    ev.evaluate()
    record = ev.outputs[1]
    return record[:n].T.copy(), record[n:2 * n].T.copy(), record[2 * n:3 * n].T.copy()


def track_line(robot: Robot, start_point: ArrayLike, end_point: ArrayLike, duration: float,
               level: str = "position", dt: float = 1e-3, q_init: ArrayLike | None = None,
               task: str = "position", gains: dict | None = None) -> LineTracking:
    """Track the straight segment start_point → end_point in `duration` seconds.

    Args:
        robot: the `optarm.Robot`.
        start_point: (3,) start of the segment in the world [m].
        end_point: (3,) end of the segment in the world [m].
        duration: T > 0 [s]; the time law is a rest-to-rest quintic.
        level: "position", "velocity" or "acceleration".
        dt: sample time [s].
        q_init: (nq,) configuration to start from; the arm is first put on the start point by
            IK from it (default: IK from the middle of the joint range).
        task: "position", "position_roll" (hold the start's roll) or "pose" (hold the start's
            orientation).
        gains: overrides of `DEFAULT_GAINS`.

    Returns:
        A `LineTracking`; a line the arm cannot follow has status "unreachable" and says when.

    Raises:
        InputError: malformed arguments, or a start point the arm cannot reach.
    """
    where = "trajectory.track_line"
    robot = as_robot(robot, where)
    p0 = as_vector("start_point", start_point, 3, where)
    p1 = as_vector("end_point", end_point, 3, where)
    duration = as_float("duration", duration, where, minimum=0.0, strict=True)
    dt = as_float("dt", dt, where, minimum=0.0, strict=True)
    if level not in LEVELS:
        raise InputError(f"The 'level' option of {where} must be one of {', '.join(LEVELS)}. "
                         f"Got {level!r}.")
    if task not in TASKS:
        raise InputError(f"The 'task' option of {where} must be one of {', '.join(TASKS)}. "
                         f"Got {task!r}.")
    if gains is not None and not isinstance(gains, dict):
        raise InputError(f"The 'gains' of {where} must be a dict of {', '.join(DEFAULT_GAINS)}. "
                         f"Got {gains!r}.")
    gains = {**DEFAULT_GAINS, **(gains or {})}
    unknown = sorted(set(gains) - set(DEFAULT_GAINS))
    if unknown:
        raise InputError(f"Unknown gains {unknown} for {where}; known: {', '.join(DEFAULT_GAINS)}.")
    gains = {k: as_float(f"gains['{k}']", v, where, minimum=0.0) for k, v in gains.items()}
    sample_count(duration, dt, where)   # refuse a dt too small for the duration at once
    guess = robot.mid_limits if q_init is None else as_vector("q_init", q_init, robot.nq, where)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IKWarning)
        on_line = solve(robot, Position(p0), guess, line_search=True)
    if not on_line.converged:
        raise InputError(f"The start point {p0.tolist()} of {where} is out of reach from q_init "
                         f"(IK error {on_line.error:.3g} m).")
    q0 = on_line.q
    law = Quintic(0.0, 1.0, duration)
    t, s, s_dot, s_ddot = (a.reshape(-1) for a in law.sample(dt))
    direction = p1 - p0
    desired = p0 + s[:, None] * direction
    T0 = robot.fk(q0)
    targets = _task_targets(task, desired, T0)
    task_obj = Pose(T0) if task == "pose" else TASKS[task](targets[0])  # its structure
    if level == "position":
        q = _position_level(robot, task_obj, targets, q0, tol=1e-10)
        qd = np.gradient(q, t, axis=0)
        qdd = np.gradient(qd, t, axis=0)
    else:
        m = task_obj.size or 0
        rates = np.zeros((len(t), m))
        accelerations = np.zeros((len(t), m))
        # the pose task's position rows are in the target's (the start's) frame
        along = T0[:3, :3].T @ direction if task == "pose" else direction
        rates[:, :3] = s_dot[:, None] * along
        accelerations[:, :3] = s_ddot[:, None] * along
        q, qd, qdd = _rate_level(robot, task_obj, level, dt, targets, rates, accelerations,
                                 q0, gains)
    positions = np.array([robot.fk(qi)[:3, 3] for qi in q])
    errors = np.linalg.norm(positions - desired, axis=1)
    off = np.flatnonzero(~(errors <= REACH_TOLERANCE))
    return LineTracking(
        t=t, q=q, qd=qd, qdd=qdd, positions=positions, desired=desired,
        max_deviation=float(distance_to_segment(positions, p0, p1).max()),
        max_error=float(errors.max()), status="tracked" if off.size == 0 else Status.UNREACHABLE,
        failed_at=None if off.size == 0 else float(t[off[0]]), level=level,
        run_time=time.perf_counter() - start)
