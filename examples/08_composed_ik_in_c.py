"""Export a composed IK problem — both of Baxter's hands — as C, build a program on it, check it.

``codegen.generate(robot, problem, directory, prefix)`` writes the problem's whole solver:
``two_hands_params`` (one named field per target, weight and tolerance), ``two_hands_solve``
and the options, statuses and info of every exported solver. The program
(examples/c/two_hands.c) fills the two target fields and solves; this script compares its
answers with `ik.solve` and with the robot's forward kinematics.

Run: ``python examples/08_composed_ik_in_c.py`` (needs a C compiler and example-robot-data)
"""

from __future__ import annotations

import subprocess
import tempfile
import warnings
from pathlib import Path

import numpy as np

import optarm
from optarm import codegen, ik
from optarm.compile import compiler
from optarm.robot import random_configuration

PROGRAM = Path(__file__).parent / "c" / "two_hands.c"
FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror")


def main() -> None:
    """Generate two_hands.c/.h, build examples/c/two_hands.c, solve 20 pose pairs, check."""
    robot = optarm.load_robot("baxter")
    q_true = random_configuration(np.random.default_rng(3), robot.lower, robot.upper, size=20)
    left = robot.batch("fk", q_true, frame="left_gripper")
    right = robot.batch("fk", q_true, frame="right_gripper")
    problem = ik.Problem([ik.Pose(left[0], frame="left_gripper"),
                          ik.Pose(right[0], frame="right_gripper")])
    with tempfile.TemporaryDirectory() as out:
        code = codegen.generate(robot, problem, out, prefix="two_hands")
        assert "two_hands_params two_hands_default_params(void);" in code.header.read_text()
        exe = Path(out) / "two_hands"
        subprocess.run([compiler(), *FLAGS, "-I", out, str(PROGRAM), str(code.source), "-lm",
                        "-o", str(exe)], check=True)
        lines = "\n".join(" ".join(f"{v:.17g}" for v in np.r_[a.ravel("F"), b.ravel("F")])
                          for a, b in zip(left, right, strict=True))
        output = subprocess.run([str(exe)], input=lines, check=True, capture_output=True,
                                text=True).stdout
    # the same solver in this process, held: compiled now (not interpreted), new targets in place
    solver = ik.Solver(robot, problem, method="qp", options=ik.QPOptions(restarts=10))
    assert solver.compiled(wait=True)
    solved, worst, same = 0, 0.0, 0
    for a, b, line in zip(left, right, output.splitlines(), strict=True):
        fields = line.split()
        q = np.array(fields[4:], dtype=float)
        solver.tasks[0].target, solver.tasks[1].target = a, b
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ik.IKWarning)
            ours = solver.solve(robot.mid_limits)
        same += (ours.status == "converged") == (fields[0] == "0") and \
            np.abs(ours.q - q).max() < 1e-9
        if fields[0] == "0":
            solved += 1
            worst = max(worst, float(np.abs(robot.fk(q, "left_gripper") - a).max()),
                        float(np.abs(robot.fk(q, "right_gripper") - b).max()))
    # no time budget (restarts counted): C and Python take the same steps on any machine
    assert solved == same == len(left) and worst < 1e-4, (solved, same)
    print(f"C solved {solved} of {len(left)} pose pairs; largest pose difference {worst:.1e} "
          f"(Robot.fk of the C solutions); {same} of {len(left)} equal ik.solve's q to 1e-9")


if __name__ == "__main__":
    main()
