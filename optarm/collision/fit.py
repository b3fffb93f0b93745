"""Sets of capsules fitted to a link's triangles: conservative, and tight by volume.

`fit_capsules(triangles, count)` returns at most `count` capsules whose union contains every
triangle: each piece of a triangle (step 1) lies inside one capsule (a capsule is convex, so
holding a piece's three corners holds the piece). How they are found:

1. triangles longer than an eighth of the link are split at their edges' midpoints (a long
   triangle, say the side of a tube's mesh, would tie the capsules at its two ends together);
2. the triangles are split in two by a plane, then one of the parts again, and so on: each
   time the split (of any part, by planes across its candidate axes below) that makes the sum
   of the capsules' volumes fall most, while it falls and fewer than `count` parts exist (a
   tube stays one capsule; a housing at its end becomes its own). The decisions are taken on
   a seeded sample of each part's triangles: the same mesh gives the same capsules;
3. each part's capsule is the least-volume one over candidate axes (its principal axes and
   the link frame's x, y, z, where a joint's housing usually lies): for an axis, the axis line
   passes through the centre of the smallest circle around the points' projections
   (Bădoiu–Clarkson iterations), the radius is the largest distance of a point from that line
   (exact, so the capsule holds every point whatever the centre), the segment the shortest whose
   end balls still hold the points beyond it;
4. every piece then moves to the capsule that holds it with the least volume (else to the
   one that must grow least) and the capsules are refitted, while the sum of volumes falls.

One capsule (``count=1``) is `fit_capsule`'s: along the points' principal axis, its radius the
largest distance of a point from the axis, its segment the shortest whose end balls still
contain every point beyond them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fit_capsule", "fit_capsules", "capsule_volume"]

Capsule = tuple[np.ndarray, np.ndarray, float]

_SPLIT = 8          # triangles longer than the link's extent / _SPLIT are split
_SAMPLE = 3000      # points of a group that decide its split
_CIRCLE_STEPS = 100  # Bădoiu–Clarkson iterations of a fit (within ~1 % of the least circle)
_DECISION_STEPS = 25  # ... of a split's decision (within ~2 %)
_MAX_ELEMENTS = 60_000


def fit_capsule(points: np.ndarray, radii: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, float]:
    """The capsule (a, b, radius) along the principal axis that contains the given balls.

    Args:
        points: (N, 3) centers [m].
        radii: (N,) their radii [m] (default 0: points).

    Returns:
        (a (3,), b (3,), radius): the segment's ends [m] and the radius [m], in the frame of
        the points.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    radii = np.zeros(len(points)) if radii is None else np.asarray(radii, dtype=float)
    center = points.mean(axis=0)
    spread = points - center
    axis = np.linalg.svd(spread, full_matrices=False)[2][0] if len(points) > 1 else \
        np.array([0.0, 0.0, 1.0])
    t = spread @ axis
    perp = np.linalg.norm(spread - np.outer(t, axis), axis=1)
    radius = float((perp + radii).max())
    reach = np.sqrt(np.maximum((radius - radii) ** 2 - perp**2, 0.0))
    upper, lower = float((t - reach).max()), float((t + reach).min())
    if lower > upper:   # short and thick: the segment collapses to the point between
        middle = 0.5 * (lower + upper)
        lower = upper = middle
    return center + lower * axis, center + upper * axis, radius


def capsule_volume(capsule: Capsule) -> float:
    """The volume of a capsule.

    Args:
        capsule: (a (3,), b (3,), radius): its segment's ends and radius [m].

    Returns:
        Its volume [m³].
    """
    a, b, r = capsule
    return float(np.pi * r * r * np.linalg.norm(np.asarray(b) - a) + 4 / 3 * np.pi * r**3)


def fit_capsules(triangles: np.ndarray, count: int, seed: int = 0,
                 thin: bool = False) -> list[Capsule]:
    """At most `count` capsules whose union holds every triangle (the module docstring).

    Args:
        triangles: (T, 3, 3) corners [m] (a point set: (N, 1, 3)).
        count: the largest number of capsules (>= 1).
        seed: the seed of the samples that decide the splits.
        thin: use all `count` capsules, splitting the thickest part where volume alone would
            stop (plates and hollow shapes, whose capsules' end balls outweigh a split's
            saving: a bin's walls); an obstacle's fit, where a thinner union is a smaller
            margin.

    Returns:
        [(a (3,), b (3,), radius)], the segments' ends and radii [m], by decreasing volume.
    """
    triangles = np.asarray(triangles, dtype=float)
    points = triangles.reshape(-1, 3)
    if count <= 1 or len(triangles) < 2:   # (each corner once: the vertices' capsule)
        return [fit_capsule(np.unique(points, axis=0))]
    extent = float(np.ptp(points, axis=0).max())
    pieces = _subdivide(triangles, extent / _SPLIT)
    members = _split(pieces, count, np.random.default_rng(seed), thin)
    capsules = [_best_capsule(m.reshape(-1, 3)) for m in members]
    if not thin:   # (moving pieces for volume would thicken a thin fit)
        capsules = _refined(pieces, capsules)
    return sorted(capsules, key=capsule_volume, reverse=True)


