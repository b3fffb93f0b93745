"""Receding-horizon trajectory optimization: the time of each warm re-solve, as an MPC sees it.

    python benchmarks/receding_horizon.py [--steps 300] [--out benchmarks/results/receding.md]

UR5, `trajectory.Optimizer(robot, 20, "jerk")`: 20 knots over a 1 s horizon, minimum jerk to
rest at a Cartesian position goal (`ik.Position`) that moves 1 cm per re-solve (a 10 cm circle,
0.1 rad per step) from the fk of a seeded start; `trajectory.receding_horizon` executes one
interval (1/19 s) of each plan and re-solves from the state it reached, warm (the last plan
shifted, with its multipliers). With the URDF's torque limits and without (effort_limit=inf),
fatrop and IPOPT. Per re-solve: wall time including Python (the first, which builds the
solver, excluded), iterations, status. Then the same re-solves cold (each from the quintic
guess) for the iterations a warm start saves. Compiled stages (a warm cache: run twice).
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
from _common import machine, markdown_table

import optarm
from optarm import ik, trajectory

Q_START = np.array([0.5, -1.0, 1.0, 0.2, 0.3, 0.1])


def goals(robot):
    centre = robot.fk(Q_START)[:3, 3]
    return lambda k: ik.Position(centre + 0.1 * np.array([np.cos(0.1 * k) - 1,
                                                          np.sin(0.1 * k), 0.0]))


def cold_iterations(optimizer, log, goal) -> list[int]:
    """Each logged re-solve again from the quintic guess (the same start state and goal)."""
    out = []
    for k in range(1, len(log.iterations)):
        plan = optimizer.solve(log.q[k], goal(k), 1.0, start_velocity=log.qd[k],
                               start_acceleration=log.qdd[k])
        out.append(sum(a[2] for a in plan.attempts))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/receding.md"))
    args = parser.parse_args()
    robot = optarm.load_robot("ur5")
    goal = goals(robot)
    rows = []
    for solver in ("fatrop", "ipopt"):
        for torque in (True, False):
            optimizer = trajectory.Optimizer(robot, 20, "jerk", solver=solver,
                                             effort_limit=None if torque else np.inf)
            optimizer.solve(Q_START, goal(0), 1.0)   # (builds and compiles)
            optarm.compile.wait_for_builds()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optarm.SolveWarning)
                log = trajectory.receding_horizon(optimizer, Q_START, goal, args.steps,
                                                  duration=1.0)
                cold = cold_iterations(optimizer, log, goal)
            t = log.solve_times[1:] * 1e3
            warm = log.iterations[1:]
            reached = np.linalg.norm(robot.fk(log.plan.q[-1])[:3, 3] - goal(len(t)).target)
            rows.append([solver, "URDF's" if torque else "none",
                         f"{np.median(t):.2f}", f"{np.percentile(t, 90):.2f}",
                         f"{np.percentile(t, 99):.2f}", f"{t.max():.2f}",
                         f"{np.median(warm):.0f} ({warm.min()}–{warm.max()})",
                         f"{np.median(cold):.0f} ({min(cold)}–{max(cold)})",
                         f"{log.statuses.count('converged')}/{len(log.statuses)}",
                         f"{reached:.1e}"])
            print(rows[-1], flush=True)
    text = "\n".join([
        "# Receding horizon: UR5, 20 knots over 1 s, a goal moving 1 cm per re-solve", "",
        f"Machine: {machine()}. Command: `python benchmarks/receding_horizon.py --steps "
        f"{args.steps}`. Times per re-solve, Python included, the first excluded.", "",
        markdown_table(["solver", "torque limits", "median [ms]", "p90 [ms]", "p99 [ms]",
                        "max [ms]", "iterations, warm", "iterations, cold", "converged",
                        "last plan's goal error [m]"], rows), ""])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
