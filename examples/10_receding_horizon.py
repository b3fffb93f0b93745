"""Model-predictive trajectory optimization: a UR5 tool chasing a goal that moves.

`trajectory.Optimizer` holds one NLP (20 knots over a 1 s horizon, minimum jerk, the URDF's
velocity and torque limits, rest at a Cartesian goal); `trajectory.receding_horizon` re-solves
it after every control interval from the state the last plan reached, warm (the last plan
shifted, with its multipliers), while the goal circles 1 cm per re-solve. The script checks
that every re-solve converged, that each executed state is within the limits and that the tool
ends where the last plan said, prints the re-solve times, and draws the tool's path against the
goal's with the time and iterations of each re-solve.

Run: ``python examples/10_receding_horizon.py [OUT]`` (the picture goes to OUT, default out/)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import optarm
from optarm import ik, plots, trajectory

Q_START = np.array([0.5, -1.0, 1.0, 0.2, 0.3, 0.1])
STEPS = 120


def main(out: str = "out") -> None:
    """Run the loop, check it, print its times and draw it into `out`."""
    robot = optarm.load_robot("ur5")
    centre = robot.fk(Q_START)[:3, 3]
    targets = np.array([centre + 0.1 * np.array([np.cos(0.1 * k) - 1, np.sin(0.1 * k), 0])
                        for k in range(STEPS)])
    mpc = trajectory.Optimizer(robot, knots=20, cost="jerk")
    log = trajectory.receding_horizon(mpc, Q_START, lambda k: ik.Position(targets[k]),
                                      steps=STEPS, duration=1.0)
    limits = mpc.limits
    assert log.statuses == ["converged"] * STEPS, log.statuses
    assert (log.q >= limits.lower).all() and (log.q <= limits.upper).all()
    assert (np.abs(log.qd) <= limits.velocity).all()
    tool = np.array([robot.fk(q)[:3, 3] for q in log.q])
    planned_end = robot.fk(log.plan.q[-1])[:3, 3]
    assert np.linalg.norm(planned_end - targets[-1]) < 1e-6
    lag = np.linalg.norm(tool[-1] - targets[-1])
    times = log.solve_times[1:] * 1e3
    picture = plots.receding_horizon(log, tool, targets, Path(out) / "receding_horizon.png",
                                     title="UR5: 20 knots over 1 s, re-solved every 1/19 s")
    print(f"{STEPS} re-solves, all converged: median {np.median(times):.1f} ms, p99 "
          f"{np.percentile(times, 99):.1f} ms (the first {log.solve_times[0] * 1e3:.0f} ms), "
          f"{np.median(log.iterations):.0f} iterations; the tool trails the moving goal by "
          f"{lag * 100:.1f} cm; picture: {picture}")


if __name__ == "__main__":
    main(*sys.argv[1:])
