"""`all_solutions`: every IK branch of a pose, by the generated C when a compiler is present."""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_int
from optarm.errors import InputError
from optarm.ik.analytic.chains import Chain, Decomposition, chain, checked_free
from optarm.ik.analytic.decompose import decompose
from optarm.ik.analytic.export import compiled_solver, default_free, result_of, status_of
from optarm.ik.analytic.records import AnalyticBatch, AnalyticSolutions, finish
from optarm.ik.analytic.solutions import MAX_SAMPLES, pose_of, reference_solutions
from optarm.robot import built_once
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["all_solutions", "all_solutions_batch", "decomposed", "sweep_values", "held_joints"]


@built_once(key=lambda robot, frame: frame)
def decomposed(robot: Robot, frame: str) -> tuple[Chain, Decomposition]:
    """A frame's chain without free joints and its class, found once per robot."""
    c = chain(robot, frame)
    return c, decompose(c)


@built_once(key=lambda robot, frame: frame)
def held_joints(robot: Robot, frame: str) -> tuple[str, ...] | None:
    """The joints the closed form holds for a frame.

    () when six move it and decompose, one of seven (`export.default_free`: the last, else
    the first), None when neither.
    """
    if decomposed(robot, frame)[1].kind is not None:
        return ()
    return default_free(robot, frame) or None


@built_once(key=lambda robot, frame: frame)
def _entry(robot: Robot, frame: str | None) -> tuple:
    """What the C needs for a frame with no joint held, in `_held_entry`'s shape.

    ((), the frame's class, its compiled solver (None: not decomposable, or no compiler), ()).
    """
    c, d = decomposed(robot, robot.frame(frame).name)
    return (), d, compiled_solver(robot, c.frame) if d.kind is not None else None, ()


@built_once(key=lambda robot, frame, names: (frame, names))
def _held_entry(robot: Robot, frame: str | None, names: tuple[str, ...]) -> tuple | None:
    """What the C needs for a frame with joints `names` held, when the C solves it.

    (held joints base first, class, compiled solver, [(index, name)] of held joints that do
    not move the frame); None when the C does not solve it (the checked path then says why,
    or answers in NumPy).
    """
    if not all(n in robot.joint_names for n in names) or len(set(names)) != len(names):
        return None
    name = robot.frame(frame).name
    order, d = _held(robot, name, tuple(sorted(names)))
    run = compiled_solver(robot, name, order) if d is not None and d.kind is not None else None
    if run is None:
        return None
    moving = {robot.joints[k].name for k, _ in chain(robot, name, dict.fromkeys(names, 0.0)).held}
    others = [(robot.joint_names.index(n), n) for n in names if n not in moving]
    return order, d, run, others


@built_once(key=lambda robot, frame, names: (frame, names))
def _held(robot: Robot, frame: str,
          names: tuple[str, ...]) -> tuple[tuple[str, ...], Decomposition | None]:
    """The free joints base first, and the class found with them at 0.

    The class holds at every value when all are before or after the solved ones; else None.
    """
    c = chain(robot, frame, dict.fromkeys(names, 0.0))
    order = tuple(robot.joints[k].name for k, _ in c.held)
    others = tuple(n for n in names if n not in order)   # (they do not move the frame)
    rigid = all(where != "between" for _, where in c.held)
    return order + others, decompose(c) if rigid else None


def sweep_values(robot: Robot, name: str, samples: int) -> np.ndarray:
    """(samples,) the values [rad] a swept free joint takes.

    Evenly over its limits, ends included (a continuous joint or one without finite limits:
    [−π, π), end excluded).
    """
    k = robot.joint_names.index(name)
    lo, hi = robot.lower[k], robot.upper[k]
    if robot.joint_types[k] == "continuous" or not (math.isfinite(lo) and math.isfinite(hi)):
        return np.linspace(-math.pi, math.pi, samples, endpoint=False)
    return np.linspace(lo, hi, samples) if samples > 1 else np.array([(lo + hi) / 2])


