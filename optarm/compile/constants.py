"""The numbers the compiled programs and their Python references share, each stated once.

The C templates get them filled in from here (`optarm.compile.templates.fill`); the Python
code that needs one imports it from here. A constant only the C uses stays in its template.
"""

from __future__ import annotations

__all__ = ["CONSTRAINT_TOLERANCE", "ALPHA_MIN", "STALL", "PERIODIC_SLACK", "CLEARANCE_TOL",
           "ROTATION_TOLERANCE", "GAIN", "DETECTION", "ESCAPE_DAMPING", "ELASTIC", "NOISE",
           "COLLISION_GAIN", "constant_values"]

CONSTRAINT_TOLERANCE = 1e-9
"""How far beyond its tolerance a converged result may leave a constraint row."""
ALPHA_MIN = 1e-8
"""Floor of the line-search step size; below it the search fails."""
STALL = 1e-14
"""A step shorter than this (largest joint move) ends an iteration: the problem is stationary."""
PERIODIC_SLACK = 1e-6
"""A revolute joint whose range spans at least 2π − this is periodic (its bound is a cut)."""
CLEARANCE_TOL = 1e-6
"""How far inside min_distance a converged q may be [m] (the solvers' constraint tolerance)."""
ROTATION_TOLERANCE = 1e-6
"""Largest entry of abs(R Rᵀ − I) (and abs(det R − 1)) of a rotation target."""
GAIN = 1.0
"""ξ of the IK solve's collision rows: the fraction of the gap to the clearance a pair may close
in one (linearised) step; 1, the linearised constraint itself, took the fewest iterations on
the TRAC-IK protocol (0.5: 2.7x as many on the Panda); the line search on the true distances
keeps every step clear."""
DETECTION = 0.1
"""Pairs closer than min_distance + this [m] get a row in the QP."""
ESCAPE_DAMPING = 1e-6
"""ε of the damped least-squares step that opens the violated pairs (q inside the clearance)."""
ELASTIC = 1e3
"""The weight of the violated constraint rows in the restoration step (inconsistent rows)."""
NOISE = 1e-14
"""A predicted merit decrease below this, relative to the merit, is rounding: a step the line
search cannot accept then ends the attempt as stationary, not as a failed line search."""
COLLISION_GAIN = 0.5
"""ξ of the tick's collision rows: a pair may close at most this fraction of its gap (beyond
min_distance and the margin) in one tick (mink's default 0.85 is less cautious)."""


def constant_values() -> dict[str, str]:
    """Every constant as a template value, ``{"ALPHA_MIN": "1e-08", ...}``."""
    return {name: repr(float(globals()[name])) for name in __all__ if name.isupper()}
