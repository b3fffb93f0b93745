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
- a segment and a box (`segment_box`): the box's signed distance function along the segment
  is convex and piecewise smooth in the segment's parameter; its least value at the
  breakpoints (the ends, the face planes crossed) brackets the minimum, which is that value
  or a piece's stationary point next to it (the closest point to a face, an edge or a corner:
  a quadratic's minimum), exact where the segment is outside the box; inside, the least of the
  depths at their kinks is the depth of the segment's deepest point (negative, with a
  gradient; not the penetration depth of the two shapes, which only a separating search
  gives).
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

    φ(t), the box's signed distance at a + t (b − a), is convex; between the breakpoints (the
    ends and where the segment crosses a face plane) each coordinate stays inside its slab or
    on one side, so φ is the root of one quadratic there (outside) and its minimum is the
    quadratic's, clamped to the piece. The least of φ at the breakpoints is in the piece that
    holds the minimum or next to it: φ at that breakpoint and at the two neighbouring pieces'
    minima is exact outside the box. Inside, φ is the greatest of the faces' depths, least at
    one of its kinks (`_inside_kinks`): the value there is the depth of the segment's deepest
    point.

    Args:
        a: the segment's first end in the world (3-vector) [m].
        b: its other end [m].
        center: the box's centre (3,) [m].
        rotation: its orientation (3, 3), box to world.
        half: its half sizes (3,) [m].
    """
    p, q = rotation.T @ (a - center), rotation.T @ (b - center)
    d = q - p
    breaks = [ca.SX(0), ca.SX(1)] + [_ratio(sign * half[i] - p[i], d[i])
                                     for i in range(3) for sign in (-1, 1)]
    values = [point_box(p + t * d, half) for t in breaks]
    best, t_best = values[0], breaks[0]
    for v, t in zip(values[1:], breaks[1:], strict=True):
        better = v < best
        best, t_best = ca.if_else(better, v, best), ca.if_else(better, t, t_best)
    left, right = ca.SX(0), ca.SX(1)   # the breakpoints next to t_best, past any tied with it
    for t in breaks:   # (rounding: a breakpoint 1e-16 from an end is the end's twin)
        left = ca.if_else(ca.logic_and(t < t_best - _TIE, t > left), t, left)
        right = ca.if_else(ca.logic_and(t > t_best + _TIE, t < right), t, right)
    for lo, hi in ((left, t_best), (t_best, right)):
        mid = p + 0.5 * (lo + hi) * d
        num, den = ca.SX(0), ca.SX(0)
        for i in range(3):   # the coordinates outside their slab in this piece, and on which side
            below, above = mid[i] < -half[i], mid[i] > half[i]
            target = ca.if_else(below, -half[i], ca.if_else(above, half[i], 0))
            active = ca.if_else(ca.logic_or(below, above), 1, 0)
            num += active * (target - p[i]) * d[i]
            den += active * d[i] * d[i]
        t = ca.if_else(den > 1e-24, num / ca.if_else(den > 1e-24, den, 1), t_best)
        t = _min(_max(t, lo), hi)
        best = _min(best, point_box(p + t * d, half))
    for t in _inside_kinks(p, d, half):   # inside: the deepest point (a kink of the depths)
        best = _min(best, point_box(p + t * d, half))
    return best


_TIE = 1e-12
"""Breakpoints this close [of the segment's parameter] are one."""


def _inside_kinks(p: ca.SX, d: ca.SX, half: ca.SX) -> list[ca.SX]:
    """Where the depth max_i(|x_i| − half_i) bends inside the box.

    Two faces as deep, or a coordinate crossing 0: the deepest point of a segment through
    the box is one of them.
    """
    out = [_ratio(-p[i], d[i]) for i in range(3)]
    for i in range(3):
        for j in range(i + 1, 3):
            for si in (-1, 1):
                for sj in (-1, 1):
                    out.append(_ratio(half[i] - half[j] - si * p[i] + sj * p[j],
                                      si * d[i] - sj * d[j]))
    return out
