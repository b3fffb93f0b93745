"""The condensed QP of a real-time iteration: one SQP step of a trajectory NLP.

A real-time iteration (RTI, Diehl et al.) is one step of sequential quadratic programming per
control period (`optarm.trajectory.rti`): `RealTimeIteration.prepare` linearizes the NLP of a
`Transcription` around a guess w̄ (the last plan, shifted) before the state is measured and
condenses it; `RealTimeIteration.feedback` takes the measured start state and solves the QP:

    min  ½ Δwᵀ H Δw + ∇f(w̄)ᵀ Δw
    s.t. lbg ≤ g(w̄) + J(w̄) Δw ≤ ubg,   lbx ≤ w̄ + Δw ≤ ubx,   Δx₀ = x_measured − x̄₀,

with H the cost's own Hessian (Gauss–Newton: the constraints' curvature left out; shifted to
positive definite where an effort term makes it indefinite). With a fixed step h the shooting
rows, the position and velocity hull rows and every bound are linear in w, so their
linearization is exact and the step keeps the joint, velocity, acceleration and jerk limits
between knots exactly; the torque, goal and clearance rows are linearized.

**Condensed, then a dense active set.** The shooting rows Δx_{k+1} = A_k Δx_k + B_k Δu_k + d_k
(d_k the guess's gaps) give every state as Δx_k = Φ_k Δx₀ + Γ_k Δu + e_k, so the QP is one in
the controls alone (N·nq variables: 114 for a UR5 at 20 knots), whose Hessian, rows and bounds
are affine in Δx₀: the preparation computes them, the feedback adds the measured state's part
(matrix-vector products) and calls daqp (a dual active set, warm-started from the last step's
active rows). Γ and Φ depend on the step alone: computed once per step length. Chosen by
measurement over CasADi's HPIPM interface on the sparse QP: HPIPM's Riccati recursion as CasADi
ships it took 1.7–2 ms a call on this QP (three iterations); daqp, on the condensed QP's rows
that may bind, tens of microseconds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm.compile import fast_evaluator
from optarm.compile.evaluator import Evaluator
from optarm.ik.backends import convexified
from optarm.symbolic import GRAVITY
from optarm.trajectory.rows import EQUALITIES
from optarm.trajectory.screened import EQUALITY, screened_qp

if TYPE_CHECKING:
    from optarm.robot import Robot
    from optarm.trajectory.transcription import Transcription

__all__ = ["RealTimeIteration", "Linearization", "Step"]

_INF = 1e20
_LINEAR = ("position", "velocity")
"""Path rows linear in the stage with a fixed step (hull points): their condensed rows are
computed once per step length; the torque and clearance rows, and the last knot's rows, are
recomputed per prepare."""


@dataclass
class Linearization:
    """What `RealTimeIteration.prepare` leaves for `feedback`: the condensed QP around w̄.

    The QP in Δu is min ½ Δuᵀ H Δu + (f + F δ)ᵀ Δu s.t. lo − P δ ≤ A Δu ≤ hi − P δ with δ the
    start state's change Δx₀ (simple bounds on Δu first, as daqp takes them).

    Attributes:
        w: (size,) the guess w̄ the QP is linearized at; p: the NLP's parameters.
        H, f, F, A, lo, hi, P, sense: the condensed QP and its sensitivities to δ (H None: the
            cost's Hessian could not be made positive definite).
        e: (N+1, nx) the states' offsets from the guess's gaps; Gamma, Phi: the state maps.
        time: the preparation's wall time [s].
    """

    w: np.ndarray
    p: np.ndarray
    H: np.ndarray | None
    f: np.ndarray
    F: np.ndarray
    A: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    P: np.ndarray
    sense: np.ndarray
    e: np.ndarray
    Gamma: np.ndarray
    Phi: np.ndarray
    time: float


@dataclass
class _Maps:
    """The condensing of the shooting rows A_k, B_k: Δx_k = Φ_k δ + Γ_k Δu (+ the gaps' e_k).

    A (N, nx, nx) the shooting rows' state blocks; Gamma (N+1, nx, N·nq), Phi (N+1, nx, nx);
    M (N, nz, N·nq) (M_T: (N·nq, N·nz)) and Psi (N, nz, nx) give Δz_k = M_k Δu + Ψ_k δ (+ ε_k);
    rows_A and rows_P are the QP's rows in Δu and δ (the buffers `prepare` updates).
    """

    step: float
    A: np.ndarray
    Gamma: np.ndarray
    Phi: np.ndarray
    M: np.ndarray
    Psi: np.ndarray
    rows_A: np.ndarray
    rows_P: np.ndarray
    M_T: np.ndarray


@dataclass
class Step:
    """One feedback: the new point, whether its QP solved, its iterations and time [s]."""

    w: np.ndarray
    solved: bool
    iterations: int
    time: float


class RealTimeIteration:
    """The RTI step of one transcription, built once: a preparation and a condensed QP.

    Args:
        robot: the transcription's robot (its RNEA gives the new plan's torques).
        tr: the transcription (fixed duration: h a parameter).
        fixed: how many leading entries of w the measured start state sets (all of x₀).
    """

    def __init__(self, robot: Robot, tr: Transcription, fixed: int):
        layout = self.layout = tr.layout
        n, nx, nz = layout.intervals, layout.nx, layout.nz
        assert fixed == nx and not layout.free_time, (fixed, layout)
        pieces = tr.derived()
        (stage, jac, lag, _), (end, end_jac, _, _) = pieces
        w, p = ca.MX.sym("w", layout.size), ca.MX.sym("p", tr.nlp["p"].size1())
        Z = ca.reshape(w[:n * nz], nz, n)
        x_end = w[n * nz:]
        W = ca.repmat(p[:tr.parameters.stage], 1, n)
        target = p[tr.parameters.end_from:]
        rows = stage.size1_out(0)
        C, L = stage.map(n)(Z, W)
        grad, H = lag.map(n)(Z, W, ca.DM.zeros(rows, n), ca.DM.ones(1, n))
        dense = ca.densify
        self.jacobians = Evaluator(ca.Function(
            "rti_jacobians", [w, p],
            [dense(C), dense(jac.map(n)(Z, W)), dense(end(x_end, target)),
             dense(end_jac(x_end, target))], ["w", "p"], ["c", "J", "c_end", "J_end"]))
        self.cost = Evaluator(ca.Function("rti_cost", [w, p], [dense(grad), dense(H)],
                                          ["w", "p"], ["grad", "H"]))
        self.values = Evaluator(ca.Function(
            "rti_values", [w, p], [dense(C), dense(end(x_end, target)), dense(ca.sum2(L))],
            ["w", "p"], ["c", "c_end", "f"]))
        self.torques = fast_evaluator(robot.functions["rnea"].map(n + 1), robot=robot.name)
        self.torques.inputs[3][...] = GRAVITY[:, None]
        self.torques.inputs[4][...] = 0.0
        self.quadratic = not tr.effort_cost
        """Without an effort term the cost is quadratic in z: its Hessian and the gradient's
        constant part are evaluated once per stage parameters (weights, step, obstacles)."""
        self.stage_parameters = tr.parameters.stage
        self.step_index = tr.parameters.weights   # (h in p: after the weights)
        self.rows, self.end_rows = rows, end.size1_out(0)
        self.equality = np.array([kind in EQUALITIES for kind, r in tr.stage_groups
                                  for _ in range(r)] * n
                                 + [kind in EQUALITIES for kind, r in tr.end_groups
                                    for _ in range(r)], dtype=bool)
        kinds = [kind for kind, r in tr.stage_groups for _ in range(r)]
        self._nonlinear = np.flatnonzero([kind not in _LINEAR for kind in kinds[nx:]])
        self.dynamics = np.array([kind == "dynamics" for kind in kinds] * n
                                 + [False] * self.end_rows, dtype=bool)
        """Which rows of g are shooting rows (linear: a step keeps them to its QP's accuracy)."""
        self.fixed = fixed
        self._maps: _Maps | None = None   # of the last shooting rows seen
        self._hessian: tuple | None = None   # (the stage Hessians, the condensed H, F)
        self._quadratic: tuple | None = None   # (stage parameters, H_k, the gradient at 0)
        self._rows_ready = False   # whether A's path rows hold the linear rows' values
        self._active: np.ndarray | None = None   # the last step's active rows (daqp's sense)

    def _state_maps(self, step: float, J: np.ndarray) -> _Maps:
        """Γ, Φ, M and the row matrices of the shooting rows, once per step length h.

        A_k and B_k are blocks of the stage Jacobians `J` (n, rows, nz); with h fixed the
        shooting rows are linear, their Jacobian a function of h alone.

        The rows of the condensed QP are, in order: the path rows of every stage (N·r), the
        states at knots 1..N (N·nx: Γ_k, Φ_k), the last knot's rows (filled per prepare).
        """
        maps = self._maps
        if maps is not None and maps.step == step:
            return maps
        nx = self.layout.nx
        A, B = J[:, :nx, :nx], J[:, :nx, nx:]
        layout = self.layout
        n, nx, nz, nu = layout.intervals, layout.nx, layout.nz, layout.nq
        Gamma, Phi = np.zeros((n + 1, nx, n * nu)), np.zeros((n + 1, nx, nx))
        Phi[0] = np.eye(nx)
        for k in range(n):
            Gamma[k + 1] = A[k] @ Gamma[k]
            Gamma[k + 1][:, k * nu:(k + 1) * nu] += B[k]
            Phi[k + 1] = A[k] @ Phi[k]
        M = np.zeros((n, nz, n * nu))   # Δz_k = M_k Δu + Ψ_k δ + ε_k
        M[:, :nx] = Gamma[:n]
        for k in range(n):
            M[k, nx:, k * nu:(k + 1) * nu] = np.eye(nu)
        Psi = np.concatenate([Phi[:n], np.zeros((n, nu, nx))], axis=1)
        path = n * (self.rows - nx)
        size = path + n * nx + self.end_rows
        rows_A, rows_P = np.zeros((size, n * nu)), np.zeros((size, nx))
        rows_A[path:path + n * nx] = Gamma[1:].reshape(n * nx, n * nu)
        rows_P[path:path + n * nx] = Phi[1:].reshape(n * nx, nx)
        self._maps = maps = _Maps(step, A.copy(), Gamma, Phi, M, Psi, rows_A, rows_P,
                                  M.reshape(n * nz, n * nu).T.copy())
        self._hessian, self._rows_ready = None, False
        return maps

    def _stage_costs(self, w: np.ndarray, p: np.ndarray, Z: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
        """(∇f per stage (n, nz), ∇²f per stage (n, nz, nz)) at `w`."""
        n, nz = self.layout.intervals, self.layout.nz
        stage_p = p[:self.stage_parameters]
        cached = self._quadratic
        if self.quadratic and cached is not None and np.array_equal(cached[0], stage_p):
            H, g0 = cached[1], cached[2]
            return g0 + (H @ Z[:, :, None])[:, :, 0], H
        grad, H = self.cost(w, p)
        H = H.reshape(nz, n, nz).transpose(1, 0, 2).copy()
        grad = grad.T.copy()
        if self.quadratic:
            self._quadratic = (stage_p.copy(), H, grad - (H @ Z[:, :, None])[:, :, 0])
        return grad, H

    def _cost(self, H: np.ndarray, maps: _Maps) -> tuple[np.ndarray, np.ndarray]:
        """(Σ M_kᵀ H_k M_k made positive definite, Σ M_kᵀ H_k Ψ_k): again when H is unchanged."""
        cached = self._hessian
        if cached is not None and (cached[0] is H or np.array_equal(cached[0], H)):
            return cached[1], cached[2]
        HM = H @ maps.M
        Hc = np.einsum("kzi,kzj->ij", maps.M, HM)
        Hc = convexified(0.5 * (Hc + Hc.T))   # (None: not even shifted; the step fails)
        F = np.einsum("kzi,kzx->ix", HM, maps.Psi)
        self._hessian = (H, Hc, F)
        return Hc, F

    def _path_rows(self, Jp: np.ndarray, maps: _Maps) -> None:
        """The path rows of A and P, J_k M_k and J_k Ψ_k.

        Every row once per step length, then only the nonlinear ones (torques, clearances).
        """
        n, nx, nu = self.layout.intervals, self.layout.nx, self.layout.nq
        r = self.rows - nx
        A = maps.rows_A[:n * r].reshape(n, r, n * nu)
        P = maps.rows_P[:n * r].reshape(n, r, nx)
        if not self._rows_ready:
            A[...], P[...] = Jp @ maps.M, Jp[:, :, :nx] @ maps.Phi[:n]
            self._rows_ready = True
            return
        rows = self._nonlinear
        if not len(rows):
            return
        J = Jp[:, rows]
        A[:, rows], P[:, rows] = J @ maps.M, J[:, :, :nx] @ maps.Phi[:n]

    def prepare(self, w: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
                lbg: np.ndarray, ubg: np.ndarray) -> Linearization:
        """The condensed QP around the guess `w` (bounds of w and of the rows as the NLP's).

        Its matrices are the RTI's own buffers: valid until the next `prepare`.
        """
        begin = time.perf_counter()
        layout = self.layout
        n, nx, nz = layout.intervals, layout.nx, layout.nz
        rows = self.rows
        jacobians = self.jacobians
        jacobians.inputs[0][:], jacobians.inputs[1][:] = w, p
        jacobians.evaluate()
        c, J, c_end, J_end = jacobians.outputs   # (views, read before the next call)
        J = J.reshape(rows, n, nz).transpose(1, 0, 2)   # (n, rows, nz)
        Z = w[:n * nz].reshape(n, nz)
        X = np.vstack([Z[:, :nx], w[n * nz:]])   # (n+1, nx)
        maps = self._state_maps(float(p[self.step_index]), J)
        gaps = c[:nx].T - X[1:]   # d_k = F(z̄_k) − x̄_{k+1}
        e = np.zeros((n + 1, nx))
        for k in range(n):   # e_{k+1} = A_k e_k + d_k
            e[k + 1] = maps.A[k] @ e[k] + gaps[k]
        grad, H = self._stage_costs(w, p, Z)
        Hc, F = self._cost(H, maps)
        eps = np.zeros((n, nz))
        eps[:, :nx] = e[:n]
        f = maps.M_T @ ((H @ eps[:, :, None])[:, :, 0] + grad).ravel()
        # the rows: path rows of every stage, the states at knots 1..N, the last knot's rows
        Jp = J[:, nx:, :]
        self._path_rows(Jp, maps)   # (A and P are maps' buffers)
        path = c[nx:].T + (Jp[:, :, :nx] @ e[:n, :, None])[:, :, 0]
        end = n * (rows - nx) + n * nx
        maps.rows_A[end:] = J_end @ maps.Gamma[n]
        maps.rows_P[end:] = J_end @ maps.Phi[n]
        end_offset = c_end.ravel() + J_end @ e[n]
        X_lo = np.vstack([lbx[:n * nz].reshape(n, nz)[:, :nx], lbx[n * nz:]])[1:]
        X_hi = np.vstack([ubx[:n * nz].reshape(n, nz)[:, :nx], ubx[n * nz:]])[1:]
        U = Z[:, nx:]
        lo = np.concatenate([(lbx[:n * nz].reshape(n, nz)[:, nx:] - U).ravel(),
                             (lbg[:n * rows].reshape(n, rows)[:, nx:] - path).ravel(),
                             (X_lo - X[1:] - e[1:]).ravel(), lbg[n * rows:] - end_offset])
        hi = np.concatenate([(ubx[:n * nz].reshape(n, nz)[:, nx:] - U).ravel(),
                             (ubg[:n * rows].reshape(n, rows)[:, nx:] - path).ravel(),
                             (X_hi - X[1:] - e[1:]).ravel(), ubg[n * rows:] - end_offset])
        sense = np.where(lo == hi, EQUALITY, 0).astype(np.intc)
        return Linearization(w, p, Hc, f, F, maps.rows_A, np.maximum(lo, -_INF),
                             np.minimum(hi, _INF), maps.rows_P, sense, e, maps.Gamma, maps.Phi,
                             time.perf_counter() - begin)

    def feedback(self, lin: Linearization, start: np.ndarray) -> Step:
        """The QP with the start state `start` ((nx,)): the new point w̄ + Δw."""
        begin = time.perf_counter()
        layout = self.layout
        n, nx, nz, nu = layout.intervals, layout.nx, layout.nz, layout.nq
        delta = start - lin.w[:nx]
        if lin.H is None:   # (the cost's Hessian could not be made positive definite)
            return Step(lin.w, False, 0, time.perf_counter() - begin)
        shift = np.concatenate([np.zeros(n * nu), lin.P @ delta])   # (Δu's own bounds first)
        du, solved, iterations, active = screened_qp(lin.H, lin.f + lin.F @ delta, lin.A,
                                                   lin.lo - shift, lin.hi - shift, lin.sense,
                                                   self._active)
        self._active = active if solved else None   # (a hint that failed is not kept)
        dX = lin.Gamma @ du + lin.Phi @ delta + lin.e   # (n+1, nx)
        dw = np.concatenate([np.hstack([dX[:n], du.reshape(n, nu)]).ravel(), dX[n]])
        assert dw.size == layout.size and nz == nx + nu
        return Step(lin.w + dw, solved, iterations, time.perf_counter() - begin)

    def residuals(self, w: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """A step's point checked: the NLP's rows g(w), the cost f(w), the torques.

        Returns:
            ((rows,) g(w), f(w), (knots, nq) the torques at the knots, for the `Trajectory`).
        """
        n, nx, nz = self.layout.intervals, self.layout.nx, self.layout.nz
        c, c_end, f = self.values(w, p)
        following = np.vstack([w[:n * nz].reshape(n, nz)[1:, :nx], w[n * nz:]])
        stage = np.vstack([(following - c[:nx].T).T, c[nx:]])   # the NLP's g per interval
        return (np.concatenate([stage.T.ravel(), np.ravel(c_end)]), float(np.ravel(f)[0]),
                self._torques(w))

    def _torques(self, w: np.ndarray) -> np.ndarray:
        """(knots, nq) RNEA(q, q̇, q̈) at the knots.

        The acceleration model's q̈ at a knot is its interval's, the last knot's the last
        interval's, as `Trajectory` has it.
        """
        layout = self.layout
        X, U = layout.split(w)
        nq = layout.nq
        torques = self.torques
        torques.inputs[0][...], torques.inputs[1][...] = X[:, :nq].T, X[:, nq:2 * nq].T
        torques.inputs[2][...] = (X[:, 2 * nq:3 * nq] if layout.model == "jerk"
                                  else np.vstack([U, U[-1:]])).T
        torques.evaluate()
        return torques.outputs[0].T.copy()

