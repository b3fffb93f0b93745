"""The lab's section 2.3: geometric and analytic Jacobians of the ur4 at q0 and two pan angles.

Run: ``python examples/01_lab_jacobians.py``
"""

from __future__ import annotations

import numpy as np

import optarm


def main() -> None:
    """Print the three pairs of Jacobian tables of the lab."""
    robot = optarm.load_robot("ur4")
    q0 = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0])
    with np.printoptions(precision=5, suppress=True):
        pans = (("q0", 0.0), ("q0 - 90° pan", -np.pi / 2), ("q0 - 45° pan", -np.pi / 4))
        for label, offset in pans:
            q = q0 + np.array([offset, 0, 0, 0])
            print(f"== {label}: q = {np.round(q, 5)}")
            print("Geometric Jacobian:")
            print(robot.jacobian(q))
            print("Analytic Jacobian:")
            print(robot.analytic_jacobian(q))


if __name__ == "__main__":
    main()
