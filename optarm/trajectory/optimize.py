"""Trajectory optimization with hard limits: `optimize`, one solve of an `Optimizer`.

A rest-to-rest motion from a start configuration to a goal (a configuration, or an IK task the
end state must meet), found by fatrop (which exploits the stage structure) or IPOPT on the
multiple-shooting NLP of `optarm.trajectory.transcription`: joint, velocity, acceleration and
jerk limits hold between knots too, torques from the symbolic RNEA within the effort limits at
every knot. Infeasible or failed solves return `converged=False` with a status and a warning.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from numpy.typing import ArrayLike

from optarm.collision import CollisionModel
from optarm.ik import Task
from optarm.trajectory.optimizer import FATROP_KNOTS, MAX_KNOTS, SOLVERS, Optimizer
from optarm.trajectory.result import Trajectory

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["optimize", "SOLVERS", "MAX_KNOTS", "FATROP_KNOTS"]


class _OneShot(Optimizer):
    where = solve_where = "trajectory.optimize"


def optimize(robot: Robot, q_start: ArrayLike, goal: ArrayLike | Task,
             duration: float | None = None, cost: str | dict[str, float] = "time",
             knots: int = 50, velocity_limit: ArrayLike | None = None,
             acceleration_limit: ArrayLike | None = None, jerk_limit: ArrayLike | None = None,
             effort_limit: ArrayLike | None = None, solver: str = "auto",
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
        solver: "auto" (default: fatrop up to `FATROP_KNOTS` knots, IPOPT above: CasADi's
            fatrop interface prepares an NLP in time quadratic in the knots), "fatrop" or
            "ipopt".
        max_iter: iteration limit of the solver.
        tol: the solver's tolerance.
        fallback: when fatrop does not converge, solve again with IPOPT from the same guess
            (fatrop, fast on well-posed problems, fails on some with binding torque limits
            that IPOPT solves); `Trajectory.attempts` records both.
        collision: an `optarm.collision.CollisionModel`: its distances are kept >=
            `min_distance` [m] at every instant, between knots too (each knot's distances less
            a bound on how far they can shrink within half an interval).
        min_distance: the clearance [m].

    A one-shot `Optimizer(...).solve(q_start, goal, duration)`: hold an `Optimizer` to re-solve
    warm (a moving goal, a measured start state).

    Returns:
        A `Trajectory`; a failed solve has converged=False and a status, with a `SolveWarning`.

    Raises:
        InputError: bad arguments (named); the start or goal outside the limits.
    """
    optimizer = _OneShot(robot, knots, cost, velocity_limit=velocity_limit,
                          acceleration_limit=acceleration_limit, jerk_limit=jerk_limit,
                          effort_limit=effort_limit, solver=solver, max_iter=max_iter, tol=tol,
                          fallback=fallback, collision=collision, min_distance=min_distance)
    return optimizer.solve(q_start, goal, duration)