def all_solutions(robot: Robot, T: ArrayLike, frame: str | None = None,
                  free: dict[str, float | None] | None = None,
                  samples: int = 8) -> AnalyticSolutions:
    """Every IK solution of a pose of a frame, in closed form (`optarm.ik.analytic`).

    The chain's class comes from `decompose`; the branches from the generated C of
    `optarm.ik.analytic.export` (built once per chain and held joints, cached) when a compiler
    is present and the held joints are before or after the six solved (a Panda's joint 7, an
    iiwa's joint 1), else from the NumPy subproblems (`solutions`): the same algorithm,
    tested to give the same branches.

    Args:
        robot: the robot.
        T: (4, 4) the pose of `frame` in the world.
        frame: the frame (None: the ee frame).
        free: {joint name: value [rad]} of joints held at a value, so that six are solved
            (a 7-joint arm's redundant joint); a value None sweeps that joint (one at most)
            over its limits at `samples` values (`sweep_values`), every branch of each.
        samples: how many values of an undetermined angle a singular pose's family has, and
            of a swept joint.

    Returns:
        `AnalyticSolutions`: the branches (n, nq), their limit flags, residuals,
        2π-equivalents and a status; never a branch off the pose. A sweep's status is
        "singular" when one of its values' is, "unreachable" when none reaches the pose.

    Raises:
        InputError: the chain does not decompose (the message says why: `decompose`), a bad
            pose, a bad free joint or sample count, more than one joint swept.
        FrameNotFound: no such frame.
    """
    start = time.perf_counter()
    if (free is None or type(free) is dict) and type(samples) is int and 0 < samples <= MAX_SAMPLES:
        out = _direct(robot, T, frame, free, samples, start)
        if out is not None:
            return out
    if type(samples) is int and 1 <= samples <= MAX_SAMPLES and (free is None
                                                                  or type(free) is dict):
        # (the common calls: one lookup, the pose checked in C; the checked path below says
        # what is wrong with anything else, or answers in NumPy)
        fast = _entry(robot, frame) if free is None else _held_entry(robot, frame, tuple(free))
        if fast is not None and fast[2] is not None:
            order, d, run, others = fast
            values = [free[n] for n in order] if free else _NONE
            if all(type(v) is float and math.isfinite(v) for v in values):
                try:
                    pose = np.asarray(T, dtype=float)
                except (TypeError, ValueError):
                    pose = None
                if pose is not None and pose.shape == (4, 4):
                    code, q, residual = run(pose, values, samples)
                    for k, n in others:
                        q[:, k] = free[n]
                    if code != 3:
                        return result_of(robot, d, code, q, residual, start)
    T = pose_of(T, "ik.all_solutions")
    samples = as_int("samples", samples, "ik.all_solutions", 1)
    name = robot.frame(frame).name
    if not free:
        c, d = decomposed(robot, name)
        _refuse(robot, c, d)
        run = compiled_solver(robot, name) if samples <= MAX_SAMPLES else None
        if run is None:
            return reference_solutions(robot, T, c, d, samples, start)
        return result_of(robot, d, *run(T, _NONE, samples), start)
    checked_free(robot, {n: 0.0 if v is None else v for n, v in free.items()} if isinstance(
        free, dict) else free, "ik.all_solutions")
    swept = [n for n, v in free.items() if v is None]
    if len(swept) > 1:
        raise InputError(f"ik.all_solutions sweeps one free joint at a time (value None). "
                         f"Got {swept}.")
    if swept:
        parts = [all_solutions(robot, T, name, {**free, swept[0]: float(v)}, samples)
                 for v in sweep_values(robot, swept[0], samples)]
        statuses = {p.status for p in parts}
        status = Status.SINGULAR if Status.SINGULAR in statuses else Status.OK
        return finish(robot, np.vstack([p.q for p in parts]),
                      np.concatenate([p.residual for p in parts]), status,
                      parts[0].decomposition, start)
    values = checked_free(robot, free, "ik.all_solutions")
    order, held = _held(robot, name, tuple(sorted(values)))
    run = (compiled_solver(robot, name, order) if held is not None and held.kind is not None
           and samples <= MAX_SAMPLES else None)
    if run is None:
        c = chain(robot, name, values)
        d = decompose(c)
        _refuse(robot, c, d)
        return reference_solutions(robot, T, c, d, samples, start)
    code, q, residual = run(T, np.array([values[n] for n in order]), samples)
    for n, v in values.items():   # (joints that do not move the frame keep their values)
        q[:, robot.joint_names.index(n)] = v
    return result_of(robot, held, code, q, residual, start)


_NONE = np.zeros(0)
_FLOAT = np.dtype(float)   # (NumPy keeps one of each built-in dtype: `is` tells float64)


