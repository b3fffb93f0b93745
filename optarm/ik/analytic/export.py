"""``ik_all``: every IK branch in generated C, and `all_solutions` answered by it.

The C (``compile/c/ik_all.c.in``) is filled with the chain's screws at q_ref, its limits and
the class found (`decompose`), and calls the frame's forward kinematics and Jacobian generated
by CasADi from the symbolic model (for the check of every branch and the polish)::

    int <prefix>_ik_all(const double T[16] /* column-major */, int samples, int capacity,
                        double *q_out /* capacity x nq, row by row */,
                        double *residual_out /* capacity, or NULL */, int *n);

returns `STATUS_CODES` (the status, never a crash; more branches than `capacity`: the first
`capacity` and ``CAPACITY``). `codegen.generate(robot, ("ik_all",), ...)` exports it;
`codegen.compile` binds ``lib.ik_all(T, samples=8)``; `all_solutions` runs it (built once per
chain, cached) when a compiler is present and no joint is free, the NumPy subproblems
(`solutions`) otherwise.
"""

from __future__ import annotations

import ctypes
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_int
from optarm.compile import (
    GeneratedSource,
    SourceExport,
    cached_library,
    jit_enabled,
    register_source_export,
    renamed,
)
from optarm.compile.templates import fill, template
from optarm.errors import CacheWarning, CompilerError, InputError
from optarm.ik.analytic.decompose import Chain, Decomposition, chain, decompose, meeting_point
from optarm.ik.analytic.solutions import (
    POLISH_FROM,
    POLISH_STEPS,
    RESIDUAL,
    AnalyticSolutions,
    finish,
    pose_of,
)
from optarm.ik.analytic.subproblems import TANGENT
from optarm.robot import Robot, built_once
from optarm.status import Status

__all__ = ["STATUS_CODES", "generate", "bind", "compiled_solver", "result_of", "CAPACITY"]

STATUS_CODES = {0: Status.OK, 1: Status.SINGULAR, 2: Status.UNREACHABLE, 3: Status.BAD_INPUT,
                4: "capacity"}
"""The C's return codes and what they mean (4: more branches than the capacity given)."""

CAPACITY = 8 * 64 * 64
"""The branches a Python call makes room for (8 branches, two sampled angles of 64 each)."""

_CLASS = {("spherical wrist", "axes 1 and 2 meet"): 0,
          ("spherical wrist", "axes 2 and 3 parallel"): 1,
          ("three parallel axes", "axes 5 and 6 meet"): 2}


def _numbers(values) -> str:
    return ", ".join(repr(float(v)) for v in np.ravel(values))


def _checked(robot: Robot, frame: str | None) -> tuple[Chain, Decomposition]:
    """The chain and its class (the compiled solver takes no free joint)."""
    c = chain(robot, frame)
    d = decompose(c)
    if d.kind is None:
        raise InputError(f"ik_all: the chain of {c.frame!r} of {robot.name!r} is {d}.")
    return c, d


def generate(robot: Robot, prefix: str, members: list[str],
             collision: object = None) -> GeneratedSource:
    """The C of ``<prefix>_ik_all`` for the robot's ee frame (the module docstring)."""
    if collision is not None:
        raise InputError("ik_all takes no collision model (it returns every branch; keep "
                         "those clear of obstacles with the model's distances).")
    return _source(robot, prefix, None)


def _source(robot: Robot, prefix: str, frame: str | None) -> GeneratedSource:
    c, d = _checked(robot, frame)
    functions = robot.frame_functions(c.frame)
    fk = renamed(functions["fk"], f"{prefix}_ia_fk")
    jac = renamed(functions["jacobian"], f"{prefix}_ia_jac")
    kinds = [0 if k == "revolute" else 1 if k == "continuous" else 2 for k in robot.joint_types]
    meet = meeting_point(c, 0, 1) if _CLASS[d.kind, d.position] == 0 else (
        meeting_point(c, 4, 5) if _CLASS[d.kind, d.position] == 2 else np.zeros(3))
    values = {
        "P": prefix, "PU": prefix.upper(), "FRAME": c.frame, "KIND": str(d), "NQ": robot.nq,
        "TOL": repr(float(c.tol)), "SIZE": repr(float(c.size)), "TANGENT": repr(TANGENT),
        "RESIDUAL": repr(RESIDUAL), "POLISH_FROM": repr(POLISH_FROM),
        "POLISH_STEPS": POLISH_STEPS, "JOINTS": ", ".join(map(str, c.coordinates)),
        "AXES": ", ".join("{" + _numbers(a) + "}" for a in c.axes),
        "POINTS": ", ".join("{" + _numbers(p) + "}" for p in c.points),
        "HOME_INV": _numbers(np.linalg.inv(c.home)), "Q_REF": _numbers(c.q_ref),
        "LOWER": _numbers(np.nan_to_num(robot.lower, neginf=-1e300)),
        "UPPER": _numbers(np.nan_to_num(robot.upper, posinf=1e300)),
        "KINDS": ", ".join(map(str, kinds)), "MEET": _numbers(meet),
        "CENTER": _numbers(d.center if d.center is not None else np.zeros(3)),
        "CLASS": _CLASS[d.kind, d.position], "FK": fk.name(), "JAC": jac.name(),
        "SZ_ARG": max(fk.sz_arg(), jac.sz_arg()), "SZ_RES": max(fk.sz_res(), jac.sz_res()),
        "SZ_IW": max(fk.sz_iw(), jac.sz_iw()), "SZ_W": max(fk.sz_w(), jac.sz_w())}
    codes = "".join(f"#define {prefix.upper()}_IK_ALL_{str(s).upper()} {k}\n"
                    for k, s in STATUS_CODES.items())
    header = (f"\n/* every IK branch of a pose of {c.frame} ({d}) */\n{codes}"
              f"int {prefix}_ik_all(const double T[16], int samples, int capacity, "
              "double *q_out, double *residual_out, int *n);\n")
    source = codes + fill(template("ik_all.c.in"), values)
    readme = (f"\n## Every IK branch\n\n`{prefix}_ik_all(T, samples, capacity, q_out, "
              f"residual_out, &n)` writes every IK solution of the pose `T` (4x4, "
              f"column-major) of `{c.frame}`, {robot.nq} numbers each, into `q_out` ({d}); "
              "it returns 0 (every branch), 1 (a singular pose: a family, `samples` values of "
              "each undetermined angle), 2 (unreachable: n = 0), 3 (bad input) or 4 (more "
              "than `capacity`: the first `capacity`). C99, libm only, no allocation.\n")
    return GeneratedSource([fk, jac], source, header, readme)


