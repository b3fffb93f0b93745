"""A study's scene: its collision model per robot, clear random targets, the clearance test."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from optarm.collision import CollisionModel
from optarm.errors import ProblemError
from optarm.experiments.scene import read_scene
from optarm.robot import Robot, random_configuration

if TYPE_CHECKING:
    from optarm.study.config import Study

__all__ = ["collision_model", "clear_configuration", "collides", "solver_options",
           "CLEAR_DRAWS"]

CLEAR_DRAWS = 1000
"""The most configurations drawn for one clear target of a study with a scene."""

_MODELS: dict[tuple[str, str], CollisionModel] = {}


def collision_model(study: Study, robot: Robot) -> CollisionModel | None:
    """The collision model of a study's scene for a robot (self pairs too), built once."""
    if study.scene is None:
        return None
    key = (study.scene, robot.name)
    if key not in _MODELS:
        _MODELS[key] = CollisionModel(robot, read_scene(study.scene))
    return _MODELS[key]


def clear_configuration(study: Study, robot: Robot, rng: np.random.Generator) -> np.ndarray:
    """A random configuration within the limits; with a scene, the first drawn clear of it.

    Raises:
        ProblemError: no clear configuration in `CLEAR_DRAWS` draws.
    """
    cm = collision_model(study, robot)
    for _ in range(CLEAR_DRAWS):
        q = random_configuration(rng, robot.lower, robot.upper)
        if cm is None or cm.is_clear(q, study.min_distance):
            return q
    raise ProblemError(f"{study.path}: no configuration of {robot.name} clear of the scene "
                       f"{study.scene} by {study.min_distance} m in {CLEAR_DRAWS} draws.")


def collides(study: Study, robot: Robot, q: np.ndarray) -> bool:
    """Whether a solution is closer than the study's clearance to a collision (no scene: no)."""
    cm = collision_model(study, robot)
    return cm is not None and not cm.is_clear(q, study.min_distance)


def solver_options(study: Study, robot: Robot, method: str) -> dict:
    """The collision options of one of optarm's methods in a study ({} without a scene).

    "qp" and "nlp" get the scene's model and the clearance; Gauss-Newton knows no obstacles.
    """
    cm = collision_model(study, robot)
    if cm is None or method == "gauss-newton":
        return {}
    return {"collision": cm, "min_distance": study.min_distance}