def _direct(robot: Robot, T: object, frame: str | None, free: dict | None, samples: int,
            start: float) -> AnalyticSolutions | None:
    """The most common calls straight to the CPython call of the C; None when it takes no part.

    A float64 ndarray pose (C or Fortran order, as `Robot.fk` gives it; the C checks it is a
    (4, 4) rigid transform), no joint held or each held at a float: one lookup of what was
    built, no closure, no copy. None for anything else, and when the C refuses the pose
    (code 3): `all_solutions`'s checked path then answers, or says what is wrong.
    """
    if free is None:
        fast = robot.build_cache.peek(_entry, frame) or _entry(robot, frame)
        values = None
    else:
        names = tuple(free)
        fast = (robot.build_cache.peek(_held_entry, (frame, names))
                or _held_entry(robot, frame, names))
        if fast is None:
            return None
        values = [free[n] for n in fast[0]] or None
        if values is not None and not (type(values[0]) is float if len(values) == 1 else
                                       all(type(v) is float for v in values)):
            return None
    direct = fast[2].direct if fast[2] is not None else None
    if direct is None or type(T) is not np.ndarray or T.dtype is not _FLOAT:
        return None
    out = direct(T, values, samples)
    if out is NotImplemented or out[0] == 3:
        return None
    code, q, residual = out
    for k, n in fast[3]:   # (held joints that do not move the frame keep their values)
        q[:, k] = free[n]
    return AnalyticSolutions.made(q, residual, status_of(code, len(q)), fast[1],
                                  time.perf_counter() - start, robot)


def all_solutions_batch(robot: Robot, poses: ArrayLike, frame: str | None = None,
                        free: dict[str, float] | None = None,
                        samples: int = 8) -> AnalyticBatch:
    """Every IK solution of each of N poses, packed: `all_solutions` for many at once.

    One call of the generated C (``<prefix>_ik_all_many``) for all of them when a compiler is
    present (and the held joints are before or after the six solved), else `all_solutions`
    pose by pose; per pose, the same branches as `all_solutions`.

    Args:
        robot: the robot.
        poses: (N, 4, 4) poses of `frame` in the world.
        frame: the frame (None: the ee frame).
        free: {joint name: value [rad]} of joints held at a value (no sweep: one value each).
        samples: how many values of an undetermined angle a singular pose's family has.

    Returns:
        `AnalyticBatch`: the branches (M, nq), pose by pose (``first``), their residuals and
        each pose's status; ``batch[k]`` is pose k's `AnalyticSolutions`.

    Raises:
        InputError: poses not (N, 4, 4), one that is not a finite rigid transform (named by
            its index), a swept joint, what `all_solutions` refuses.
        FrameNotFound: no such frame.
    """
    start = time.perf_counter()
    where = "ik.all_solutions_batch"
    try:
        P = np.asarray(poses, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"The 'poses' of {where} must be (N, 4, 4) homogeneous transforms. "
                         f"Got {type(poses).__name__}.") from None
    if P.ndim != 3 or P.shape[1:] != (4, 4):
        raise InputError(f"The 'poses' of {where} must be (N, 4, 4) homogeneous transforms. "
                         f"Got shape {P.shape}.")
    samples = as_int("samples", samples, where, 1)
    if isinstance(free, dict) and any(v is None for v in free.values()):
        raise InputError(f"{where} sweeps no joint (a value None): give each free joint a "
                         "value, or sweep with ik.all_solutions pose by pose.")
    values = checked_free(robot, free, where)
    name = robot.frame(frame).name
    if values:
        order, d = _held(robot, name, tuple(sorted(values)))
        run = (compiled_solver(robot, name, order) if d is not None and d.kind is not None
               else None)
    else:
        order = ()
        _, d, run, _ = _entry(robot, name)
    if run is None or samples > MAX_SAMPLES:
        parts = [all_solutions(robot, pose_of(T, f"{where} (pose {k})"), name, values or None,
                               samples) for k, T in enumerate(P)]
        first = np.concatenate([[0], np.cumsum([len(p) for p in parts])]).astype(int)
        return AnalyticBatch(
            q=np.vstack([p.q for p in parts]) if parts else np.zeros((0, robot.nq)),
            residual=np.concatenate([p.residual for p in parts]) if parts else np.zeros(0),
            first=first, status=tuple(p.status for p in parts),
            decomposition=parts[0].decomposition if parts else decomposed(robot, name)[1],
            solve_time=time.perf_counter() - start, robot=robot)
    q, residual, first, codes = run.many(P, np.array([values[n] for n in order]), samples)
    bad = np.flatnonzero(codes == 3)
    if len(bad):
        pose_of(P[bad[0]], f"{where} (pose {int(bad[0])})")   # (raises, naming what is wrong)
        raise InputError(f"The pose {int(bad[0])} of {where} must be a finite rigid transform.")
    for n, v in values.items():   # (joints that do not move the frame keep their values)
        q[:, robot.joint_names.index(n)] = v
    counts = np.diff(first)
    return AnalyticBatch(q=q, residual=residual, first=first,
                         status=tuple(status_of(int(c), int(n)) for c, n in zip(codes, counts,
                                                                                 strict=True)),
                         decomposition=d, solve_time=time.perf_counter() - start, robot=robot)


def _refuse(robot: Robot, c: Chain, d: Decomposition) -> None:
    if d.kind is None:
        raise InputError(f"ik.all_solutions: the chain of {c.frame!r} of {robot.name!r} is "
                         f"{d}.")
