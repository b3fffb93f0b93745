"""``ik_all``: every IK branch in generated C, and `all_solutions` answered by it.

The C (``compile/c/ik_all.c.in``) is filled with the chain's screws at q_ref, its limits and
the class found (`decompose`), and calls the frame's forward kinematics and Jacobian generated
by CasADi from the symbolic model (for the check of every branch and the polish)::

    int <prefix>_ik_all(const double T[16] /* column-major */,
                        const double *free /* the held joints' values, or NULL */,
                        int samples, int capacity,
                        double *q_out /* capacity x nq, row by row */,
                        double *residual_out /* capacity, or NULL */, int *n);

returns `STATUS_CODES` (the status, never a crash; more branches than `capacity`: the first
`capacity` and ``CAPACITY``). `codegen.generate(robot, ("ik_all",), ...)` exports it;
`codegen.compile` binds ``lib.ik_all(T, free=None, samples=8)``. A 7-joint chain is exported
with a joint held (`default_free`: the last, else the first) whose value is an argument;
`all_solutions` runs the C (built once per chain and held joints, cached) when a compiler is
present and the held joints are before or after the solved six, the NumPy subproblems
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
from optarm.compile.cache import cache_key
from optarm.compile.constants import ROTATION_TOLERANCE
from optarm.compile.native import load_module, python_flags
from optarm.compile.templates import fill, template
from optarm.errors import CacheWarning, CompilerError, InputError, OptarmError
from optarm.ik.analytic.decompose import (
    Chain,
    Decomposition,
    chain,
    checked_free,
    decompose,
    meeting_point,
    screws,
    solved_chain,
)
from optarm.ik.analytic.records import AnalyticSolutions
from optarm.ik.analytic.solutions import POLISH_FROM, POLISH_STEPS, RESIDUAL, pose_of
from optarm.ik.analytic.subproblems import TANGENT, rotation
from optarm.robot import Robot, built_once
from optarm.status import Status

__all__ = ["STATUS_CODES", "generate", "bind", "compiled_solver", "result_of", "CAPACITY",
           "layout", "default_free"]

STATUS_CODES = {0: Status.OK, 1: Status.SINGULAR, 2: Status.UNREACHABLE, 3: Status.BAD_INPUT,
                4: "capacity"}
"""The C's return codes and what they mean (4: more branches than the capacity given)."""

CAPACITY = 8 * 64 * 64
"""The branches a Python call makes room for (8 branches, two sampled angles of 64 each)."""

def _numbers(values) -> str:
    return ", ".join(repr(float(v)) for v in np.ravel(values))


def layout(robot: Robot, frame: str | None,
           free: tuple[str, ...] = ()) -> tuple[Chain, Decomposition]:
    """The chain with the `free` joints held at 0, and its class, as the C solves it.

    Raises:
        InputError: the chain does not decompose, or a free joint lies between solved ones
            (the C holds joints before or after the solved six: their screws move the solved
            chain rigidly, so the class found at 0 holds at every value).
    """
    c = chain(robot, frame, dict.fromkeys(free, 0.0))
    d = decompose(c)
    if d.kind is None:
        raise InputError(f"ik_all: the chain of {c.frame!r} of {robot.name!r} is {d}.")
    between = [robot.joints[k].name for k, where in c.held if where == "between"]
    if between:
        raise InputError(f"ik_all: the free joints {between} lie between solved joints of "
                         f"{c.frame!r}; the generated C holds joints before or after the six "
                         "solved (ik.all_solutions solves the others in NumPy).")
    return c, d


def default_free(robot: Robot, frame: str | None = None) -> tuple[str, ...]:
    """The joints an export holds.

    None for a 6-joint chain; of 7, the last joint, else the first, when the six left
    decompose (the Panda: panda_joint7); else none.
    """
    c = chain(robot, frame)
    if len(c.names) != 7:
        return ()
    for name in (c.names[-1], c.names[0]):
        if decompose(chain(robot, frame, {name: 0.0})).kind is not None:
            return (name,)
    return ()


def generate(robot: Robot, prefix: str, members: list[str],
             collision: object = None) -> GeneratedSource:
    """The C of ``<prefix>_ik_all`` for the robot's ee frame (the module docstring)."""
    if collision is not None:
        raise InputError("ik_all takes no collision model (it returns every branch; keep "
                         "those clear of obstacles with the model's distances).")
    return _source(robot, prefix, None, default_free(robot))


