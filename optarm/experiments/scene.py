"""Scene files: the world's obstacles in TOML, one file for IK, the tick, trajectories, studies.

::

    # shelf.toml
    [scene]
    description = "a shelf of three boards in front of the robot"   # optional

    [[obstacles]]
    kind = "box"               # box | sphere | capsule | plane | mesh | points
    size = [0.8, 0.3, 0.02]    # full extents [m] along its own axes
    xyz = [0.5, 0.0, 0.4]      # its centre in the world [m]
    rpy = [0.0, 0.0, 0.0]      # roll, pitch, yaw [rad] (optional)

    [[obstacles]]
    kind = "mesh"
    path = "bin.stl"           # relative to this file (STL, OBJ, DAE: coal's loader)
    scale = 0.001              # optional (a file in mm)
    xyz = [0.4, -0.3, 0.0]
    capsules = 8               # the most capsules fitted to it (optional)

The keys of each kind (numbers may be expressions of pi, as in problem files):

- ``sphere``: ``center`` (3), ``radius``;
- ``capsule``: ``a``, ``b`` (3 each), ``radius``;
- ``plane``: ``normal`` (3), ``offset`` (the half-space normal·x >= offset is free);
- ``box``: ``size`` (3), ``xyz`` (3), ``rpy`` (3, optional);
- ``mesh``: ``path``, ``scale`` (optional, 1), ``xyz``, ``rpy`` (optional), ``capsules``
  (optional, `optarm.collision.MESH_FIT`);
- ``points``: ``path`` (a ``.npy`` file of an (N, 3) array [m]), ``radius`` (optional, 0),
  ``spheres`` (optional, `optarm.collision.CLOUD_SPHERES`), ``xyz``, ``rpy`` (optional: where
  the points' frame is; the identity without).

A problem names its scene in its ``[collision]`` table (``scene = "scenes/shelf.toml"``,
relative to the problem file), a study in its ``[study]`` table, and ``optarm view`` and
``optarm codegen`` take ``--scene FILE``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from optarm import collision
from optarm.errors import InputError, ProblemError
from optarm.experiments.schema import Reader, read_toml
from optarm.rotations import matrix_from_rpy

__all__ = ["read_scene", "OBSTACLE_KEYS"]

OBSTACLE_KEYS = {
    "sphere": ("center", "radius"),
    "capsule": ("a", "b", "radius"),
    "plane": ("normal", "offset"),
    "box": ("size", "xyz", "rpy"),
    "mesh": ("path", "scale", "xyz", "rpy", "capsules"),
    "points": ("path", "radius", "spheres", "xyz", "rpy"),
}
"""The keys of each kind of obstacle (besides ``kind``)."""


def read_scene(path: str | Path) -> list[collision.Obstacle]:
    """The obstacles of a scene file (the module docstring), in the file's order.

    Raises:
        ProblemError: an unreadable file, TOML syntax, unknown tables, kinds or keys, or an
            obstacle the collision module refuses (named by its index and kind).
    """
    path = Path(path)
    data = read_toml(path)
    unknown = sorted(set(data) - {"scene", "obstacles"})
    if unknown:
        raise ProblemError(f"{path}: unknown table(s) {unknown} in a scene file; allowed: "
                           "[scene] (description) and [[obstacles]].")
    Reader(str(path), "scene", data.get("scene", {}), ("description",))
    entries = data.get("obstacles", [])
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise ProblemError(f"{path}: 'obstacles' must be an array of tables ([[obstacles]]).")
    return [_obstacle(path, k, entry) for k, entry in enumerate(entries)]


def _obstacle(path: Path, k: int, entry: dict) -> collision.Obstacle:
    kind = entry.get("kind")
    if kind not in OBSTACLE_KEYS:
        raise ProblemError(f"{path}: [[obstacles]] {k} needs a kind, one of "
                           f"{', '.join(OBSTACLE_KEYS)}. Got {kind!r}.")
    table = Reader(str(path), f"obstacles[{k}] ({kind})", entry,
                   ("kind", *OBSTACLE_KEYS[kind]))
    try:
        if kind == "sphere":
            return collision.Sphere(table.vector("center", 3), table.number("radius"))
        if kind == "capsule":
            return collision.Capsule(table.vector("a", 3), table.vector("b", 3),
                                     table.number("radius"))
        if kind == "plane":
            return collision.Plane(table.vector("normal", 3), table.number("offset", 0.0))
        pose = np.eye(4)
        pose[:3, 3] = table.vector("xyz", 3, default=np.zeros(3) if kind == "points" else None)
        pose[:3, :3] = matrix_from_rpy(table.vector("rpy", 3, default=np.zeros(3)))
        if kind == "points":
            return collision.PointCloud(_points(path.parent / table.string("path"), table),
                                        table.number("radius", 0.0),
                                        table.integer("spheres", collision.CLOUD_SPHERES, 1,
                                                      256)).moved(pose)
        if kind == "box":
            return collision.Box(table.vector("size", 3), pose)
        mesh = path.parent / table.string("path")
        return collision.Mesh.from_file(mesh, pose, table.number("scale", 1.0, positive=True),
                                        table.integer("capsules", collision.MESH_FIT, 1, 64))
    except InputError as error:
        raise ProblemError(f"{path}: [[obstacles]] {k} ({kind}): {error}") from None


def _points(path: Path, table: Reader) -> np.ndarray:
    """The (N, 3) array of a ``.npy`` file."""
    try:
        points = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise ProblemError(f"{table.path}: [{table.table}] path: cannot read the point cloud "
                           f"'{path}' (a .npy file of an (N, 3) array): {error}") from None
    if points.ndim != 2 or points.shape[1] != 3 or not np.issubdtype(points.dtype, np.number):
        raise ProblemError(f"{table.path}: [{table.table}] path: '{path}' holds a "
                           f"{points.dtype} array of shape {points.shape}; a point cloud is "
                           "(N, 3) numbers [m].")
    return points.astype(float)
