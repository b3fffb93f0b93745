"""Signed distances between capsules, spheres, planes and boxes, as CasADi SX expressions.

A capsule is a segment [a, b] swept by a ball of radius r; a sphere is a capsule whose segment
is a point; a plane (unit normal n, offset o) bounds the free half-space n·x >= o. Each distance
is the distance between the two core sets (segment, point, plane) minus the radii: positive
when the shapes are apart, 0 in contact, negative by the penetration depth while the cores
stay apart (for capsules that is exact as long as their segments do not cross).

How the non-smooth parts are handled (the solvers need gradients):

- the closest points of two segments are Ericson's clamped parameters (Real-Time Collision
  Detection, 5.1.9): s and t are clamped to [0, 1], which makes the distance
  piecewise smooth, with continuous gradient where the closest points move from an end to the
  interior; parallel segments (a vanishing determinant) take s = 0, where any s is optimal, so
  the distance stays continuous;
- min and max are selections (if_else), not fmin/fmax: the same values and derivatives, and
  the generated C inlines them;
- the Euclidean norm is sqrt(max(‖v‖², 1e-24)): exact above 1e-12 m and without the NaN
  gradient of ‖v‖ at v = 0 (crossing cores);
- a segment of zero length (a sphere) divides by max(‖b − a‖², 1e-24), so its parameter is 0;
- a segment and a box (`segment_box`): the squared distance to the box along the segment is
  convex and piecewise quadratic in the segment's parameter, its slope piecewise linear; the
  two breakpoints (the ends, the face planes crossed) where the slope changes sign bracket
  the minimum, the slope's root between them (the closest point to a face, an edge or a
  corner), exact where the segment is outside the box; inside, the least of the depths at
  their kinks is the depth of the segment's deepest point (negative, with a gradient; not the
  penetration depth of the two shapes, which only a separating search gives).
"""

from __future__ import annotations

import casadi as ca

__all__ = ["segment_segment", "segment_point", "segment_plane", "point_plane", "segment_box",
           "point_box", "least"]

_TINY = 1e-24


def _min(x: ca.SX, y: ca.SX) -> ca.SX:
    """min(x, y) as a selection: generated C inlines it (fmin is a libm call, ~5 ns)."""
    return ca.if_else(x < y, x, y)


def least(values: list[ca.SX]) -> ca.SX:
    """The least of scalar expressions, by selections (the distance of two sets of shapes)."""
    out = values[0]
    for value in values[1:]:
        out = _min(out, value)
    return out


def _max(x: ca.SX, y: ca.SX) -> ca.SX:
    return ca.if_else(x > y, x, y)


def _clamp(x: ca.SX) -> ca.SX:
    return _min(_max(x, 0), 1)


def _norm(v: ca.SX) -> ca.SX:
    return ca.sqrt(_max(ca.dot(v, v), _TINY))


def segment_segment(a1: ca.SX, b1: ca.SX, a2: ca.SX, b2: ca.SX,
                    lengths: tuple[float, float] | None = None) -> ca.SX:
    """Distance between the segments [a1, b1] and [a2, b2] (3-vectors) [m].

    `lengths`: the squared lengths ‖b1 − a1‖², ‖b2 − a2‖² when they are known numbers (a rigid
    link's capsule): the expression then divides by constants and, where one is 0, is the
    segment–point distance, with fewer operations.
    """
    if lengths is not None:
        if lengths[1] <= _TINY:
            return segment_point(a1, b1, a2) if lengths[0] > _TINY else _norm(a1 - a2)
        if lengths[0] <= _TINY:
            return segment_point(a2, b2, a1)
    d1, d2, r = b1 - a1, b2 - a2, a1 - a2
    a, e = (ca.dot(d1, d1), ca.dot(d2, d2)) if lengths is None else (ca.SX(lengths[0]),
                                                                        ca.SX(lengths[1]))
    f, c, b = ca.dot(d2, r), ca.dot(d1, r), ca.dot(d1, d2)
    if lengths is None:
        inv_a, inv_e = 1 / _max(a, _TINY), 1 / _max(e, _TINY)
    else:   # constants: multiplications instead of divisions
        inv_a, inv_e = ca.SX(1 / lengths[0]), ca.SX(1 / lengths[1])
    denom = a * e - b * b
    s = ca.if_else(denom > 1e-12 * _max(a, _TINY) * _max(e, _TINY),
                   _clamp((b * f - c * e) / _max(denom, _TINY)), 0)
    t = (b * s + f) * inv_e
    # t outside [0, 1]: clamp it and recompute s for that end of the second segment
    s = ca.if_else(t < 0, _clamp(-c * inv_a), ca.if_else(t > 1, _clamp((b - c) * inv_a), s))
    t = _clamp(t)
    if lengths is None:   # the second segment a point: t = 0, s the projection of it
        point = e <= _TINY
        s = ca.if_else(point, _clamp(-c * inv_a), s)
        t = ca.if_else(point, 0, t)
    return _norm(a1 + s * d1 - (a2 + t * d2))


