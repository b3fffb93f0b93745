"""Where each number of the trajectory NLP sits: the decision vector and the parameters.

`KnotLayout` places the states and controls of every knot in the decision vector w;
`Parameters` places the cost weights, a fixed duration's interval, the obstacles and the goal
task's target in the parameter vector p. Both are records of sizes, built by keyword, so no
size is recovered by subtraction and no weight is read by position.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["KnotLayout", "Parameters", "COSTS", "MODELS"]

MODELS = ("acceleration", "jerk")
COSTS = ("time", "effort", "acceleration", "jerk")


@dataclass(frozen=True)
class KnotLayout:
    """Where each quantity sits in the decision vector w = (z_0, ..., z_{N-1}, x_N), z = (x, u)."""

    nq: int
    knots: int
    model: str
    free_time: bool = True

    @property
    def nx(self) -> int:
        """State size: q, q̇ (and q̈ with the jerk model), and h when the time is free."""
        return (3 if self.model == "jerk" else 2) * self.nq + (1 if self.free_time else 0)

    @property
    def nz(self) -> int:
        """State and control of one interval."""
        return self.nx + self.nq

    @property
    def intervals(self) -> int:
        """N = knots − 1."""
        return self.knots - 1

    @property
    def size(self) -> int:
        """Length of w."""
        return self.intervals * self.nz + self.nx

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(X (knots, nx), U (N, nq)) from w."""
        n, nx, nz = self.intervals, self.nx, self.nz
        body = np.asarray(w[:n * nz]).reshape(n, nz)
        X = np.vstack([body[:, :nx], np.asarray(w[n * nz:]).reshape(1, nx)])
        return X, body[:, nx:]

    def join(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The decision vector from X (knots, nx) and U (N, nq)."""
        return np.concatenate([np.hstack([X[:-1], U]).ravel(), X[-1]])


@dataclass(frozen=True)
class Parameters:
    """The NLP's parameter vector p = [weights; h; obstacles; target], each part named.

    Every interval's stage takes ``p[:stage]`` (weights, h, obstacles), the last knot
    ``p[end_from:]`` (obstacles, target).

    Attributes:
        step: 1 when the duration is fixed (h a parameter), 0 when it is free (h a state).
        obstacles: the collision model's obstacle parameters (0: no collision model).
        target: the goal task's parameters (0: a joint goal, held by bounds).
        weights: the cost weights, one per `COSTS`.
    """

    step: int
    obstacles: int
    target: int
    weights: int = len(COSTS)

    @property
    def end_from(self) -> int:
        """Where the last knot's parameters start."""
        return self.weights + self.step

    @property
    def stage(self) -> int:
        """How many parameters (the first ones) each interval's stage takes."""
        return self.end_from + self.obstacles

    def symbols(self, sym=ca.MX.sym) -> dict[str, ca.MX]:
        """One symbol per part, by name."""
        return {name: sym(name, getattr(self, name))
                for name in ("weights", "step", "obstacles", "target")}

    def vector(self, *, weights: np.ndarray, step: np.ndarray, obstacles: np.ndarray,
               target: np.ndarray) -> np.ndarray:
        """The vector p from its parts (each of its size)."""
        parts = {"weights": weights, "step": step, "obstacles": obstacles, "target": target}
        for name, value in parts.items():
            assert np.size(value) == getattr(self, name), (name, np.size(value))
        return np.concatenate([np.ravel(v) for v in parts.values()]).astype(float)