def _binding(robot: Robot, library: Path, prefix: str) -> Callable[[np.ndarray, int], tuple]:
    lib = ctypes.CDLL(str(library))
    call = getattr(lib, f"{prefix}_ik_all")
    double_p = ctypes.POINTER(ctypes.c_double)
    call.argtypes = [double_p, ctypes.c_int, ctypes.c_int, double_p, double_p,
                     ctypes.POINTER(ctypes.c_int)]
    call.restype = ctypes.c_int
    q_out = np.zeros((CAPACITY, robot.nq))
    residual = np.zeros(CAPACITY)
    count = ctypes.c_int(0)
    T_col = np.zeros(16)
    T_rows = T_col.reshape(4, 4)   # (a view: T_rows[:] = T.T writes T column-major)
    pointers = [T_col.ctypes.data_as(double_p), q_out.ctypes.data_as(double_p),
                residual.ctypes.data_as(double_p), ctypes.byref(count)]   # (made once)

    def run(T: np.ndarray, samples: int) -> tuple[int, np.ndarray, np.ndarray]:
        T_rows[:] = T.T
        code = call(pointers[0], samples, CAPACITY, pointers[1], pointers[2], pointers[3])
        n = count.value
        return code, q_out[:n].copy(), residual[:n].copy()
    run.library = lib   # (kept alive with the closure)
    return run


def result_of(robot: Robot, d: Decomposition, code: int, q: np.ndarray,
              residual: np.ndarray, start: float) -> AnalyticSolutions:
    """The `AnalyticSolutions` of one call of the C: its code, branches and residuals.

    Raises:
        InputError: code 3 (the C refused the pose).
    """
    if code == 3:
        raise InputError("ik_all: the pose must be a finite (4, 4) rigid transform.")
    status = STATUS_CODES.get(code, Status.SOLVER_ERROR)
    if status == "capacity":
        status = Status.SINGULAR
    return finish(robot, q, residual, status, d, start)


def bind(robot: Robot, library: Path, prefix: str, member: str,
         collision: object = None) -> Callable[..., AnalyticSolutions]:
    """``ik_all(T, samples=8)`` -> `AnalyticSolutions` on a compiled library."""
    _, d = _checked(robot, None)
    run = _binding(robot, library, prefix)

    def ik_all(T: ArrayLike, samples: int = 8) -> AnalyticSolutions:
        start = time.perf_counter()
        pose = pose_of(T, "CompiledLibrary.ik_all")
        samples = as_int("samples", samples, "CompiledLibrary.ik_all", 1)
        if samples > 64:
            raise InputError(f"The 'samples' of CompiledLibrary.ik_all must be <= 64. Got "
                             f"{samples}.")
        return result_of(robot, d, *run(pose, samples), start)
    return ik_all


@built_once(key=lambda robot, frame: frame)
def compiled_solver(robot: Robot, frame: str) -> Callable[..., tuple] | None:
    """The compiled ``ik_all`` of a frame's chain (no free joint), built once.

    None without a compiler or when its build fails (with a `CacheWarning`; the NumPy
    subproblems answer then).
    """
    if not jit_enabled():
        return None
    prefix = "optarm_ik_all"
    try:
        code = _source(robot, prefix, frame)
        library = cached_library(code.functions, prefix, code.source, code.header,
                                 label=f"ik_all of {robot.name}")
    except (CompilerError, InputError, OSError) as error:
        reason = " ".join(str(error).split())[:200]
        warnings.warn(f"optarm: the ik_all C of {robot.name!r} ({frame!r}) did not build "
                      f"({reason}); the NumPy subproblems answer instead.", CacheWarning,
                      stacklevel=3)
        return None
    return _binding(robot, library, prefix)


register_source_export("ik_all", SourceExport("ik_all", "all", generate, bind))
