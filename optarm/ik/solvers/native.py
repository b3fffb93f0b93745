"""Whole IK solves in C: iterations, line search, QPs, restarts and time budget in one call.

For a robot and a lowered problem (`optarm.ik.problem.Lowered`), two CasADi kernels of the
symbolic model — the iteration's data (`kernels.eval_function`) and the cost
(`kernels.cost_function`), and with a collision model its distances and their Jacobian — are
generated as C (`c_source`), and a C driver written once for every problem (``c/``: the
iteration, optarm's box QP, the dual active-set QP for constraint and collision rows, the line
search, restarts, time budget) runs the sequential QP within the joint limits (or the
unconstrained Gauss-Newton iteration) around them. It uses only the C standard library and
libm, keeps no mutable global state, and is the same code `optarm.codegen` exports.

Restart guesses come from SplitMix64 seeded with `seed`: guess k is, joint by joint over the
problem's active joints, ``lo + (hi − lo)·u`` with u the next number of the generator (its top
53 bits over 2⁵³) and [lo, hi] the limits (an unbounded side spans a full turn);
`optarm.ik.restarts.restart_guesses` is the same sequence in Python.
"""

from __future__ import annotations

import ctypes
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from optarm.collision import CollisionModel
from optarm.compile import cached_library, jit_enabled
from optarm.compile.background import Build, in_background, submit
from optarm.compile.native import load_module, python_flags
from optarm.errors import CacheWarning, CompilerError
from optarm.ik.options import IKOptions
from optarm.ik.problem import Lowered
from optarm.ik.solvers.c_source import (
    common_source,
    option_defaults,
    problem_code,
    problem_source,
    python_call,
)
from optarm.robot import built_once

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["NativeSolver", "native_solver", "available", "available_for", "option_defaults",
           "C_STATUSES", "SQP", "GAUSS_NEWTON", "LOG_CAP", "PREFIX", "SYMBOL"]

SQP, GAUSS_NEWTON = 0, 1
"""The `method` argument of the C solve: sequential QP in the limits, or Gauss-Newton."""

C_STATUSES = {0: "converged", 1: "local_minimum", 2: "max_iter", 3: "line_search_failed",
              4: "diverged", 5: "solver_failed", 6: "in_collision", 7: "infeasible",
              -1: "bad_input", -2: "bad_options"}
"""The C status codes and the `IKResult` statuses they stand for."""

LOG_CAP = 100_000
"""At most this many iterates of the returned attempt are logged (errors, gradients)."""

PREFIX, SYMBOL = "optarm", "optarm_p"
"""The C prefix and problem symbol of the solvers optarm builds for itself."""


class _Info(ctypes.Structure):
    _fields_ = [("iterations", ctypes.c_int), ("restarts", ctypes.c_int),
                ("error", ctypes.c_double), ("solve_time", ctypes.c_double)]


def options_type(nq: int) -> type[ctypes.Structure]:
    """The ctypes mirror of ``<prefix>_ik_options`` for nq joints."""
    vector = ctypes.c_double * nq
    return type(f"IKOptions{nq}", (ctypes.Structure,), {"_fields_": [
        ("tolerance", ctypes.c_double), ("error_tolerance", ctypes.c_double),
        ("max_iter", ctypes.c_int), ("restarts", ctypes.c_int),
        ("time_budget", ctypes.c_double), ("seed", ctypes.c_uint64),
        ("line_search", ctypes.c_int), ("damping", ctypes.c_double),
        ("error_damping", ctypes.c_double), ("beta", ctypes.c_double),
        ("weight", ctypes.c_double), ("q_posture", vector), ("lower", vector),
        ("upper", vector)]})


_P = ctypes.c_void_p


