"""Collision avoidance: capsules fitted to a robot's links, obstacles, signed distances.

`shapes` (Sphere, Capsule, Plane: obstacles in the world), `geometry` (capsules fitted to the
URDF geometry), `model` (`CollisionModel`: the pairs and their distances, one CasADi function
of q and the obstacles' parameters, written with `optarm.symbolic.collision`).
"""

from optarm.collision.geometry import fit_capsule, link_points
from optarm.collision.model import CollisionModel
from optarm.collision.shapes import Capsule, Obstacle, Plane, Sphere

__all__ = ["Sphere", "Capsule", "Plane", "Obstacle", "CollisionModel", "fit_capsule",
           "link_points"]
