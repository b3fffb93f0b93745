"""Gauss-Newton IK (the lab's Fig. 3): damping, backtracking line search, postural task.

Δq = −(J̄ᵀJ̄ + λI)⁻¹J̄ᵀē until ‖J̄ᵀē‖ < tol: one iteration is a CasADi function of the lowered
problem (`optarm.ik.kernels.step_function`); with a C compiler the whole solve is one call of
the compiled program (`native`, the driver of "qp" without bounds or restarts), without one
the Python reference (`reference`) iterates.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.compile import register_exportable
from optarm.errors import InputError
from optarm.ik.kernels import step_function
from optarm.ik.options import GaussNewtonOptions, IKOptions
from optarm.ik.problem import Lowered, lower
from optarm.ik.result import IKResult
from optarm.ik.solvers import compiled, native, reference
from optarm.ik.solvers.base import Method, Prepared
from optarm.ik.solvers.c_source import READY_MADE, ready_made

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["GaussNewton", "exported_step"]

_UNBOUNDED = {"restarts": 0, "time_budget": math.inf, "seed": 0, "error_damping": 0.0}
"""The C options Gauss-Newton sets itself (no bounds, no restarts, no error damping)."""


class GaussNewton(Method):
    """The lab's Gauss-Newton: e = x(q) − x_d, Δq = −(J̄ᵀJ̄ + λI)⁻¹J̄ᵀē until ‖J̄ᵀē‖ < tol."""

    name = "gauss-newton"
    options_type = GaussNewtonOptions

    def check(self, problem: Lowered, tasks: tuple, options: IKOptions) -> None:
        """Refuse constraints and tolerances (unconstrained least squares only)."""
        if problem.constrained:
            raise InputError("The 'gauss-newton' method of ik.solve takes no constraints; use "
                             "method='qp' or 'nlp'.")
        for task in tasks:
            if task.has_tolerance:
                raise InputError(f"The 'gauss-newton' method of ik.solve takes tasks without "
                                 f"tolerances; {task!r} has tolerance "
                                 f"{task.tolerance.tolist()}. Use method='qp' or 'nlp'.")

    def prepare(self, robot: Robot, problem: Lowered, options: GaussNewtonOptions) -> Prepared:
        """The compiled program when a compiler is there; else the reference."""
        if not native.available_for(robot):
            return Prepared(self, robot, problem, options)
        unbounded = np.full(robot.nq, math.inf)
        return compiled.CompiledSolve(self, robot, problem, options, native.GAUSS_NEWTON,
                                    {**_UNBOUNDED, "lower": -unbounded, "upper": unbounded})

    def solve(self, robot: Robot, problem: Lowered, parameters: np.ndarray,
              q_init: np.ndarray, options: GaussNewtonOptions) -> IKResult:
        """The Python reference (independent parts one after the other)."""
        if problem.parts:
            return self.solve_parts(robot, problem, parameters, q_init, options)
        return reference.solve(robot, problem, parameters, q_init, options, self.name)


def exported_step(robot: Robot, kind: str) -> ca.Function:
    """The ee frame's Gauss-Newton step function of a ready-made problem (``ik_step_<kind>``)."""
    return step_function(robot, lower(robot, (ready_made(kind),), ()))


for _kind in READY_MADE:
    register_exportable(f"ik_step_{_kind}",
                        lambda robot, kind=_kind: exported_step(robot, kind))