def segment_point(a: ca.SX, b: ca.SX, p: ca.SX) -> ca.SX:
    """Distance between the segment [a, b] and the point p [m]."""
    d = b - a
    s = _clamp(ca.dot(p - a, d) / _max(ca.dot(d, d), _TINY))
    return _norm(a + s * d - p)


def point_plane(p: ca.SX, normal: ca.SX, offset: ca.SX) -> ca.SX:
    """Signed distance of p to the plane n·x = offset (n unit), positive on the free side."""
    return ca.dot(normal, p) - offset


def segment_plane(a: ca.SX, b: ca.SX, normal: ca.SX, offset: ca.SX) -> ca.SX:
    """Signed distance of the segment [a, b] to the plane: its lower end's (fmin)."""
    return _min(point_plane(a, normal, offset), point_plane(b, normal, offset))


def point_box(x: ca.SX, half: ca.SX) -> ca.SX:
    """Signed distance of x (in the box's frame) to the box [−half, half] [m]."""
    depth = [ca.fabs(x[i]) - half[i] for i in range(3)]
    outside = ca.vertcat(*(_max(d, 0) for d in depth))
    inside = _min(_max(_max(depth[0], depth[1]), depth[2]), 0)
    return ca.sqrt(_max(ca.dot(outside, outside), _TINY)) * ca.if_else(
        ca.dot(outside, outside) > _TINY, 1, 0) + inside


def _ratio(num: ca.SX, den: ca.SX) -> ca.SX:
    """The ratio num / den clamped to [0, 1]; 0 where den vanishes."""
    return ca.if_else(ca.fabs(den) > 1e-12, _clamp(num / ca.if_else(ca.fabs(den) > 1e-12, den,
                                                                      1)), 0)


