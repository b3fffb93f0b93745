"""Whole IK solves in C: iterations, line search, QPs, restarts and time budget in one call.

For a robot and a lowered problem (`optarm.ik.problem.Lowered`), two CasADi kernels of the
symbolic model — the iteration's data (`kernels.eval_function`) and the cost
(`kernels.cost_function`), and with a collision model its distances and their Jacobian — are
generated as C (`c_source`), and a C driver written once for every problem
(``optarm/compile/c/ik_*.c.in``: the iteration, optarm's box QP, the dual active-set QP for
constraint and collision rows, the line search, restarts, time budget) runs the sequential
QP within the joint limits (or the unconstrained Gauss-Newton iteration) around them. It uses
only the C standard library and libm, keeps no mutable global state, and is the same code
`optarm.codegen` exports.

Restart guesses come from SplitMix64 seeded with `seed`: guess k is, joint by joint over the
problem's active joints, ``lo + (hi − lo)·u`` with u the next number of the generator (its top
53 bits over 2⁵³) and [lo, hi] the limits (an unbounded side spans a full turn); the
README documents the sequence and the tests check it.
"""

from __future__ import annotations

import ctypes
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from optarm.collision import CollisionModel
from optarm.compile import cached_library, jit_enabled
from optarm.compile.background import Build, in_background, submit
from optarm.compile.native import load_module, python_flags
from optarm.errors import CacheWarning, CompilerError
from optarm.ik.options import IK_INFO, IK_OPTIONS
from optarm.ik.problem import Lowered
from optarm.ik.result import IK_STATUSES
from optarm.ik.solvers.c_source import common_source, problem_code, problem_source, python_call
from optarm.robot import built_once
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["NativeSolver", "native_solver", "available", "available_for", "REFUSED", "SQP",
           "GAUSS_NEWTON", "LOG_CAP", "PREFIX", "SYMBOL"]

SQP, GAUSS_NEWTON = 0, 1
"""The `method` argument of the C solve: sequential QP in the limits, or Gauss-Newton."""

LOG_CAP = 100_000
"""At most this many iterates of the returned attempt are logged (errors, gradients)."""

PREFIX, SYMBOL = "optarm", "optarm_p"
"""The C prefix and problem symbol of the solvers optarm builds for itself."""

REFUSED = (Status.BAD_INPUT, Status.BAD_OPTIONS)
"""The statuses of inputs a compiled solve refuses (q_out untouched)."""
_BY_CODE = tuple(IK_STATUSES.status(k) for k in range(min(IK_STATUSES.of_code),
                                                      max(IK_STATUSES.of_code) + 1))
"""The statuses by C code, from the smallest (what the Python call of a library maps with)."""

_P = ctypes.c_void_p


