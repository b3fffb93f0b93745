"""The curvature of a collision model's distances, for Lagrangians' Hessians.

`curvature_function` builds ``CollisionModel.curvature``: (q, obstacle parameters, w) ->
(∇_q wᵀd, H). H is ∇²_q wᵀd where the pair's obstacle kind is `curved` (self pairs, spheres,
capsules, planes): exact. For the other kinds (boxes, meshes, point clouds: a least over many
pieces) H keeps the kinematics' curvature and leaves out the distance's own in the capsules'
ends: with e(q) the ends and d = g(e(q)), ∇²(wᵀd) = Jₑᵀ ∇²ₑ(wᵀg) Jₑ + Σ_k ∂(wᵀg)/∂e_k ∇²e_k,
and the first term is dropped (Gauss–Newton in the geometry; a box's is zero on its faces
anyway). That costs the geometry's gradient, not its Hessian. The trajectory optimizer's stage
Hessians use it (`optarm.trajectory.derivatives`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca

__all__ = ["curvature_function"]


def curvature_function(name: str, q: ca.SX, n_parameters: int, pairs: Sequence[tuple],
                       curved: Sequence[bool], distance: Callable[..., ca.SX],
                       capsules: Callable[[str], list]) -> ca.Function:
    """``name``: (q, obstacles, w (P,)) -> (∇_q wᵀd (nq,), H (nq, nq)).

    Args:
        name: the function's name.
        q: the joints' symbols (nq,).
        n_parameters: the obstacles' parameter count.
        pairs: the model's pairs, (link, link or obstacle index) each; a pair's first link
            carries the capsules the geometry's curvature is left out for.
        curved: per pair, whether its distance's curvature is kept.
        distance: (pair, parameters, capsules=None) -> its distance; `capsules` (link ->
            [(a, b, r)]) gives the capsules' ends to use instead of their places in the world.
        capsules: link -> its capsules [(a, b, radius)] in the world, as expressions of q.
    """
    nq = q.size1()
    params = ca.SX.sym("obstacles", n_parameters)
    w = ca.SX.sym("w", len(pairs))
    kept = [k for k in range(len(pairs)) if curved[k]]
    flat = [k for k in range(len(pairs)) if not curved[k]]
    d = ca.vertcat(*[distance(p, params) for p in pairs]) if pairs else ca.SX(0, 1)
    gradient = ca.gradient(ca.dot(w, d), q)
    hessian = ca.SX(nq, nq)
    if kept:
        hessian += ca.hessian(ca.dot(w[kept], d[kept]), q)[0]
    if flat:   # (the ends of the capsules these pairs use, as symbols and as e(q))
        links = list(dict.fromkeys(pairs[k][0] for k in flat))
        ends = {link: [(ca.SX.sym(f"a_{n}_{i}", 3), ca.SX.sym(f"b_{n}_{i}", 3), r)
                       for i, (_, _, r) in enumerate(capsules(link))]
                for n, link in enumerate(links)}
        symbols = ca.vertcat(*(ca.vertcat(a, b) for link in links for a, b, _ in ends[link]))
        values = ca.vertcat(*(ca.vertcat(a, b) for link in links
                              for a, b, _ in capsules(link)))
        geometric = ca.vertcat(*[distance(pairs[k], params, ends.__getitem__) for k in flat])
        slope = ca.substitute(ca.gradient(ca.dot(w[flat], geometric), symbols), symbols,
                              values)   # ∂(wᵀg)/∂e at e(q)
        seed = ca.SX.sym("seed", symbols.numel())
        hessian += ca.substitute(ca.hessian(ca.dot(seed, values), q)[0], seed, slope)
    return ca.Function(name, [q, params, w], [gradient, ca.densify(hessian)],
                       ["q", "obstacles", "w"], ["grad", "H"], {"cse": True})