def segment_box(a: ca.SX, b: ca.SX, center: ca.SX, rotation: ca.SX, half: ca.SX) -> ca.SX:
    """Signed distance between the segment [a, b] and a box [m] (the module docstring).

    Outside: ψ(t), the squared distance to the box of a + t (b − a), is convex and piecewise
    quadratic between the breakpoints (the ends and where the segment crosses a face plane),
    so its slope ψ' is continuous, non-decreasing and linear between them. The minimum lies
    between the last breakpoint where ψ' ≤ 0 and the first where ψ' ≥ 0 (no breakpoint
    between them): where ψ' interpolated there vanishes. That search only selects: the
    coordinates outside their slabs there, on which side, and whether the minimum is at an
    end; the distance is then written in closed form from them (the piece's own quadratic),
    so its derivatives are the piece's, exact, and cost no more than it (first and second
    derivatives do not go through the search: 1 200 instructions, Hessian in the ends ~2 000).
    Inside, the depth max_i(abs(x_i) − half_i) is least at one of its kinks (`_inside_kinks`):
    the depth of the segment's deepest point.

    Args:
        a: the segment's first end in the world (3-vector) [m].
        b: its other end [m].
        center: the box's centre (3,) [m].
        rotation: its orientation (3, 3), box to world.
        half: its half sizes (3,) [m].
    """
    p, q = rotation.T @ (a - center), rotation.T @ (b - center)
    d = q - p
    breaks = [_ratio(sign * half[i] - p[i], d[i]) for i in range(3) for sign in (-1, 1)]
    t_lo, s_lo = ca.SX(0), _slope(p, d, half, 0)
    t_hi, s_hi = ca.SX(1), _slope(p, d, half, 1)
    for t in breaks:
        s = _slope(p, d, half, t)
        later = ca.logic_and(s <= 0, t > t_lo)
        earlier = ca.logic_and(s >= 0, t < t_hi)
        t_lo, s_lo = ca.if_else(later, t, t_lo), ca.if_else(later, s, s_lo)
        t_hi, s_hi = ca.if_else(earlier, t, t_hi), ca.if_else(earlier, s, s_hi)
    rise = s_hi - s_lo
    t = ca.if_else(rise > _TINY, t_lo - s_lo * (t_hi - t_lo) / ca.if_else(rise > _TINY, rise, 1),
                   t_lo)
    t = ca.if_else(s_lo > 0, 0, ca.if_else(s_hi < 0, 1, _min(_max(t, t_lo), t_hi)))
    # the piece there (selections: 0/1 and ±half, no derivative) and its closed form
    x = p + t * d
    active = [ca.if_else(ca.fabs(x[i]) > half[i], 1, 0) for i in range(3)]
    face = [ca.if_else(x[i] > 0, half[i], -half[i]) for i in range(3)]
    num = sum(m * (f - p[i]) * d[i] for i, (m, f) in enumerate(zip(active, face, strict=True)))
    den = sum(m * d[i] * d[i] for i, m in enumerate(active))
    interior = ca.logic_and(ca.logic_and(s_lo <= 0, s_hi >= 0), den > _TINY)
    t = ca.if_else(interior, num / ca.if_else(interior, den, 1), ca.if_else(s_hi < 0, 1, 0))
    gap = sum(m * (p[i] + t * d[i] - f) ** 2
              for i, (m, f) in enumerate(zip(active, face, strict=True)))
    best = ca.sqrt(_max(gap, _TINY))
    touching = ca.logic_not(ca.logic_or(ca.logic_or(active[0], active[1]), active[2]))
    best = ca.if_else(touching, 0, best)
    for t in _inside_kinks(p, d, half):   # inside: the deepest point (a kink of the depths)
        x = p + t * d
        depth = _max(_max(ca.fabs(x[0]) - half[0], ca.fabs(x[1]) - half[1]),
                     ca.fabs(x[2]) - half[2])
        best = ca.if_else(ca.logic_and(depth < 0, depth < best), depth, best)
    return best


def _slope(p: ca.SX, d: ca.SX, half: ca.SX, t) -> ca.SX:
    """ψ'(t)/2: the slope of the squared distance to the box of p + t d (box frame)."""
    out = 0
    for i in range(3):
        x = p[i] + t * d[i]
        above, below = x - half[i], x + half[i]
        out += ca.if_else(above > 0, above, ca.if_else(below < 0, below, 0)) * d[i]
    return out


def _inside_kinks(p: ca.SX, d: ca.SX, half: ca.SX) -> list[ca.SX]:
    """Where the depth max_i(abs(x_i) − half_i) along the segment may be least.

    Its ends, and where an increasing face depth meets a decreasing one: the depth is the
    greatest of three increasing lines σ_i x_i − half_i (σ_i the sign of d_i) and three
    decreasing ones −σ_i x_i − half_i; the greatest of each kind is monotone, so the least
    of the two together is at an end or where one of each crosses (nine candidates; i = j
    is where x_i crosses 0).
    """
    signed = [ca.if_else(d[i] >= 0, p[i], -p[i]) for i in range(3)]   # σ_i p_i
    rate = [ca.fabs(d[i]) for i in range(3)]
    return [ca.SX(0), ca.SX(1)] + [_ratio(half[i] - half[j] - signed[i] - signed[j],
                                          rate[i] + rate[j])
                                   for i in range(3) for j in range(3)]
