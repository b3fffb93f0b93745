"""Time-optimal retiming of a joint path by reachability analysis (TOPP-RA).

The path is the cubic spline through the waypoints at s = linspace(0, 1, M) with not-a-knot
ends (the path toppra's ``SplineInterpolator`` builds). On ``grid + 1`` points s_i it is
timed by the path parameter's squared speed x = ṡ² and acceleration u = s̈, constant on each
segment (x_{i+1} = x_i + 2 Δs u_i). Every limit is linear in (u, x) at a grid point:

- velocity: |q'(s)| √x ≤ v, i.e. x ≤ (v / |q'|)²;
- acceleration: q̈ = q' u + q'' x, |q̈| ≤ a;
- torque: τ = a(s) u + b(s) x + c(s), |τ| ≤ τ_max, with c = RNEA(q, 0, 0),
  a = RNEA(q, 0, q') − c and b = RNEA(q, q', q'') − c from the symbolic RNEA, evaluated over
  the whole grid in one batched call.

The backward pass computes each grid point's controllable set of x (the path ends at rest),
the forward pass starts at rest and takes the largest acceleration that stays controllable
(``c/topp.c``; a Python transcription of the same passes runs where C cannot be compiled).
Constraints are imposed at the grid points (collocation; the last point's on the last segment).
"""

from __future__ import annotations

import ctypes
import functools
import time
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_array, as_int
from optarm.compile import cached_library, jit_enabled
from optarm.compile.templates import TEMPLATES
from optarm.errors import InputError, MissingDependency, SolveWarning
from optarm.robot import as_robot
from optarm.status import Status
from optarm.trajectory.limits import TrajectoryLimits, trajectory_limits

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["TimedPath", "retime", "path_spline", "path_constraints", "with_end_rows",
           "interpolated_rows", "topp_passes", "TOPP_SOURCE", "CHECK_POINTS", "CHECK_TOLERANCE",
           "REFINEMENTS"]

TOPP_SOURCE = TEMPLATES / "topp.c"
"""The C of the two passes."""

_MAX_GRID = 100_000

CHECK_POINTS = 8
"""Points inside each segment at which "interpolation" checks the represented motion."""
CHECK_TOLERANCE = 2e-4
"""A limit exceeded by more than this (relative) inside a segment refines it."""
REFINEMENTS = 8
"""The most refinements of the grid (each halves the segments that exceed a limit)."""