class NativeSolver:
    """The compiled solver of one lowered problem: its library, its Python call, its structs.

    `solve` is for one parameter vector (preallocated buffers for the ctypes path: not
    thread-safe); `batch` runs many, across threads (each thread its own buffers; the calls
    release the GIL).
    """

    def __init__(self, robot: Robot, lowered: Lowered, library: Path, symbol: str,
                 module: str | None = None):
        self.nq, self.np = robot.nq, lowered.layout.size
        parts = lowered.parts or ()
        self.log_factor = max(1, len(parts)) * (2 if lowered.polish or any(
            part.problem.polish for part in parts) else 1)
        """Logged runs of `max_iter` iterations a solve may hold: parts × stages."""
        self.library = library
        self._lib = ctypes.CDLL(str(library))
        loaded = None if module is None else load_module(library, module)
        self._call = None if loaded is None else loaded.solve
        """The library's own Python call of the solve (None: ctypes only)."""
        self._call_clear = getattr(loaded, "solve_clear", None)
        self._solve = getattr(self._lib, f"{symbol}_solve")
        self._solve.restype = ctypes.c_int
        self._solve.argtypes = [_P, _P, _P, ctypes.c_int, _P, _P, _P, _P, ctypes.c_int, _P, _P]
        self._solve_clear = getattr(self._lib, f"{symbol}_solve_clear", None)
        if self._solve_clear is not None:
            self._solve_clear.restype = ctypes.c_int
            self._solve_clear.argtypes = [_P, _P, ctypes.c_double, _P, _P, _P, _P, _P, _P,
                                          ctypes.c_int, _P, _P]
        self._batch = getattr(self._lib, f"{symbol}_batch")
        self._batch.restype = ctypes.c_int
        self._batch.argtypes = [ctypes.c_int, _P, _P, ctypes.c_int, _P, _P, ctypes.c_int, _P, _P,
                                _P]
        sizes = {"nq": self.nq}
        self.Options = IK_OPTIONS.ctypes(f"IKOptions{self.nq}", sizes)
        self.Info = IK_INFO.ctypes("IKInfo", sizes)
        self._rows = lowered.rows.shape[0]

    def options(self, values: dict[str, Any]) -> ctypes.Structure:
        """A ``<prefix>_ik_options`` with `values` by C member (`optarm.ik.options.c_options`)."""
        return IK_OPTIONS.fill(self.Options(), values)

    def log_capacity(self, max_iter: int) -> int:
        """The log a solve of `max_iter` iterations per attempt needs (at most `LOG_CAP`)."""
        return min((max_iter + 2) * self.log_factor, LOG_CAP)

    def bound(self, options: ctypes.Structure, method: int, capacity: int, name: str,
              problem: Lowered, obstacles: np.ndarray | None = None,
              min_distance: float = 0.0) -> Callable[[np.ndarray, np.ndarray], dict[str, Any]]:
        """``solve(parameters, q_init) -> outcome`` with these options and method, bound once.

        The outcome is a dict of the `IKResult` fields by name (the method's `name`, the
        `problem`; ``solve_time`` the C's) and ``clipped`` (joints of the guess the C clipped
        into the limits). The library's own Python call makes it where it has one (its context
        tuple: the statuses by code, the name, the problem); ctypes otherwise, and for inputs
        that call does not take.
        """
        address, context = ctypes.addressof(options), (_BY_CODE, name, problem)
        call = self._call if obstacles is None else self._call_clear

        def fallback(parameters: np.ndarray, q_init: np.ndarray) -> dict[str, Any]:
            out = self.solve(parameters, q_init, options, method, capacity, obstacles,
                             min_distance)
            status = IK_STATUSES.status(out.pop("code"))
            return {**out, "status": status, "converged": status is Status.CONVERGED,
                    "method": name, "problem": problem}

        if call is None:
            return fallback
        if obstacles is None:
            def solve(parameters: np.ndarray, q_init: np.ndarray) -> dict[str, Any]:
                out = call(parameters, q_init, address, method, capacity, context)
                return fallback(parameters, q_init) if out is NotImplemented else out
        else:
            distance = float(min_distance)

            def solve(parameters: np.ndarray, q_init: np.ndarray) -> dict[str, Any]:
                out = call(parameters, obstacles, distance, q_init, address, capacity, context)
                return fallback(parameters, q_init) if out is NotImplemented else out
        return solve

    def solve(self, parameters: np.ndarray, q_init: np.ndarray, options: ctypes.Structure,
              method: int, capacity: int, obstacles: np.ndarray | None = None,
              min_distance: float = 0.0) -> dict[str, Any]:
        """One solve through ctypes, with the log of the returned attempt.

        With `obstacles` (the collision model's parameters; a library built with one), the
        sequential QP clear of collisions (``_solve_clear``).

        Returns:
            {"code", "q", "iterations", "restarts", "error", "solve_time", "clipped", "errors",
            "gradients", "rows"} (the C status code, the arrays new).
        """
        p = np.zeros(max(self.np, 1))
        p[:self.np] = parameters
        q0 = np.ascontiguousarray(q_init, dtype=float)
        q_out, rows = np.zeros(self.nq), np.zeros(self._rows)
        errors, gradients = np.zeros(2 * capacity), np.zeros(2 * capacity)
        info, count = self.Info(), ctypes.c_int()
        logs = (errors.ctypes.data, gradients.ctypes.data, capacity, ctypes.addressof(count),
                rows.ctypes.data)
        if obstacles is not None:
            obstacles = np.ascontiguousarray(obstacles, dtype=float)
            code = self._solve_clear(p.ctypes.data, obstacles.ctypes.data, float(min_distance),
                                     q0.ctypes.data, ctypes.addressof(options), q_out.ctypes.data,
                                     ctypes.addressof(info), *logs)
        else:
            code = self._solve(p.ctypes.data, q0.ctypes.data, ctypes.addressof(options), method,
                               q_out.ctypes.data, ctypes.addressof(info), *logs)
        return {"code": code, "q": q_out, "iterations": info.iterations,
                "restarts": info.restarts, "error": info.error, "solve_time": info.solve_time,
                "clipped": info.clipped, "errors": errors[:count.value].copy(),
                "gradients": gradients[:count.value].copy(), "rows": rows}

    def batch(self, parameters: np.ndarray, q_init: np.ndarray, options: ctypes.Structure,
              method: int, workers: int, seeds: np.ndarray | None = None) -> dict[str, Any]:
        """N solves across `workers` threads.

        Returns {"code", "q", "iterations", "restarts", "error", "solve_time"}, arrays (N, ...).
        `parameters` is (N, P); `q_init` (nq,) for all or (N, nq); `seeds` (N,) overrides the
        options' seed.
        """
        count = len(parameters)
        parameters = np.ascontiguousarray(parameters, dtype=float).reshape(count, self.np)
        if self.np == 0:
            parameters = np.zeros((count, 1))
        q_init = np.ascontiguousarray(q_init, dtype=float)
        stride = 0 if q_init.ndim == 1 else self.nq
        seeds = None if seeds is None else np.ascontiguousarray(seeds, dtype=np.uint64)
        q_out = np.zeros((count, self.nq))
        infos = (self.Info * max(count, 1))()
        codes = np.zeros(count, dtype=np.intc)
        size = ctypes.sizeof(self.Info)

        def run(start: int, stop: int) -> None:
            start, stop = int(start), int(stop)
            self._batch(stop - start, parameters[start:].ctypes.data,
                        q_init[start:].ctypes.data if stride else q_init.ctypes.data, stride,
                        ctypes.addressof(options),
                        None if seeds is None else seeds[start:].ctypes.data, method,
                        q_out[start:].ctypes.data, ctypes.addressof(infos) + start * size,
                        codes[start:].ctypes.data)

        edges = np.linspace(0, count, max(1, min(workers, count)) + 1).astype(int)
        if len(edges) == 2:
            run(0, count)
        else:
            with ThreadPoolExecutor(len(edges) - 1) as pool:
                list(pool.map(run, edges[:-1], edges[1:]))
        records = infos[:count]
        return {"code": codes, "q": q_out,
                "iterations": np.array([i.iterations for i in records], dtype=int),
                "restarts": np.array([i.restarts for i in records], dtype=int),
                "error": np.array([i.error for i in records], dtype=float),
                "solve_time": np.array([i.solve_time for i in records], dtype=float)}


