"""`all_solutions`: every IK branch of a pose, by the generated C when a compiler is present."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from numpy.typing import ArrayLike

from optarm._validate import as_int
from optarm.errors import InputError
from optarm.ik.analytic.decompose import Chain, Decomposition, chain, decompose
from optarm.ik.analytic.export import compiled_solver, result_of
from optarm.ik.analytic.solutions import (
    MAX_SAMPLES,
    AnalyticSolutions,
    pose_of,
    reference_solutions,
)
from optarm.robot import built_once

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["all_solutions", "decomposed"]


@built_once(key=lambda robot, frame: frame)
def decomposed(robot: Robot, frame: str) -> tuple[Chain, Decomposition]:
    """A frame's chain without free joints and its class, found once per robot."""
    c = chain(robot, frame)
    return c, decompose(c)


def all_solutions(robot: Robot, T: ArrayLike, frame: str | None = None,
                  free: dict[str, float] | None = None,
                  samples: int = 8) -> AnalyticSolutions:
    """Every IK solution of a pose of a frame, in closed form (`optarm.ik.analytic`).

    The chain's class comes from `decompose`; the branches from the generated C of
    `optarm.ik.analytic.export` (built once per chain and cached) when a compiler is present
    and no joint is free, else from the NumPy subproblems (`solutions`): the same algorithm,
    tested to give the same branches.

    Args:
        robot: the robot.
        T: (4, 4) the pose of `frame` in the world.
        frame: the frame (None: the ee frame).
        free: {joint name: value [rad]} of joints held at a value, so that six are solved
            (a 7-joint arm's redundant joint).
        samples: how many values of an undetermined angle a singular pose's family has.

    Returns:
        `AnalyticSolutions`: the branches (n, nq), their limit flags, residuals,
        2π-equivalents and a status; never a branch off the pose.

    Raises:
        InputError: the chain does not decompose (the message says why: `decompose`), a bad
            pose, a bad free joint or sample count.
        FrameNotFound: no such frame.
    """
    start = time.perf_counter()
    T = pose_of(T, "ik.all_solutions")
    samples = as_int("samples", samples, "ik.all_solutions", 1)
    c, d = decomposed(robot, robot.frame(frame).name) if not free else (
        chain(robot, frame, free), None)
    d = d or decompose(c)
    if d.kind is None:
        raise InputError(f"ik.all_solutions: the chain of {c.frame!r} of {robot.name!r} is "
                         f"{d}.")
    run = compiled_solver(robot, c.frame) if not free and samples <= MAX_SAMPLES else None
    if run is None:
        return reference_solutions(robot, T, c, d, samples, start)
    return result_of(robot, d, *run(T, samples), start)
