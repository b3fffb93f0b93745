"""Per-call time of optarm's numeric functions against Pinocchio, both called from Python.

For each robot: fk (ee placement), jacobian (ee frame, LOCAL_WORLD_ALIGNED), rnea, mass
matrix, forward dynamics; optarm's `Robot` methods (validated inputs, compiled functions,
buffers) and `Robot.batch` over 10 000 configurations, against the Pinocchio calls that
produce the same numbers. Best-of-5 means over 2000 calls; ratios optarm / Pinocchio (below 1:
optarm is faster). The same table as ``optarm bench``.

Run: ``python benchmarks/python_calls.py --robots ur5 panda``
"""

from __future__ import annotations

import argparse

from optarm.benchmark import machine, markdown_table, python_calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    args = parser.parse_args()
    header, rows = python_calls(args.robots)
    print(machine() + "\n\n" + markdown_table(header, rows))


if __name__ == "__main__":
    main()
