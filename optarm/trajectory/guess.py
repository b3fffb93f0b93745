"""The moving parts of a trajectory NLP: cost weights, goal, bounds and the initial guess.

A cold guess is the quintic from the start state to rest at the goal; a warm one is a previous
solution shifted by whole intervals (primal and multipliers), its tail held at rest at the
previous end, as a model-predictive controller re-solves.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from optarm._validate import as_float, as_vector
from optarm.errors import InputError
from optarm.ik import Task, solve
from optarm.ik.problem import lower
from optarm.trajectory.layout import COSTS, KnotLayout
from optarm.trajectory.limits import TrajectoryLimits
from optarm.trajectory.quintic import Quintic
from optarm.trajectory.result import Trajectory

if TYPE_CHECKING:
    from optarm.collision import CollisionModel
    from optarm.robot import Robot
    from optarm.trajectory.transcription import Transcription

__all__ = ["CostWeights", "weights_of", "goal_guess", "guess_duration", "cold_guess", "bounds",
           "shifted", "resampled", "check_plan", "Posed", "checked_duration",
           "checked_warm_start", "blocked_reason", "MIN_STEP", "MAX_DURATION"]

MIN_STEP = 1e-5         # the smallest interval length [s] of a free-time motion
MAX_DURATION = 1e4      # the longest free-time motion [s]


@dataclass(frozen=True)
class CostWeights:
    """The weight of each term of a trajectory's cost (`COSTS`), each >= 0, not all 0."""

    time: float
    effort: float
    acceleration: float
    jerk: float

    def vector(self) -> np.ndarray:
        """(4,) the weights in the order of `COSTS` (the NLP's weight parameters)."""
        return np.array([getattr(self, k) for k in COSTS])


@dataclass
class Posed:
    """A goal posed on its transcription: the goal, the rows' bounds, the parameters.

    q_goal is the end configuration's guess; a task goal (`task`) holds the end by its rows, a
    joint goal by bounds (`end`).
    """

    tr: Transcription
    task: Task | None
    q_goal: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    p: np.ndarray
    duration: float | None

    @property
    def end(self) -> np.ndarray | None:
        """The end configuration the bounds hold (None: the task's rows hold it)."""
        return None if self.task is not None else self.q_goal


def checked_duration(duration: float | None, knots: int, time_cost: bool,
                     where: str) -> float | None:
    """A motion's duration checked against its knots and cost (None: free, a time cost).

    Raises:
        InputError: not a number in [MIN_STEP·(knots − 1), MAX_DURATION], or None without a
            time cost, or given with one.
    """
    if duration is not None:
        duration = as_float("duration", duration, where, 0.0, strict=True)
        shortest = MIN_STEP * (knots - 1)
        if not shortest <= duration <= MAX_DURATION:
            raise InputError(f"The 'duration' of {where} must be in [{shortest:g}, "
                             f"{MAX_DURATION:g}] s ({knots} knots, each interval at "
                             f"least {MIN_STEP:g} s). Got {duration:g}.")
    if duration is None and not time_cost:
        raise InputError(f"{where} needs a 'duration' unless the cost includes 'time'.")
    if duration is not None and time_cost:
        raise InputError(f"The 'time' cost of {where} needs duration=None (free final time).")
    return duration


def checked_warm_start(warm_start, shift, robot: Robot, where: str) -> None:
    """A warm start (a `Trajectory` of this robot's joints, or None) and its shift checked.

    Raises:
        InputError: a shift without a warm start, not a `Trajectory`, another robot's plan.
    """
    if shift is not None and warm_start is None:
        raise InputError(f"The 'shift' of {where} applies to a warm_start; none was given.")
    if warm_start is not None and not isinstance(warm_start, Trajectory):
        raise InputError(f"The 'warm_start' of {where} must be a Trajectory or None. Got "
                         f"{type(warm_start).__name__}.")
    if warm_start is not None and (warm_start.q.ndim != 2 or
                                   warm_start.q.shape[1] != robot.nq):
        raise InputError(f"The 'warm_start' of {where} is a motion of "
                         f"{warm_start.q.shape[-1]} joints; this optimizer moves "
                         f"{robot.nq} ({robot.name}'s): another robot's plan.")


def weights_of(cost: str | dict[str, float], where: str) -> CostWeights:
    """The `CostWeights` of a cost name or a dict of weights.

    Raises:
        InputError: an unknown cost, a weight that is not a number >= 0, or all zero.
    """
    if isinstance(cost, str):
        cost = {cost: 1.0}
    if not isinstance(cost, dict) or not cost:
        raise InputError(f"The 'cost' argument of {where} must be one of {list(COSTS)} or a "
                         f"dict of weights over them. Got {cost!r}.")
    unknown = [k for k in cost if k not in COSTS]
    if unknown:
        raise InputError(f"Unknown cost {unknown} in {where}; the costs are {list(COSTS)}.")
    weights = CostWeights(**{k: as_float(f"cost['{k}']", cost.get(k, 0.0), where, 0.0)
                             for k in COSTS})
    if not weights.vector().any():
        raise InputError(f"The cost weights of {where} must not all be zero.")
    return weights


