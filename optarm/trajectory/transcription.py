"""The NLP of `trajectory.optimize`: direct multiple shooting on the symbolic model.

N = knots − 1 intervals of one length h: a parameter when the duration N·h is fixed, a state
when it is free (a fixed state would cost fatrop's Riccati recursion about twice its time).
The control is piecewise constant, so the represented motion is an exact polynomial between
knots:

- model "acceleration": state (q, q̇[, h]), control q̈ (a quadratic q per interval);
- model "jerk": state (q, q̇, q̈[, h]), control the jerk (a cubic q, continuous q̈).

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

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.collision.speed import speed_bounds
from optarm.compile import DerivedLibrary, c_name, cache_dir, jit_enabled
from optarm.compile.background import Build, mode, submit
from optarm.compile.store import slow_notice
from optarm.robot import built_once
from optarm.symbolic import GRAVITY
from optarm.trajectory.derivatives import (
    RECIPE,
    Composed,
    assembled,
    composed_stage,
    derivative_functions,
    derivative_names,
)
from optarm.trajectory.layout import COSTS, KnotLayout, Parameters
from optarm.trajectory.limits import TrajectoryLimits
from optarm.trajectory.rows import EQUALITIES, group_bounds

if TYPE_CHECKING:
    from optarm.collision import CollisionModel
    from optarm.ik.problem import Lowered
    from optarm.robot import Robot

__all__ = ["Transcription", "transcription", "STAGE_FLAGS"]

STAGE_FLAGS = ("-O1", "-fPIC", "-shared")
"""Compiler flags of the stage derivatives (large code: -O1 compiles ~3x faster than -O3)."""


def _stage(robot: Robot, layout: KnotLayout, torque: bool, collision: CollisionModel | None,
           effort_cost: bool = False) -> tuple[ca.Function, tuple[tuple[str, int], ...]]:
    """One interval: (z, [weights; h; obstacles]) -> ([x⁺; path rows; clearances], cost).

    The clearance rows hold between the knots: d(q_k) and d(q_{k+1}) less h/2 times the bound
    ρ·v̄ on how fast the distances can change (`optarm.collision.speed`), v̄_c ≥ |q̇_c(t)| over
    the interval (the root sum of squares of q̇'s Bézier points): every instant is within h/2
    of a knot.

    h is the last state when the time is free (no parameter then). The effort term of the cost
    is there only with `effort_cost` (its Hessian, second derivatives of the RNEA squared, is a
    third of a UR5 acceleration stage's Lagrangian Hessian, half of a jerk stage's: 44 000 and
    15 000 instructions with it, 28 000 and 7 300 without).

    Returns:
        The function and its row groups ((kind, rows), ...) in the order of its rows.
    """
    nq, nx = layout.nq, layout.nx
    z, wts = ca.SX.sym("z", layout.nz), ca.SX.sym("weights", len(COSTS))
    distances = None if collision is None else collision.function
    obstacles = ca.SX.sym("obstacles", 0 if distances is None else distances.size1_in(1))
    step = ca.SX.sym("h", 0 if layout.free_time else 1)
    q, qd, u = z[:nq], z[nq:2 * nq], z[nx:]
    h = z[nx - 1] if layout.free_time else step[0]
    held = [h] if layout.free_time else []
    rnea = robot.functions["rnea"]
    zero = np.zeros(6)
    if layout.model == "acceleration":
        qn, qdn = q + h * qd + h**2 / 2 * u, qd + h * u
        groups = [("dynamics", ca.vertcat(qn, qdn, *held)), ("position", q + h * qd / 2)]
        taus = [rnea(q, qd, u, GRAVITY, zero), rnea(qn, qdn, u, GRAVITY, zero)] if (
            torque or effort_cost) else []
        effort = sum(ca.sumsqr(t) for t in taus) / 2
        acc, jerk = ca.sumsqr(u), 0
        hull = [qd, qdn]
    else:
        qdd = z[2 * nq:3 * nq]
        qn, qdn = q + h * qd + h**2 / 2 * qdd + h**3 / 6 * u, qd + h * qdd + h**2 / 2 * u
        nxt = ca.vertcat(qn, qdn, qdd + h * u, *held)
        groups = [("dynamics", nxt),
                  ("position", ca.vertcat(q + h * qd / 3, q + 2 * h * qd / 3 + h**2 * qdd / 6)),
                  ("velocity", qd + h * qdd / 2)]
        taus = [rnea(q, qd, qdd, GRAVITY, zero)] if torque or effort_cost else []
        effort = sum(ca.sumsqr(t) for t in taus)
        acc = ca.sumsqr(qdd) + h * ca.dot(qdd, u) + h**2 * ca.sumsqr(u) / 3
        jerk = ca.sumsqr(u)
        hull = [qd, qd + h * qdd / 2, qdn]
    if torque:
        groups.append(("effort", ca.vertcat(*taus)))
    if not effort_cost:
        effort = 0
    held = []   # (the distances at q and q_{k+1}, as symbols: `Composed`)
    if distances is not None:
        fastest = ca.sqrt(sum(v**2 for v in hull) + 1e-6)   # >= |q̇_c| on the interval
        margin = h / 2 * (ca.DM(speed_bounds(collision)) @ fastest)
        held = [ca.SX.sym(f"d{j}", distances.size1_out(0)) for j in range(2)]
        groups.append(("clearance", ca.vertcat(held[0] - margin, held[1] - margin)))
    w = dict(zip(COSTS, ca.vertsplit(wts), strict=True))
    cost = h * (w["time"] + w["effort"] * effort + w["acceleration"] * acc + w["jerk"] * jerk)
    name = f"trajopt_{c_name(robot.name)}_{layout.model}{'_tau' if torque else ''}" + (
        "_effort" if effort_cost else "") + ("_free" if layout.free_time else "") + (
        "" if distances is None else f"_{distances.name()}")
    parameters = ca.vertcat(wts, step, obstacles)
    rows = ca.vertcat(*(rows for _, rows in groups))
    groups = tuple((kind, rows.size1()) for kind, rows in groups)
    if distances is None:
        return ca.Function(name, [z, parameters], [rows, cost], ["z", "parameters"],
                           ["c", "cost"], {"cse": True}), groups, None
    composed = composed_stage(name, collision, obstacles, [z, parameters], [q, qn], held,
                         [rows, cost])
    return composed.function(name, ("c", "cost")), groups, composed


def _terminal(robot: Robot, layout: KnotLayout, torque: bool, goal: Lowered | None,
              collision: CollisionModel | None) -> tuple[ca.Function,
                                                          tuple[tuple[str, int], ...]]:
    """The last knot: (x_N, [obstacles; target]) -> [goal error; holding torque; distances].

    Returns:
        The function and its row groups, as `_stage`'s.
    """
    distances = None if collision is None else collision.function
    x = ca.SX.sym("x", layout.nx)
    obstacles = ca.SX.sym("obstacles", 0 if distances is None else distances.size1_in(1))
    q = x[:layout.nq]
    groups, target = [], ca.SX.sym("target", 0)
    if goal is not None:   # the goal task's error rows vanish at the last knot
        target = ca.SX.sym("target", goal.layout.size)
        groups.append(("goal", goal.rows_function("goal")(q, target)))
    if torque:
        groups.append(("effort", robot.functions["rnea"](
            q, np.zeros(layout.nq), np.zeros(layout.nq), GRAVITY, np.zeros(6))))
    held = [] if distances is None else [ca.SX.sym("d", distances.size1_out(0))]
    if distances is not None:
        groups.append(("clearance", held[0]))
    suffix = "" if goal is None else "_" + goal.digest[:12]
    name = f"trajopt_{c_name(robot.name)}_{layout.model}{'_tau' if torque else ''}_end{suffix}" + (
        "_free" if layout.free_time else "") + ("" if distances is None else
                                                f"_{distances.name()}")
    rows = ca.vertcat(*(r for _, r in groups)) if groups else ca.SX(0, 1)
    parameters = ca.vertcat(obstacles, target)
    groups = tuple((kind, r.size1()) for kind, r in groups)
    if distances is None:
        return ca.Function(name, [x, parameters], [rows], ["x", "parameters"], ["c"],
                           {"cse": True}), groups, None
    composed = composed_stage(name, collision, obstacles, [x, parameters], [q], held, [rows])
    return composed.function(name, ("c",)), groups, composed


def _derivation(composed: Composed | None) -> tuple[str, Callable[[ca.Function], list]]:
    """(the recipe's name, the derivation) of a stage: through its distances when it has them."""
    return (RECIPE, derivative_functions) if composed is None else (composed.RECIPE,
                                                                     composed.derive)


def _compiled(functions: list[ca.Function], composed: list[Composed | None]):
    """(the `derivative_functions` of each, compiled, or None; the build under way, or None).

    Compiled forms are cached on disk, keyed by the stage functions alone (`DerivedLibrary`:
    a warm store loads them without building the derivatives). Under the default policy,
    libraries not in the store yet are built in the background while the solvers expand the
    functions in CasADi's virtual machine (a first solve in seconds, not the build's minute);
    "sync" builds them first; without a compiler there are none.
    """
    if not jit_enabled():
        return None, None
    libraries = [DerivedLibrary(function, *_derivation(c), derivative_names(function.name()),
                                STAGE_FLAGS) for function, c in zip(functions, composed,
                                                                    strict=True)]
    if mode() == "1" and not all(library.stored for library in libraries):
        for library in libraries:   # (CasADi's symbolic work stays in this thread)
            library.prepare()
        key = ("trajopt", str(cache_dir()), *(str(library.library) for library in libraries))
        return None, submit(key, functions[0].name(),
                            lambda: [library.load(derive=False) for library in libraries])
    return [library.load() for library in libraries], None


def _nlp(layout: KnotLayout, stage: ca.Function, end: ca.Function,
         parameters: Parameters) -> dict:
    """The NLP {x, p, f, g}: the stages mapped over the intervals, then the last knot."""
    n, nx, nz = layout.intervals, layout.nx, layout.nz
    Z = [ca.MX.sym(f"z{k}", nz) for k in range(n)]
    x_end = ca.MX.sym("x_end", nx)
    p = parameters.symbols()
    C, L = stage.map(n)(ca.horzcat(*Z), ca.repmat(ca.vertcat(p["weights"], p["step"],
                                                             p["obstacles"]), 1, n))
    # whole-matrix operations, not a slice of C per interval: each slice's adjoint is as big
    # as C, which made preparing the NLP quadratic in the knots (IPOPT's, UR5 jerk model with
    # torques: 0.86 s at 800 knots and 5.0 s at 2000 that way, 0.20 s and 0.48 s this way)
    following = ca.horzcat(*(z[:nx] for z in Z[1:]), x_end)
    rows = ca.vertcat(following - C[:nx, :], C[nx:, :])
    g = ca.vertcat(ca.vec(rows), end(x_end, ca.vertcat(p["obstacles"], p["target"])))
    return {"x": ca.vertcat(*Z, x_end), "p": ca.vertcat(*p.values()),
            "f": ca.sum2(L), "g": g}


@dataclass
class Transcription:
    """The NLP of one robot, knot count, model, torque rows and goal kind, with its solvers.

    Attributes:
        layout: the decision vector's layout; parameters: the parameter vector's.
        torque: whether torque rows are present.
        goal: the goal task's lowered problem (None: a joint goal, held by bounds).
        stage_groups, end_groups: ((kind, rows), ...) of each interval's rows (shooting
            continuity first) and of the last knot's, in their order (`rows.GROUPS`).
        nlp: the CasADi NLP {x, p, f, g}; equality: which rows of g are equalities.
    """

    layout: KnotLayout
    parameters: Parameters
    torque: bool
    goal: Lowered | None
    stage_groups: tuple[tuple[str, int], ...]
    end_groups: tuple[tuple[str, int], ...]
    nlp: dict
    equality: list[bool]
    expand: bool
    stage: ca.Function
    end: ca.Function
    compiled: list | None = None
    """The compiled `derivative_functions` of the stage and the end (None: the VM's)."""
    effort_cost: bool = False
    """Whether the cost has an effort term (without one it is quadratic in the stage)."""
    solvers: dict[tuple, ca.Function] = field(default_factory=dict)
    pending: Build | None = None
    """The background build of the compiled stage and end (None: none under way)."""
    label: str = ""
    composed: list = field(default_factory=lambda: [None, None])
    """The stage's and the end's `Composed` (their distances' chain rule), or None each."""
    interpreted: list | None = None
    """`derived` before the compiled stages are there (made once)."""

    def derived(self) -> list[list[ca.Function]]:
        """The `derivative_functions` of the stage and the end (compiled when they are)."""
        if self.compiled is not None:
            return self.compiled
        if self.interpreted is None:
            self.interpreted = [_derivation(c)[1](f) for f, c in zip(
                (self.stage, self.end), self.composed, strict=True)]
        return self.interpreted

    def upgrade(self) -> None:
        """Switch to the compiled stages once their background builds are done."""
        pending = self.pending
        if pending is None or not pending.done():
            return
        self.pending = None
        built = pending.result()
        if built is None:   # (a failed build warned; the VM stays)
            return
        stage, end = built[0][0], built[1][0]
        self.nlp = _nlp(self.layout, stage, end, self.parameters)
        self.stage, self.end, self.compiled, self.expand = stage, end, built, False
        self.solvers.clear()

    def solver(self, name: str, options: tuple[tuple[str, object], ...]) -> ca.Function:
        """The nlpsol of `name` ("fatrop" or "ipopt") with its own options, built once.

        While the compiled stages build in the background, the NLP is expanded in CasADi's
        virtual machine (a line on stderr when that takes over 2 s), and a stage with distances
        gets its derivatives from `Composed` there too; the next call after the build uses the
        compiled stages.
        """
        self.upgrade()
        key = (name, options)
        if key not in self.solvers:
            inner = dict(options)
            if name == "fatrop":
                opts = {"structure_detection": "auto", "equality": self.equality,
                        "fatrop": {"print_level": 0, **inner}}
            else:
                opts = {"ipopt": {"print_level": 0, "sb": "yes", **inner}}
            opts.update({"print_time": False, "expand": self.expand, "error_on_fail": False})
            if not self.expand or any(self.composed):
                # the block-structured derivatives: compiled, or (stages with distances, whose
                # derivatives written out are 4-40x larger) in the virtual machine
                opts["cache"] = assembled(name, self.nlp, *self.derived(),
                                          self.layout.intervals, self.layout.nx,
                                          self.parameters.stage, self.parameters.end_from)
            if self.expand:
                where = " in CasADi's virtual machine" + (
                    " (compiled in the background)" if self.pending else "")
            elif name == "fatrop":   # (CasADi's fatrop interface: time quadratic in the knots)
                where = " for fatrop (solver='ipopt' prepares in linear time)"
            else:
                where = ""
            with slow_notice(f"optarm: preparing the trajectory NLP {self.label}{where}..."):
                self.solvers[key] = ca.nlpsol(f"trajopt_{name}", name, self.nlp, opts)
        return self.solvers[key]

    def row_bounds(self, limits: TrajectoryLimits,
                   min_distance: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(lbg, ubg) of every row of the NLP, each group's from `group_bounds`."""
        stage = [group_bounds(kind, rows, limits, min_distance)
                 for kind, rows in self.stage_groups]
        end = [group_bounds(kind, rows, limits, min_distance) for kind, rows in self.end_groups]
        stage_lo = np.concatenate([lo for lo, _ in stage])
        stage_hi = np.concatenate([hi for _, hi in stage])
        n = self.layout.intervals
        return (np.concatenate([np.tile(stage_lo, n), *(lo for lo, _ in end)]),
                np.concatenate([np.tile(stage_hi, n), *(hi for _, hi in end)]))


def _key(robot: Robot, knots: int, model: str, torque: bool, goal: Lowered | None,
         collision: CollisionModel | None = None, free_time: bool = True,
         effort_cost: bool = False):   # (one per distance function: with_obstacles shares it)
    return (knots, model, torque, None if goal is None else goal.digest,
            None if collision is None else collision.digest, free_time, effort_cost)


@built_once(key=_key)
def transcription(robot: Robot, knots: int, model: str, torque: bool,
                  goal: Lowered | None, collision: CollisionModel | None = None,
                  free_time: bool = True, effort_cost: bool = False) -> Transcription:
    """The robot's NLP for a knot count, model, torque rows, goal kind and collision model.

    `effort_cost`: the cost has an effort term (its weight a parameter; without it the term
    is left out, not weighted 0). `free_time`: the duration is free (h a state) or fixed (h a
    parameter). A `collision` model's distances stay above the clearance between knots too
    (`_stage`); the NLP's parameters are laid out by `Parameters`.
    """
    layout = KnotLayout(robot.nq, knots, model, free_time)
    n = layout.intervals
    stage_sx, stage_groups, stage_composed = _stage(robot, layout, torque, collision,
                                                    effort_cost)
    end_sx, end_groups, end_composed = _terminal(robot, layout, torque, goal, collision)
    composed = [stage_composed, end_composed]
    compiled, pending = _compiled([stage_sx, end_sx], composed)
    stage, end = (stage_sx, end_sx) if compiled is None else (compiled[0][0], compiled[1][0])
    parameters = Parameters(step=0 if free_time else 1,
                            obstacles=0 if collision is None else collision.function.size1_in(1),
                            target=0 if goal is None else goal.layout.size)
    nlp = _nlp(layout, stage, end, parameters)
    equality = [kind in EQUALITIES for kind, rows in stage_groups for _ in range(rows)] * n
    equality += [kind in EQUALITIES for kind, rows in end_groups for _ in range(rows)]
    return Transcription(layout=layout, parameters=parameters, torque=torque, goal=goal,
                         stage_groups=stage_groups, end_groups=end_groups, nlp=nlp,
                         equality=equality, expand=compiled is None, stage=stage, end=end,
                         compiled=compiled, effort_cost=effort_cost, composed=composed,
                         pending=pending, label=f"of {robot.name} ({knots} knots, {model} model"
                                                f"{', torques' if torque else ''}"
                                                f"{', effort' if effort_cost else ''}"
                                                f"{', free time' if free_time else ''})")