def available() -> bool:
    """Whether the C solvers can be built here (a compiler, and OPTARM_JIT not "0")."""
    return jit_enabled()


@built_once(key=lambda robot: ())
def available_for(robot: Robot) -> bool:
    """`available()`, decided once per robot at its first solve.

    As the robot's functions decide whether they compile at their first call.
    """
    return available()


class _Slot:
    """A solver that is built, or being built in the background (`optarm.compile.background`)."""

    def __init__(self, robot: Robot, lowered: Lowered, library: Path | None,
                 build: Build | None, module: str | None, collision: CollisionModel | None):
        self.robot, self.lowered, self.module = robot, lowered, module
        self.build = build
        self.solver = None if library is None else NativeSolver(robot, lowered, library, SYMBOL,
                                                                 module)

    def get(self, wait: bool) -> NativeSolver | None:
        if self.solver is None and self.build is not None and (wait or self.build.done()):
            build, self.build = self.build, None
            library = build.result()   # None when it failed (it warned)
            if library is not None:
                self.solver = NativeSolver(self.robot, self.lowered, library, SYMBOL,
                                           self.module)
        return self.solver


def _slot_key(robot, lowered, collision):
    return (lowered.digest, None if collision is None else collision.digest)


@built_once(key=_slot_key)
def _slot(robot: Robot, lowered: Lowered, collision: CollisionModel | None) -> _Slot:
    name = f"ik_{lowered.digest[:16]}" + ("" if collision is None
                                          else f"_clear_{collision.digest[:12]}")
    code = problem_code(robot, lowered, SYMBOL, collision, f"{len(lowered.items)} tasks")
    common, common_header = common_source(robot, PREFIX, [code])
    source, header = problem_source(robot, PREFIX, code)
    headers = common_header + header
    label = f"the IK solver of {lowered.named()} for {robot.name}"
    flags = python_flags()   # with the Python call compiled in, when it can be
    module = None if flags is None else f"_optarm_{name}"
    companions = () if module is None else (
        (f"{module}.c", python_call(PREFIX, code, f"{name}.h", module)),)

    def build() -> Path:
        return cached_library(code.functions, name, headers + common + source, headers,
                              label=label, replaces=True, **({} if flags is None else {
                                  "flags": flags, "companions": companions}))

    if in_background(code.functions):
        return _Slot(robot, lowered, None, submit(("ik", name), label,
                                                  build), module, collision)
    try:
        library = build()
    except CompilerError as error:   # (a failed build, or a library that does not load)
        warnings.warn(f"optarm: {label} did not build or load ({error}); it runs in Python "
                      "instead.", CacheWarning, stacklevel=4)
        library = None
    return _Slot(robot, lowered, library, None, module, collision)


def native_solver(robot: Robot, lowered: Lowered, wait: bool = True,
                  collision: CollisionModel | None = None) -> NativeSolver | None:
    """The robot's compiled solver of a lowered problem (built once, cached on disk).

    Its default options are "qp"'s (`optarm.ik.options.IK_OPTIONS`). A small solver is
    compiled at the first call; a large one (`optarm.compile.background`) in the
    background: with ``wait=False`` this returns None until that build is done (and for good
    if it failed), so the caller can run its Python path meanwhile. A build that takes longer
    than `optarm.compile.store.SLOW_BUILD` seconds says so on stderr. With a collision model
    the solver also solves clear of its collisions (`NativeSolver.solve` with obstacles).
    """
    return _slot(robot, lowered, collision).get(wait)
