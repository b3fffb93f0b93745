"""`all_solutions`: every IK branch of a pose, by the generated C when a compiler is present."""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_int
from optarm.errors import InputError
from optarm.ik.analytic.decompose import Chain, Decomposition, chain, checked_free, decompose
from optarm.ik.analytic.export import compiled_solver, result_of
from optarm.ik.analytic.solutions import (
    MAX_SAMPLES,
    AnalyticSolutions,
    finish,
    pose_of,
    reference_solutions,
)
from optarm.robot import built_once
from optarm.status import Status

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["all_solutions", "decomposed", "sweep_values"]


@built_once(key=lambda robot, frame: frame)
def decomposed(robot: Robot, frame: str) -> tuple[Chain, Decomposition]:
    """A frame's chain without free joints and its class, found once per robot."""
    c = chain(robot, frame)
    return c, decompose(c)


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


def _refuse(robot: Robot, c: Chain, d: Decomposition) -> None:
    if d.kind is None:
        raise InputError(f"ik.all_solutions: the chain of {c.frame!r} of {robot.name!r} is "
                         f"{d}.")
