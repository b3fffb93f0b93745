"""The NLP's Jacobian and Lagrangian Hessian assembled from the compiled stage derivatives.

CasADi would differentiate the mapped stage function as a whole (directional derivatives over
all intervals, several times slower); here each interval's Jacobian and Hessian block comes
from compiled functions of one interval (`derivative_functions`: the rows' Jacobian in z only,
the Lagrangian's gradient and Hessian in z only, nothing in the parameters), mapped over the
intervals, and is placed in the NLP's block structure: the shooting rows x_{k+1} − F(z_k)
give −∂F/∂z_k and an identity on x_{k+1}; the Hessian is block diagonal (x_{k+1} enters
stage k linearly). The functions are handed to the solvers through nlpsol's function cache.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from optarm.collision import CollisionModel

__all__ = ["assembled", "derivative_functions", "derivative_names", "RECIPE", "Composed",
           "composed_stage", "GROUP_INSTRUCTIONS"]

RECIPE = "trajopt stage derivatives 1"
"""The name of `derivative_functions` in the libraries' keys: change it when they change."""


def derivative_names(name: str) -> list[str]:
    """The names of `derivative_functions` of the function `name`, in their order."""
    return [name, f"dz_{name}", f"lag_{name}", f"adj1_{name}"]


def derivative_functions(function: ca.Function) -> list[ca.Function]:
    """A stage function and the derivatives the assembled NLP calls, for one library.

    Args:
        function: an SX function (z, p) -> (c[, cost]).

    Returns:
        [function, ``dz_<name>``: (z, p) -> ∂c/∂z, ``lag_<name>``: (z, p, λ, σ) ->
        (∇_z L, ∇²_z L) with L = λᵀc + σ·cost (σ unused without a cost), and CasADi's
        ``adj1_<name>`` (its reverse mode, which the solvers' own gradients call)].
    """
    name = function.name()
    z, p = function.sx_in()
    out = function.call([z, p])
    c, cost = out[0], (out[1] if function.n_out() > 1 else 0)
    lam, sigma = ca.SX.sym("lam", c.size1()), ca.SX.sym("sigma")
    H, g = ca.hessian(ca.dot(lam, c) + sigma * cost, z)
    options = {"cse": True}
    return [function,
            ca.Function(f"dz_{name}", [z, p], [ca.jacobian(c, z)], ["z", "p"], ["J"], options),
            ca.Function(f"lag_{name}", [z, p, lam, sigma], [g, H], ["z", "p", "lam", "sigma"],
                        ["grad", "H"], options),
            function.reverse(1)]


