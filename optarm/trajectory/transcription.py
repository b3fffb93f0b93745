"""The NLP of `trajectory.optimize`: direct multiple shooting on the symbolic model.

N = knots − 1 intervals of one length h (a state, so that the duration N·h can be free). The
control is piecewise constant, so the represented motion is an exact polynomial between knots:

- model "acceleration": state (q, q̇, h), control q̈ (a quadratic q per interval);
- model "jerk": state (q, q̇, q̈, h), control the jerk (a cubic q, continuous q̈).

The shooting constraints x_{k+1} = F(x_k, u_k) are that polynomial's exact values. Limits hold
*between* knots, not only at them: a polynomial on an interval lies in the convex hull of its
Bernstein (Bézier) coefficients, so position is bounded through its Bézier points (the
interval's ends and q + h q̇/2; or q + h q̇/3 and q + 2h q̇/3 + h² q̈/6), velocity likewise
(linear, or quadratic with the middle point q̇ + h q̈/2), acceleration (constant, or linear) at
the ends, jerk as the control. Torques RNEA(q, q̇, q̈) from the symbolic RNEA are bounded at
every knot: with the acceleration model at both ends of every interval (q̈ jumps at knots);
holding the end at rest (gravity) is a torque row of the last knot.

The cost is Σ weights · (time N·h, effort ∫‖τ‖², acceleration ∫‖q̈‖², jerk ∫‖q⃛‖²) with the
weights and the goal as NLP parameters, so one NLP per robot, knot count, model, torque rows
and goal kind serves every start, goal, limit set and cost. The stage function and its first
and second derivatives are generated as C once (one interval's code, mapped over the
intervals) and cached on disk; the solvers call them through CasADi's external functions, and
get the NLP's Jacobian and Hessian assembled from them block by block
(`optarm.trajectory.derivatives`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.compile import c_name, cached_library, jit_enabled
from optarm.robot import built_once
from optarm.symbolic import GRAVITY
from optarm.trajectory.derivatives import assembled

if TYPE_CHECKING:
    from optarm.ik.problem import Lowered
    from optarm.robot import Robot

__all__ = ["Layout", "Transcription", "transcription", "COSTS", "MODELS", "STAGE_FLAGS"]

MODELS = ("acceleration", "jerk")
COSTS = ("time", "effort", "acceleration", "jerk")
STAGE_FLAGS = ("-O1", "-fPIC", "-shared")
"""Compiler flags of the stage derivatives (large code: -O1 compiles ~3x faster than -O3)."""


@dataclass(frozen=True)
class Layout:
    """Where each quantity sits in the decision vector w = (z_0, ..., z_{N-1}, x_N), z = (x, u)."""

    nq: int
    knots: int
    model: str

    @property
    def nx(self) -> int:
        """State size: q, q̇ (and q̈ with the jerk model), h."""
        return (3 if self.model == "jerk" else 2) * self.nq + 1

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


def _stage(robot: Robot, layout: Layout, torque: bool,
           distances: ca.Function | None) -> ca.Function:
    """One interval: (z, [weights; obstacles]) -> ([x⁺; path rows; distances at q], cost)."""
    nq, nx = layout.nq, layout.nx
    z, wts = ca.SX.sym("z", layout.nz), ca.SX.sym("weights", len(COSTS))
    obstacles = ca.SX.sym("obstacles", 0 if distances is None else distances.size1_in(1))
    q, qd, h, u = z[:nq], z[nq:2 * nq], z[nx - 1], z[nx:]
    rnea = robot.functions["rnea"]
    zero = np.zeros(6)
    if layout.model == "acceleration":
        qn, qdn = q + h * qd + h**2 / 2 * u, qd + h * u
        nxt = ca.vertcat(qn, qdn, h)
        rows = [q + h * qd / 2]
        taus = [rnea(q, qd, u, GRAVITY, zero), rnea(qn, qdn, u, GRAVITY, zero)] if torque else []
        effort = sum(ca.sumsqr(t) for t in taus) / 2
        acc, jerk = ca.sumsqr(u), 0
    else:
        qdd = z[2 * nq:3 * nq]
        nxt = ca.vertcat(q + h * qd + h**2 / 2 * qdd + h**3 / 6 * u,
                         qd + h * qdd + h**2 / 2 * u, qdd + h * u, h)
        rows = [q + h * qd / 3, q + 2 * h * qd / 3 + h**2 * qdd / 6, qd + h * qdd / 2]
        taus = [rnea(q, qd, qdd, GRAVITY, zero)] if torque else []
        effort = sum(ca.sumsqr(t) for t in taus)
        acc = ca.sumsqr(qdd) + h * ca.dot(qdd, u) + h**2 * ca.sumsqr(u) / 3
        jerk = ca.sumsqr(u)
    clear = [] if distances is None else [distances(q, obstacles)]
    cost = h * (wts[0] + wts[1] * effort + wts[2] * acc + wts[3] * jerk)
    name = f"trajopt_{c_name(robot.name)}_{layout.model}{'_tau' if torque else ''}" + (
        "" if distances is None else f"_{distances.name()}")
    return ca.Function(name, [z, ca.vertcat(wts, obstacles)],
                       [ca.vertcat(nxt, *rows, *taus, *clear), cost],
                       ["z", "parameters"], ["c", "cost"], {"cse": True})


def _terminal(robot: Robot, layout: Layout, torque: bool, goal: Lowered | None,
              distances: ca.Function | None) -> ca.Function:
    """The last knot: (x_N, [obstacles; target]) -> [goal error; holding torque; distances]."""
    x = ca.SX.sym("x", layout.nx)
    obstacles = ca.SX.sym("obstacles", 0 if distances is None else distances.size1_in(1))
    q = x[:layout.nq]
    rows, target = [], ca.SX.sym("target", 0)
    if goal is not None:   # the goal task's error rows vanish at the last knot
        target = ca.SX.sym("target", goal.layout.size)
        rows.append(goal.rows_function("goal")(q, target))
    if torque:
        rows.append(robot.functions["rnea"](q, np.zeros(layout.nq), np.zeros(layout.nq),
                                            GRAVITY, np.zeros(6)))
    if distances is not None:
        rows.append(distances(q, obstacles))
    suffix = "" if goal is None else "_" + goal.digest[:12]
    name = f"trajopt_{c_name(robot.name)}_{layout.model}{'_tau' if torque else ''}_end{suffix}" + (
        "" if distances is None else f"_{distances.name()}")
    return ca.Function(name, [x, ca.vertcat(obstacles, target)],
                       [ca.vertcat(*rows) if rows else ca.SX(0, 1)],
                       ["x", "parameters"], ["c"], {"cse": True})


def _compiled(function: ca.Function) -> ca.Function:
    """`function` with its first and second derivatives compiled (cached on disk)."""
    if not jit_enabled():
        return function
    adjoint = function.reverse(1)
    library = cached_library([function, function.jacobian(), adjoint, adjoint.jacobian()],
                             function.name(), flags=STAGE_FLAGS)
    return ca.external(function.name(), str(library))


@dataclass
class Transcription:
    """The NLP of one robot, knot count, model, torque rows and goal kind, with its solvers.

    Attributes:
        layout: the decision vector's layout.
        torque: whether torque rows (and the effort cost) are present.
        clearance_rows: distance rows per knot (the collision model's pairs; 0 without).
        goal: the goal task's lowered problem (None: a joint goal, held by bounds).
        path_rows: rows of the path constraints per interval (hull points, then torques).
        end_rows: rows of the last knot's constraints (goal error, then torque at rest).
        nlp: the CasADi NLP {x, p, f, g}; equality: which rows of g are equalities.
    """

    layout: Layout
    torque: bool
    clearance_rows: int
    goal: Lowered | None
    path_rows: int
    end_rows: int
    nlp: dict
    equality: list[bool]
    expand: bool
    stage: ca.Function
    end: ca.Function
    solvers: dict[tuple, ca.Function] = field(default_factory=dict)

    def solver(self, name: str, options: tuple[tuple[str, object], ...]) -> ca.Function:
        """The nlpsol of `name` ("fatrop" or "ipopt") with its own options, built once."""
        key = (name, options)
        if key not in self.solvers:
            inner = dict(options)
            if name == "fatrop":
                opts = {"structure_detection": "auto", "equality": self.equality,
                        "fatrop": {"print_level": 0, **inner}}
            else:
                opts = {"ipopt": {"print_level": 0, "sb": "yes", **inner}}
            opts.update({"print_time": False, "expand": self.expand, "error_on_fail": False})
            if not self.expand:   # compiled stages: the block-structured derivatives
                opts["cache"] = assembled(name, self.nlp, self.stage, self.end,
                                          self.layout.intervals, self.layout.nx,
                                          self.stage.size1_in(1), len(COSTS))
            self.solvers[key] = ca.nlpsol(f"trajopt_{name}", name, self.nlp, opts)
        return self.solvers[key]


def _key(robot: Robot, knots: int, model: str, torque: bool, goal: Lowered | None,
         distances: ca.Function | None = None):
    return (knots, model, torque, None if goal is None else goal.digest,
            None if distances is None else id(distances))   # the cache keeps it alive


@built_once(key=_key)
def transcription(robot: Robot, knots: int, model: str, torque: bool,
                  goal: Lowered | None, distances: ca.Function | None = None) -> Transcription:
    """The robot's NLP for a knot count, model, torque rows, goal kind and collision model.

    `distances` is a `CollisionModel.function` (q, obstacles) -> d, whose rows are imposed at
    every knot; the NLP's parameters are then (weights, obstacles, target).
    """
    layout = Layout(robot.nq, knots, model)
    n, nx, nz = layout.intervals, layout.nx, layout.nz
    stage_sx = _stage(robot, layout, torque, distances)
    end_sx = _terminal(robot, layout, torque, goal, distances)
    stage, end = _compiled(stage_sx), _compiled(end_sx)
    Z = [ca.MX.sym(f"z{k}", nz) for k in range(n)]
    x_end = ca.MX.sym("x_end", nx)
    n_obstacles = 0 if distances is None else distances.size1_in(1)
    weights = ca.MX.sym("weights", len(COSTS))
    obstacles = ca.MX.sym("obstacles", n_obstacles)
    target = ca.MX.sym("target", end_sx.size1_in(1) - n_obstacles)
    C, L = stage.map(n)(ca.horzcat(*Z), ca.repmat(ca.vertcat(weights, obstacles), 1, n))
    path_rows = stage_sx.size1_out(0) - nx
    end_rows = end_sx.size1_out(0)
    g, equality = [], []
    for k in range(n):
        following = Z[k + 1][:nx] if k + 1 < n else x_end
        g += [following - C[:nx, k], C[nx:, k]]
        equality += [True] * nx + [False] * path_rows
    goal_rows = goal.rows.shape[0] if goal is not None else 0
    g.append(end(x_end, ca.vertcat(obstacles, target)))
    equality += [True] * goal_rows + [False] * (end_rows - goal_rows)
    nlp = {"x": ca.vertcat(*Z, x_end), "p": ca.vertcat(weights, obstacles, target),
           "f": ca.sum2(L), "g": ca.vertcat(*g)}
    clearance = 0 if distances is None else distances.size1_out(0)
    return Transcription(layout, torque, clearance, goal, path_rows, end_rows, nlp, equality,
                         expand=not jit_enabled(), stage=stage, end=end)
