"""How the trajectory optimizer's cost grows with the knot count, side by side in one run.

For each knot count, the UR5's minimum-jerk motion of a fixed duration with the URDF's torque
limits (the stage derivatives compiled beforehand, as a warm cache has them):

- preparation: the NLP's solver object for fatrop and for IPOPT (`Transcription.solver`, what a
  first solve pays once per optimizer and options), each in a fresh transcription;
- the first and second solve of a held `trajectory.Optimizer` with the default solver
  ("auto": fatrop up to `FATROP_KNOTS` knots, IPOPT above), and their iterations.

fatrop's preparation is quadratic in the knots inside CasADi's interface (it assembles its
block sparsity one block at a time); IPOPT's is linear. The duration grows with the knots so
that every interval stays 20 ms.

Run: ``python benchmarks/trajopt_knots.py`` (results in ``benchmarks/results/trajopt_knots.md``;
``--knots 50 200`` for a shorter run; fatrop's preparation is skipped above ``--fatrop-max``).
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np
from _common import machine, markdown_table

import optarm
from optarm import trajectory
from optarm.compile import wait_for_builds
from optarm.trajectory import FATROP_KNOTS
from optarm.trajectory.transcription import transcription

STEP = 0.02
"""The interval [s] of every knot count (the duration is (knots − 1) · STEP)."""


def _preparation(robot, knots: int, solver: str) -> float:
    """Seconds to build the solver object of a fresh transcription (compiled stages)."""
    tr = transcription.__wrapped__(robot, knots, "jerk", True, None, None, False, False)
    assert not tr.expand, "the stages are not compiled"   # (built by main beforehand)
    start = time.perf_counter()
    tr.solver(solver, (("max_iter", 500), ("tol", 1e-8)))
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--knots", type=int, nargs="+", default=[50, 100, 200, 400, 800, 2000])
    parser.add_argument("--fatrop-max", type=int, default=800)
    args = parser.parse_args()
    robot = optarm.load_robot("ur5")
    q0 = robot.mid_limits
    q1 = q0 + np.array([0.8, -0.6, 0.7, -0.5, 0.6, -0.4])
    trajectory.optimize(robot, q0, q1, duration=1.0, cost="jerk", knots=5)   # the stages' build
    wait_for_builds()
    rows = []
    for knots in args.knots:
        fatrop = _preparation(robot, knots, "fatrop") if knots <= args.fatrop_max else None
        ipopt = _preparation(robot, knots, "ipopt")
        duration = (knots - 1) * STEP
        optimizer = trajectory.Optimizer(robot, knots, "jerk")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optarm.SolveWarning)
            start = time.perf_counter()
            first = optimizer.solve(q0, q1, duration)
            middle = time.perf_counter()
            second = optimizer.solve(q0, q1 - 0.2, duration)
            end = time.perf_counter()
        rows.append([str(knots), "–" if fatrop is None else f"{fatrop:.2f}", f"{ipopt:.3f}",
                     optimizer.solver, f"{middle - start:.2f}",
                     f"{first.status}, {first.iterations} it", f"{end - middle:.2f}",
                     f"{second.status}, {second.iterations} it"])
        print(" | ".join(rows[-1]), flush=True)
    text = "\n".join([
        "# Trajectory optimization: cost against the knot count", "", machine(), "",
        f"Command: `python benchmarks/trajopt_knots.py --knots {' '.join(map(str, args.knots))}`"
        f" (UR5, minimum jerk, URDF torque limits, {STEP * 1e3:.0f} ms intervals; "
        f"\"auto\" = fatrop up to {FATROP_KNOTS} knots)", "",
        markdown_table(["knots", "fatrop preparation [s]", "IPOPT preparation [s]",
                        "auto solver", "first solve [s]", "first", "second solve [s]",
                        "second"], rows), ""])
    out = Path(__file__).parent / "results" / "trajopt_knots.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
