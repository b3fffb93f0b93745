"""`Optimizer`: a trajectory optimization built once and re-solved warm, as an MPC does.

It holds what does not change between solves (robot, knots, cost, limits, collision model,
solver options) and the NLPs of `optarm.trajectory.transcription`; each `solve` is validation
of the moving parts (start state, goal, duration), the guess (a quintic, or the previous
solution shifted by the time elapsed, with its multipliers), the attempts (`outcome.run`: the
chosen solver, then IPOPT when fatrop fails) and the `Trajectory`.
"""

from __future__ import annotations

import importlib.util
import warnings
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_int
from optarm.collision import CollisionModel
from optarm.errors import InputError, SolveWarning
from optarm.ik import Task
from optarm.ik.problem import lower
from optarm.robot import as_robot
from optarm.status import Status
from optarm.trajectory.guess import (
    Posed,
    blocked_reason,
    bounds,
    checked_duration,
    checked_warm_start,
    cold_guess,
    goal_guess,
    overdetermined,
    shifted,
    weights_of,
)
from optarm.trajectory.limits import trajectory_limits
from optarm.trajectory.outcome import run
from optarm.trajectory.result import Trajectory
from optarm.trajectory.rti import RTI_MAX_KNOTS, RealTimeIterations
from optarm.trajectory.transcription import transcription

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Optimizer", "SOLVERS", "MODES", "MAX_KNOTS", "FATROP_KNOTS"]

