"""`optarm bench`: per-call time of the numeric functions against Pinocchio, from Python.

Also the shared helpers of the scripts in ``benchmarks/`` (machine description, timing).
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import casadi
import numpy as np
import pinocchio as pin

from optarm._validate import as_int
from optarm.compile import wait_for_builds
from optarm.compile.background import HOT_CALLS
from optarm.robot import Robot, load_robot

__all__ = ["machine", "per_call", "per_call_pair", "python_calls", "markdown_table", "FUNCTIONS"]

FUNCTIONS = ("fk", "jacobian", "rnea", "mass_matrix", "forward_dynamics")


def machine() -> str:
    """One line describing the machine and the library versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f
                        if line.startswith("model name")), cpu)
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"casadi {casadi.__version__}, pinocchio {pin.__version__}")


def warm_up(fn: Callable[[], object]) -> None:
    """Call `fn` until whatever it compiles is compiled (`optarm.compile.background`)."""
    for _ in range(HOT_CALLS):
        fn()
    wait_for_builds()
    fn()


def per_call(fn: Callable[[], object], repeat: int = 5, number: int = 2000) -> float:
    """Best-of-`repeat` mean time of one call [s] (the minimum is the least noisy estimate).

    After a `warm_up`: compilation is not timed.
    """
    warm_up(fn)
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best


def per_call_pair(a: Callable[[], object], b: Callable[[], object], repeat: int = 9,
                  number: int = 2000) -> tuple[float, float]:
    """Best-of-`repeat` per-call times of a and b [s], measured alternately.

    a, b, a, b, ...: a noisy neighbour on a shared machine hits both alike. After a `warm_up`
    of each.
    """
    warm_up(a)
    warm_up(b)
    best = [np.inf, np.inf]
    for _ in range(repeat):
        for k, fn in enumerate((a, b)):
            start = time.perf_counter()
            for _ in range(number):
                fn()
            best[k] = min(best[k], (time.perf_counter() - start) / number)
    return best[0], best[1]


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _cases(robot: Robot, rng: np.random.Generator):
    """(name, optarm call, optarm batch call per config, Pinocchio call) at one random state."""
    model = robot.pinocchio_model
    data = model.createData()
    q = rng.uniform(-1, 1, robot.nq)
    qd, qdd, tau = (rng.uniform(-1, 1, robot.nv) for _ in range(3))
    qp = robot.pinocchio_configuration(q)
    fid = [i for i, f in enumerate(model.frames) if f.name == robot.ee_frame][0]
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def pin_fk():
        pin.forwardKinematics(model, data, qp)
        return pin.updateFramePlacement(model, data, fid)

    return {
        "fk": (lambda: robot.fk(q), pin_fk, (q,)),
        "jacobian": (lambda: robot.jacobian(q),
                     lambda: pin.computeFrameJacobian(model, data, qp, fid, lwa), (q,)),
        "rnea": (lambda: robot.rnea(q, qd, qdd), lambda: pin.rnea(model, data, qp, qd, qdd),
                 (q, qd, qdd)),
        "mass_matrix": (lambda: robot.mass_matrix(q), lambda: pin.crba(model, data, qp), (q,)),
        "forward_dynamics": (lambda: robot.forward_dynamics(q, qd, tau),
                             lambda: pin.aba(model, data, qp, qd, tau), (q, qd, tau)),
    }


def python_calls(robot_names: list[str], functions: tuple[str, ...] = FUNCTIONS,
                 batch: int = 10_000, seed: int = 0) -> tuple[list[str], list[list[str]]]:
    """Per-call times of optarm (single and batched) and Pinocchio; (header, rows).

    Single calls: best of 9 alternating runs of 2000 calls each, at one random state.
    """
    batch = as_int("batch", batch, "optarm bench", minimum=1)
    rng = np.random.default_rng(seed)
    rows = []
    for name in robot_names:
        robot = load_robot(name)
        cases = _cases(robot, rng)
        for fn in functions:
            ours, theirs, args = cases[fn]
            t_ours, t_pin = per_call_pair(ours, theirs)
            batch_args = [np.tile(a, (batch, 1)) for a in args]
            robot.batch(fn, *batch_args)  # build (and compile) once
            start = time.perf_counter()
            robot.batch(fn, *batch_args)
            t_batch = (time.perf_counter() - start) / batch
            rows.append([name, fn, f"{t_ours * 1e6:.2f}", f"{t_batch * 1e6:.3f}",
                         f"{t_pin * 1e6:.2f}", f"{t_ours / t_pin:.2f}", f"{t_batch / t_pin:.2f}"])
    header = ["robot", "function", "optarm µs/call", f"optarm batched µs/config (N={batch})",
              "Pinocchio µs/call", "ratio optarm/Pinocchio", "ratio batched/Pinocchio"]
    return header, rows
