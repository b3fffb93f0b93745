"""Signed distances between capsules, spheres and planes, as CasADi SX expressions.

A capsule is a segment [a, b] swept by a ball of radius r; a sphere is a capsule whose segment
is a point; a plane (unit normal n, offset o) bounds the free half-space n·x >= o. Each distance
is the distance between the two core sets (segment, point, plane) minus the radii: positive
when the shapes are apart, 0 in contact, negative by the penetration depth while the cores
stay apart (for capsules that is exact as long as their segments do not cross).

How the non-smooth parts are handled (the solvers need gradients):

- the closest points of two segments are Ericson's clamped parameters (Real-Time Collision
  Detection, 5.1.9): s and t are clamped to [0, 1] with fmin/fmax, which makes the distance
  piecewise smooth, with continuous gradient where the closest points move from an end to the
  interior; parallel segments (a vanishing determinant) take s = 0, where any s is optimal, so
  the distance stays continuous;
- the Euclidean norm is sqrt(max(‖v‖², 1e-24)): exact above 1e-12 m and without the NaN
  gradient of ‖v‖ at v = 0 (crossing cores);
- a segment of zero length (a sphere) divides by max(‖b − a‖², 1e-24), so its parameter is 0.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["segment_segment", "segment_point", "segment_plane", "point_plane"]

_TINY = 1e-24


def _clamp(x: ca.SX) -> ca.SX:
    return ca.fmin(ca.fmax(x, 0), 1)


def _norm(v: ca.SX) -> ca.SX:
    return ca.sqrt(ca.fmax(ca.dot(v, v), _TINY))


def segment_segment(a1: ca.SX, b1: ca.SX, a2: ca.SX, b2: ca.SX) -> ca.SX:
    """Distance between the segments [a1, b1] and [a2, b2] (3-vectors) [m]."""
    d1, d2, r = b1 - a1, b2 - a2, a1 - a2
    a, e, f = ca.dot(d1, d1), ca.dot(d2, d2), ca.dot(d2, r)
    c, b = ca.dot(d1, r), ca.dot(d1, d2)
    a_safe, e_safe = ca.fmax(a, _TINY), ca.fmax(e, _TINY)
    denom = a * e - b * b
    s = ca.if_else(denom > 1e-12 * a_safe * e_safe,
                   _clamp((b * f - c * e) / ca.fmax(denom, _TINY)), 0)
    t = (b * s + f) / e_safe
    # t outside [0, 1]: clamp it and recompute s for that end of the second segment
    s = ca.if_else(t < 0, _clamp(-c / a_safe), ca.if_else(t > 1, _clamp((b - c) / a_safe), s))
    t = _clamp(t)
    # the second segment a point: its parameter is 0, the first's the projection of it
    point = e <= _TINY
    s = ca.if_else(point, _clamp(-c / a_safe), s)
    t = ca.if_else(point, 0, t)
    return _norm(a1 + s * d1 - (a2 + t * d2))


def segment_point(a: ca.SX, b: ca.SX, p: ca.SX) -> ca.SX:
    """Distance between the segment [a, b] and the point p [m]."""
    d = b - a
    s = _clamp(ca.dot(p - a, d) / ca.fmax(ca.dot(d, d), _TINY))
    return _norm(a + s * d - p)


def point_plane(p: ca.SX, normal: ca.SX, offset: ca.SX) -> ca.SX:
    """Signed distance of p to the plane n·x = offset (n unit), positive on the free side."""
    return ca.dot(normal, p) - offset


def segment_plane(a: ca.SX, b: ca.SX, normal: ca.SX, offset: ca.SX) -> ca.SX:
    """Signed distance of the segment [a, b] to the plane: its lower end's (fmin)."""
    return ca.fmin(point_plane(a, normal, offset), point_plane(b, normal, offset))