def _source(robot: Robot, prefix: str, frame: str | None,
            free: tuple[str, ...]) -> GeneratedSource:
    held_chain, d = layout(robot, frame, free)
    c = solved_chain(held_chain, d)   # (reversed for a spherical shoulder: the C solves G^-1)
    held = [k for k, _ in held_chain.held]
    free_axes, free_points = screws(robot, tuple(held), held_chain.q_ref)
    _check_screws(robot, held_chain, free_axes, free_points)
    names = [robot.joints[k].name for k in held]
    functions = robot.frame_functions(c.frame)
    fk = renamed(functions["fk"], f"{prefix}_ia_fk")
    jac = renamed(functions["jacobian"], f"{prefix}_ia_jac")
    kinds = [0 if k == "revolute" else 1 if k == "continuous" else 2 for k in robot.joint_types]
    meet = meeting_point(c, 0, 1) if d.form == 0 else (
        meeting_point(c, 4, 5) if d.form == 2 else np.zeros(3))
    values = {
        "P": prefix, "PU": prefix.upper(), "FRAME": c.frame, "KIND": str(d), "NQ": robot.nq,
        "TOL": repr(float(c.tol)), "SIZE": repr(float(c.size)), "TANGENT": repr(TANGENT),
        "RESIDUAL": repr(RESIDUAL), "POLISH_FROM": repr(POLISH_FROM),
        "ROTATION_TOLERANCE": repr(ROTATION_TOLERANCE),
        "POLISH_STEPS": POLISH_STEPS, "JOINTS": ", ".join(map(str, c.coordinates)),
        "AXES": ", ".join("{" + _numbers(a) + "}" for a in [*c.axes, *free_axes]),
        "POINTS": ", ".join("{" + _numbers(p) + "}" for p in [*c.points, *free_points]),
        "NFREE": len(held),
        "FREE_JOINTS": ", ".join(str(robot.symbolic.coordinate_of[k]) for k in held),
        "FREE_AFTER": ", ".join(str(int(w == "after")) for _, w in held_chain.held),
        "HOME_INV": _numbers(np.linalg.inv(c.home)), "HOME_P": _numbers(c.home[:3, 3]),
        "Q_REF": _numbers(c.q_ref),
        "LOWER": _numbers(np.nan_to_num(robot.lower, neginf=-1e300)),
        "UPPER": _numbers(np.nan_to_num(robot.upper, posinf=1e300)),
        "KINDS": ", ".join(map(str, kinds)), "MEET": _numbers(meet),
        "CENTER": _numbers(d.center if d.center is not None else np.zeros(3)),
        "CLASS": d.form, "REVERSED": int(d.reversed), "FK": fk.name(), "JAC": jac.name(),
        "SZ_ARG": max(fk.sz_arg(), jac.sz_arg()), "SZ_RES": max(fk.sz_res(), jac.sz_res()),
        "SZ_IW": max(fk.sz_iw(), jac.sz_iw()), "SZ_W": max(fk.sz_w(), jac.sz_w())}
    codes = "".join(f"#define {prefix.upper()}_IK_ALL_{str(s).upper()} {k}\n"
                    for k, s in STATUS_CODES.items())
    held_text = (f"the free joints, held at the values `free` gives in this order: "
                 f"{', '.join(names)}" if names else "no free joint (`free` may be NULL)")
    header = (f"\n/* every IK branch of a pose of {c.frame} ({d}); {held_text} */\n{codes}"
              f"#define {prefix.upper()}_IK_ALL_NFREE {len(names)}\n"
              f"int {prefix}_ik_all(const double T[16], const double *free, int samples, "
              "int capacity, double *q_out, double *residual_out, int *n);\n"
              f"int {prefix}_ik_all_many(const double *T, int count, const double *free, "
              "int samples, int capacity, double *q_out, double *residual_out, int *first, "
              "int *status_out);\n")
    source = codes + fill(template("ik_all.c.in"), values)
    readme = (f"\n## Every IK branch\n\n`{prefix}_ik_all(T, free, samples, capacity, q_out, "
              f"residual_out, &n)` writes every IK solution of the pose `T` (4x4, "
              f"column-major) of `{c.frame}`, {robot.nq} numbers each, into `q_out` ({d}); "
              f"{held_text}. It returns 0 (every branch), 1 (a singular pose: a family, "
              "`samples` values of each undetermined angle), 2 (unreachable: n = 0), 3 (bad "
              "input: not a finite rigid transform, a NULL pointer, `samples` outside 1..64) "
              "or 4 (more than `capacity`: the first `capacity`). "
              f"`{prefix}_ik_all_many(T, count, free, samples, capacity, q_out, "
              "residual_out, first, status_out)` does `count` poses (16 numbers each) into one "
              "`q_out`: pose k's branches are rows `first[k]` to `first[k + 1] - 1`, its status "
              "`status_out[k]`. C99, libm only, no allocation.\n")
    return GeneratedSource([fk, jac], source, header, readme)


