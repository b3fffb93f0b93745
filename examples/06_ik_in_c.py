"""Export the UR5's whole IK solver as C, build a C program on it, and check its answers.

The program (examples/c/ik.c) includes only the generated ur5.h and links only ur5.c and libm:
constrained IK (joint limits, restarts, a 5 ms budget) with no Python, CasADi or optarm.

Run: ``python examples/06_ik_in_c.py`` (needs a C compiler)
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

import optarm
from optarm import codegen
from optarm.compile import compiler
from optarm.robot import random_configuration

PROGRAM = Path(__file__).parent / "c" / "ik.c"
FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror")


def main() -> None:
    """Generate ur5.c/ur5.h with ik_pose, build examples/c/ik.c, solve 20 poses, check them."""
    robot = optarm.load_robot("ur5")
    q_true = random_configuration(np.random.default_rng(7), robot.lower, robot.upper, size=20)
    targets = robot.batch("fk", q_true)
    with tempfile.TemporaryDirectory() as out:
        code = codegen.generate(robot, ("ik_pose",), out, prefix="ur5")
        exe = Path(out) / "ik"
        subprocess.run([compiler(), *FLAGS, "-I", out, str(PROGRAM), str(code.source), "-lm",
                        "-o", str(exe)], check=True)
        lines = "\n".join(" ".join(f"{v:.17g}" for v in T.ravel("F")) for T in targets)
        output = subprocess.run([str(exe)], input=lines, check=True, capture_output=True,
                                text=True).stdout
    worst, solved = 0.0, 0
    for T, line in zip(targets, output.splitlines(), strict=True):
        status, q = line.split()[0], np.array(line.split()[4:], dtype=float)
        solved += status == "0"
        worst = max(worst, float(np.abs(robot.fk(q) - T).max()))
    print(f"C solved {solved} of {len(targets)} poses; largest pose difference {worst:.1e} "
          "(Robot.fk of the C solutions against the targets)")
    if solved < len(targets) or worst > 1e-4:   # (what it prints is what it checks: within
        # the solver's error_tol, 1e-4 by default)
        raise SystemExit(f"the C solver missed: {solved} of {len(targets)} solved, largest "
                         f"difference {worst:.1e} (at most 1e-4, its error_tol)")


if __name__ == "__main__":
    main()
