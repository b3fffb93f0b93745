"""Model-predictive trajectory optimization: a UR5 tool chasing a goal that moves.

`trajectory.Optimizer` holds one NLP (20 knots over a 1 s horizon, minimum jerk, the URDF's
velocity and torque limits, rest at a Cartesian goal); `trajectory.receding_horizon` re-solves
it after every control interval from the state the last plan reached, warm (the last plan
shifted, with its multipliers), while the goal circles 1 cm per re-solve. The same loop runs
again with real-time iterations (``mode="rti"``: one condensed QP per step, a full solve as its
safeguard). The script checks that every re-solve converged (or, with RTI, was accepted), that
the executed motion keeps every limit on a dense resampling and that the tool ends where the
last plan said, prints both loops' step times and tracking errors, and draws both tool paths
against the goal's with the time of each step.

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

    def goal(k: int) -> ik.Position:
        return ik.Position(targets[k])

    runs = {}
    for label, mode in (("full re-solves", "full"), ("real-time iterations", "rti")):
        mpc = trajectory.Optimizer(robot, knots=20, cost="jerk", mode=mode)
        log = trajectory.receding_horizon(mpc, Q_START, goal, steps=STEPS, duration=1.0)
        accepted = "converged" if mode == "full" else "ok"
        assert log.statuses[0] == "converged", log.statuses
        assert set(log.statuses[1:]) <= {accepted, "converged"}, log.statuses
        assert log.largest_violation(robot) <= 1e-6   # (the executed motion, densely sampled)
        planned_end = robot.fk(log.plan.q[-1])[:3, 3]   # (RTI: one QP step from the goal)
        tolerance = 1e-6 if mode == "full" else trajectory.RTI_RESIDUAL
        assert np.linalg.norm(planned_end - targets[-1]) < tolerance
        tool = np.array([robot.fk(q)[:3, 3] for q in log.q])
        runs[label] = (log, tool)
        times = log.solve_times[1:] * 1e3
        error = np.linalg.norm(tool[1:] - targets, axis=1)
        print(f"{label}: {log.statuses.count(accepted)} of {STEPS} steps {accepted}, median "
              f"{np.median(times):.2f} ms, p99 {np.percentile(times, 99):.2f} ms (the first "
              f"{log.solve_times[0] * 1e3:.0f} ms); the tool trails the moving goal by "
              f"{error.mean() * 100:.1f} cm on average")
    picture = plots.receding_horizons(runs, targets, Path(out) / "receding_horizon.png",
                                      title="UR5: 20 knots over 1 s, re-solved every 1/19 s")
    print(f"picture: {picture}")


if __name__ == "__main__":
    main(*sys.argv[1:])
