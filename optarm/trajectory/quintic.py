"""Quintic (fifth-order) joint polynomials: the lab's section 2.5.

q(t) = a0 + a1 t + a2 t² + a3 t³ + a4 t⁴ + a5 t⁵, with the six coefficients from the boundary
conditions on position, velocity and acceleration at t = 0 and t = duration (the seed's 6×6
linear system). Scalars or per-joint vectors.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_array, as_float, sample_count
from optarm.errors import InputError

__all__ = ["quintic_coefficients", "Quintic", "minimum_quintic_duration",
           "REST_TO_REST_PEAKS"]

REST_TO_REST_PEAKS = (1.875, 10.0 / np.sqrt(3.0), 60.0)
"""Peak ``|q̇|``, ``|q̈|``, ``|q⃛|`` of a rest-to-rest quintic over a move h in time T:
c·h/T, c·h/T², c·h/T³."""


def _boundary_matrix(T: float) -> np.ndarray:
    return np.array([
        [1, 0, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0],
        [0, 0, 2, 0, 0, 0],
        [1, T, T**2, T**3, T**4, T**5],
        [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
        [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3],
    ], dtype=float)


def _broadcast(where: str, **values: ArrayLike) -> tuple[np.ndarray, ...]:
    arrays = {k: as_array(k, v, where) for k, v in values.items()}
    try:
        out = np.broadcast_arrays(*arrays.values())
    except ValueError:
        shapes = ", ".join(f"{k} {a.shape}" for k, a in arrays.items())
        raise InputError(f"The boundary conditions of {where} must be scalars or vectors of "
                         f"one length. Got {shapes}.") from None
    if out[0].ndim > 1:
        raise InputError(f"The boundary conditions of {where} must be scalars or 1-D vectors.")
    return tuple(np.array(a, dtype=float) for a in out)


MIN_DURATION, MAX_DURATION = 1e-4, 1e5
"""The durations a quintic takes [s]: within them its coefficients are exact to ~1e-14."""


def quintic_coefficients(duration: float, start: ArrayLike, end: ArrayLike,
                         start_vel: ArrayLike = 0.0, end_vel: ArrayLike = 0.0,
                         start_acc: ArrayLike = 0.0, end_acc: ArrayLike = 0.0) -> np.ndarray:
    """Coefficients a0..a5 of the quintic meeting the boundary conditions.

    Args:
        duration: T > 0 [s].
        start: position at t = 0, scalar or (n,) [rad, m].
        end: position at t = T, scalar or (n,).
        start_vel: velocity at t = 0 (default 0).
        end_vel: velocity at t = T (default 0).
        start_acc: acceleration at t = 0 (default 0).
        end_acc: acceleration at t = T (default 0).

    Returns:
        (6,) for scalar conditions, else (6, n): row k holds a_k.
    """
    where = "trajectory.quintic_coefficients"
    T = as_float("duration", duration, where, minimum=0.0, strict=True)
    if not MIN_DURATION <= T <= MAX_DURATION:
        raise InputError(f"The 'duration' of a quintic must be in [{MIN_DURATION:g}, "
                         f"{MAX_DURATION:g}] s (its boundary matrix holds T⁵). Got {T:g}.")
    q0, qf, v0, vf, a0, af = _broadcast(where, start=start, end=end, start_vel=start_vel,
                                        end_vel=end_vel, start_acc=start_acc, end_acc=end_acc)
    rhs = np.stack([q0, v0, a0, qf, vf, af])
    return np.linalg.solve(_boundary_matrix(T), rhs.reshape(6, -1)).reshape(rhs.shape)


class Quintic:
    """A quintic trajectory per joint, from start to end in `duration` seconds.

    Outside [0, duration] the trajectory is evaluated at the nearest end (clamped).

    Args:
        start, end: (n,) or scalar positions.
        duration: T > 0 [s].
        start_vel, end_vel, start_acc, end_acc: boundary velocities and accelerations.

    Attributes:
        coefficients: (6, n) a0..a5 per joint.
        duration: T [s].
    """

    def __init__(self, start: ArrayLike, end: ArrayLike, duration: float,
                 start_vel: ArrayLike = 0.0, end_vel: ArrayLike = 0.0,
                 start_acc: ArrayLike = 0.0, end_acc: ArrayLike = 0.0):
        coefficients = quintic_coefficients(duration, start, end, start_vel, end_vel,
                                            start_acc, end_acc)
        self.coefficients = coefficients.reshape(6, -1)
        self.duration = float(duration)
        self.dofs = self.coefficients.shape[1]

    def _powers(self, t: np.ndarray) -> np.ndarray:
        t = np.clip(t, 0.0, self.duration)
        return t[..., None] ** np.arange(6)

    def at_time(self, t: float | ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at time(s) t [s].

        Returns:
            (q, qd, qdd), each (n,) for a scalar t or (len(t), n).
        """
        t = as_array("t", t, "Quintic.at_time")
        a = self.coefficients
        P = self._powers(t)
        q = P @ a
        qd = P[..., :5] @ (a[1:] * np.arange(1, 6)[:, None])
        qdd = P[..., :4] @ (a[2:] * np.array([2, 6, 12, 20])[:, None])
        return q, qd, qdd

    def jerk(self, t: float | ArrayLike) -> np.ndarray:
        """Jerk q⃛ at time(s) t [rad/s³]."""
        P = self._powers(as_array("t", t, "Quintic.jerk"))
        return P[..., :3] @ (self.coefficients[3:] * np.array([6, 24, 60])[:, None])

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, q, qd, qdd) at t = 0, dt, ..., duration (the last sample exactly at the end)."""
        dt = as_float("dt", dt, "Quintic.sample", minimum=0.0, strict=True)
        steps = sample_count(self.duration, dt, "Quintic.sample")
        t = np.linspace(0.0, self.duration, steps + 1)
        return (t, *self.at_time(t))

    @property
    def start_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at t = 0."""
        return self.at_time(0.0)

    @property
    def end_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at t = duration."""
        return self.at_time(self.duration)

    def peaks(self, samples: int = 2001) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-joint peak ``|q̇|``, ``|q̈|``, ``|q⃛|`` over the trajectory.

        Found exactly: the extrema of a polynomial are at its ends or at the real roots of its
        derivative, which are evaluated too (`samples` only adds a dense check).
        """
        t = np.linspace(0.0, self.duration, samples)
        out = []
        for order in (1, 2, 3):
            derivative = [np.polynomial.Polynomial(self.coefficients[:, j]).deriv(order)
                          for j in range(self.dofs)]
            peak = np.empty(self.dofs)
            for j, p in enumerate(derivative):
                roots = p.deriv().roots() if p.degree() > 0 else np.array([])
                candidates = [r.real for r in roots if abs(r.imag) < 1e-12
                              and 0 <= r.real <= self.duration]
                values = np.abs(p(np.concatenate([t, candidates])))
                peak[j] = values.max()
            out.append(peak)
        return tuple(out)