class NativeSolver:
    """The compiled solver of one lowered problem, called through ctypes.

    `solve` is for one parameter vector (preallocated buffers: not thread-safe); `batch` runs
    many, across threads (each thread its own buffers; ctypes releases the GIL during the call).
    """

    def __init__(self, robot: Robot, lowered: Lowered, library: Path, symbol: str,
                 module: str | None = None):
        self.nq, self.np = robot.nq, lowered.layout.size
        parts = lowered.parts or ()
        self._log_factor = max(1, len(parts)) * (2 if lowered.polish or any(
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
        self.Options = options_type(self.nq)
        self._parameters = np.zeros(max(self.np, 1))
        self._q_init = np.zeros(self.nq)
        self._q_out = np.zeros(self.nq)
        self._rows = np.zeros(lowered.rows.shape[0])
        self._info = _Info()
        self._count = ctypes.c_int()
        self._recent: dict[tuple, tuple] = {}
        self._log_capacity = 0
        self._grow_log(256)

    def _grow_log(self, capacity: int) -> None:
        self._log_capacity = capacity
        self._errors = np.zeros(2 * capacity)
        self._gradients = np.zeros(2 * capacity)
        self._pointers = (self._parameters.ctypes.data, self._q_init.ctypes.data,
                          self._q_out.ctypes.data, ctypes.addressof(self._info),
                          self._errors.ctypes.data, self._gradients.ctypes.data,
                          ctypes.addressof(self._count), self._rows.ctypes.data)

    def options(self, o: IKOptions, lower: np.ndarray, upper: np.ndarray, restarts: int,
                time_budget: float | None, seed: int) -> ctypes.Structure:
        """The C options of validated `IKOptions` (and the limits and restart settings).

        The last few are kept: the same options object gives the same structure at once.
        """
        key = (id(o), restarts, time_budget, seed, id(lower), id(upper))
        hit = self._recent.get(key)
        if hit is not None and hit[0] is o:
            return hit[1]
        c = self._fill(o, lower, upper, restarts, time_budget, seed)
        if len(self._recent) > 8:
            self._recent.clear()
        self._recent[key] = (o, c, lower, upper)
        return c

    def _fill(self, o: IKOptions, lower: np.ndarray, upper: np.ndarray, restarts: int,
              time_budget: float | None, seed: int) -> ctypes.Structure:
        c = self.Options()
        c.tolerance, c.error_tolerance, c.max_iter = o.tol, o.error_tol, o.max_iter
        c.restarts = restarts
        c.time_budget = np.inf if time_budget is None else time_budget
        c.seed = seed
        c.line_search = int(getattr(o, "line_search", False))
        c.damping = getattr(o, "damping", 1e-8)
        c.error_damping = getattr(o, "error_damping", 0.0)
        c.beta = getattr(o, "beta", 0.5)
        c.weight = 0.0   # postures are tasks in Python (the C options' own is for C users)
        c.lower[:], c.upper[:] = lower, upper
        return c

    def solve(self, parameters: np.ndarray, q_init: np.ndarray, options: ctypes.Structure,
              method: int, obstacles: np.ndarray | None = None,
              min_distance: float = 0.0) -> tuple:
        """One solve, with the log of the returned attempt.

        With `obstacles` (the collision model's parameters; a library built with one), the
        sequential QP clear of collisions (``_solve_clear``).

        Returns (status, q, iterations, restarts, error, solve_time, errors, gradients, rows).
        """
        needed = min((options.max_iter + 2) * self._log_factor, LOG_CAP)
        if obstacles is None and self._call is not None:   # one call, its outputs made in C
            out = self._call(parameters, q_init, ctypes.addressof(options), method, needed)
            if out is not NotImplemented:
                return (C_STATUSES[out[0]], *out[1:])
        elif obstacles is not None and self._call_clear is not None:
            out = self._call_clear(parameters, obstacles, float(min_distance), q_init,
                                   ctypes.addressof(options), needed)
            if out is not NotImplemented:
                return (C_STATUSES[out[0]], *out[1:])
        if needed > self._log_capacity:
            self._grow_log(needed)
        self._parameters[:self.np] = parameters
        self._q_init[:] = q_init
        p, q0, q_out, info, errors, gradients, count, rows = self._pointers
        if obstacles is not None:
            obstacles = np.ascontiguousarray(obstacles, dtype=float)
            code = self._solve_clear(p, obstacles.ctypes.data, float(min_distance), q0,
                                     ctypes.addressof(options), q_out, info, errors, gradients,
                                     self._log_capacity, count, rows)
        else:
            code = self._solve(p, q0, ctypes.addressof(options), method, q_out, info, errors,
                               gradients, self._log_capacity, count, rows)
        count = self._count.value
        info = self._info
        return (C_STATUSES[code], self._q_out.copy(), info.iterations, info.restarts,
                info.error, info.solve_time, self._errors[:count].copy(),
                self._gradients[:count].copy(), self._rows.copy())

    def batch(self, parameters: np.ndarray, q_init: np.ndarray, options: ctypes.Structure,
              method: int, workers: int,
              seeds: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """N solves: (codes (N,), q (N, nq), iterations, restarts, error, solve_time (N,)).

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
        infos = (_Info * max(count, 1))()
        codes = np.zeros(count, dtype=np.intc)
        size = ctypes.sizeof(_Info)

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
        fields = np.array([(i.iterations, i.restarts, i.error, i.solve_time)
                           for i in infos[:count]]).reshape(count, 4)
        return (codes, q_out, fields[:, 0].astype(int), fields[:, 1].astype(int), fields[:, 2],
                fields[:, 3])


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
        # the slot is keyed by id(collision.function): holding it keeps that id its own
        self.distance_function = None if collision is None else collision.function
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


def _slot_key(robot, lowered, defaults, collision):
    return (lowered.digest, defaults,
            None if collision is None else id(collision.function))   # shared by its moves;
    # the slot holds the function, so no other function can take its id while it is cached


@built_once(key=_slot_key)
def _slot(robot: Robot, lowered: Lowered, defaults: tuple[tuple[str, object], ...],
          collision: CollisionModel | None) -> _Slot:
    name = f"ik_{lowered.digest[:16]}" + ("" if collision is None
                                          else f"_{collision.function.name()}")
    code = problem_code(robot, lowered, SYMBOL, collision, f"{len(lowered.items)} tasks")
    common, common_header = common_source(robot, PREFIX, dict(defaults), [code])
    source, header = problem_source(robot, PREFIX, code)
    headers = common_header + header
    label = f"the IK solver of {', '.join(i.name for i in lowered.items)} for {robot.name}"
    flags = python_flags()   # with the Python call compiled in, when it can be
    module = None if flags is None else f"_optarm_{name}"
    companions = () if module is None else (
        (f"{module}.c", python_call(PREFIX, code, f"{name}.h", module)),)

    def build() -> Path:
        return cached_library(code.functions, name, headers + common + source, headers,
                              label=label, **({} if flags is None else {
                                  "flags": flags, "companions": companions}))

    if in_background(code.functions):
        return _Slot(robot, lowered, None, submit(("ik", id(robot), name, defaults), label,
                                                  build), module, collision)
    try:
        library = build()
    except CompilerError as error:   # (a failed build, or a library that does not load)
        warnings.warn(f"optarm: {label} did not build or load ({error}); it runs in Python "
                      "instead.", CacheWarning, stacklevel=4)
        library = None
    return _Slot(robot, lowered, library, None, module, collision)


def native_solver(robot: Robot, lowered: Lowered, defaults: tuple[tuple[str, object], ...],
                  wait: bool = True,
                  collision: CollisionModel | None = None) -> NativeSolver | None:
    """The robot's compiled solver of a lowered problem (built once, cached on disk).

    `defaults` (the items of `option_defaults`) are written into its default options. A small
    solver is compiled at the first call; a large one (`optarm.compile.background`) in the
    background: with ``wait=False`` this returns None until that build is done (and for good
    if it failed), so the caller can run its Python path meanwhile. A build that takes longer
    than `optarm.compile.store.SLOW_BUILD` seconds says so on stderr. With a collision model
    the solver also solves clear of its collisions (`NativeSolver.solve` with obstacles).
    """
    return _slot(robot, lowered, defaults, collision).get(wait)
