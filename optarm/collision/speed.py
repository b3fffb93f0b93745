"""How fast a collision distance can change: bounds that hold in every configuration.

A pair's signed distance d changes no faster than its two bodies' fastest points move:
``|ḋ| ≤ max‖ṗ_a‖ + max‖ṗ_b‖``, velocities relative to any frame both share (the joints above
both links of a self pair move them rigidly together and count for nothing). A point p of a
link moved by joints k (angles θ_k about axes through origins o_k) moves at
``‖ṗ‖ ≤ Σ_k |θ̇_k| ‖p − o_k‖`` (revolute; ``|θ̇_k|`` prismatic), and ‖p − o_k‖ is at most the
length of the chain from o_k to the link's frame (the joints' offsets, a prismatic joint's
largest travel) plus the farthest point and radius of the link's capsules. So
``|ḋ_i| ≤ Σ_c ρ_ic |q̇_c|`` with a constant (P, nq) ρ, whatever q is: what a trajectory needs to
keep its clearance *between* knots (`optarm.trajectory.transcription`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from optarm.collision.model import CollisionModel

__all__ = ["speed_bounds"]


def _travel(model, k: int) -> float:
    """The largest ``|θ_k|`` of prismatic tree joint k, through its mimic map if it has one.

    A mimic joint's own limits are not imposed: its coordinate's range is what bounds it.
    """
    source = model.joints[model.coordinates[model.coordinate_of[k]]]
    reach = max(abs(source.lower), abs(source.upper))
    return abs(model.multipliers[k]) * reach + abs(model.offsets[k])


def _reach(cm: CollisionModel, link: str, shared: set[int] = frozenset()) -> np.ndarray:
    """(nq,) per coordinate, the bound on the speed of a point of `link`'s capsule per rate.

    Relative to the frame of the joints in `shared` (which move both bodies of a pair alike).
    """
    model = cm.robot.symbolic
    out = np.zeros(model.nq)
    joint = cm.joint_of(link)
    if joint < 0:
        return out
    extent = max(max(np.linalg.norm(a), np.linalg.norm(b)) + radius
                 for a, b, radius in cm.capsules[link])
    chain = model.ancestors(joint)
    for i, k in enumerate(chain):
        if k in shared:
            continue
        below = chain[i + 1:]
        length = extent + sum(np.linalg.norm(model.joints[m].translation) for m in below) + sum(
            _travel(model, m) for m in below if model.joints[m].kind == "prismatic")
        arm = 1.0 if model.joints[k].kind == "prismatic" else length
        out[model.coordinate_of[k]] += abs(model.multipliers[k]) * arm
    return out


def speed_bounds(cm: CollisionModel) -> np.ndarray:
    """ρ (P, nq): ``|ḋ_i(q, q̇)| ≤ Σ_c ρ_ic |q̇_c|`` for each pair i of `cm`, at every q.

    Args:
        cm: the collision model (obstacles are fixed: their side adds nothing; the joints
            above both links of a self pair add nothing either).

    Returns:
        The bounds [m/rad, m/m]; infinite for a pair below a prismatic joint without limits.
    """
    rows, model = [], cm.robot.symbolic
    for first, second in cm.pairs:
        if not isinstance(second, str):
            rows.append(_reach(cm, first))
            continue
        chains = [set(model.ancestors(j)) if j >= 0 else set()
                  for j in (cm.joint_of(first), cm.joint_of(second))]
        shared = chains[0] & chains[1]   # (they move the pair rigidly: no change of distance)
        rows.append(_reach(cm, first, shared) + _reach(cm, second, shared))
    return np.array(rows).reshape(len(cm.pairs), cm.robot.nq)
