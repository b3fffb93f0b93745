"""Trajectory optimization with hard limits: `optimize` and its result, `Trajectory`.

A rest-to-rest motion from a start configuration to a goal (a configuration, or an IK task the
end state must meet), found by fatrop (which exploits the stage structure) or IPOPT on the
multiple-shooting NLP of `optarm.trajectory.transcription`: joint, velocity, acceleration and
jerk limits hold between knots too, torques from the symbolic RNEA within the effort limits at
every knot. Infeasible or failed solves return `converged=False` with a status and a warning.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_array, as_float, as_int, as_vector
from optarm.collision import CollisionModel
from optarm.errors import InputError, SolveWarning
from optarm.ik import Task, solve
from optarm.ik.problem import lower
from optarm.robot import as_robot
from optarm.trajectory.limits import TrajectoryLimits, trajectory_limits
from optarm.trajectory.quintic import Quintic
from optarm.trajectory.transcription import COSTS, Layout, transcription

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Trajectory", "optimize", "SOLVERS", "MAX_KNOTS"]

SOLVERS = ("fatrop", "ipopt")
MAX_KNOTS = 2000
_CONSTRAINT_TOL = 1e-6   # largest constraint violation of a converged result (scaled rows)
_MIN_STEP = 1e-5         # the smallest interval length [s] of a free-time motion
_MAX_DURATION = 1e4      # the longest free-time motion [s]


@dataclass
class Trajectory:
    """An optimized motion: knots and the exact piecewise polynomial between them.

    Attributes:
        status: "converged", "infeasible", "max_iter", "solver_failed", "solver_error" (the
            solver raised, e.g. fatrop on a problem shape it does not take; IPOPT is tried
            next) or "constraint_violation" (the solver stopped on a point that breaks a
            limit). A goal task with more rows than joints (a pose on a 4-joint arm) goes to
            IPOPT at once (fatrop does not take it; `attempts` says "not_applicable").
        converged: status == "converged".
        duration: [s]; solve_time: wall time of the solver call [s]; iterations.
        solver: "fatrop" or "ipopt"; model: "acceleration" or "jerk".
        t: (K,) knot times [s]; q, qd, qdd: (K, nq) at the knots (q̈ of the acceleration model
            is the interval's, the last knot's that of the last interval); tau: (K, nq) torques
            RNEA(q, q̇, q̈) at the knots [N·m]; controls: (K−1, nq) q̈ or jerk per interval.
        limits: the limits it was solved with; cost: the objective value.
        attempts: (solver, status, iterations, solve time) of each solver call (a fatrop
            failure followed by IPOPT, see `optimize`'s fallback); solve_time is their sum.
    """

    status: str
    duration: float
    solve_time: float
    iterations: int
    solver: str
    model: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    controls: np.ndarray
    limits: TrajectoryLimits
    cost: float
    attempts: list[tuple[str, str, int, float]]

    @property
    def converged(self) -> bool:
        """Whether the solve converged to a point within every limit."""
        return self.status == "converged"

    def sample(self, times: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ (len(times), nq) of the represented motion at `times` (clamped to [0, T])."""
        t = np.clip(np.atleast_1d(as_array("times", times, "Trajectory.sample")), 0.0,
                    self.duration)
        h = self.t[1] - self.t[0]
        k = np.minimum((t / h).astype(int), len(self.t) - 2)
        s = (t - self.t[k])[:, None]
        u = self.controls[k]
        q, qd = self.q[k], self.qd[k]
        if self.model == "acceleration":
            return q + qd * s + u * s**2 / 2, qd + u * s, u.copy()
        a = self.qdd[k]
        return (q + qd * s + a * s**2 / 2 + u * s**3 / 6, qd + a * s + u * s**2 / 2, a + u * s)


def _weights(cost: str | dict[str, float], duration: float | None) -> np.ndarray:
    where = "trajectory.optimize"
    if isinstance(cost, str):
        cost = {cost: 1.0}
    if not isinstance(cost, dict) or not cost:
        raise InputError(f"The 'cost' argument of {where} must be one of {list(COSTS)} or a "
                         f"dict of weights over them. Got {cost!r}.")
    unknown = [k for k in cost if k not in COSTS]
    if unknown:
        raise InputError(f"Unknown cost {unknown} in {where}; the costs are {list(COSTS)}.")
    weights = np.array([as_float(f"cost['{k}']", cost.get(k, 0.0), where, 0.0) for k in COSTS])
    if not weights.any():
        raise InputError(f"The cost weights of {where} must not all be zero.")
    if duration is None and weights[0] == 0:
        raise InputError(f"{where} needs a 'duration' unless the cost includes 'time'.")
    if duration is not None and weights[0] > 0:
        raise InputError(f"The 'time' cost of {where} needs duration=None (free final time).")
    return weights


def _goal(robot: Robot, goal, q_start: np.ndarray, limits: TrajectoryLimits,
          collision: CollisionModel | None = None, min_distance: float = 0.0):
    """(q_goal guess, task or None).

    A task goal's guess comes from constrained IK (clear of the collision model's obstacles
    when there is one).
    """
    where = "trajectory.optimize"
    if isinstance(goal, Task):
        clear = {} if collision is None else {"collision": collision,
                                              "min_distance": min_distance}
        with warnings.catch_warnings():   # a guess: the NLP decides
            warnings.simplefilter("ignore")
            result = solve(robot, goal, q_start, method="qp",
                           limits=(limits.lower, limits.upper), **clear)
        return result.q, goal
    q_goal = as_vector("goal", goal, robot.nq, where)
    if (q_goal < limits.lower).any() or (q_goal > limits.upper).any():
        raise InputError(f"The 'goal' of {where} is outside the joint limits.")
    return q_goal, None


def _guess_duration(move: np.ndarray, limits: TrajectoryLimits) -> float:
    """A duration guess of a free-time motion: the slowest joint's time-optimal profile.

    Per joint, the trapezoidal (bang-coast-bang) time for a move h under v and a (ruckig's
    time-optimal duration with an infinite jerk limit), and (32 h / j)^(1/3) under a jerk
    limit alone; infinite limits impose nothing (1 s when nothing does).
    """
    v, a, j = limits.velocity, limits.acceleration, limits.jerk
    with np.errstate(divide="ignore", invalid="ignore"):
        coast = move / v + v / a
        triangle = 2.0 * np.sqrt(move / a)
        trapezoid = np.where(move * a <= v**2, triangle, coast)
        trapezoid = np.where(np.isfinite(a), trapezoid, move / v)
        T = np.maximum(np.nan_to_num(trapezoid, nan=0.0, posinf=0.0), np.cbrt(32 * move / j))
    return float(np.max(T)) or 1.0


def _guess(layout: Layout, q0, q1, duration: float) -> np.ndarray:
    """The decision vector of the rest-to-rest quintic from q0 to q1 in `duration`."""
    n = layout.intervals
    t = np.linspace(0.0, duration, layout.knots)
    q, qd, qdd = Quintic(q0, q1, duration).at_time(t)
    h = np.full((layout.knots, 1), duration / n)
    if layout.model == "acceleration":
        X, U = np.hstack([q, qd, h]), qdd[:-1]
    else:
        X, U = np.hstack([q, qd, qdd, h]), np.diff(qdd, axis=0) / (duration / n)
    return layout.join(X, U)


def _bounds(layout: Layout, limits: TrajectoryLimits, q0, q_goal, duration: float | None):
    """(lbx, ubx) of the decision vector."""
    n, nq = layout.intervals, layout.nq
    jerk = layout.model == "jerk"
    v, a = limits.velocity, limits.acceleration
    state_lo = [limits.lower, -v] + ([-a] if jerk else [])
    state_hi = [limits.upper, v] + ([a] if jerk else [])
    if duration is None:
        h = (_MIN_STEP, _MAX_DURATION / n)
    else:
        h = (duration / n, duration / n)
    X_lo = np.tile(np.concatenate([*state_lo, [h[0]]]), (layout.knots, 1))
    X_hi = np.tile(np.concatenate([*state_hi, [h[1]]]), (layout.knots, 1))
    rest = slice(nq, layout.nx - 1)
    X_lo[0, :nq] = X_hi[0, :nq] = q0
    X_lo[[0, -1], rest] = X_hi[[0, -1], rest] = 0.0
    if q_goal is not None:
        X_lo[-1, :nq] = X_hi[-1, :nq] = q_goal
    control = limits.jerk if jerk else a
    U_lo, U_hi = np.tile(-control, (n, 1)), np.tile(control, (n, 1))
    return layout.join(X_lo, U_lo), layout.join(X_hi, U_hi)


def _row_bounds(tr, limits: TrajectoryLimits, min_distance: float = 0.0):
    """(lbg, ubg) of the rows.

    Shooting rows = 0, hull points and torques within the limits, goal = 0, distances >=
    min_distance.
    """
    nx = tr.layout.nx
    jerk = tr.layout.model == "jerk"
    lo = [limits.lower] * (2 if jerk else 1) + ([-limits.velocity] if jerk else [])
    hi = [limits.upper] * (2 if jerk else 1) + ([limits.velocity] if jerk else [])
    taus = (1 if jerk else 2) if tr.torque else 0
    lo += [-limits.effort] * taus
    hi += [limits.effort] * taus
    clear_lo = np.full(tr.clearance_rows, min_distance)
    clear_hi = np.full(tr.clearance_rows, np.inf)
    stage_lo = np.concatenate([np.zeros(nx), *lo, clear_lo])
    stage_hi = np.concatenate([np.zeros(nx), *hi, clear_hi])
    goal = tr.goal.rows.shape[0] if tr.goal is not None else 0
    end_tau = tr.end_rows - goal - tr.clearance_rows
    end_lo = np.concatenate([np.zeros(goal), -limits.effort[:end_tau], clear_lo])
    end_hi = np.concatenate([np.zeros(goal), limits.effort[:end_tau], clear_hi])
    n = tr.layout.intervals
    return (np.concatenate([np.tile(stage_lo, n), end_lo]),
            np.concatenate([np.tile(stage_hi, n), end_hi]))


def _status(stats: dict) -> str:
    if stats.get("success"):
        return "converged"
    text = f"{stats.get('return_status', '')} {stats.get('unified_return_status', '')}"
    if "Infeasible" in text or "INFEASIBLE" in text:
        return "infeasible"
    if "Maximum_Iterations" in text or "LIMITED" in text or "MAX_ITER" in text.upper():
        return "max_iter"
    return "solver_failed"


def _violation(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest constraint violation, relative to the bound where it is above 1."""
    excess = np.maximum(lo - values, values - hi)
    bound = np.where(values > hi, hi, lo)
    scale = np.maximum(1.0, np.abs(np.where(np.isfinite(bound), bound, 1.0)))
    return float(np.max(excess / scale, initial=0.0))


def _run(tr, name: str, options, w0, lbx, ubx, lbg, ubg, p):
    """One solver call: (status, w, cost, solve time, iterations)."""
    nlpsol = tr.solver(name, options)
    start = time.perf_counter()
    try:
        out = nlpsol(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p)
    except RuntimeError:   # (e.g. fatrop's assertion on a stage with more equalities than
        # tangent variables, a pose goal on a 4-joint arm): a status, and the fallback next
        return "solver_error", np.asarray(w0, dtype=float).ravel(), float("nan"), \
            time.perf_counter() - start, 0
    elapsed = time.perf_counter() - start
    stats = nlpsol.stats()
    status = _status(stats)
    w, g = np.asarray(out["x"]).ravel(), np.asarray(out["g"]).ravel()
    if status == "converged" and max(_violation(w, lbx, ubx),
                                     _violation(g, lbg, ubg)) > _CONSTRAINT_TOL:
        status = "constraint_violation"
    return status, w, float(out["f"]), elapsed, int(stats.get("iter_count", 0))


def optimize(robot: Robot, q_start: ArrayLike, goal: ArrayLike | Task,
             duration: float | None = None, cost: str | dict[str, float] = "time",
             knots: int = 50, velocity_limit: ArrayLike | None = None,
             acceleration_limit: ArrayLike | None = None, jerk_limit: ArrayLike | None = None,
             effort_limit: ArrayLike | None = None, solver: str = "fatrop",
             max_iter: int = 500, tol: float = 1e-8, fallback: bool = True,
             collision: CollisionModel | None = None,
             min_distance: float = 0.0) -> Trajectory:
    """An optimal rest-to-rest motion within hard limits (see `optarm.trajectory.transcription`).

    Args:
        robot: the robot.
        q_start: (nq,) start configuration, within the joint limits [rad, m].
        goal: (nq,) goal configuration, or a `Position`, `PositionRoll` or `Pose` task the end
            state must meet (its guess comes from constrained IK from `q_start`).
        duration: fixed duration [s]; None: free (the cost must include "time").
        cost: "time", "effort" (∫‖τ‖² dt), "acceleration" (∫‖q̈‖² dt), "jerk" (∫‖q⃛‖² dt), or a
            dict of weights over them.
        knots: K ≥ 3 knots (K − 1 intervals of one length).
        velocity_limit: scalar or (nq,) [rad/s]; None: the URDF's; inf allowed.
        acceleration_limit: scalar or (nq,) [rad/s²]; None: unlimited.
        jerk_limit: scalar or (nq,) [rad/s³]; None: unlimited. A finite jerk limit or a jerk
            cost selects the jerk model (continuous q̈).
        effort_limit: scalar or (nq,) [N·m]; None: the URDF's.
        solver: "fatrop" (default) or "ipopt".
        max_iter: iteration limit of the solver.
        tol: the solver's tolerance.
        fallback: when fatrop does not converge, solve again with IPOPT from the same guess
            (fatrop, fast on well-posed problems, fails on some with binding torque limits
            that IPOPT solves); `Trajectory.attempts` records both.
        collision: an `optarm.collision.CollisionModel`: its distances are kept >=
            `min_distance` [m] at every knot (not between knots: use enough knots).
        min_distance: the clearance [m].

    Returns:
        A `Trajectory`; a failed solve has converged=False and a status, with a `SolveWarning`.

    Raises:
        InputError: bad arguments (named); the start or goal outside the limits.
    """
    where = "trajectory.optimize"
    robot = as_robot(robot, where)
    knots = as_int("knots", knots, where, 3)
    if knots > MAX_KNOTS:
        raise InputError(f"The 'knots' argument of {where} must be <= {MAX_KNOTS}. Got {knots}.")
    if solver not in SOLVERS:
        raise InputError(f"The 'solver' of {where} must be one of {list(SOLVERS)}. "
                         f"Got {solver!r}.")
    max_iter = as_int("max_iter", max_iter, where, 1)
    tol = as_float("tol", tol, where, 0.0, strict=True)
    if duration is not None:
        duration = as_float("duration", duration, where, 0.0, strict=True)
    weights = _weights(cost, duration)
    limits = trajectory_limits(robot, where, velocity_limit, acceleration_limit, jerk_limit,
                               effort_limit)
    q0 = as_vector("q_start", q_start, robot.nq, where)
    if (q0 < limits.lower).any() or (q0 > limits.upper).any():
        raise InputError(f"The 'q_start' of {where} is outside the joint limits.")
    if collision is not None and not isinstance(collision, CollisionModel):
        raise InputError(f"The 'collision' argument of {where} must be an "
                         f"optarm.collision.CollisionModel or None. Got {collision!r}.")
    if collision is not None and collision.robot.nq != robot.nq:
        raise InputError(f"The 'collision' model of {where} is of {collision.robot.name!r}, "
                         f"not of {robot.name!r}.")
    min_distance = as_float("min_distance", min_distance, where, 0.0)
    q_goal, task = _goal(robot, goal, q0, limits, collision, min_distance)
    model = "jerk" if weights[3] > 0 or np.isfinite(limits.jerk).any() else "acceleration"
    torque = bool(np.isfinite(limits.effort).any() or weights[1] > 0)
    goal_problem = None if task is None else lower(robot, (task,), ())
    tr = transcription(robot, knots, model, torque, goal_problem,
                       None if collision is None else collision.function)
    obstacles = np.zeros(0) if collision is None else collision.parameters
    layout = tr.layout
    guess_T = duration or _guess_duration(np.abs(q_goal - q0), limits)
    lbx, ubx = _bounds(layout, limits, q0, None if task is not None else q_goal, duration)
    lbg, ubg = _row_bounds(tr, limits, min_distance)
    target = np.zeros(0) if task is None else goal_problem.parameters((task,), ())
    w0 = np.clip(_guess(layout, q0, q_goal, guess_T), lbx, ubx)
    holding = [q0] + ([q_goal] if task is None else [])
    attempts: list[tuple[str, str, int, float]] = []
    blocked = collision is not None and any(
        collision.distances(q).min(initial=np.inf) < min_distance for q in holding)
    if blocked or torque and any((np.abs(robot.gravity(q)) > limits.effort).any()
                                 for q in holding):
        status, w, solve_time, iterations, value = "infeasible", w0, 0.0, 0, float("nan")
    else:
        order = [solver] + (["ipopt"] if solver == "fatrop" and fallback else [])
        goal_rows = 0 if tr.goal is None else tr.goal.rows.shape[0]
        if solver == "fatrop" and fallback and goal_rows > robot.nq:
            # fatrop refuses a last stage with more equalities than its tangent states (a
            # pose goal on a 4-joint arm): IPOPT, by design
            attempts.append(("fatrop", "not_applicable", 0, 0.0))
            order = ["ipopt"]
        for name in order:
            status, w, value, elapsed, iterations = _run(
                tr, name, (("max_iter", max_iter), ("tol", tol)), w0, lbx, ubx, lbg, ubg,
                np.concatenate([weights, obstacles, target]))
            attempts.append((name, status, iterations, elapsed))
            if status == "converged":
                break
        solver = name
        solve_time = sum(a[3] for a in attempts)
    X, U = layout.split(w)
    nq = robot.nq
    q, qd = X[:, :nq], X[:, nq:2 * nq]
    qdd = X[:, 2 * nq:3 * nq] if model == "jerk" else np.vstack([U, U[-1:]])
    h = X[0, -1]
    result = Trajectory(status, h * layout.intervals, solve_time, iterations, solver, model,
                        h * np.arange(knots), q, qd, qdd, robot.batch("rnea", q, qd, qdd), U,
                        limits, value, attempts)
    if not result.converged:
        reason = f"{solver}: {status}"
        if iterations == 0 and status == "infeasible":
            reason = "the start or goal is closer than min_distance to a collision" if blocked \
                else "the start or goal cannot be held at rest within the effort limit"
        warnings.warn(f"{where} did not converge ({reason}); see the result's status.",
                      SolveWarning, stacklevel=2)
    return result