def _subdivide(triangles: np.ndarray, longest: float) -> np.ndarray:
    """The triangles, those with an edge over `longest` split in four (repeatedly)."""
    done, work = [], triangles
    while len(work):
        edges = np.linalg.norm(work - np.roll(work, 1, axis=1), axis=2).max(axis=1)
        long = edges > longest
        done.append(work[~long])
        work = work[long]
        if sum(len(d) for d in done) + 4 * len(work) > _MAX_ELEMENTS:
            done.append(work)   # enough pieces: the rest stay whole
            break
        a, b, c = work[:, 0], work[:, 1], work[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        work = np.concatenate([np.stack(t, axis=1) for t in
                               ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return np.concatenate(done)


def _cuts(group: np.ndarray, rng: np.random.Generator):
    """A seeded sample of a group's points, and its candidate cuts (the `_split` docstring).

    Returns:
        (sample (S, 3), [(which of the sample's points go left, which of the group's
        triangles go left)]): a plane normal to each candidate axis (`_axes`) at seven
        positions (the sample's centroids' octiles); a triangle goes with its centroid.
    """
    centroids = group.mean(axis=1)
    pick = rng.choice(len(group), min(len(group), _SAMPLE // 3), replace=False)
    sample, sample_centroids = group[pick].reshape(-1, 3), centroids[pick]
    cuts = []
    for axis in _axes(group.reshape(-1, 3)):
        t, ts = centroids @ axis, sample_centroids @ axis
        for cut in np.quantile(ts, np.arange(1, 8) / 8):
            left = np.repeat(ts < cut, 3)
            if left.any() and not left.all():
                cuts.append((left, t < cut))
    return sample, cuts


def _thickness(points: np.ndarray) -> float:
    """The radius of a decision's capsule of points (N, 3) [m]."""
    return _best_capsule(points, steps=_DECISION_STEPS)[2]


def _split(pieces: np.ndarray, count: int, rng: np.random.Generator,
           thin: bool = False) -> list[np.ndarray]:
    """Groups of triangles, split in two by planes, best first (the module docstring, step 2).

    A group's candidate planes are `_cuts`. A split's worth is the fall of the sum of volumes
    (capsules of up to `_SAMPLE` of the group's points: a decision, not the fit); the best
    split of any group is made while it makes the sum fall and fewer than `count` groups
    exist. With `thin`, `_thinned`'s splits instead.
    """
    if thin:
        return _thinned(pieces, count, rng)

    def best_split(group: np.ndarray):
        sample, cuts = _cuts(group, rng)
        whole = capsule_volume(_best_capsule(sample, steps=_DECISION_STEPS))
        best = (0.0, None)
        for left, members in cuts:
            gain = whole - sum(capsule_volume(_best_capsule(half, steps=_DECISION_STEPS))
                               for half in (sample[left], sample[~left]))
            if gain > best[0]:
                best = (gain, members)
        return best

    groups = [pieces]
    options = [best_split(pieces)]
    while len(groups) < count:
        k = int(np.argmax([gain for gain, _ in options]))
        gain, left = options[k]
        if left is None:
            break
        parts = [groups[k][left], groups[k][~left]]
        groups[k:k + 1] = parts
        options[k:k + 1] = [best_split(part) if len(part) > 1 else (0.0, None) for part in parts]
    return groups


def _thinned(pieces: np.ndarray, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    """`count` groups (fewer with too few triangles), for `fit_capsules`' `thin`.

    Each time the thickest group is split by the cut whose thicker half is thinnest.
    """
    groups = [pieces]
    radii = [_thickness(pieces.reshape(-1, 3)) if len(pieces) > 1 else 0.0]
    while len(groups) < count:
        k = int(np.argmax(radii))
        if radii[k] <= 0:
            break
        sample, cuts = _cuts(groups[k], rng)
        if not cuts:
            break
        _, left = min(((max(_thickness(sample[side]), _thickness(sample[~side])), members)
                       for side, members in cuts), key=lambda c: c[0])
        parts = [groups[k][left], groups[k][~left]]
        groups[k:k + 1] = parts
        radii[k:k + 1] = [_thickness(p.reshape(-1, 3)) if len(p) > 1 else 0.0 for p in parts]
    return groups


def _axes(points: np.ndarray) -> np.ndarray:
    """(6, 3) candidate axes of a point set: its principal axes and the frame's x, y, z."""
    centre = points.mean(axis=0)
    principal = np.linalg.svd(points - centre, full_matrices=False)[2] if len(points) > 2 else \
        np.eye(3)
    return np.vstack([principal, np.eye(3)])


def _refined(pieces: np.ndarray, capsules: list[Capsule], steps: int = 6) -> list[Capsule]:
    """Capsules refitted after moving each piece to its best capsule (step 4)."""
    best, total = capsules, sum(map(capsule_volume, capsules))
    for _ in range(steps):
        growth = np.array([np.maximum(_segment_distances(pieces, c).max(axis=1) - c[2], 0)
                           for c in best])
        volumes = np.array([capsule_volume(c) for c in best])
        labels = np.where(growth.min(axis=0) > 0, growth.argmin(axis=0),
                          np.where(growth == 0, volumes[:, None], np.inf).argmin(axis=0))
        new = [_best_capsule(pieces[labels == j].reshape(-1, 3)) for j in range(len(best))
               if (labels == j).any()]
        new_total = sum(map(capsule_volume, new))
        if new_total >= total * (1 - 1e-6):
            break
        best, total = new, new_total
    return best


def _segment_distances(points: np.ndarray, capsule: Capsule) -> np.ndarray:
    """Distances (...,) of points (..., 3) from a capsule's segment [m]."""
    a, b, _ = capsule
    d = b - a
    s = np.clip((points - a) @ d / max(float(d @ d), 1e-24), 0, 1)
    return np.linalg.norm(points - (a + s[..., None] * d), axis=-1)


def _best_capsule(points: np.ndarray, steps: int = _CIRCLE_STEPS) -> Capsule:
    """The least-volume capsule holding `points` (N, 3) over the candidate axes (step 3)."""
    points = points.reshape(-1, 3)
    return min(_on_axes(points, _axes(points), steps), key=capsule_volume)


def _on_axes(points: np.ndarray, axes: np.ndarray, steps: int) -> list[Capsule]:
    """Per axis (A, 3), the capsule along it that holds the points (N, 3).

    Its line passes through the centre of the smallest circle around the points' projections
    (`steps` Bădoiu–Clarkson iterations on the points farthest along 256 directions).
    """
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    other = np.where(np.abs(axes[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(axes, other)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(axes, u)
    flat = np.stack([points @ u.T, points @ v.T], axis=-1).transpose(1, 0, 2)   # (A, N, 2)
    ends = points[np.unique(np.argmax(_SPHERE @ points.T, axis=1))]
    hull = np.stack([ends @ u.T, ends @ v.T], axis=-1).transpose(1, 0, 2)        # (A, H, 2)
    rows = np.arange(len(axes))
    c = hull.mean(axis=1)
    for i in range(1, steps + 1):
        far = hull[rows, np.argmax(((hull - c[:, None]) ** 2).sum(axis=2), axis=1)]
        c = c + (far - c) / (i + 1)
    perp = np.sqrt(((flat - c[:, None]) ** 2).sum(axis=2))                     # (A, N)
    radius = perp.max(axis=1)
    t = axes @ points.T
    reach = np.sqrt(np.maximum(radius[:, None] ** 2 - perp**2, 0.0))
    upper, lower = (t - reach).max(axis=1), (t + reach).min(axis=1)
    short = lower > upper   # short and thick: the segment collapses to the point between
    lower[short] = upper[short] = 0.5 * (lower[short] + upper[short])
    base = c[:, :1] * u + c[:, 1:] * v
    return [(base[k] + lower[k] * axes[k], base[k] + upper[k] * axes[k], float(radius[k]))
            for k in range(len(axes))]


def _sphere_directions(n: int) -> np.ndarray:
    """Directions (n, 3) spread evenly over the sphere (a Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    polar, turn = np.arccos(1 - 2 * i / n), np.pi * (1 + 5**0.5) * i
    return np.c_[np.cos(turn) * np.sin(polar), np.sin(turn) * np.sin(polar), np.cos(polar)]


_SPHERE = _sphere_directions(256)
