"""Real-time iterations against full re-solves: the receding-horizon loop, closed, side by side.

    python benchmarks/receding_rti.py [--steps 300] [--out benchmarks/results/receding_rti.md]

Example 10's loop (`trajectory.receding_horizon`): 20 knots over a 1 s horizon, minimum jerk
with the URDF's velocity and torque limits, to rest at a Cartesian position goal that circles
1 cm per step (a 10 cm circle, 0.1 rad per step) from the fk of a start configuration. Each
loop runs with `Optimizer(mode="full")` (every re-solve to convergence, fatrop, warm) and
`mode="rti"` (one condensed QP per step, `optarm.trajectory.rti`), on the UR5 and on the Panda
(its joint 7 moving too), and with RTI at a control period of half an interval (not a whole
number of intervals; the goal then moves half as far per step, the same speed in time). Per
loop: the step's wall time, Python included (the first, cold solve excluded), the tracking
error (the tool at each executed state against the goal its step was given), the largest
limit violation of the executed motion on a dense resampling (20 instants per period: joints,
velocities, accelerations, torques), the steps that fell back to a full solve. One picture per
robot (`plots.receding_horizons`).
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
from _common import machine, markdown_table

import optarm
from optarm import ik, plots, trajectory

STARTS = {"ur5": np.array([0.5, -1.0, 1.0, 0.2, 0.3, 0.1]),
          "panda": np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])}


INTERVAL = 1.0 / 19   # the plans' interval [s]


def circle(robot, q_start, period: float):
    """The goal of step k: 0.1 rad of a 10 cm circle per interval of time (1 cm per step when
    the period is one interval)."""
    centre = robot.fk(q_start)[:3, 3]
    rate = 0.1 / INTERVAL * period
    return lambda k: centre + 0.1 * np.array([np.cos(rate * k) - 1, np.sin(rate * k), 0.0])


def loop(robot, mode: str, steps: int, period: float | None):
    """One closed loop: (log, tool positions, targets)."""
    q_start = STARTS[robot.name]
    target = circle(robot, q_start, period or INTERVAL)
    optimizer = trajectory.Optimizer(robot, 20, "jerk", mode=mode)
    optimizer.solve(q_start, ik.Position(target(0)), 1.0)   # (builds and compiles)
    optarm.compile.wait_for_builds()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optarm.SolveWarning)
        log = trajectory.receding_horizon(optimizer, q_start, lambda k: ik.Position(target(k)),
                                          steps, duration=1.0, period=period)
    tool = np.array([robot.fk(q)[:3, 3] for q in log.q])
    return log, tool, np.array([target(k) for k in range(steps)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/receding_rti.md"))
    args = parser.parse_args()
    rows, pictures = [], []
    for name in ("ur5", "panda"):
        robot = optarm.load_robot(name)
        runs, errors = {}, {}
        for label, mode, fraction in (("full re-solves", "full", None), ("RTI", "rti", None),
                                      ("RTI, period ½ interval", "rti", 0.5)):
            period = None if fraction is None else fraction * INTERVAL
            log, tool, targets = loop(robot, mode, args.steps, period)
            error = np.linalg.norm(tool[1:] - targets, axis=1)
            errors[label] = error.mean()
            t = log.solve_times[1:] * 1e3
            full = sum(1 for s in log.statuses[1:] if s != "ok") if mode == "rti" else None
            rows.append([name, label, f"{np.median(t):.2f}", f"{np.percentile(t, 90):.2f}",
                         f"{np.percentile(t, 99):.2f}", f"{t.max():.2f}",
                         f"{error.mean() * 100:.2f} / {error.max() * 100:.2f}",
                         f"{errors[label] / errors['full re-solves']:.3f}" if fraction is None
                         else "–",
                         f"{log.largest_violation(robot):.1e}",
                         "–" if full is None else f"{full} of {len(t)}",
                         f"{sum(s in ('ok', 'converged') for s in log.statuses)}/"
                         f"{len(log.statuses)}"])
            print(rows[-1], flush=True)
            if fraction is None:
                runs[label] = (log, tool)
        pictures.append(plots.receding_horizons(
            runs, targets, Path("benchmarks/results") / f"receding_rti_{name}.png",
            title=f"{name}: 20 knots over 1 s, a goal circling 1 cm per step"))
    text = "\n".join([
        "# Real-time iterations against full re-solves (issue 34)", "",
        f"Machine: {machine()}. Command: `python benchmarks/receding_rti.py --steps "
        f"{args.steps}`. Times per step, Python included (prepare + feedback for RTI), the "
        "first (cold) solve excluded; tracking error: the tool at each executed state against "
        "the goal its step was given; violation: the largest of the executed motion sampled 20 "
        "times per period (joints, velocities, accelerations, torques; relative above 1).", "",
        markdown_table(["robot", "loop", "median [ms]", "p90 [ms]", "p99 [ms]", "max [ms]",
                        "tracking error mean / max [cm]", "error / full's", "violation",
                        "full solves (RTI's safeguard)", "usable plans"], rows), "",
        *(f"![{p.stem}]({p.name})" for p in pictures), ""])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