SOLVERS = ("auto", "fatrop", "ipopt")
MODES = ("full", "rti")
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
        mode: "full" (every `solve` to convergence) or "rti": a warm `solve` is one real-time
            iteration (`prepare`, then `feedback`: one condensed QP solved by daqp,
            `optarm.trajectory.rti`), with a full solve as its safeguard. RTI needs a fixed
            duration and at most `RTI_MAX_KNOTS` knots.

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
                 min_distance: float = 0.0, mode: str = "full"):
        where = self.where
        self.robot = robot = as_robot(robot, where)
        if mode not in MODES:
            raise InputError(f"The 'mode' of {where} must be one of {list(MODES)}. Got "
                             f"{mode!r}.")
        self.mode = mode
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
        self._fixed = (3 if self.model == "jerk" else 2) * robot.nq   # (the start state's size)
        self._rows: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}   # by the rows' structure
        if mode == "rti" and self.weights.time > 0:
            raise InputError(f"mode='rti' of {where} needs a fixed duration: a cost without "
                             "'time'.")
        if mode == "rti" and self.knots > RTI_MAX_KNOTS:
            raise InputError(f"mode='rti' of {where} takes at most {RTI_MAX_KNOTS} knots (its "
                             f"condensed QP is dense). Got {knots}.")
        if mode == "rti" and importlib.util.find_spec("daqp") is None:
            raise InputError(f"mode='rti' of {where} needs daqp (its QP solver): pip install "
                             "'optarm[trajectory]'.")
        self._rti = RealTimeIterations(robot, self.limits, self._fixed)

    def solve(self, q_start: ArrayLike, goal: ArrayLike | Task, duration: float | None = None,
              start_velocity: ArrayLike | None = None,
              start_acceleration: ArrayLike | None = None,
              warm_start: Trajectory | None = None, shift: float | None = None) -> Trajectory:
        """A motion from a start state to rest at a goal, within every limit.

        With ``mode="rti"`` and a `warm_start`, one real-time iteration: `prepare` then
        `feedback` (the status "ok" when it is accepted).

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
                intervals by full solves (any time in RTI mode); None: one interval.

        Returns:
            A `Trajectory`; a failed solve is not `usable` and has a status, with a
            `SolveWarning`.

        Raises:
            InputError: bad arguments (named); the start or goal outside the limits.
        """
        where = self.solve_where
        duration = checked_duration(duration, self.knots, self.weights.time > 0, where)
        start = self.limits.start_state(q_start, start_velocity, start_acceleration,
                                        self.model == "jerk", where)
        checked_warm_start(warm_start, shift, self.robot, where)
        if self.mode == "rti" and warm_start is not None:
            self._linearized(goal, duration, warm_start, shift, where)
            return self._feedback(start, where)
        posed = self._posed(goal, duration, start[0] if warm_start is None else
                            warm_start.q[-1], warm_start is not None, where)
        if warm_start is not None:
            w0, lam_x, lam_g = shifted(posed.tr, warm_start, shift, where)
        else:
            w0, lam_x, lam_g = cold_guess(posed.tr.layout, start, posed.q_goal, duration,
                                          self.limits), None, None
        result = self._full(posed, start, w0, lam_x, lam_g, [], where)
        if self.mode == "rti" and duration is not None:   # (the next steps' QP, built now)
            self._rti.build(posed, result)
        return result

    def prepare(self, goal: ArrayLike | Task, duration: float | None = None,
                warm_start: Trajectory | None = None, shift: float | None = None) -> None:
        """A real-time iteration's preparation, before the state is measured (``mode="rti"``).

        Linearizes around `warm_start` advanced by `shift` (any time: the plan is sampled
        between its knots) toward `goal` (which may have moved); `feedback` solves the QP.

        Args:
            goal: as `solve`'s.
            duration: the horizon [s]; None: the plan's.
            warm_start: the plan; None: this optimizer's last usable one.
            shift: the time [s] elapsed since the plan started; None: one interval.

        Raises:
            InputError: not in RTI mode, no plan yet, a bad argument (named).
        """
        where = f"{self.where}.prepare"
        if self.mode != "rti":
            raise InputError(f"{where} needs mode='rti'; this optimizer has mode="
                             f"{self.mode!r} (solve re-solves in full).")
        warm_start = self._rti.plan if warm_start is None else warm_start
        if warm_start is None:
            raise InputError(f"{where} needs a plan: solve once first, or give a 'warm_start'.")
        checked_warm_start(warm_start, shift, self.robot, where)
        duration = checked_duration(warm_start.duration if duration is None else duration,
                                    self.knots, self.weights.time > 0, where)
        self._linearized(goal, duration, warm_start, shift, where)

    def feedback(self, q_start: ArrayLike, start_velocity: ArrayLike | None = None,
                 start_acceleration: ArrayLike | None = None) -> Trajectory:
        """A real-time iteration's feedback: the measured start state, one QP, the new plan.

        The step is accepted (status "ok") when its QP solved and the new plan keeps every
        limit; otherwise, or after steps without progress, a full solve from the same guess
        takes over (its status; both calls in `attempts`): `optarm.trajectory.rti`.

        Args:
            q_start: (nq,) the measured configuration [rad, m].
            start_velocity: (nq,) the measured q̇ [rad/s] (None: at rest).
            start_acceleration: (nq,) the measured q̈ [rad/s²] (None: zero; jerk model).

        Returns:
            The new plan (a `Trajectory`; never an exception on a failed step).

        Raises:
            InputError: no `prepare` before, or a bad state (named).
        """
        where = f"{self.where}.feedback"
        if self._rti.prepared is None:
            raise InputError(f"{where} needs a prepare first (one prepare per feedback).")
        start = self.limits.start_state(q_start, start_velocity, start_acceleration,
                                        self.model == "jerk", where)
        return self._feedback(start, where)

    def _posed(self, goal, duration, seed, warm: bool, where) -> Posed:
        """The transcription, goal and row bounds of a goal (the start state not yet set)."""
        robot, limits = self.robot, self.limits
        if warm and isinstance(goal, Task) and not overdetermined(robot, goal):
            q_goal, task = seed, goal   # (the guess is the last plan's)
        else:   # (an over-determined goal's end state is its IK's, on the last plan's branch)
            q_goal, task = goal_guess(robot, goal, seed, limits, self.collision,
                                      self.min_distance, where)
        problem = None if task is None else lower(robot, (task,), ())
        tr = transcription(robot, self.knots, self.model, self.torque, problem,
                           self.collision, duration is None, self.effort)
        rows = (tr.layout, tr.stage_groups, tr.end_groups)
        if rows not in self._rows:
            self._rows[rows] = tr.row_bounds(limits, self.min_distance)
        target = np.zeros(0) if task is None else problem.parameters((task,), ())
        obstacles = np.zeros(0) if self.collision is None else self.collision.parameters
        p = tr.parameters.vector(
            weights=self.weights.vector(), obstacles=obstacles, target=target,
            step=[] if duration is None else [duration / tr.layout.intervals])
        return Posed(tr, task, q_goal, *self._rows[rows], p, duration)

    def _full(self, posed, start, w0, lam_x, lam_g, attempts, where) -> Trajectory:
        """A full solve of a posed problem from the start state and a guess."""
        tr = posed.tr
        lbx, ubx = bounds(tr.layout, self.limits, start, posed.end, posed.duration)
        w0 = np.clip(w0, lbx, ubx)
        arguments = {"x0": w0, "lbx": lbx, "ubx": ubx, "lbg": posed.lbg, "ubg": posed.ubg,
                     "p": posed.p}
        blocked = blocked_reason(self.robot, self.limits if self.torque else None,
                                 self.collision, self.min_distance, start[0], posed.end)
        calls, outcome = self._attempts(tr, arguments, lam_x, lam_g, blocked)
        self._rti.restart()
        result = self._result(tr, outcome, attempts + calls, blocked, w0, posed.duration, where)
        if result.usable:
            self._rti.plan = result
        return result

    def _linearized(self, goal, duration, warm_start, shift, where) -> None:
        """Prepare the RTI step around `warm_start` advanced by `shift`."""
        if duration is None:
            raise InputError(f"mode='rti' of {where} needs a fixed 'duration' (the horizon).")
        posed = self._posed(goal, duration, warm_start.q[-1], True, where)
        self._rti.prepare(posed, warm_start, shift, where)

    def _feedback(self, start, where) -> Trajectory:
        prepared, outcome, attempts, tau = self._rti.step(
            np.concatenate(start[:3 if self.model == "jerk" else 2]))
        posed, w = prepared.posed, prepared.linearization.w
        if outcome.status != Status.OK:   # the safeguard: a full solve from the same guess
            return self._full(posed, start, w, None, None, attempts, where)
        self._rti.plan = plan = self._result(posed.tr, outcome, attempts, None, w,
                                             posed.duration, where, tau)
        return plan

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

    def _result(self, tr, outcome, attempts, blocked, w0, duration, where,
                tau=None) -> Trajectory:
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
                            robot.batch("rnea", q, qd, qdd) if tau is None else tau, U,
                            self.limits, value, attempts,
                            multipliers)
        if not result.usable:
            reason = blocked or f"{solver}: {status}"
            warnings.warn(f"{where} did not converge ({reason}); see the result's status.",
                          SolveWarning, stacklevel=3)
        return result

