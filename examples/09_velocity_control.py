"""Differential IK at 1 kHz: a UR5 tool following a moving target, then the tick as C.

`ik.VelocityController` solves one QP per control tick — the tasks' weighted first-order
dynamics J q̇ dt = −g e within the joint, velocity and acceleration limits — in one call of
C; `ik.servo` runs a closed loop (q += q̇ dt). The script follows a target circling at 0.5 Hz
in Python, reaches a fixed one with the whole loop in C, checks the limits on every tick, then
exports the tick (`codegen.generate(robot, controller, ...)`), builds examples/c/servo.c on it
and checks that the program lands where the controller does.

Run: ``python examples/09_velocity_control.py`` (the C part needs a C compiler)
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

import optarm
from optarm import codegen, ik
from optarm.compile import compiler

PROGRAM = Path(__file__).parent / "c" / "servo.c"
FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror")


def follow(robot, controller, centre) -> str:
    """A target circling 5 cm around `centre` at 0.5 Hz, tracked for 4 s; limits checked."""
    T = controller.tasks[0].target.copy()

    def targets(t):
        T[:3, 3] = centre + 0.05 * np.array([np.cos(np.pi * t), np.sin(np.pi * t), 0.0])
        return [T, None]

    log = ik.servo(controller, robot.mid_limits, 4.0, targets=targets)
    lim = controller.limits
    assert np.all(log.q >= lim.lower - 1e-9) and np.all(log.q <= lim.upper + 1e-9)
    assert np.all(np.abs(log.qd) <= lim.velocity + 1e-9)
    steps = np.abs(np.diff(np.vstack([np.zeros(robot.nq), log.qd]), axis=0))
    assert np.all(steps <= lim.acceleration * controller.dt + 1e-9)
    lag = float(np.max(log.error[-1000:]))
    assert lag < 0.02   # the last second: following, a few mm behind
    return (f"followed a circling target for 4 s ({len(log.qd)} ticks, {log.run_time * 1e3:.0f}"
            f" ms in Python), largest error over the last second {lag:.1e}, limits held")


def main() -> None:
    """Follow, reach, export and check."""
    robot = optarm.load_robot("ur5")
    q_goal = robot.mid_limits + np.array([0.5, -0.4, 0.5, -0.3, 0.4, 0.6])
    T = robot.fk(q_goal)
    controller = ik.VelocityController(
        robot, [ik.Pose(T, weight=[1, 1, 1, 0.3, 0.3, 0.3]), ik.Posture(robot.mid_limits, 1e-4)],
        dt=1e-3, gains=[0.01, 0.01], limits=ik.Limits(acceleration=20.0))
    print(follow(robot, controller, T[:3, 3]))
    controller.tasks[0].target = T
    log = ik.servo(controller, robot.mid_limits, 3.0)   # a fixed target: the loop in C
    assert log.final_error < 1e-5, log.final_error
    print(f"reached a fixed pose in C: 3000 ticks in {log.run_time * 1e3:.1f} ms, final error "
          f"{log.final_error:.1e}")
    with tempfile.TemporaryDirectory() as out:
        code = codegen.generate(robot, controller, out, prefix="servo")
        exe = Path(out) / "servo"
        subprocess.run([compiler(), *FLAGS, "-I", out, str(PROGRAM), str(code.source), "-lm",
                        "-o", str(exe)], check=True)
        line = " ".join(f"{v:.17g}" for v in T.ravel("F")) + " 3000\n"
        fields = subprocess.run([str(exe)], input=line, check=True, capture_output=True,
                                text=True).stdout.split()
    q_c = np.array(fields[2:], dtype=float)
    assert fields[0] in ("0", "1") and np.abs(q_c - log.q[-1]).max() < 1e-9
    print(f"the exported tick in C: status {fields[0]}, {fields[1]} clamped ticks, q equal to "
          f"the controller's to {np.abs(q_c - log.q[-1]).max():.1e}")


if __name__ == "__main__":
    main()
