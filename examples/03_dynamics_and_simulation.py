"""The lab's section 3: RNEA terms at q0, and the ur4 falling with damping and end-stops.

Run: ``python examples/03_dynamics_and_simulation.py``
"""

from __future__ import annotations

import numpy as np

import optarm
from optarm import simulate


def main() -> None:
    """Print g, M, c at q0, then simulate 3 s with and without damping and end-stops."""
    robot = optarm.load_robot("ur4")
    q0 = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0])
    with np.printoptions(precision=4, suppress=True):
        print("g(q0) =", robot.gravity(q0))
        print("M(q0) =\n", robot.mass_matrix(q0))
        print("c(q0, 1) =", robot.coriolis(q0, np.ones(4)))
    q_max = np.array([2 * np.pi, 0.5, 2 * np.pi, 2 * np.pi])
    for label, kwargs in (("no damping", {}), ("b = 2", {"damping": 2.0}),
                          ("b = 2, end-stops", {"damping": 2.0,
                                                "end_stops": simulate.EndStops(-q_max, q_max)})):
        log = simulate.run(robot, q0, np.zeros(4), 3.0, **kwargs)
        print(f"{label:17s}: energy {log.energy[0]:7.2f} -> {log.energy[-1]:7.2f} J, "
              f"shoulder max {log.q[:, 1].max():.3f} rad, {log.run_time * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