def _check_screws(robot: Robot, c: Chain, free_axes: list, free_points: list) -> None:
    """The product of the screws' exponentials is the model's FK (the C checks branches by it).

    At three seeded configurations; the screws come from the same model, so a mismatch is a
    bug of optarm's, reported as such.
    """
    solved = {k: (w, p) for k, w, p in zip(c.coordinates, c.axes, c.points, strict=True)}
    coordinate = robot.symbolic.coordinate_of
    before = [(coordinate[k], w, p) for (k, where), w, p in
              zip(c.held, free_axes, free_points, strict=True) if where == "before"]
    after = [(coordinate[k], w, p) for (k, where), w, p in
             zip(c.held, free_axes, free_points, strict=True) if where == "after"]
    order = [*before, *((k, *solved[k]) for k in c.coordinates), *after]
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = c.q_ref + rng.uniform(-1.0, 1.0, robot.nq)
        P = np.eye(4)
        for k, w, p in order:
            E = np.eye(4)
            E[:3, :3] = rotation(w, q[k])
            E[:3, 3] = p - E[:3, :3] @ p
            P = P @ E
        gap = float(np.abs(P @ c.home - robot.fk(q, c.frame)).max())
        if not gap <= 1e-9 * max(c.size, 1.0):
            raise OptarmError(f"ik_all: the joint screws of {c.frame!r} of {robot.name!r} do "
                              f"not reproduce its forward kinematics ({gap:.2g} apart): a bug "
                              "of optarm's; please report it.")