@dataclass(frozen=True)
class Composed:
    """A stage whose rows hold a vector function D (distances) at points y_j(z, p) of it.

    c(z, p) = outer(z, p, D(y_1), ..., D(y_m)), affine in each D(y_j) with constant
    coefficients (a distance row minus a margin). The stage and its derivatives are MX
    functions that call D's functions (compiled once into the stage's library, whichever
    point and whichever derivative calls them), and the derivatives go through D's own in
    y's nq dimensions by the chain rule: a distance at the interval's end q_{k+1}(q, q̇, q̈, u)
    is differentiated in 6 directions instead of the stage's 24; D's curvature is the
    collision model's (`CollisionModel.curvature`: Gauss–Newton in the geometry of boxes,
    meshes and clouds). A UR5 jerk stage with one box: the library's functions written out
    were 286 000 instructions (1 000 000 before `segment_box`'s closed form), and are 53 500
    this way.

    Attributes:
        outer: (z, p, v_1, ..., v_m) -> (c[, cost]), SX: the rows with v_j in D(y_j)'s place.
        points: (z, p) -> (y_1, ..., y_m), SX, each (nq,).
        distances: (y, p) -> D (P,).
        jacobian: (y, p) -> ∂D/∂y (P, nq).
        curvature: (y, p, w) -> ∇²_y wᵀD (or its approximation).
    """

    outer: ca.Function
    points: ca.Function
    distances: ca.Function
    jacobian: ca.Function
    curvature: ca.Function

    RECIPE = "trajopt stage derivatives through distances 1"
    """The name of `derive` in the libraries' keys: change it when it changes."""

    def function(self, name: str, names: tuple[str, ...]) -> ca.Function:
        """The stage (z, p) -> outer(z, p, D(y_1), ...), an MX function named `name`."""
        z, p = (ca.MX.sym(n, self.outer.sparsity_in(k)) for k, n in enumerate("zp"))
        ys = self.points.call([z, p])
        out = self.outer.call([z, p, *(self.distances.call([y, p])[0] for y in ys)])
        return ca.Function(name, [z, p], out, ["z", "p"], list(names))

    def derive(self, function: ca.Function) -> list[ca.Function]:
        """`derivative_functions` of the stage `function` (`self.function`), by the chain rule.

        The same four functions, names, signatures and sparsity.
        """
        name = function.name()
        m = len(self.points.sx_out())
        zs, ps, *vs = self.outer.sx_in()
        out = self.outer.call([zs, ps, *vs])
        c, cost = out[0], (out[1] if self.outer.n_out() > 1 else 0)
        lam, sigma = ca.SX.sym("lam", c.size1()), ca.SX.sym("sigma")
        H0, g0 = ca.hessian(ca.dot(lam, c) + sigma * cost, zs)   # (the D(y_j) held)
        J0 = ca.jacobian(c, zs)
        if any(ca.depends_on(x, ca.vertcat(*vs)) for x in (J0, g0, H0)):
            raise ValueError(f"{name}: the rows are not affine in the distances")
        rows = [ca.evalf(ca.jacobian(c, v)) for v in vs]   # where each D(y_j) enters
        outer_jac = ca.Function(f"outer_dz_{name}", [zs, ps], [J0], {"cse": True})
        outer_lag = ca.Function(f"outer_lag_{name}", [zs, ps, lam, sigma], [g0, H0],
                                {"cse": True})
        ys = self.points.call([zs, ps])
        seeds = [ca.SX.sym(f"seed{j}", y.size1()) for j, y in enumerate(ys)]
        shape = ca.Function(f"points_d_{name}", [zs, ps],
                            [*ys, *(ca.jacobian(y, zs) for y in ys)], {"cse": True})
        bent = ca.Function(f"points_dd_{name}", [zs, ps, *seeds],   # y's curvature (free h)
                           [ca.hessian(sum(ca.dot(s, y) for s, y in zip(seeds, ys,
                                                                         strict=True)), zs)[0]],
                           {"cse": True})
        z, p = (ca.MX.sym(n, self.outer.sparsity_in(k)) for k, n in enumerate("zp"))
        lam_mx, sigma_mx = ca.MX.sym("lam", c.size1()), ca.MX.sym("sigma")
        J = outer_jac(z, p)
        g, H = outer_lag(z, p, lam_mx, sigma_mx)
        points = shape(z, p)
        gradients = []
        for j in range(m):
            y, Jy = points[j], points[m + j]
            dD = self.jacobian(y, p)
            w = ca.mtimes(rows[j].T, lam_mx)
            gy = ca.mtimes(dD.T, w)
            gradients.append(gy)
            J = J + ca.mtimes([rows[j], dD, Jy])
            g = g + ca.mtimes(Jy.T, gy)
            H = H + ca.mtimes([Jy.T, self.curvature(y, p, w), Jy])
        H = H + bent(z, p, *gradients)
        return [function,
                ca.Function(f"dz_{name}", [z, p], [J], ["z", "p"], ["J"]),
                ca.Function(f"lag_{name}", [z, p, lam_mx, sigma_mx], [g, H],
                            ["z", "p", "lam", "sigma"], ["grad", "H"]),
                function.reverse(1)]


GROUP_INSTRUCTIONS = 4000
"""Distance rows are packed into functions of at most this many instructions (or one row
each): each of their derivatives' C functions then compiles at its level (one function of a
UR5's 30 shelf pairs' curvature, 60 000 instructions and 2.4 MB, would go to -O0: 4x slower
to run, `optarm.compile.background.HUGE_SOURCE`)."""


def composed_stage(name: str, collision: CollisionModel, obstacles: ca.SX,
                   inputs: list[ca.SX], points: list[ca.SX], held: list[ca.SX],
                   outputs: list[ca.SX]) -> Composed:
    """The stage (or last knot) `inputs` -> `outputs`, its distances `held` at `points`.

    As `Composed`: its derivatives go by the chain rule through the collision model's. The
    distances, their Jacobian and curvature are MX functions of row groups' SX functions
    (`GROUP_INSTRUCTIONS`).
    """
    nq, rows = collision.robot.nq, collision.function.size1_out(0)
    y, p = ca.SX.sym("y", nq), inputs[1]
    d = collision.function.call([y, obstacles])[0]
    options = {"cse": True}
    groups: list[list[int]] = []
    size = 0
    for i in range(rows):
        cost = ca.Function("row", [y, p], [d[i]]).n_instructions()
        if not groups or size + cost > GROUP_INSTRUCTIONS:
            groups.append([])
            size = 0
        groups[-1].append(i)
        size += cost
    y_mx, p_mx, w_mx = ca.MX.sym("y", nq), ca.MX.sym("p", p.sparsity()), ca.MX.sym("w", rows)
    values, jacobians, curvature = [], [], ca.MX(nq, nq)
    for k, group in enumerate(groups):
        w = ca.SX.sym("w", len(group))
        scattered = ca.SX(rows, 1)
        scattered[group] = w   # (the other rows' weights are zeros: their terms drop out)
        values.append(ca.Function(f"d{k}_{name}", [y, p], [d[group]], options)(y_mx, p_mx))
        jacobians.append(ca.Function(f"dd{k}_{name}", [y, p], [ca.vertcat(*(
            ca.jacobian(d[i], y) for i in group))], options)(y_mx, p_mx))   # (row by row)
        curvature += ca.Function(f"ddd{k}_{name}", [y, p, w], [collision.curvature.call(
            [y, obstacles, scattered])[1]], options)(y_mx, p_mx, w_mx[group])
    empty = ca.MX(0, 1), ca.MX(0, nq)
    return Composed(
        outer=ca.Function(f"outer_{name}", [*inputs, *held], outputs, options),
        points=ca.Function(f"points_{name}", inputs, points, options),
        distances=ca.Function(f"d_{name}", [y_mx, p_mx], [ca.vertcat(empty[0], *values)]),
        jacobian=ca.Function(f"dd_{name}", [y_mx, p_mx], [ca.vertcat(empty[1], *jacobians)]),
        curvature=ca.Function(f"ddd_{name}", [y_mx, p_mx, w_mx], [curvature]))


