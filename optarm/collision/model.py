"""Collision models: one capsule per link, obstacles, and their signed distances in CasADi.

::

    scene = [Sphere(c, r), Capsule(a, b, r), Plane(n, o), Box(size, pose),
             Mesh.from_file(path, pose)]
    cm = CollisionModel(robot, obstacles=scene)
    cm.distances(q)                 # (len(cm.pairs),) signed distances [m]
    cm.with_obstacles(new_scene)    # same kinds of obstacles, new numbers: no rebuild

**Capsules.** Each link that moves with a joint (and the fixed base) gets up to `fit` capsules
whose union contains its collision geometry, or its visual geometry when the URDF has no
collision tags (`optarm.collision.geometry` gives the triangles, `optarm.collision.fit` the
capsules: every triangle inside their union); links fixed to it are merged into it. ``fit=1`` is
one capsule per link. `capsules` overrides them per link; a link without geometry gets none
(listed in `uncovered`). Capsules are given in the frame of the joint that moves the link (the
link's URDF frame). A pair's distance is the least over its two links' capsules (for an
obstacle, over the link's capsules): one number per pair, however many capsules.

**Pairs.** Self pairs are every two links but those a collision matrix leaves out, found as
MoveIt's setup assistant finds its own, by sampling `samples` seeded configurations within the
limits (continuous joints within ±π); `disabled` gives each left-out pair its reason:

- ``"adjacent"``: parent and child;
- ``"default"``: closer than `touching` (1 cm) at the neutral configuration q = 0: capsules are
  conservative envelopes (a UR5's forearm and wrist_2 capsules overlap there, though the
  links never collide);
- ``"always"``: closer than `touching` in at least 95 % of the samples;
- ``"fixed"``: its distance changes by less than `touching` over the samples: the joints between
  the two links cannot bring them together or apart, so a clearance below `touching` is the
  envelopes' and not the motion's (the UR5's wrist_1 and wrist_3 capsules are 8.3–13.3 mm
  apart in every configuration);
- ``"never"``: never closer than `near` (0.1 m) in any sample; raise `near` above the largest
  `min_distance` (plus margin) you use, or set ``samples=0`` to keep these;
- ``"srdf"``: listed by an SRDF file's ``<disable_collisions>``; ``"ignored"``: in `ignore`.

Sampling is a heuristic, as MoveIt's is (a pair sampled never near could come nearer in a
configuration no sample hit); ``samples=0`` keeps every pair but the adjacent, default, SRDF and
ignored ones. Within a kept pair, the two links' capsules that were never nearer than `near`
in any sample are left out of its least (the same rule, one level down: the hand's capsule
and the far end of the upper arm's); `shape_pairs` lists what is kept.

Obstacle pairs are every moving link with every obstacle (the fixed base is not: its distance
to a fixed obstacle cannot change); `ignore` removes them too.

**Distances** are one CasADi function of (q, the obstacles' parameters), written with
`optarm.symbolic.collision` on the robot's symbolic kinematics, so the solvers use its exact
derivatives, it compiles, and C exports take the obstacles as an input.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_float, as_int, as_vector
from optarm.collision.curvature import curvature_function
from optarm.collision.geometry import FIT, body_names, checked_capsules, robot_capsules
from optarm.collision.matrix import Sampling
from optarm.collision.shapes import Obstacle, checked_obstacles
from optarm.compile import fast_checked, fast_evaluator, with_finite_flag
from optarm.compile.constants import CLEARANCE_TOL
from optarm.compile.native import fast_call
from optarm.errors import FrameNotFound, InputError
from optarm.robot import as_robot
from optarm.symbolic.collision import least, segment_segment

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["CollisionModel"]



class CollisionModel:
    """The capsules of a robot's links, obstacles, the pairs checked and their distances.

    Args:
        robot: the robot.
        obstacles: spheres, capsules, planes, boxes and meshes in the world frame.
        self_collision: check pairs of links (see the module docstring for which).
        capsules: {link name: (a (3,), b (3,), radius), or a list of them} replacing fitted
            capsules (link frame).
        srdf: an SRDF file whose ``<disable_collisions link1= link2=>`` pairs are not checked.
        ignore: more pairs not to check: (link, link) or (link, obstacle index).
        touching: the distance [m] below which two capsules count as touching (see the module
            docstring for the self pairs it leaves out).
        samples: configurations sampled for the collision matrix (0: no sampling).
        near: self pairs never closer than this [m] in any sample are not checked.
        seed: the seed of the samples (the same seed gives the same pairs).
        fit: the most capsules fitted to one link (>= 1; `optarm.collision.fit`).

    Attributes:
        capsules: {link name: ((a, b, radius), ...)} in the frame of the joint moving the link.
        shape_pairs: {self pair: [(i, j), ...]} the capsules of its two links whose least is its
            distance (indices into `capsules` of each).
        pairs: [(link, link) self pairs, then (link, obstacle index) pairs].
        disabled: {(link, link): reason} the self pairs left out (see the module docstring).
        near: the distance [m] beyond which sampled pairs were left out as "never" near (inf
            with ``samples=0``): a clearance plus detection band beyond it may miss them.
        obstacles: the obstacles (a tuple).
        geometry: "collision", "visual" or "none": what the capsules were fitted to.
        uncovered: links without geometry (and so without a capsule).
        parameters: the obstacles' parameter vector (read-only), the function's second input.
        function: the CasADi function (q, obstacle parameters) -> (P,) distances.
        with_jacobian: (q, obstacle parameters) -> (distances, their (P, nq) Jacobian).

    Raises:
        InputError: an unknown link, a bad capsule, obstacle or pair.
    """

    def __init__(self, robot: Robot, obstacles: Sequence[Obstacle] = (),
                 self_collision: bool = True,
                 capsules: dict[str, tuple[ArrayLike, ArrayLike, float]] | None = None,
                 srdf: str | os.PathLike | None = None,
                 ignore: Sequence[tuple[str, str | int]] = (), touching: float = 0.01,
                 samples: int = 2000, near: float = 0.1, seed: int = 0, fit: int = FIT):
        where = "collision.CollisionModel"
        self.robot = as_robot(robot, where)
        self.obstacles = checked_obstacles(obstacles)
        bodies = body_names(robot)
        self._body = {name: k for k, name in bodies.items()}
        shapes, self.geometry = robot_capsules(self.robot, as_int("fit", fit, where, 1, 64))
        fitted = {bodies[k]: c for k, c in shapes.items() if k in bodies}
        if capsules is not None and not isinstance(capsules, Mapping):
            raise InputError(f"The 'capsules' option of {where} must be a dict of link name -> "
                             f"(a, b, radius) (or a list of them), or None. Got {capsules!r}.")
        for link, given in (capsules or {}).items():
            fitted[self.resolve_link(link, "capsules")] = checked_capsules(link, given)
        order = [bodies[k] for k in sorted(bodies)]
        self.capsules = {name: fitted[name] for name in order if name in fitted}
        self.uncovered = [name for name in order if name not in fitted]
        if isinstance(ignore, str | bytes) or not isinstance(ignore, Iterable):
            raise InputError(f"The 'ignore' option of {where} must be a list of pairs. "
                             f"Got {ignore!r}.")
        skipped = {frozenset(self._pair_names(p)): "ignored" for p in ignore}
        if srdf is not None:
            skipped.update(dict.fromkeys(_srdf_pairs(srdf, self) - set(skipped), "srdf"))
        matrix = Sampling(as_float("touching", touching, where, 0),
                           as_int("samples", samples, where, 0, 1_000_000),
                           as_float("near", near, where, 0), as_int("seed", seed, where, 0))
        self.near = matrix.near if matrix.samples else np.inf
        self.pairs: list[tuple[str, str | int]] = []
        self.disabled: dict[tuple[str, str], str] = {}
        self.shape_pairs: dict[tuple[str, str], list[tuple[int, int]]] = {}
        self._placed: dict[str, list] = {}
        if self_collision:
            self.pairs += self._self_pairs(skipped, matrix)
        self.pairs += [(link, i) for link in self.capsules if self._body[link] >= 0
                       for i in range(len(self.obstacles))
                       if frozenset((link, i)) not in skipped]
        self.kinds = tuple(type(o) for o in self.obstacles)
        self._signatures = tuple(o.signature() for o in self.obstacles)
        self.function = self._function()
        q, params = self.function.sx_in()
        d = self.function(q, params)
        rows = [ca.jacobian(d[i], q) for i in range(d.size1())]   # (row by row: each row's
        self.with_jacobian = ca.Function(                          # own graph, reversed)
            f"{self.function.name()}_jacobian", [q, params],
            [d, ca.densify(ca.vertcat(ca.SX(0, q.size1()), *rows))], ["q", "obstacles"],
            ["d", "J"], {"cse": True})
        self._call = self._jacobian_evaluator = None
        self.parameters = self.parameters_of(self.obstacles)
        self.digest = hashlib.sha256(self.function.serialize().encode()).hexdigest()[:16]
        """A digest of the distance function: what keys everything compiled with the model
        (shared by its `with_obstacles` moves, whose numbers are parameters)."""

    # -- construction -------------------------------------------------------------------------

    def resolve_link(self, name: str, where: str = "links") -> str:
        """The link of a link or frame name (a frame names the link it is fixed to).

        Raises:
            InputError: neither a link nor a frame of the robot.
        """
        if name in self._body:
            return name
        try:
            joint = self.robot.frame(name).joint
        except FrameNotFound:
            raise InputError(f"'{name}' in the {where} of collision.CollisionModel is not a "
                             f"link of {self.robot.name}; its links are "
                             f"{sorted(self._body)}.") from None
        return {k: n for n, k in self._body.items()}[joint]

    def _pair_names(self, pair) -> tuple[str, str | int]:
        if not (isinstance(pair, tuple | list) and len(pair) == 2):
            raise InputError(f"An 'ignore' pair of collision.CollisionModel must be (link, link) "
                             f"or (link, obstacle index). Got {pair!r}.")
        first, second = pair
        first = self.resolve_link(first, "ignore pairs")
        if isinstance(second, int) and not isinstance(second, bool):
            if not 0 <= second < len(self.obstacles):
                raise InputError(f"Obstacle index {second} in 'ignore' is not in "
                                 f"[0, {len(self.obstacles)}).")
            return first, second
        return first, self.resolve_link(second, "ignore pairs")

    def _self_pairs(self, skipped: dict, matrix: Sampling) -> list[tuple[str, str]]:
        parents = {k: j.parent for k, j in enumerate(self.robot.joints)}
        names = list(self.capsules)
        candidates = []
        for i, first in enumerate(names):
            for second in names[i + 1:]:
                a, b = self._body[first], self._body[second]
                reason = "adjacent" if parents.get(a) == b or parents.get(b) == a else \
                    skipped.get(frozenset((first, second)))
                if reason is None:
                    candidates.append((first, second))
                else:
                    self.disabled[(first, second)] = reason
        if not candidates:
            return []
        rows = [(p, i, j) for p in candidates for i in range(len(self.capsules[p[0]]))
                for j in range(len(self.capsules[p[1]]))]
        probe = ca.Function("probe", [self.robot.symbolic.q],
                            [ca.vertcat(*[self._capsule_distance(p[0], i, p[1], j)
                                          for p, i, j in rows])])
        at_zero, sampled = matrix.sample(probe, self.robot)
        of = np.array([candidates.index(p) for p, _, _ in rows])
        least_of = [np.flatnonzero(of == k) for k in range(len(candidates))]
        reasons = matrix.reasons(np.array([at_zero[r].min() for r in least_of]),
                                 None if sampled is None else
                                 np.array([sampled[r].min(axis=0) for r in least_of]))
        kept = []
        for k, (pair, reason) in enumerate(zip(candidates, reasons, strict=True)):
            if reason:
                self.disabled[pair] = reason
                continue
            near = least_of[k] if sampled is None else \
                least_of[k][sampled[least_of[k]].min(axis=1) <= matrix.near]
            self.shape_pairs[pair] = [rows[r][1:] for r in near]
            kept.append(pair)
        return kept

    def world_capsules(self, link: str) -> list[tuple[ca.SX, ca.SX, float]]:
        """The link's capsules (a, b, radius) in the world, as expressions of q (made once)."""
        if link not in self._placed:
            self._placed[link] = self._placed_capsules(link)
        return self._placed[link]

    def _placed_capsules(self, link: str) -> list[tuple[ca.SX, ca.SX, float]]:
        k = self._body[link]
        if k < 0:
            return [(ca.SX(ca.DM(a)), ca.SX(ca.DM(b)), r) for a, b, r in self.capsules[link]]
        model = self.robot.symbolic
        R, p = model.rotations[k], model.positions[k]
        return [(p + R @ ca.DM(a), p + R @ ca.DM(b), r) for a, b, r in self.capsules[link]]

    def _capsule_distance(self, first: str, i: int, second: str, j: int) -> ca.SX:
        (a1, b1, r1), (a2, b2, r2) = self.world_capsules(first)[i], self.world_capsules(second)[j]
        lengths = tuple(float(np.sum((c[1] - c[0]) ** 2))
                        for c in (self.capsules[first][i], self.capsules[second][j]))
        return segment_segment(a1, b1, a2, b2, lengths) - r1 - r2

    def pair_distance(self, pair: tuple[str, str | int], params: ca.SX, world=None) -> ca.SX:
        """The pair's distance, an expression of q (and of the obstacles' parameters).

        `world` (link -> its capsules (a, b, r)) gives the capsules' ends to use instead of
        their places in the world (`optarm.collision.curvature` writes them as symbols).
        """
        first, second = pair
        if isinstance(second, str):
            return least([self._capsule_distance(first, i, second, j)
                          for i, j in self.shape_pairs[pair]])
        obstacle = self.obstacles[second]
        x = params[self._offsets[second]:][:obstacle.n_parameters]
        ends = (world or self.world_capsules)(first)
        return least([obstacle.distance(x, a, b, r, float(np.sum((end - start) ** 2)))
                      for (a, b, r), (start, end, _) in zip(ends, self.capsules[first],
                                                            strict=True)])

    def _function(self) -> ca.Function:
        sizes = [o.n_parameters for o in self.obstacles]
        self._offsets = np.r_[0, np.cumsum(sizes)].astype(int).tolist()
        params = ca.SX.sym("obstacles", int(sum(sizes)))
        d = ca.vertcat(*[self.pair_distance(p, params) for p in self.pairs]) if self.pairs else \
            ca.SX(0, 1)
        name = f"collision_distances_{len(self.pairs)}"
        return ca.Function(name, [self.robot.symbolic.q, params], [ca.densify(d)],
                           ["q", "obstacles"], ["d"], {"cse": True})

    @functools.cached_property
    def curvature(self) -> ca.Function:
        """The distances' gradient and Hessian for Lagrangians (`optarm.collision.curvature`)."""
        curved = [isinstance(second, str) or self.obstacles[second].curved
                  for _, second in self.pairs]
        return curvature_function(f"{self.function.name()}_curvature", self.robot.symbolic.q,
                                  self.function.size1_in(1), self.pairs, curved,
                                  self.pair_distance, self.world_capsules)

    # -- use ----------------------------------------------------------------------------------

    def joint_of(self, link: str) -> int:
        """The index of the joint that moves `link` (-1: the fixed base)."""
        return self._body[self.resolve_link(link, "joint_of")]

    @staticmethod
    def parameters_of(obstacles: Sequence[Obstacle]) -> np.ndarray:
        """The parameter vector of obstacles (each one's `parameters()`, concatenated)."""
        vector = np.concatenate([o.parameters() for o in obstacles]) if obstacles else \
            np.zeros(0)
        vector.setflags(write=False)
        return vector

    def distances(self, q: ArrayLike) -> np.ndarray:
        """(len(pairs),) signed distances [m] at q (nq,): negative where shapes overlap.

        Called through the function's compiled extension once it is built (as `Robot` calls:
        `optarm.compile.native.fast_call`).
        """
        if self._call is None:
            checked = fast_checked(with_finite_flag(self.function), "CollisionModel.distances",
                                   compiled=False)
            self._call = fast_call(self.function, checked.fast, self._install, self.robot.name)
        return self._call(q, self.parameters)

    def _install(self, call) -> None:
        self._call = call

    def distances_and_jacobian(self, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The distances (P,) [m] and their Jacobian ∂d/∂q (P, nq) at q."""
        q = as_vector("q", q, self.robot.nq, "CollisionModel.distances_and_jacobian")
        if self._jacobian_evaluator is None:
            self._jacobian_evaluator = fast_evaluator(self.with_jacobian, robot=self.robot.name)
        ev = self._jacobian_evaluator
        ev.inputs[0][:] = q
        ev.inputs[1][:] = self.parameters
        ev.evaluate()
        return ev.outputs[0].copy(), ev.outputs[1].copy()

    def is_clear(self, q: ArrayLike, min_distance: float) -> bool:
        """Whether every distance at q is >= min_distance − `CLEARANCE_TOL` (a solver's test)."""
        distances = self.distances(q)
        return bool(distances.size == 0 or distances.min() >= min_distance - CLEARANCE_TOL)

    def with_obstacles(self, obstacles: Sequence[Obstacle]) -> CollisionModel:
        """The same model with other obstacles of the same kinds, in the same order.

        Numbers change, code does not: the distance function (and its compiled code) is
        shared. A mesh must be the same mesh (`Mesh.moved`: its capsules are in the code).

        Raises:
            InputError: the kinds or their order differ (that needs a new model).
        """
        new = checked_obstacles(obstacles)
        kinds = tuple(type(o) for o in new)
        if kinds != self.kinds:
            raise InputError(
                "CollisionModel.with_obstacles takes obstacles of the same kinds in the same "
                f"order ({[k.__name__ for k in self.kinds]}); got {[k.__name__ for k in kinds]}. "
                "Build a new CollisionModel for another scene.")
        other = [i for i, o in enumerate(new) if o.signature() != self._signatures[i]]
        if other:
            raise InputError(
                f"CollisionModel.with_obstacles: obstacle {other[0]} is another mesh than the "
                "model's (its fitted capsules are in the model's code); move the model's own "
                "with Mesh.moved(pose), or build a new CollisionModel.")
        moved = copy.copy(self)   # shares the pairs, the function and its evaluator
        moved.obstacles = new
        moved.parameters = self.parameters_of(new)
        return moved

    def __repr__(self) -> str:
        return (f"CollisionModel({self.robot.name!r}, "
                f"{sum(len(c) for c in self.capsules.values())} capsules, "
                f"{len(self.pairs)} pairs, {len(self.obstacles)} obstacles)")


def _srdf_pairs(path: str | os.PathLike, cm: CollisionModel) -> set[frozenset]:
    if not isinstance(path, str | os.PathLike):   # (an int would be read as a file descriptor)
        raise InputError(f"The 'srdf' option of collision.CollisionModel must be a path. Got "
                         f"{path!r}.")
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as error:
        raise InputError(f"Cannot read the SRDF '{path}': {error}") from None
    pairs = set()
    for item in root.iter("disable_collisions"):
        names = item.get("link1"), item.get("link2")
        if None in names:
            raise InputError(f"The SRDF '{path}' has a <disable_collisions> without link1 and "
                             "link2.")
        try:
            pairs.add(frozenset(cm.resolve_link(n, "SRDF") for n in names))
        except InputError:
            continue   # a link the (reduced) robot does not have
    return pairs