def minimum_quintic_duration(start: ArrayLike, end: ArrayLike, max_velocity: ArrayLike,
                             max_acceleration: ArrayLike, max_jerk: ArrayLike) -> float:
    """The shortest rest-to-rest quintic from start to end within the limits [s].

    With ``h = |end − start|``, the peaks are 1.875 h/T, 5.7735 h/T² and 60 h/T³, so
    T = max over joints of max(1.875 h/v, sqrt(5.7735 h/a), cbrt(60 h/j)).

    Args:
        start: (n,) or scalar start positions.
        end: (n,) or scalar end positions.
        max_velocity: (n,) or scalar velocity limits (> 0).
        max_acceleration: (n,) or scalar acceleration limits (> 0).
        max_jerk: (n,) or scalar jerk limits (> 0).

    Returns:
        The duration T [s] (0 when start equals end).

    Raises:
        InputError: arguments that do not broadcast to one 1-D shape, or a limit <= 0.
    """
    where = "trajectory.minimum_quintic_duration"
    q0, qf, v, a, j = _broadcast(where, start=start, end=end, max_velocity=max_velocity,
                                 max_acceleration=max_acceleration, max_jerk=max_jerk)
    if (v <= 0).any() or (a <= 0).any() or (j <= 0).any():
        raise InputError(f"The limits of {where} must be > 0.")
    h = np.abs(qf - q0)
    cv, ca, cj = REST_TO_REST_PEAKS
    T = np.maximum.reduce([cv * h / v, np.sqrt(ca * h / a), np.cbrt(cj * h / j)])
    return float(np.max(T))
