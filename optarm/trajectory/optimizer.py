"""`Optimizer`: a trajectory optimization built once and re-solved warm, as an MPC does.

It holds what does not change between solves (robot, knots, cost, limits, collision model,
solver options) and the NLPs of `optarm.trajectory.transcription`; each `solve` is validation
of the moving parts (start state, goal, duration), the guess (a quintic, or the previous
solution shifted by the time elapsed, with its multipliers), the attempts (`outcome.run`: the
chosen solver, then IPOPT when fatrop fails) and the `Trajectory`.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_int, as_vector
from optarm.collision import CollisionModel
from optarm.errors import InputError, SolveWarning
from optarm.ik import Task
from optarm.ik.problem import lower
from optarm.robot import as_robot
from optarm.status import Status
from optarm.trajectory.guess import (
    MAX_DURATION,
    MIN_STEP,
    bounds,
    cold_guess,
    goal_guess,
    overdetermined,
    shifted,
    weights_of,
)
from optarm.trajectory.limits import trajectory_limits
from optarm.trajectory.outcome import run
from optarm.trajectory.result import Trajectory
from optarm.trajectory.transcription import transcription

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Optimizer", "SOLVERS", "MAX_KNOTS", "FATROP_KNOTS"]

SOLVERS = ("auto", "fatrop", "ipopt")
MAX_KNOTS = 2000
FATROP_KNOTS = 400
"""The most knots "auto" gives fatrop; IPOPT above. CasADi's fatrop interface prepares an NLP in
time quadratic in the knots (its block sparsity is assembled one block at a time: UR5, jerk
model with torques, 0.20 s at 100 knots, 2.8 s at 400, 12.3 s at 800), IPOPT's in linear time
(0.15 s at 400, 0.79 s at 2000; `benchmarks/trajopt_knots.py`); fatrop re-solves about 3x
faster (300 knots: 0.11 s vs 0.38 s)."""
_WARM = {"ipopt": (("warm_start_init_point", "yes"), ("warm_start_bound_push", 1e-9),
                   ("warm_start_mult_bound_push", 1e-9), ("mu_init", 1e-6)),
         "fatrop": (("mu_init", 1e-6),)}
"""Solver options of a warm start: start at the given point and multipliers, a small barrier
(fatrop takes the multipliers given; its interface has no warm_start_init_point)."""


class Optimizer:
    """A trajectory optimization of one robot, knot count, cost and limits, re-solved warm.

    Args:
        robot: the robot.
        knots: K ≥ 3 knots (K − 1 intervals of one length), at most `MAX_KNOTS`. (Minimum
            time with torque limits needs many iterations as K grows: UR5, 127–331 IPOPT
            iterations at 200 knots, `max_iter` reached at 1000; smooth costs take 6–24.)
        cost: "time", "effort" (∫‖τ‖² dt), "acceleration" (∫‖q̈‖² dt), "jerk" (∫‖q⃛‖² dt), or a
            dict of weights over them.
        velocity_limit: scalar or (nq,) [rad/s]; None: the URDF's; inf allowed.
        acceleration_limit: scalar or (nq,) [rad/s²]; None: unlimited.
        jerk_limit: scalar or (nq,) [rad/s³]; None: unlimited. A finite jerk limit or a jerk
            cost selects the jerk model (continuous q̈).
        effort_limit: scalar or (nq,) [N·m]; None: the URDF's.
        solver: "auto" (default: fatrop up to `FATROP_KNOTS` knots, IPOPT above), "fatrop" or
            "ipopt".
        max_iter: iteration limit of the solver.
        tol: the solver's tolerance.
        fallback: when fatrop does not converge, solve again with IPOPT from the same guess.
        collision: an `optarm.collision.CollisionModel` whose distances stay >= `min_distance`
            [m] at every instant, between knots too.
        min_distance: the clearance [m].

    Raises:
        InputError: a bad argument (named).
    """

    where = "trajectory.Optimizer"
    solve_where = "trajectory.Optimizer.solve"
    """Names in messages (`optimize`'s own one-shot optimizer says "trajectory.optimize")."""

    def __init__(self, robot: Robot, knots: int = 50, cost: str | dict[str, float] = "time", *,
                 velocity_limit: ArrayLike | None = None,
                 acceleration_limit: ArrayLike | None = None,
                 jerk_limit: ArrayLike | None = None, effort_limit: ArrayLike | None = None,
                 solver: str = "auto", max_iter: int = 500, tol: float = 1e-8,
                 fallback: bool = True, collision: CollisionModel | None = None,
                 min_distance: float = 0.0):
        where = self.where
        self.robot = robot = as_robot(robot, where)
        self.knots = as_int("knots", knots, where, 3)
        if self.knots > MAX_KNOTS:
            raise InputError(f"The 'knots' argument of {where} must be <= {MAX_KNOTS}. "
                             f"Got {knots}.")
        if solver not in SOLVERS:
            raise InputError(f"The 'solver' of {where} must be one of {list(SOLVERS)}. "
                             f"Got {solver!r}.")
        if solver == "auto":   # (the solver of the first attempt, resolved by the knot count)
            solver = "fatrop" if self.knots <= FATROP_KNOTS else "ipopt"
        self.solver, self.fallback = solver, bool(fallback)
        self.options = (("max_iter", as_int("max_iter", max_iter, where, 1)),
                        ("tol", as_float("tol", tol, where, 0.0, strict=True)))
        self.weights = weights_of(cost, where)
        self.limits = trajectory_limits(robot, where, velocity_limit, acceleration_limit,
                                        jerk_limit, effort_limit)
        if collision is not None and not isinstance(collision, CollisionModel):
            raise InputError(f"The 'collision' argument of {where} must be an "
                             f"optarm.collision.CollisionModel or None. Got {collision!r}.")
        if collision is not None and (collision.robot.nq != robot.nq
                                      or collision.robot.name != robot.name):
            raise InputError(f"The 'collision' model of {where} is of "
                             f"{collision.robot.name!r}, not of {robot.name!r}.")
        self.collision = collision
        self.min_distance = as_float("min_distance", min_distance, where, 0.0)
        self.model = ("jerk" if self.weights.jerk > 0 or np.isfinite(self.limits.jerk).any()
                      else "acceleration")
        self.torque = bool(np.isfinite(self.limits.effort).any())   # torque rows
        self.effort = bool(self.weights.effort > 0)   # an effort term in the cost
        self._rows: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}   # by the rows' structure

    def solve(self, q_start: ArrayLike, goal: ArrayLike | Task, duration: float | None = None,
              start_velocity: ArrayLike | None = None,
              start_acceleration: ArrayLike | None = None,
              warm_start: Trajectory | None = None, shift: float | None = None) -> Trajectory:
        """A motion from a start state to rest at a goal, within every limit.

        Args:
            q_start: (nq,) start configuration, within the joint limits [rad, m].
            goal: (nq,) goal configuration, or a `Position`, `PositionRoll` or `Pose` task the
                end state must meet (its guess from constrained IK).
            duration: fixed duration [s]; None: free (the cost must include "time").
            start_velocity: (nq,) q̇ at the start [rad/s] (None: at rest), within the limit.
            start_acceleration: (nq,) q̈ at the start [rad/s²] (None: zero); the jerk model
                only (the acceleration model's q̈ jumps at knots).
            warm_start: a previous result of this optimizer: the guess is that motion
                shifted by `shift`, with its multipliers (a model-predictive loop).
            shift: the time [s] elapsed since `warm_start` started, rounded to whole
                intervals; None: one interval.

        Returns:
            A `Trajectory`; a failed solve has converged=False and a status, with a
            `SolveWarning`.

        Raises:
            InputError: bad arguments (named); the start or goal outside the limits.
        """
        where = self.solve_where
        robot, limits = self.robot, self.limits
        if duration is not None:
            duration = as_float("duration", duration, where, 0.0, strict=True)
            shortest = MIN_STEP * (self.knots - 1)
            if not shortest <= duration <= MAX_DURATION:
                raise InputError(f"The 'duration' of {where} must be in [{shortest:g}, "
                                 f"{MAX_DURATION:g}] s ({self.knots} knots, each interval at "
                                 f"least {MIN_STEP:g} s). Got {duration:g}.")
        if duration is None and self.weights.time == 0:
            raise InputError(f"{where} needs a 'duration' unless the cost includes 'time'.")
        if duration is not None and self.weights.time > 0:
            raise InputError(f"The 'time' cost of {where} needs duration=None (free final "
                             "time).")
        start = self._start(q_start, start_velocity, start_acceleration, where)
        if shift is not None and warm_start is None:
            raise InputError(f"The 'shift' of {where} applies to a warm_start; none was given.")
        if warm_start is not None and not isinstance(warm_start, Trajectory):
            raise InputError(f"The 'warm_start' of {where} must be a Trajectory or None. Got "
                             f"{type(warm_start).__name__}.")
        if warm_start is not None and (warm_start.q.ndim != 2 or
                                       warm_start.q.shape[1] != robot.nq):
            raise InputError(f"The 'warm_start' of {where} is a motion of "
                             f"{warm_start.q.shape[-1]} joints; this optimizer moves {robot.nq} "
                             f"({robot.name}'s): another robot's plan.")
        if warm_start is not None and isinstance(goal, Task) and not overdetermined(robot, goal):
            q_goal, task = warm_start.q[-1], goal   # (the guess is the last plan's)
        else:   # (an over-determined goal's end state is its IK's, on the last plan's branch)
            seed = start[0] if warm_start is None else warm_start.q[-1]
            q_goal, task = goal_guess(robot, goal, seed, limits, self.collision,
                                      self.min_distance, where)
        problem = None if task is None else lower(robot, (task,), ())
        tr = transcription(robot, self.knots, self.model, self.torque, problem,
                           self.collision, duration is None, self.effort)
        lbx, ubx = bounds(tr.layout, limits, start, None if task is not None else q_goal,
                          duration)
        rows = (tr.layout, tr.stage_groups, tr.end_groups)
        if rows not in self._rows:
            self._rows[rows] = tr.row_bounds(limits, self.min_distance)
        lbg, ubg = self._rows[rows]
        if warm_start is not None:
            w0, lam_x, lam_g = shifted(tr, warm_start, shift, where)
        else:
            w0, lam_x, lam_g = cold_guess(tr.layout, start, q_goal, duration, limits), None, None
        w0 = np.clip(w0, lbx, ubx)
        target = np.zeros(0) if task is None else problem.parameters((task,), ())
        obstacles = np.zeros(0) if self.collision is None else self.collision.parameters
        arguments = {"x0": w0, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg,
                     "p": tr.parameters.vector(
                         weights=self.weights.vector(), obstacles=obstacles, target=target,
                         step=[] if duration is None else [duration / tr.layout.intervals])}
        blocked = self._blocked(start[0], None if task is not None else q_goal)
        attempts, outcome = self._attempts(tr, arguments, lam_x, lam_g, blocked)
        return self._result(tr, outcome, attempts, blocked, w0, duration, where)

    def _start(self, q_start, start_velocity, start_acceleration, where):
        robot, limits = self.robot, self.limits
        q0 = as_vector("q_start", q_start, robot.nq, where)
        if (q0 < limits.lower).any() or (q0 > limits.upper).any():
            raise InputError(f"The 'q_start' of {where} is outside the joint limits.")
        qd0 = np.zeros(robot.nq) if start_velocity is None else as_vector(
            "start_velocity", start_velocity, robot.nq, where)
        if (np.abs(qd0) > limits.velocity).any():
            raise InputError(f"The 'start_velocity' of {where} exceeds the velocity limit.")
        if start_acceleration is not None and self.model != "jerk":
            raise InputError(f"The 'start_acceleration' of {where} needs the jerk model (a jerk "
                             "cost or a jerk limit); the acceleration model's q̈ jumps at knots.")
        qdd0 = np.zeros(robot.nq) if start_acceleration is None else as_vector(
            "start_acceleration", start_acceleration, robot.nq, where)
        if (np.abs(qdd0) > limits.acceleration).any():
            raise InputError(f"The 'start_acceleration' of {where} exceeds the acceleration "
                             "limit.")
        return q0, qd0, qdd0

    def _blocked(self, q0: np.ndarray, q_goal: np.ndarray | None) -> str | None:
        """Why the start or goal cannot be held (None: they can)."""
        holding = [q0] + ([] if q_goal is None else [q_goal])
        collision, limits = self.collision, self.limits
        if collision is not None and any(
                collision.distances(q).min(initial=np.inf) < self.min_distance for q in holding):
            return "the start or goal is closer than min_distance to a collision"
        if self.torque and any((np.abs(self.robot.gravity(q)) > limits.effort).any()
                               for q in holding):
            return "the start or goal cannot be held at rest within the effort limit"
        return None

    def _attempts(self, tr, arguments, lam_x, lam_g, blocked):
        """The solver calls: (attempts, the last outcome)."""
        if blocked:
            return [], None
        order = [self.solver] + (["ipopt"] if self.solver == "fatrop" and self.fallback else [])
        attempts = []
        goal_rows = sum(rows for kind, rows in tr.end_groups if kind == "goal")
        if self.solver == "fatrop" and self.fallback and goal_rows > self.robot.nq:
            # fatrop refuses a last stage with more equalities than its tangent states (a
            # pose goal on a 4-joint arm): IPOPT, by design
            attempts.append(("fatrop", Status.NOT_APPLICABLE, 0, 0.0))
            order = ["ipopt"]
        for name in order:
            options = self.options
            call = dict(arguments)
            if lam_x is not None:
                options = options + _WARM[name]
                call.update(lam_x0=lam_x, lam_g0=lam_g)
            outcome = run(tr.solver(name, options), name, call)
            attempts.append((name, outcome.status, outcome.iterations, outcome.time))
            if outcome.status == Status.CONVERGED:
                break
        return attempts, outcome

    def _result(self, tr, outcome, attempts, blocked, w0, duration, where) -> Trajectory:
        layout, robot = tr.layout, self.robot
        if outcome is None:
            w, status, iterations, value = w0, Status.INFEASIBLE, 0, float("nan")
            solver = self.solver
        else:
            w, status, iterations, value = outcome.w, outcome.status, outcome.iterations, \
                outcome.cost
            solver = attempts[-1][0]
        X, U = layout.split(w)
        nq = robot.nq
        q, qd = X[:, :nq], X[:, nq:2 * nq]
        qdd = X[:, 2 * nq:3 * nq] if self.model == "jerk" else np.vstack([U, U[-1:]])
        h = X[0, -1] if duration is None else duration / layout.intervals
        multipliers = None if outcome is None or outcome.lam_x is None else (
            outcome.lam_x, outcome.lam_g)
        result = Trajectory(status, h * layout.intervals, sum(a[3] for a in attempts),
                            iterations, solver, self.model, h * np.arange(self.knots), q, qd, qdd,
                            robot.batch("rnea", q, qd, qdd), U, self.limits, value, attempts,
                            multipliers)
        if not result.converged:
            reason = blocked or f"{solver}: {status}"
            warnings.warn(f"{where} did not converge ({reason}); see the result's status.",
                          SolveWarning, stacklevel=3)
        return result