def goal_guess(robot: Robot, goal, seed: np.ndarray, limits: TrajectoryLimits,
               collision: CollisionModel | None, min_distance: float, where: str):
    """(q_goal guess, task or None) of a goal configuration or task.

    A task goal's guess comes from constrained IK from `seed` (clear of the collision model's
    obstacles when there is one): the NLP decides the end state. A task with more error rows
    than the joints that move its frame (a pose on a 4-joint arm) has isolated solutions: the
    IK's, when it converged, is the end state, held by bounds as a joint goal (task None). Its
    rows as equalities of the last knot would be linearly dependent, where IPOPT stalls
    ("search direction too small" with an effort cost) and which fatrop does not take.

    Raises:
        InputError: a configuration goal of the wrong size or outside the joint limits.
    """
    if isinstance(goal, Task):
        clear = {} if collision is None else {"collision": collision,
                                              "min_distance": min_distance}
        with warnings.catch_warnings():   # a guess: the NLP decides
            warnings.simplefilter("ignore")
            result = solve(robot, goal, seed, method="qp", limits=(limits.lower, limits.upper),
                           **clear)
        if result.converged and overdetermined(robot, goal):
            return result.q, None
        return result.q, goal
    q_goal = as_vector("goal", goal, robot.nq, where)
    if (q_goal < limits.lower).any() or (q_goal > limits.upper).any():
        raise InputError(f"The 'goal' of {where} is outside the joint limits.")
    return q_goal, None


def overdetermined(robot: Robot, goal: Task) -> bool:
    """Whether a goal task has more error rows than the joints that move its frame."""
    problem = lower(robot, (goal,), ())
    return sum(item.rows for item in problem.items) > len(problem.active)


def guess_duration(move: np.ndarray, limits: TrajectoryLimits) -> float:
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


def cold_guess(layout: KnotLayout, start, q_goal: np.ndarray, duration: float | None,
               limits: TrajectoryLimits) -> np.ndarray:
    """The decision vector of the quintic from the start state (q, q̇, q̈) to rest at q_goal."""
    q0, qd0, qdd0 = start
    duration = duration or guess_duration(np.abs(q_goal - q0), limits)
    n = layout.intervals
    t = np.linspace(0.0, duration, layout.knots)
    q, qd, qdd = Quintic(q0, q_goal, duration, start_vel=qd0, start_acc=qdd0).at_time(t)
    h = np.full((layout.knots, 1 if layout.free_time else 0), duration / n)
    if layout.model == "acceleration":
        X, U = np.hstack([q, qd, h]), qdd[:-1]
    else:
        X, U = np.hstack([q, qd, qdd, h]), np.diff(qdd, axis=0) / (duration / n)
    return layout.join(X, U)


def bounds(layout: KnotLayout, limits: TrajectoryLimits, start, q_goal: np.ndarray | None,
           duration: float | None) -> tuple[np.ndarray, np.ndarray]:
    """(lbx, ubx) of the decision vector: the limits, the start state, rest at the end."""
    n, nq = layout.intervals, layout.nq
    jerk = layout.model == "jerk"
    v, a = limits.velocity, limits.acceleration
    state_lo = [limits.lower, -v] + ([-a] if jerk else [])
    state_hi = [limits.upper, v] + ([a] if jerk else [])
    h = [MIN_STEP], [MAX_DURATION / n]   # (a state of free-time motions only)
    if not layout.free_time:
        h = [], []
    X_lo = np.tile(np.concatenate([*state_lo, h[0]]), (layout.knots, 1))
    X_hi = np.tile(np.concatenate([*state_hi, h[1]]), (layout.knots, 1))
    first = np.concatenate(start[:3 if jerk else 2])
    moving = slice(0, len(first))
    X_lo[0, moving] = X_hi[0, moving] = first
    X_lo[-1, nq:len(first)] = X_hi[-1, nq:len(first)] = 0.0
    if q_goal is not None:
        X_lo[-1, :nq] = X_hi[-1, :nq] = q_goal
    control = limits.jerk if jerk else a
    U_lo, U_hi = np.tile(-control, (n, 1)), np.tile(control, (n, 1))
    return layout.join(X_lo, U_lo), layout.join(X_hi, U_hi)


