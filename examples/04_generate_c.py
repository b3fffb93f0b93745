"""Generate C for the UR5 (fk and RNEA), build the C program of examples/c and compare.

Run: ``python examples/04_generate_c.py`` (needs a C compiler)
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

import optarm
from optarm import codegen
from optarm.compile import compiler

PROGRAM = Path(__file__).parent / "c" / "main.c"


def main() -> None:
    """Write ur5.c/ur5.h, compile main.c against them, run it, check against the Robot."""
    robot = optarm.load_robot("ur5")
    q = np.array([0.1, -0.5, 0.9, 0.2, 0.3, -0.4])
    with tempfile.TemporaryDirectory() as out:
        code = codegen.generate(robot, ("fk", "rnea"), out, prefix="ur5")
        exe = Path(out) / "ur5_demo"
        subprocess.run([compiler(), "-O3", "-I", out, str(PROGRAM), str(code.source),
                        "-lm", "-o", str(exe)], check=True)
        output = subprocess.run([str(exe), *map(str, q)], check=True, capture_output=True,
                                text=True).stdout
    print(output.strip())
    lines = dict(line.split(" ", 1) for line in output.splitlines())
    position = np.array(lines["position"].split(), dtype=float)
    torques = np.array(lines["gravity"].split()[1:], dtype=float)
    print("difference from Robot.fk:", np.abs(position - robot.fk(q)[:3, 3]).max())
    print("difference from Robot.gravity:", np.abs(torques - robot.gravity(q)).max())


if __name__ == "__main__":
    main()
