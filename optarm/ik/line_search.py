"""The backtracking line search of the IK methods, on the cost ½‖ē‖² of a lowered problem."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from optarm.compile import fast_evaluator
from optarm.ik.kernels import cost_function
from optarm.ik.problem import Lowered
from optarm.robot import built_once

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["LineSearch", "line_search", "ALPHA_MIN"]

ALPHA_MIN = 1e-8
"""Floor of the line-search step size; below it the search fails."""


class LineSearch:
    """Backtracking on the cost through an evaluator of `kernels.cost_function`.

    `bind` sets the parameters; `backtrack` tries α, βα, β²α, ... down to `ALPHA_MIN`.
    Not thread-safe (one per robot and problem, like the robot).
    """

    def __init__(self, robot: Robot, lowered: Lowered, compiled: bool = True):
        self.cost = fast_evaluator(cost_function(robot, lowered), compiled)
        self._x = self.cost.input["x"]
        self._cost = self.cost.output["cost"]
        self._error = self.cost.output["error"]

    def bind(self, parameters: np.ndarray, q_posture: np.ndarray, weight: float) -> None:
        """Set the parameters, posture (active joints) and weight of the next evaluations."""
        self.cost.input["p"][:] = parameters
        self.cost.input["q_posture"][:] = q_posture
        self.cost.input["weight"][...] = weight

    def evaluate(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Every output of the cost kernel at x (arrays owned by the evaluator)."""
        self._x[:] = x
        self.cost.evaluate()
        return self.cost.output

    def error(self, x: np.ndarray) -> float:
        """The goal error at x."""
        return float(self.evaluate(x)["error"][0])

    def backtrack(self, x: np.ndarray, dx: np.ndarray, cost0: float, alpha: float,
                  beta: float) -> float | None:
        """The first α of alpha, βα, β²α, ... (>= ALPHA_MIN) with cost(x + α dx) < cost0."""
        while alpha >= ALPHA_MIN:
            self._x[:] = x + alpha * dx
            self.cost.evaluate()
            if self._cost[0] < cost0:
                return alpha
            alpha *= beta
        return None


@built_once(key=lambda robot, lowered, compiled=True: (lowered.digest, compiled))
def line_search(robot: Robot, lowered: Lowered, compiled: bool = True) -> LineSearch:
    """The robot's `LineSearch` of a problem (built once; `compiled=False`: CasADi's VM)."""
    return LineSearch(robot, lowered, compiled)
