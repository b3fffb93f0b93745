"""How well the link capsules fit: flagged near contacts and missed contacts against coal on the
meshes, and what a distance call costs, for one capsule per link and for the fitted sets.

    python benchmarks/collision_fit.py [--robots ur5 panda z1] [--samples 2000] [--band 0.01]
                                       [--out benchmarks/results/collision_fit.md]

For each robot and each `fit` (1 and 6), at `--samples` seeded random
configurations within the limits (continuous joints within ±π):

- flagged: the share of configurations in which some pair the model checks (its collision
  matrix, found from its own capsules) is closer than `--band`; coal's column is the same pairs
  on the description's meshes (Pinocchio's geometry loading; a pair's distance the least over
  the two links' geometry objects);
- missed: configurations in which coal finds the meshes of a pair the model checks in contact
  while the model finds that pair apart (the issue's figure: 0); and, beside it, those in which
  coal finds a pair the collision matrix leaves out in contact, with the matrix's reasons;
- per call: `CollisionModel.distances(q)` against Pinocchio's `computeDistances` on the meshes
  of the same pairs, best-of-5 mean per call, alternately;
- fit: the time to fit the capsules (no store), and the capsules and capsule pairs.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from _common import machine, markdown_table

import optarm
from optarm.benchmark import per_call_pair
from optarm.collision import CollisionModel, fit_capsules, link_triangles
from optarm.robot.registry import mesh_dirs

FIT_MEASURED = 6   # the fitted sets measured beside one capsule per link


def mesh_model(robot, cm: CollisionModel) -> tuple[pin.GeometryModel, dict, list]:
    """The description's geometry with every non-adjacent pair of links, and which are `cm`'s."""
    flag = pin.GeometryType.COLLISION if cm.geometry == "collision" else pin.GeometryType.VISUAL
    geometry = pin.buildGeomFromUrdfString(robot.pinocchio_model, robot.urdf, flag,
                                           package_dirs=[str(d) for d in mesh_dirs(robot)])
    objects: dict[int, list[int]] = {}
    for k, o in enumerate(geometry.geometryObjects):
        objects.setdefault(int(o.parentJoint) - 1, []).append(k)
    links = list(cm.capsules)
    pairs = [(a, b) for i, a in enumerate(links) for b in links[i + 1:]
             if cm.disabled.get((a, b)) != "adjacent"]
    rows: dict[tuple[str, str], list[int]] = {}
    for a, b in pairs:
        for x in objects.get(cm.joint_of(a), []):
            for y in objects.get(cm.joint_of(b), []):
                rows.setdefault((a, b), []).append(len(geometry.collisionPairs))
                geometry.addCollisionPair(pin.CollisionPair(x, y))
    return geometry, rows, pairs


def checked_only(geometry: pin.GeometryModel, rows: dict, cm: CollisionModel
                 ) -> pin.GeometryModel:
    """A copy of the mesh model with only the pairs `cm` checks (for the timing)."""
    out = pin.GeometryModel()
    for o in geometry.geometryObjects:
        out.addGeometryObject(o)
    for pair in cm.pairs:
        for r in rows.get(pair, []):
            cp = geometry.collisionPairs[r]
            out.addCollisionPair(pin.CollisionPair(cp.first, cp.second))
    return out


def robot_rows(name: str, samples: int, band: float) -> list[list[str]]:
    robot = optarm.load_robot(name)
    model, data = robot.pinocchio_model, robot.pinocchio_model.createData()
    low = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    high = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    qs = np.random.default_rng(7).uniform(low, high, (samples, robot.nq))
    triangles, _ = link_triangles(robot)
    out, theirs = [], None
    for fit in (1, FIT_MEASURED):
        start = time.perf_counter()
        for t in triangles.values():
            fit_capsules(t, fit)
        fit_time = time.perf_counter() - start
        cm = CollisionModel(robot, fit=fit)
        geometry, rows, all_pairs = mesh_model(robot, cm)
        geometry_data = pin.GeometryData(geometry)
        checked = [all_pairs.index(p) for p in cm.pairs if isinstance(p[1], str)]
        ours = np.array([cm.distances(q) for q in qs])
        if theirs is None:   # (every non-adjacent pair of links: the same for every fit)
            theirs = np.empty((samples, len(all_pairs)))
            for s, q in enumerate(qs):
                pin.computeDistances(model, data, geometry, geometry_data,
                                     robot.pinocchio_configuration(q))
                d = np.array([r.min_distance for r in geometry_data.distanceResults])
                theirs[s] = [d[rows[p]].min() if p in rows else np.inf for p in all_pairs]
        flagged = float(np.mean(ours.min(axis=1) < band))
        mesh_flags = float(np.mean(theirs[:, checked].min(axis=1) < band))
        self_rows = [k for k, p in enumerate(cm.pairs) if isinstance(p[1], str)]
        contact = theirs[:, checked] <= 0
        missed = int(np.sum((contact & (ours[:, self_rows] > 0)).any(axis=1)))
        left = [k for k, p in enumerate(all_pairs) if k not in checked]
        left_contact = theirs[:, left] <= 0
        reasons = sorted({cm.disabled[all_pairs[left[k]]]
                          for k in np.flatnonzero(left_contact.any(axis=0))})
        timed = checked_only(geometry, rows, cm)
        timed_data = pin.GeometryData(timed)
        q = qs[0]
        configuration = robot.pinocchio_configuration(q)
        t_ours, t_coal = per_call_pair(
            lambda cm=cm, q=q: cm.distances(q),
            lambda g=timed, gd=timed_data, c=configuration: pin.computeDistances(model, data, g,
                                                                                 gd, c))
        capsules = sum(len(c) for c in cm.capsules.values())
        shape_pairs = sum(len(v) for v in cm.shape_pairs.values())
        out.append([name, cm.geometry, str(fit), str(capsules), f"{len(cm.pairs)} / {shape_pairs}",
                    f"{100 * flagged:.1f}", f"{100 * mesh_flags:.1f}",
                    f"{100 * (flagged - mesh_flags):+.1f}",
                    f"{missed} of {int(contact.any(axis=1).sum())}",
                    f"{int(left_contact.any(axis=1).sum())} ({', '.join(reasons) or '-'})",
                    f"{t_ours * 1e6:.2f}", f"{t_coal * 1e6:.0f}", f"{fit_time:.1f}"])
        print(" | ".join(out[-1]), flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda", "z1"])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--band", type=float, default=0.01)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/collision_fit.md"))
    args = parser.parse_args()
    table = [row for name in args.robots for row in robot_rows(name, args.samples, args.band)]
    text = "\n".join([
        "# How well the link capsules fit, against coal on the meshes", "",
        f"Machine: {machine()}. Command: `python benchmarks/collision_fit.py --robots "
        f"{' '.join(args.robots)} --samples {args.samples} --band {args.band}`.", "",
        markdown_table(["robot", "geometry", "fit", "capsules", "pairs / capsule pairs",
                        f"flagged < {args.band} m [%]", "coal on meshes [%]", "gap [pp]",
                        "mesh contacts missed", "contacts on left-out pairs",
                        "optarm [µs/call]", "coal meshes [µs/call]",
                        "fit [s]"], table), ""])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
