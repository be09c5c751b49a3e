"""Nonlinear MPC with a smoothed contact, solved with IPOPT (the ``"ipopt-nlp"`` variant).

Same cost, limits, reference and terminal cost as the tracking QP of :mod:`mpc.qp`, but the
prediction crosses the contact: one step is the blend of the simulator's exact 1 ms maps of the
open and the slip mode (the same matrices, no second copy of the equations),

    xr+ = x_open + sigma(g) (x_slip - x_open),   g = C xr + f0 (the slip model's force),

with ``sigma(g) = (1 + tanh(g / (2 eps))) / 2`` and the predicted clamp force the softplus
``F = eps log(1 + exp(g / eps))`` (``F ~ max(g, 0)`` away from the contact, ``eps`` [N] the
smoothing width). So the plan can bring the wedge onto the plate and build the force within one
horizon, or foresee a separation, which the mode-frozen linear QP cannot. Multiple shooting
(states are decision variables), exact Hessian, warm-started from the shifted last solution.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .model import NX, DiscreteModel
from .qp import FEAS_TOL, QPWeights, SolveResult


class SmoothedContactNLP:
    """Parametric NLP over ``N`` steps (see the module docstring).

    Parameters ``p = [xr_0 (4), w (4), I_prev, r_1 .. r_N]`` as in
    :class:`~mpc.qp.CondensedQP` (``r`` in units of ``force_scale``); ``w`` enters the slip map.
    ``target_map`` is the slip model's equilibrium map (force in units of ``force_scale``).
    Keyword arguments only.
    """

    def __init__(
        self,
        *,
        open_model: DiscreteModel,
        slip_model: DiscreteModel,
        N: int,
        force_scale: float,
        target_map: tuple[np.ndarray, np.ndarray],
        weights: QPWeights,
        force_hi: float,
        i_max: float,
        eps: float = 50.0,
        max_iter: int | None = None,
    ) -> None:
        if open_model.h != slip_model.h:
            raise ValueError("open and slip models must share the step size")
        if N < 1:
            raise ValueError(f"horizon N must be >= 1, got {N}")
        if not eps > 0:
            raise ValueError(f"smoothing width eps must be > 0 N, got {eps!r}")
        self.N, self.i_max, self.solver_name = N, float(i_max), "ipopt-nlp"
        self.np_ = 2 * NX + 1 + N
        Fs = float(force_scale)
        S, s0 = target_map
        U = ca.SX.sym("U", N)
        X = ca.SX.sym("X", NX, N)
        s = ca.SX.sym("s")
        p = ca.SX.sym("p", self.np_)
        x0, w, u_prev, r = p[:NX], p[NX : 2 * NX], p[2 * NX], p[2 * NX + 1 :]
        Ao, Bo, co = (ca.DM(v) for v in (open_model.A, open_model.B, open_model.c))
        As, Bs, cs = (ca.DM(v) for v in (slip_model.A, slip_model.B, slip_model.c))
        C, f0 = ca.DM(slip_model.C).T, slip_model.f0

        def force(x):
            g = ca.mtimes(C, x) + f0
            z = g / eps
            return g, eps * (ca.fmax(z, 0) + ca.log1p(ca.exp(-ca.fabs(z))))

        cost = 0
        dyn, frows = [], []
        x = x0
        qx = ca.DM(weights.q_x)
        for k in range(N):
            g, _ = force(x)
            sig = 0.5 * (1 + ca.tanh(g / (2 * eps)))
            xo = ca.mtimes(Ao, x) + Bo * U[k] + co
            xs = ca.mtimes(As, x) + Bs * U[k] + cs + w
            dyn.append(X[:, k] - (xo + sig * (xs - xo)))
            x = X[:, k]
            _, F = force(x)
            tgt = ca.mtimes(ca.DM(S), ca.vertcat(r[k], w)) + ca.DM(s0)
            cost += weights.q_y * (F / Fs - r[k]) ** 2
            cost += ca.sum1(qx * (x - tgt[:NX]) ** 2)
            cost += weights.r_u * (U[k] - tgt[NX]) ** 2
            if weights.r_du > 0:
                cost += weights.r_du * (U[k] - (u_prev if k == 0 else U[k - 1])) ** 2
            frows.append(F / Fs - s)
        tgt = ca.mtimes(ca.DM(S), ca.vertcat(r[N - 1], w)) + ca.DM(s0)
        dx = x - tgt[:NX]
        cost += ca.mtimes([dx.T, ca.DM(weights.P), dx])
        cost += weights.w_s * s**2 + weights.w_s1 * s
        z = ca.vertcat(U, ca.vec(X), s)
        self.nz = z.shape[0]
        self.n_dyn = NX * N
        ipopt = {
            "print_level": 0,
            "sb": "yes",
            "tol": 1e-8,
            "acceptable_tol": 1e-6,
            "warm_start_init_point": "yes",
            "mu_strategy": "adaptive",
            "max_iter": 100 if max_iter is None else int(max_iter),
        }
        nlp = {"x": z, "p": p, "f": cost, "g": ca.vertcat(*dyn, *frows)}
        self._solver = ca.nlpsol(
            "mpc_nmpc", "ipopt", nlp, {"print_time": False, "error_on_fail": False, "ipopt": ipopt}
        )
        inf = np.inf
        self.lbx = np.concatenate([np.full(N, -self.i_max), np.full(NX * N, -inf), [0.0]])
        self.ubx = np.concatenate([np.full(N, self.i_max), np.full(NX * N, inf), [inf]])
        self.lbg = np.concatenate([np.zeros(NX * N), np.full(N, -inf)])
        self.ubg = np.concatenate([np.zeros(NX * N), np.full(N, force_hi / Fs)])
        self._predict = ca.Function(
            "predict", [z, p], [ca.vertcat(*[force(X[:, k])[1] for k in range(N)])]
        )
        self.reset()

    def reset(self) -> None:
        """Forget the warm start."""
        self._z: np.ndarray | None = None
        self._lam_x = np.zeros(self.nz)
        self._lam_g = np.zeros(self.lbg.size)

    def parameters(self, x0: np.ndarray, w: np.ndarray, u_prev: float, ref: np.ndarray):
        """Assemble ``p`` as :meth:`mpc.qp.CondensedQP.parameters`."""
        ref = np.asarray(ref, dtype=float).ravel()
        if ref.size < self.N:
            ref = np.concatenate([ref, np.full(self.N - ref.size, ref[-1] if ref.size else 0.0)])
        return np.concatenate(
            [np.asarray(x0, float), np.asarray(w, float), [u_prev], ref[: self.N]]
        )

    def _initial_guess(self, p: np.ndarray) -> np.ndarray:
        N = self.N
        if self._z is None:  # hold the last current, states at x0
            return np.concatenate([np.full(N, p[2 * NX]), np.tile(p[:NX], N), [0.0]])
        U = self._z[:N]
        X = self._z[N : N + NX * N].reshape(N, NX)
        return np.concatenate([U[1:], U[-1:], X[1:].ravel(), X[-1], self._z[-1:]])

    def solve(self, p: np.ndarray) -> SolveResult:
        """Solve for parameters ``p``, warm-started from the shifted previous solution."""
        z0 = self._initial_guess(p)
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = self._solver(
            x0=z0,
            p=p,
            lbx=self.lbx,
            ubx=self.ubx,
            lbg=self.lbg,
            ubg=self.ubg,
            lam_x0=self._lam_x,
            lam_g0=self._lam_g,
        )
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        st = self._solver.stats()
        z = np.asarray(out["x"]).ravel()
        gval = np.asarray(out["g"]).ravel()
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(z)))
        if ok:
            viol = max(np.max(self.lbg - gval), np.max(gval - self.ubg))
            ok = viol <= 10 * FEAS_TOL
        if ok:
            self._z = z
            self._lam_x = np.asarray(out["lam_x"]).ravel()
            self._lam_g = np.asarray(out["lam_g"]).ravel()
        else:
            self.reset()
        return SolveResult(
            plan=np.clip(np.nan_to_num(z[: self.N]), -self.i_max, self.i_max),
            slack=z[-1:],
            status=str(st.get("return_status", "")),
            iterations=int(st.get("iter_count", -1)),
            wall_s=wall,
            success=ok,
            cpu_s=cpu,
        )

    def predict_force(self, p: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Predicted clamp force [N] at steps 1..N of the decision vector ``z``."""
        return np.asarray(self._predict(z, p)).ravel()
