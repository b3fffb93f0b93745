"""Collision avoidance: capsules fitted to a robot's links, obstacles, signed distances.

`shapes` (Sphere, Capsule, Plane, Box, Mesh: obstacles in the world), `cloud` (PointCloud:
points as a bounded set of balls), `geometry` (the URDF geometry as triangles per link), `fit`
(sets of capsules that hold those triangles), `matrix` (which self pairs to leave out, by
sampling), `model` (`CollisionModel`: the pairs and their
distances, one CasADi function of q and the obstacles' parameters, written with
`optarm.symbolic.collision`), `speed` (bounds on how fast those distances can change, for
clearance between a trajectory's knots).
"""

from optarm.collision.cloud import CLOUD_SPHERES, PointCloud
from optarm.collision.fit import capsule_volume, fit_capsule, fit_capsules
from optarm.collision.geometry import link_points, link_triangles
from optarm.collision.model import CollisionModel
from optarm.collision.shapes import MESH_FIT, Box, Capsule, Mesh, Obstacle, Plane, Sphere
from optarm.collision.speed import speed_bounds

__all__ = ["Sphere", "Capsule", "Plane", "Box", "Mesh", "MESH_FIT", "PointCloud", "CLOUD_SPHERES",
           "Obstacle", "CollisionModel", "fit_capsule", "fit_capsules", "capsule_volume",
           "link_points", "link_triangles", "speed_bounds"]
