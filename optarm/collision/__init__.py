"""Collision avoidance: capsules fitted to a robot's links, obstacles, signed distances.

`shapes` (Sphere, Capsule, Plane, Box: obstacles in the world), `geometry` (capsules fitted to the
URDF geometry), `model` (`CollisionModel`: the pairs and their distances, one CasADi function
of q and the obstacles' parameters, written with `optarm.symbolic.collision`), `speed` (bounds
on how fast those distances can change, for clearance between a trajectory's knots).
"""

from optarm.collision.geometry import fit_capsule, link_points
from optarm.collision.model import CollisionModel
from optarm.collision.shapes import Box, Capsule, Obstacle, Plane, Sphere
from optarm.collision.speed import speed_bounds

__all__ = ["Sphere", "Capsule", "Plane", "Box", "Obstacle", "CollisionModel", "fit_capsule",
           "link_points", "speed_bounds"]