def shifted(tr: Transcription, previous: Trajectory, shift: float | None, where: str):
    """(w0, lam_x0, lam_g0): `previous` advanced by `shift` [s] (whole intervals).

    Knot k of the guess is knot k + s of `previous` (its last knot beyond the end), the
    controls likewise (zero beyond the end); the multipliers of interval k are those of
    interval k + s. None for the multipliers when `previous` has none.

    Raises:
        InputError: `previous` has another knot count or model, or `shift` is not >= 0.
    """
    layout = tr.layout
    check_plan(layout, previous, where)
    h = previous.t[1] - previous.t[0]
    shift = h if shift is None else as_float("shift", shift, where, 0.0)
    s = int(round(min(shift / h, layout.intervals))) if h > 0 else 0
    n, nq = layout.intervals, layout.nq
    knots = np.minimum(np.arange(layout.knots) + s, layout.knots - 1)
    states = [previous.q, previous.qd] + ([previous.qdd] if layout.model == "jerk" else [])
    step = np.full((layout.knots, 1 if layout.free_time else 0), h)
    X = np.hstack([*(x[knots] for x in states), step])
    U = np.zeros((n, nq))
    U[:max(n - s, 0)] = previous.controls[min(s, n):]
    w0 = layout.join(X, U)
    lam_x, lam_g = previous.multipliers or (None, None)
    if lam_g is None or len(lam_x) != layout.size or len(lam_g) != tr.nlp["g"].size1():
        return w0, None, None   # (another goal kind: the rows differ)
    blocks = np.minimum(np.arange(n) + s, n - 1)
    nz, rows = layout.nz, len(lam_g) - sum(r for _, r in tr.end_groups)
    rows //= n
    lam_x = np.concatenate([lam_x[:n * nz].reshape(n, nz)[blocks].ravel(), lam_x[n * nz:]])
    lam_g = np.concatenate([lam_g[:n * rows].reshape(n, rows)[blocks].ravel(),
                            lam_g[n * rows:]])
    return w0, lam_x, lam_g


def blocked_reason(robot: Robot, limits: TrajectoryLimits | None,
                   collision: CollisionModel | None, min_distance: float, q0: np.ndarray,
                   q_goal: np.ndarray | None) -> str | None:
    """Why the start or goal cannot be held (None: they can).

    Args:
        robot: the robot.
        limits: its limits when torques are bounded (None: they are not).
        collision: the collision model or None.
        min_distance: its clearance [m].
        q0: (nq,) the start.
        q_goal: (nq,) the goal held by bounds, or None.
    """
    holding = [q0] + ([] if q_goal is None else [q_goal])
    if collision is not None and any(
            collision.distances(q).min(initial=np.inf) < min_distance for q in holding):
        return "the start or goal is closer than min_distance to a collision"
    if limits is not None and any((np.abs(robot.gravity(q)) > limits.effort).any()
                                  for q in holding):
        return "the start or goal cannot be held at rest within the effort limit"
    return None


def check_plan(layout: KnotLayout, previous: Trajectory, where: str) -> None:
    """A warm start's shape checked against the layout.

    Raises:
        InputError: another joint count, knot count or model, or controls of another shape.
    """
    if previous.q.ndim != 2 or previous.q.shape[1] != layout.nq:
        raise InputError(f"The 'warm_start' of {where} is a motion of {previous.q.shape[-1]} "
                         f"joints; this optimizer moves {layout.nq}.")
    if len(previous.t) != layout.knots or previous.model != layout.model or \
            np.shape(previous.controls) != (layout.intervals, layout.nq):
        raise InputError(f"The 'warm_start' of {where} is a {len(previous.t)}-knot "
                         f"{previous.model} motion; this optimizer solves {layout.knots}-knot "
                         f"{layout.model} ones.")


def resampled(layout: KnotLayout, previous: Trajectory, shift: float, h: float) -> np.ndarray:
    """The decision vector of `previous` advanced by `shift` [s], any time, at the step `h`.

    Knot k of the guess is the state of `previous` at k·h + shift (its end state, at rest,
    beyond its end): the represented motion sampled exactly, so the guess has shooting gaps
    only where an interval of the guess spans a knot of `previous` (or the step changed). The
    controls are those that join the sampled states' highest derivative (the jerk model's q̈;
    the acceleration model's q̈ at the interval's middle), zero beyond the end.
    """
    t = h * np.arange(layout.knots) + shift
    q, qd, qdd = previous.sample(t)
    if layout.model == "jerk":
        X, U = np.hstack([q, qd, qdd]), np.diff(qdd, axis=0) / h
    else:
        middle = t[:-1] + h / 2
        U = np.where((middle < previous.duration)[:, None], previous.sample(middle)[2], 0.0)
        X = np.hstack([q, qd])
    return layout.join(X, U)
