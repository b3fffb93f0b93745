"""Native benchmark: Pinocchio C++ against optarm's generated C, same robot, same inputs.

For each robot, generates optarm's C (fk, jacobian, rnea, mass_matrix, forward_dynamics),
compiles `benchmarks/native/bench.cpp` against the Pinocchio headers and libraries inside the
`pin` wheel (needs Debian's liburdfdom-headers-dev and the `cmeel-eigen` wheel), runs it, and
prints per-call times and the ratio Pinocchio / optarm (above 1: optarm's C is faster). The
program first checks that both give the same numbers (largest difference reported).

Flags: -O3, no -march=native (an Eigen alignment mismatch with the prebuilt Pinocchio library
crashes in ~Model).

Run: ``python benchmarks/native_vs_pinocchio.py --robots ur5 panda``
"""

from __future__ import annotations

import argparse
import importlib.metadata
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import machine, markdown_table

import optarm
from optarm import codegen
from optarm.robot.registry import EXAMPLE_ROBOT_DATA

HERE = Path(__file__).parent
PREFIX = Path(str(importlib.metadata.distribution("pin").locate_file("cmeel.prefix")))
DEFINES = ["BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12",
           "PINOCCHIO_WITH_URDFDOM"]
FUNCTIONS = ("fk", "jacobian", "rnea", "mass_matrix", "forward_dynamics")


def compile_bench(robot, workdir: Path) -> Path:
    """bench.cpp compiled once (the generated header only declares opt_* functions)."""
    codegen.generate(robot, FUNCTIONS, workdir, prefix="opt")
    obj = workdir / "bench.o"
    subprocess.run(["g++", "-O3", "-DNDEBUG", "-std=c++17", *(f"-D{d}" for d in DEFINES),
                    f"-I{PREFIX / 'include'}", f"-I{PREFIX / 'include' / 'eigen3'}",
                    f"-I{workdir}", "-c", str(HERE / "native" / "bench.cpp"), "-o", str(obj)],
                   check=True)
    return obj


def link(robot, bench_obj: Path, workdir: Path) -> Path:
    """The robot's generated C compiled and linked with the benchmark."""
    code = codegen.generate(robot, FUNCTIONS, workdir, prefix="opt")
    obj = workdir / "opt.o"
    subprocess.run(["gcc", "-O3", "-c", str(code.source), "-o", str(obj)], check=True)
    exe = workdir / "bench"
    lib = PREFIX / "lib"
    subprocess.run(["g++", str(bench_obj), str(obj), f"-L{lib}", f"-Wl,-rpath,{lib}",
                    "-lpinocchio_parsers", "-lpinocchio_default", "-lurdfdom_model", "-o",
                    str(exe)], check=True)
    return exe


def run(names: list[str], calls: int, repeats: int) -> str:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        bench_obj = compile_bench(optarm.load_robot(names[0]), Path(tmp))
        for name in names:
            robot = optarm.load_robot(name)
            locked = ",".join(EXAMPLE_ROBOT_DATA[name][2]) if name in EXAMPLE_ROBOT_DATA else "-"
            workdir = Path(tmp) / name
            exe = link(robot, bench_obj, workdir)
            out = subprocess.run([str(exe), robot.urdf_path, robot.ee_frame, locked or "-",
                                  str(calls), str(repeats)], check=True, capture_output=True,
                                 text=True).stdout
            for line in out.splitlines():
                fn, t_pin, t_opt, diff = line.split()
                rows.append([name, fn, t_pin, t_opt, f"{float(t_pin) / float(t_opt):.2f}",
                             diff])
    return (f"{machine()}; g++ -O3 -DNDEBUG; {calls} random states, best of {repeats}\n\n"
            + markdown_table(["robot", "function", "Pinocchio ns", "optarm C ns",
                              "speed-up Pinocchio/optarm", "max difference"], rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    parser.add_argument("--calls", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    print(run(args.robots, args.calls, args.repeats))


if __name__ == "__main__":
    sys.exit(main())