def _blocks(matrix: ca.MX, rows: int, cols: int, count: int) -> list[ca.MX]:
    return [matrix[:rows, k * cols:(k + 1) * cols] for k in range(count)]


def _identity(n: int, nx: int, nz: int, stage_rows: int, shape: tuple[int, int]) -> ca.DM:
    """The +I of x_{k+1} in the shooting rows of every interval."""
    rows = np.concatenate([k * stage_rows + np.arange(nx) for k in range(n)])
    cols = np.concatenate([(k + 1) * nz + np.arange(nx) for k in range(n)])
    sp = ca.Sparsity.triplet(shape[0], shape[1], rows.tolist(), cols.tolist())
    return ca.DM(sp, 1.0)


def assembled(solver: str, nlp: dict, stage: list[ca.Function], end: list[ca.Function],
              n: int, nx: int, n_weights: int, end_from: int) -> dict[str, ca.Function]:
    """nlp_jac_g and nlp_hess_l (in `solver`'s signature: "fatrop" or "ipopt") for the cache.

    Args:
        solver: "fatrop" (full Hessian and the Lagrangian's gradient) or "ipopt" (upper
            triangle).
        nlp: the NLP {x: w = (z_0, ..., z_{N-1}, x_N), p, f, g}.
        stage: `derivative_functions` of (z, p[:n_weights]) -> (c = [x⁺; path rows], cost),
            compiled.
        end: `derivative_functions` of (x_N, p[end_from:]) -> rows of the last knot.
        n: the number of intervals.
        nx: the state size.
        n_weights: how many parameters the stage takes (the first ones).
        end_from: where the last knot's parameters start in p.
    """
    (function, jac, lag, _), (end_function, end_jac, end_lag, _) = stage, end
    w, p = nlp["x"], nlp["p"]
    nz = function.size1_in(0)
    rows = function.size1_out(0)
    end_rows = end_function.size1_out(0)
    Z = ca.reshape(w[:n * nz], nz, n)
    x_end = w[n * nz:]
    weights, target = p[:n_weights], p[end_from:]
    W = ca.repmat(weights, 1, n)
    sign = ca.DM(np.r_[-np.ones(nx), np.ones(rows - nx)])
    # Jacobian of g = [x_{k+1} − F(z_k); P(z_k)]_k, end(x_N)
    J_all = jac.map(n)(Z, W)
    blocks = [ca.diag(sign) @ b for b in _blocks(J_all, rows, nz, n)]
    J = ca.diagcat(*blocks, end_jac(x_end, target))
    J = J + _identity(n, nx, nz, rows, J.shape)
    # Hessian of σ f + λᵀ g: stage blocks of the Lagrangian with seeds (−λ_F, λ_P, σ)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n * rows + end_rows)
    Lam = ca.reshape(lam_g[:n * rows], rows, n)
    lam_end = lam_g[n * rows:]
    seeds = ca.vertcat(-Lam[:nx, :], Lam[nx:, :])
    grad_all, H_all = lag.map(n)(Z, W, seeds, ca.repmat(lam_f, 1, n))
    grad_end, H_end = end_lag(x_end, target, lam_end, 0)
    H = ca.diagcat(*_blocks(H_all, nz, nz, n), H_end)
    # the Lagrangian's gradient: stage gradients, the identities' λ_F on x_{k+1}, the end's
    shifted = ca.horzcat(ca.MX(nx, 1), Lam[:nx, :n - 1])
    grad = ca.vertcat(ca.vec(grad_all + ca.vertcat(shifted, ca.MX(nz - nx, n))),
                      Lam[:nx, n - 1] + grad_end)
    jac_g = ca.Function("nlp_jac_g", [w, p], [nlp["g"], J], ["x", "p"], ["g", "jac_g_x"])
    if solver == "fatrop":
        hess_l = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [grad, H],
                             ["x", "p", "lam_f", "lam_g"], ["grad_gamma_x", "hess_gamma_x_x"])
    else:
        hess_l = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(H)],
                             ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return {"nlp_jac_g": jac_g, "nlp_hess_l": hess_l}