def _segments_over(robot: Robot, spline, s: np.ndarray, x: np.ndarray, u: np.ndarray,
                   limits: TrajectoryLimits) -> np.ndarray:
    """(n,) whether the motion inside each segment exceeds a limit by `CHECK_TOLERANCE`.

    Inside segment i the represented motion has s̈ = u_i and ṡ² = x_i + 2 (s − s_i) u_i; its
    q̇ = q'(s) ṡ, q̈ = q'(s) s̈ + q''(s) ṡ², and τ from the symbolic RNEA where effort is limited.
    """
    n = len(s) - 1
    f = (np.arange(1, CHECK_POINTS + 1) / (CHECK_POINTS + 1))[None, :]
    ds = np.diff(s)[:, None]
    points = (s[:-1, None] + f * ds).ravel()
    xs = np.maximum((x[:-1, None] + 2 * f * ds * u[:-1, None]).ravel(), 0.0)
    us = np.repeat(u[:-1], CHECK_POINTS)
    qs, qss = spline(points, 1), spline(points, 2)
    qd, qdd = qs * np.sqrt(xs)[:, None], qs * us[:, None] + qss * xs[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.maximum(np.abs(qd) / limits.velocity, np.abs(qdd) / limits.acceleration)
        if np.isfinite(limits.effort).any():
            tau = robot.batch("rnea", spline(points), qd, qdd)
            ratio = np.maximum(ratio, np.abs(tau) / limits.effort)
    ratio = np.nan_to_num(ratio, nan=0.0, posinf=np.inf)
    return (ratio.max(axis=1) > 1 + CHECK_TOLERANCE).reshape(n, CHECK_POINTS).any(axis=1)


def path_spline(waypoints: np.ndarray):
    """The not-a-knot cubic spline (scipy's ``CubicSpline``) through waypoints at s_i = i/(M−1)."""
    try:
        from scipy.interpolate import CubicSpline
    except ImportError:
        raise MissingDependency("scipy", "trajectory", "trajectory.retime") from None
    s = np.linspace(0.0, 1.0, len(waypoints))
    return CubicSpline(s, waypoints, bc_type="not-a-knot")


def path_constraints(robot: Robot, q: np.ndarray, qs: np.ndarray, qss: np.ndarray,
                     limits: TrajectoryLimits) -> tuple[np.ndarray, ...]:
    """Rows alpha u + beta x <= gamma (each (n+1, m)) and xmax (n+1,) at every grid point.

    Args:
        robot: the robot (its symbolic RNEA gives the torque rows).
        q: (n+1, nq) the path at the grid points.
        qs: (n+1, nq) q'(s).
        qss: (n+1, nq) q''(s).
        limits: velocity, acceleration and effort limits (inf: no row).
    """
    with np.errstate(divide="ignore"):
        ratio = np.where(np.abs(qs) > 0, limits.velocity / np.abs(qs), np.inf)
    xmax = np.min(ratio, axis=1) ** 2
    alpha = [qs, -qs]
    beta = [qss, -qss]
    gamma = [np.broadcast_to(limits.acceleration, qs.shape)] * 2
    if np.isfinite(limits.effort).any():
        n = len(q)
        zero = np.zeros_like(q)
        tau = robot.batch("rnea", np.vstack([q, q, q]), np.vstack([zero, zero, qs]),
                          np.vstack([zero, qs, qss]))
        c, a, b = tau[:n], tau[n:2 * n] - tau[:n], tau[2 * n:] - tau[:n]
        alpha += [a, -a]
        beta += [b, -b]
        gamma += [limits.effort - c, limits.effort + c]   # inf where there is no limit
    alpha, beta, gamma = (np.ascontiguousarray(np.hstack(v), dtype=float)
                          for v in (alpha, beta, gamma))
    return alpha, beta, gamma, xmax


def interpolated_rows(ds: np.ndarray, alpha: np.ndarray, beta: np.ndarray,
                      gamma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each segment's rows with the next point's too (toppra's interpolation scheme).

    A segment's state (u_i, x_i) reaches x_{i+1} = x_i + 2 Δs_i u_i at its end, so the next
    point's rows are imposed on it as (alpha_{i+1} + 2 Δs_i beta_{i+1}) u + beta_{i+1} x <=
    gamma_{i+1}: the limits hold at both ends of every segment, with the segment's own s̈.

    Args:
        ds: (n,) segment lengths.
        alpha: (n+1, m) the points' coefficients of u (`path_constraints`).
        beta: (n+1, m) their coefficients of x.
        gamma: (n+1, m) their right-hand sides (inf: no row).

    Returns:
        (alpha, beta, gamma), each (n+1, 2m) (the last point's extra rows free: inf).
    """
    extra_a, extra_b = np.zeros_like(alpha), np.zeros_like(beta)
    extra_c = np.full_like(gamma, np.inf)
    extra_a[:-1] = alpha[1:] + 2 * ds[:, None] * beta[1:]
    extra_b[:-1] = beta[1:]
    extra_c[:-1] = gamma[1:]
    return np.hstack([alpha, extra_a]), np.hstack([beta, extra_b]), np.hstack([gamma, extra_c])


def with_end_rows(ds: np.ndarray, alpha: np.ndarray, beta: np.ndarray,
                  gamma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows with the last grid point's rows added to the last segment's.

    The passes impose a point's rows on (u_i, x_i) of the segment that starts there; the last
    point starts none, so its rows are imposed on the last segment through x_n = x + 2 Δs u:
    (alpha_n + 2 Δs beta_n) u + beta_n x <= gamma_n (so that arriving at rest is in the limits).
    """
    n = len(ds)
    extra_a, extra_b = np.zeros_like(alpha), np.zeros_like(beta)
    extra_c = np.full_like(gamma, np.inf)
    extra_a[n - 1] = alpha[n] + 2 * ds[n - 1] * beta[n]
    extra_b[n - 1] = beta[n]
    extra_c[n - 1] = gamma[n]
    return np.hstack([alpha, extra_a]), np.hstack([beta, extra_b]), np.hstack([gamma, extra_c])


@functools.cache
def _compiled_passes():
    """The compiled passes (built once per process, cached on disk)."""
    lib = ctypes.CDLL(str(cached_library([], "optarm_topp", source=TOPP_SOURCE.read_text())))
    f = lib.optarm_topp
    f.restype = ctypes.c_int
    f.argtypes = [ctypes.c_int, ctypes.c_int] + [ctypes.c_void_p] * 10
    return f


def topp_passes(ds: np.ndarray, alpha: np.ndarray, beta: np.ndarray, gamma: np.ndarray,
                xmax: np.ndarray, native: bool | None = None) -> tuple[np.ndarray, ...] | int:
    """The backward and forward passes: (x, u, lo, hi), or the index of an empty set.

    Args:
        ds: (n,) segment lengths.
        alpha: (n+1, m) coefficients of u in the rows.
        beta: (n+1, m) coefficients of x.
        gamma: (n+1, m) right-hand sides (inf: no row).
        xmax: (n+1,) upper bounds of x (velocity limits).
        native: use the compiled passes (default: when compiling is enabled).
    """
    n, m = len(ds), alpha.shape[1]
    if native is None:
        native = jit_enabled()
    if not native:
        return _passes_python(ds, alpha, beta, gamma, xmax)
    lo, hi, x, u = (np.zeros(n + 1) for _ in range(4))
    where = ctypes.c_int(-1)
    arrays = [np.ascontiguousarray(a, dtype=float) for a in (ds, alpha, beta, gamma, xmax)]
    status = _compiled_passes()(n, m, *(a.ctypes.data for a in arrays),
                            *(a.ctypes.data for a in (lo, hi, x, u)), ctypes.addressof(where))
    if status != 0:
        return where.value
    return x, u, lo, hi


def _interval(a, b, c, xmax, ds, next_lo, next_hi):
    a = np.r_[a, 2 * ds, -2 * ds]
    b = np.r_[b, 1.0, -1.0]
    c = np.r_[c, next_hi, -next_lo]
    keep = np.isfinite(c)
    a, b, c = a[keep], b[keep], c[keep]
    only_x = a == 0
    up, down = a > 0, a < 0
    e = (-a[down][None, :] * b[up][:, None] + a[up][:, None] * b[down][None, :]).ravel()
    f = (-a[down][None, :] * c[up][:, None] + a[up][:, None] * c[down][None, :]).ravel()
    e, f = np.r_[e, b[only_x]], np.r_[f, c[only_x]]
    if ((e == 0) & (f < -1e-12)).any():
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        hi = min(xmax, np.min(f[e > 0] / e[e > 0], initial=np.inf))
        lo = max(0.0, np.max(f[e < 0] / e[e < 0], initial=0.0))
    if lo > hi:
        if lo - hi > 1e-12 * (1 + hi):
            return None
        lo = hi
    return lo, hi


def _passes_python(ds, alpha, beta, gamma, xmax):
    n = len(ds)
    lo, hi, x, u = (np.zeros(n + 1) for _ in range(4))
    for i in range(n - 1, -1, -1):
        interval = _interval(alpha[i], beta[i], gamma[i], xmax[i], ds[i], lo[i + 1], hi[i + 1])
        if interval is None:
            return i
        lo[i], hi[i] = interval
    if lo[0] > 0:
        return 0
    for i in range(n):
        a, b, c = alpha[i], beta[i], gamma[i]
        rows = np.isfinite(c) & (a != 0)
        bound = (c[rows] - b[rows] * x[i]) / a[rows]
        up = min((hi[i + 1] - x[i]) / (2 * ds[i]), np.min(bound[a[rows] > 0], initial=np.inf))
        down = max((lo[i + 1] - x[i]) / (2 * ds[i]), np.max(bound[a[rows] < 0], initial=-np.inf))
        u[i] = max(up, down)
        x[i + 1] = min(max(x[i] + 2 * ds[i] * u[i], lo[i + 1]), hi[i + 1])
    u[n] = u[n - 1]
    return x, u, lo, hi


@dataclass
class TimedPath:
    """A path timed by TOPP-RA: s(t) piecewise quadratic on the grid, q(s) the spline.

    Attributes:
        status: "converged" or "infeasible" (some grid point cannot be passed within the
            limits; `infeasible_at` is its index); converged: status == "converged".
        duration: [s] (nan when infeasible); solve_time: wall time of the passes [s].
        s: (n+1,) grid; t: (n+1,) times at the grid points [s]; sd: ṡ; sdd: s̈ (the segment's).
        q, qd, qdd, tau: (n+1, nq) at the grid points (torques from the symbolic RNEA).
        limits: the limits it was timed with.
    """

    status: str
    duration: float
    solve_time: float
    s: np.ndarray
    t: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    limits: TrajectoryLimits
    infeasible_at: int | None = None
    spline: object = field(default=None, repr=False)

    @property
    def converged(self) -> bool:
        """Whether the path could be timed within the limits."""
        return self.status == Status.CONVERGED

    def sample(self, times: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ (len(times), nq) at `times` (clamped to [0, duration])."""
        if not self.converged:
            raise InputError(f"This path could not be timed ({self.status}); nothing to sample.")
        t = np.clip(np.atleast_1d(as_array("times", times, "TimedPath.sample")), 0, self.duration)
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        dt = t - self.t[k]
        sdd = self.sdd[k]
        sd = self.sd[k] + sdd * dt
        s = np.clip(self.s[k] + self.sd[k] * dt + sdd * dt**2 / 2, 0.0, 1.0)
        qs, qss = self.spline(s, 1), self.spline(s, 2)
        return (self.spline(s), qs * sd[:, None],
                qs * sdd[:, None] + qss * (sd**2)[:, None])


def retime(robot: Robot, waypoints: ArrayLike, velocity_limit: ArrayLike | None = None,
           acceleration_limit: ArrayLike | None = None, effort_limit: ArrayLike | None = None,
           grid: int = 200, discretization: str = "interpolation") -> TimedPath:
    """Time the spline through `waypoints` in minimum time within the limits (TOPP-RA).

    Args:
        robot: the robot.
        waypoints: (M, nq) joint waypoints, M ≥ 2, passed at s = linspace(0, 1, M) by a
            not-a-knot cubic spline; the motion starts and ends at rest.
        velocity_limit: scalar or (nq,) [rad/s]; None: the URDF's; inf allowed.
        acceleration_limit: scalar or (nq,) [rad/s²]; None: unlimited.
        effort_limit: scalar or (nq,) [N·m]; None: unlimited (inf); give ``robot.effort_limit``
            for the URDF's.
        grid: n, the number of segments (n + 1 grid points), 2 ≤ n ≤ 100 000: the first
            grid; "interpolation" refines it where a limit is exceeded between its points.
        discretization: "interpolation" (default: the limits at both ends of every segment,
            as toppra's `Interpolation`, then a check of the represented motion at
            `CHECK_POINTS` points inside each segment and a finer grid in the segments that
            exceed a limit by more than `CHECK_TOLERANCE`, up to `REFINEMENTS` times) or
            "collocation" (the limits at the grid points only, toppra's `Collocation`).

    Returns:
        A `TimedPath`; when the path cannot be timed, status "infeasible" and a `SolveWarning`.

    Raises:
        InputError: bad waypoints or limits (named); all limits infinite (no finite time).
    """
    where = "trajectory.retime"
    robot = as_robot(robot, where)
    wp = as_array("waypoints", waypoints, where)
    if wp.ndim != 2 or wp.shape[1] != robot.nq or len(wp) < 2:
        raise InputError(f"The 'waypoints' of {where} must have shape (M, {robot.nq}) with "
                         f"M >= 2. Got shape {wp.shape}.")
    if np.ptp(wp, axis=0).max() == 0:
        raise InputError(f"The 'waypoints' of {where} do not move: there is no path to time.")
    grid = as_int("grid", grid, where, 2)   # (one segment from rest to rest cannot move)
    if grid > _MAX_GRID:
        raise InputError(f"The 'grid' of {where} must be <= {_MAX_GRID}. Got {grid}.")
    limits = trajectory_limits(robot, where, velocity_limit, acceleration_limit, None,
                               np.inf if effort_limit is None else effort_limit)
    if not (np.isfinite(limits.velocity).any() or np.isfinite(limits.acceleration).any()
            or np.isfinite(limits.effort).any()):
        raise InputError(f"{where} needs a finite velocity, acceleration or effort limit.")
    if discretization not in ("interpolation", "collocation"):
        raise InputError(f"The 'discretization' of {where} must be 'interpolation' or "
                         f"'collocation'. Got {discretization!r}.")
    spline = path_spline(wp)
    s = np.linspace(0.0, 1.0, grid + 1)
    start = time.perf_counter()
    for refinement in range(REFINEMENTS + 1):
        q, qs, qss = spline(s), spline(s, 1), spline(s, 2)
        alpha, beta, gamma, xmax = path_constraints(robot, q, qs, qss, limits)
        rows = (interpolated_rows if discretization == "interpolation" else with_end_rows)(
            np.diff(s), alpha, beta, gamma)
        passes = topp_passes(np.diff(s), *rows, xmax)
        if isinstance(passes, int) or discretization == "collocation":
            break
        over = _segments_over(robot, spline, s, passes[0], passes[1], limits)
        if refinement == REFINEMENTS or not over.any() or len(s) + over.sum() > _MAX_GRID + 1:
            break
        s = np.sort(np.r_[s, 0.5 * (s[:-1] + s[1:])[over]])   # (their midpoints added)
    grid = len(s) - 1
    if isinstance(passes, int):
        nan = np.full(grid + 1, np.nan)
        warnings.warn(f"{where}: the path cannot be timed within the limits (grid point "
                      f"{passes} of {grid}).", SolveWarning, stacklevel=2)
        return TimedPath(Status.INFEASIBLE, float("nan"), time.perf_counter() - start, s, nan, nan,
                         nan, q, nan[:, None] * qs, nan[:, None] * qs, nan[:, None] * qs,
                         limits, passes, spline)
    x, u, _, _ = passes
    sd = np.sqrt(np.maximum(x, 0.0))
    t = np.concatenate([[0.0], np.cumsum(2 * np.diff(s) / (sd[:-1] + sd[1:]))])
    solve_time = time.perf_counter() - start
    qd, qdd = qs * sd[:, None], qs * u[:, None] + qss * x[:, None]
    return TimedPath(Status.CONVERGED, float(t[-1]), solve_time, s, t, sd, u, q, qd, qdd,
                     robot.batch("rnea", q, qd, qdd), limits, None, spline)
