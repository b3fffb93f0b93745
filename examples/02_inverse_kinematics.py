"""The lab's section 2.4: Gauss-Newton IK of the ur4 with and without line search.

Run: ``python examples/02_inverse_kinematics.py``
"""

from __future__ import annotations

import numpy as np

import optarm
from optarm import ik


def main() -> None:
    """Solve the lab's position + roll target from the elbow-up guess, both ways."""
    robot = optarm.load_robot("ur4")
    task = ik.PositionRoll([-0.5, -0.2, 0.5, np.pi / 3])
    guess = [0.5, -1.5, 1.0, -np.pi]
    for line_search in (False, True):
        res = ik.solve(robot, task, guess, line_search=line_search, wrap=True)
        print(f"line_search={line_search}: {res.status} in {res.iterations} iterations, "
              f"error {res.error:.2e}, q = {np.round(res.q, 4)}")
    limits = (-np.array([2 * np.pi, 0.5, 2 * np.pi, 2 * np.pi]),
              np.array([2 * np.pi, 0.5, 2 * np.pi, 2 * np.pi]))
    res = ik.solve(robot, task, [-0.5, 0.5, -0.8, -np.pi], method="qp", limits=limits)
    print(f"within the lab's end-stops (QP): {res.status}, q = {np.round(res.q, 4)}")


if __name__ == "__main__":
    main()
