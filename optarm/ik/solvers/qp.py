"""IK by sequential quadratic programming, within the limits and constraints, clear of collisions.

Each iteration solves the Gauss-Newton model of the problem's cost,

    min_Δx ½ΔxᵀHΔx + gᵀΔx   s.t.  lower − x ≤ Δx ≤ upper − x   (and the problem's rows),

H = J_rᵀJ_r + (w² + λ + μ‖ē‖²)I, g = J_rᵀr from `optarm.ik.kernels.eval_function`, over the
problem's active joints x. With the default QP solver ("box": optarm's box QP, and its dual
active-set QP for constraint and collision rows) and a C compiler, the whole solve —
iterations, QPs, line search, restarts, time budget — is one call of the compiled program
(`native`); with a qpsolvers backend named, or without a compiler, the Python reference
(`reference`) solves it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from optarm.collision import CollisionModel
from optarm.errors import SolverNotFound
from optarm.ik.backends import qp_backends
from optarm.ik.options import BOX, QPOptions
from optarm.ik.problem import Lowered
from optarm.ik.result import IKResult
from optarm.ik.solvers import compiled, native, reference
from optarm.ik.solvers.base import Method, Prepared

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["SequentialQP", "available_solvers", "c_solver"]


def available_solvers() -> list[str]:
    """The QP solvers usable here: "box" and the qpsolvers backends installed."""
    return sorted([BOX, *qp_backends()])


def _collision(options: QPOptions) -> CollisionModel | None:
    cm = options.collision   # a model without pairs constrains nothing
    return cm if cm is not None and cm.pairs else None


def c_solver(robot: Robot, lowered: Lowered, wait: bool = True,
             collision: CollisionModel | None = None) -> native.NativeSolver | None:
    """The compiled whole-solve program of a lowered problem (`native.native_solver`)."""
    return native.native_solver(robot, lowered, wait, collision)


class SequentialQP(Method):
    """Constrained IK by sequential QP within the joint limits, with restarts."""

    name = "qp"
    options_type = QPOptions

    def prepare(self, robot: Robot, problem: Lowered, options: QPOptions) -> Prepared:
        """The compiled program with the box solver and a compiler; else the reference."""
        solver = options.solver or BOX
        if solver != BOX and solver not in available_solvers():
            raise SolverNotFound("QP solver", solver, available_solvers())
        if solver == BOX and native.available_for(robot):
            return compiled.CompiledSolve(self, robot, problem, options, native.SQP, {},
                                        _collision(options))
        return Prepared(self, robot, problem, options)

    def solve(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
              q_init: np.ndarray, options: QPOptions) -> IKResult:
        """The Python reference (independent parts one after the other)."""
        if problem.parts and _collision(options) is None:
            return self.solve_parts(robot, problem, parameters, q_init, options)
        return reference.solve(robot, problem, parameters, q_init, options, self.name)