def _binding(robot: Robot, library: Path, prefix: str, nfree: int,
             module: str | None = None) -> Callable[[np.ndarray, np.ndarray, int], tuple]:
    loaded = None if module is None else load_module(library, module)
    fast = None if loaded is None else loaded.ik_all   # (the CPython call, when compiled in)
    lib = ctypes.CDLL(str(library))
    call = getattr(lib, f"{prefix}_ik_all")
    call.restype = ctypes.c_int   # (no argtypes: the pointers are made once, as c_void_p,
    # which ctypes passes without a conversion: 0.7 us a call against 2 us with argtypes)
    q_out = np.zeros((CAPACITY, robot.nq))
    residual = np.zeros(CAPACITY)
    held = np.zeros(max(nfree, 1))
    count = ctypes.c_int(0)
    T_col = np.zeros(16)
    T_rows = T_col.reshape(4, 4)   # (a view: T_rows[:] = T.T writes T column-major)
    pointer = ctypes.c_void_p
    arguments = {"T": pointer(T_col.ctypes.data), "free": pointer(held.ctypes.data),
                 "capacity": ctypes.c_int(CAPACITY), "q": pointer(q_out.ctypes.data),
                 "residual": pointer(residual.ctypes.data),
                 "n": pointer(ctypes.addressof(count))}   # (made once)
    samples_of = {k: ctypes.c_int(k) for k in range(1, 65)}

    def run(T: np.ndarray, free: np.ndarray | list, samples: int) -> tuple[int, np.ndarray,
                                                                           np.ndarray]:
        if fast is not None:
            out = fast(T, list(free) if nfree else None, samples)
            if out is not NotImplemented:
                return out
        T_rows[:] = T.T
        if nfree:
            held[:nfree] = free
        code = call(arguments["T"], arguments["free"], samples_of[samples],
                    arguments["capacity"], arguments["q"], arguments["residual"],
                    arguments["n"])
        n = count.value
        return code, q_out[:n].copy(), residual[:n].copy()
    many = getattr(lib, f"{prefix}_ik_all_many")
    many.restype = ctypes.c_int

    def run_many(poses: np.ndarray, free: np.ndarray,
                 samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q (M, nq), residual (M,), first (N + 1,), status codes (N,)) of poses (N, 4, 4)."""
        count = len(poses)
        columns = np.ascontiguousarray(np.transpose(poses, (0, 2, 1)))
        if nfree:
            held[:nfree] = free
        qs, residuals, firsts, codes = [], [], [0], np.zeros(count, np.int32)
        start = 0
        while start < count:   # (in rounds when a round's room runs out)
            left = count - start
            room = max(8 * left, CAPACITY)
            q = np.empty((room, robot.nq))
            r = np.empty(room)
            first = np.empty(left + 1, np.int32)
            status = np.empty(left, np.int32)
            code = many(pointer(columns[start:].ctypes.data), ctypes.c_int(left),
                        arguments["free"], samples_of[samples], ctypes.c_int(room),
                        pointer(q.ctypes.data), pointer(r.ctypes.data),
                        pointer(first.ctypes.data), pointer(status.ctypes.data))
            done = left if code != 4 else int(np.argmax(status == 4))
            if done == 0:   # (one pose's family beyond any room: reported, not looped on)
                codes[start:] = 4
                firsts.extend([firsts[-1]] * left)
                break
            qs.append(q[:first[done]])
            residuals.append(r[:first[done]])
            firsts.extend((first[1:done + 1] + firsts[-1]).tolist())
            codes[start:start + done] = status[:done]
            start += done
        return (np.concatenate(qs), np.concatenate(residuals), np.array(firsts), codes)
    run.many = run_many
    run.library = lib   # (kept alive with the closure, as are the arrays)
    return run


_RESULT = (Status.OK, Status.SINGULAR, Status.UNREACHABLE, Status.BAD_INPUT, Status.SINGULAR)
"""The status of a result by the C's code (4, more than the room: the family's first rows)."""


def result_of(robot: Robot, d: Decomposition, code: int, q: np.ndarray,
              residual: np.ndarray, start: float) -> AnalyticSolutions:
    """The `AnalyticSolutions` of one call of the C: its code, branches (n, nq), residuals.

    Raises:
        InputError: code 3 (the C refused the pose).
    """
    if code == 3:
        raise InputError("ik_all: the pose must be a finite (4, 4) rigid transform: a rotation "
                         f"(orthonormal, det +1, within {ROTATION_TOLERANCE:g}) and a last row "
                         "[0, 0, 0, 1].")
    status = _RESULT[code] if 0 <= code < 5 and len(q) else (
        Status.UNREACHABLE if not len(q) else Status.SOLVER_ERROR)
    return AnalyticSolutions.made(q, residual, status, d, time.perf_counter() - start, robot)


def bind(robot: Robot, library: Path, prefix: str, member: str,
         collision: object = None) -> Callable[..., AnalyticSolutions]:
    """``ik_all(T, free=None, samples=8)`` -> `AnalyticSolutions` on a compiled library.

    `free` is {name: value [rad]} of the export's free joints (`default_free`), required when
    it has some.
    """
    names = default_free(robot)
    _, d = layout(robot, None, names)
    run = _binding(robot, library, prefix, len(names))
    where = "CompiledLibrary.ik_all"

    def ik_all(T: ArrayLike, free: dict[str, float] | None = None,
               samples: int = 8) -> AnalyticSolutions:
        start = time.perf_counter()
        pose = pose_of(T, where)
        samples = as_int("samples", samples, where, 1)
        if samples > 64:
            raise InputError(f"The 'samples' of {where} must be <= 64. Got {samples}.")
        values = checked_free(robot, free, where)
        if set(values) != set(names):
            raise InputError(f"The 'free' of {where} must give the joints this export holds, "
                             f"{list(names)} (name: value [rad]). Got {sorted(values)}.")
        q_free = np.array([values[n] for n in names])
        return result_of(robot, d, *run(pose, q_free, samples), start)
    return ik_all


@built_once(key=lambda robot, frame, free=(): (frame, free))
def compiled_solver(robot: Robot, frame: str,
                    free: tuple[str, ...] = ()) -> Callable[..., tuple] | None:
    """The compiled ``ik_all`` of a frame's chain with joints `free` held, built once.

    The free joints are given base first (the C takes their values in that order). None
    without a compiler, when a free joint lies between solved ones (`layout`) or when the
    build fails (with a `CacheWarning`): the NumPy subproblems answer then.
    """
    if not jit_enabled():
        return None
    prefix = "optarm_ik_all"
    try:
        code = _source(robot, prefix, frame, free)
    except InputError:
        return None
    flags = python_flags()   # with the CPython call compiled in, when it can be
    module = None if flags is None else f"_optarm_ik_all_{cache_key(code.source)[:16]}"
    extra = {} if module is None else {"flags": flags, "companions": ((
        f"{module}.c", fill(template("ik_all_python.c.in"), {
            "P": prefix, "PU": prefix.upper(), "NQ": robot.nq, "NFREE": len(free),
            "CAPACITY": CAPACITY, "HEADER": f"{prefix}.h", "MODULE": module})),)}
    try:
        library = cached_library(code.functions, prefix, code.source, code.header,
                                 label=f"ik_all of {robot.name}", **extra)
    except (CompilerError, OSError) as error:
        reason = " ".join(str(error).split())[:200]
        warnings.warn(f"optarm: the ik_all C of {robot.name!r} ({frame!r}) did not build "
                      f"({reason}); the NumPy subproblems answer instead.", CacheWarning,
                      stacklevel=3)
        return None
    return _binding(robot, library, prefix, len(free), module)


register_source_export("ik_all", SourceExport("ik_all", "all", generate, bind))
