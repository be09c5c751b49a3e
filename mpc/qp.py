"""Condensed, parametric tracking QP of a linear MPC, solved with CasADi.

The prediction of one :class:`~mpc.model.DiscreteModel` over ``N`` steps is condensed: the
decision vector is ``z = [I_0 .. I_{N-1}, s_hi, s_lo]`` (currents [A] and two slacks of the soft
output constraint). Every cost term is a linear residual ``e = L z + Lp p + l0`` in the
parameter vector ``p = [xr_0 (4), w (4), I_prev, r_1 .. r_N]`` (initial reduced state,
additive state disturbance per step ``xr+ = A xr + B I + c + w``, last current [A], output
reference over the horizon). Hence the Hessian ``H = 2 L^T L`` and the constraint matrix are
constant: they are converted to ``casadi.DM`` once, and each call only computes
``g = Gp p + g0`` and the constraint bounds (affine in ``p``) with two small matrix products.

Cost (``y = out_row xr + out_off`` is the tracked output, ``(xr_ss, I_ss)`` the equilibrium that
holds ``y = r`` under ``w``)::

    sum_k q_y (y_k - r_k)^2 + (xr_k - xr_ss,k)^T diag(q_x) (xr_k - xr_ss,k)
        + r_u (I_k - I_ss,k)^2 + r_du (I_k - I_{k-1})^2
    + (xr_N - xr_ss,N)^T P (xr_N - xr_ss,N) + w_s (s_hi^2 + s_lo^2 [+ s_g^2])
    + w_s1 (s_hi + s_lo [+ s_g])

subject to ``|I_k| <= I_max``, the soft output bounds
``con_lo - s_lo <= con_row xr_k + con_off <= con_hi + s_hi`` for ``k`` in ``con_steps`` and,
optionally, soft guards ``row xr_k + off + ref_coef r_k >= -s_g`` at ``guard_steps`` (one third
slack for all, penalised alike): e.g. the region where the prediction model's mode holds.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .buffered import BufferedFunction
from .model import NX, DiscreteModel

#: solvers of the fast QP path (``casadi.conic`` plugins) and the NLP path
QP_SOLVERS = ("daqp", "qrqp", "osqp")
NLP_SOLVERS = ("ipopt",)
#: largest bound violation of an accepted solution (currents [A], scaled outputs)
FEAS_TOL = 1e-5


@dataclass(frozen=True)
class QPWeights:
    """Weights of :class:`CondensedQP` (see the module docstring); ``P`` is the terminal cost."""

    q_y: float
    q_x: np.ndarray  # (4,)
    r_u: float
    r_du: float
    P: np.ndarray  # (4, 4)
    w_s: float = 1e4
    w_s1: float = 1e2


@dataclass
class SolveResult:
    """Outcome of one QP solve: the current plan [A], solver status, iterations, wall time [s],
    CPU time of this process [s] (excludes time the OS gave to other processes) and
    whether the solve succeeded."""

    plan: np.ndarray
    slack: np.ndarray
    status: str
    iterations: int
    wall_s: float
    success: bool
    cpu_s: float = float("nan")


def _prediction(model: DiscreteModel, N: int):
    """Condensed prediction ``X = Phi x0 + Gam U + Psi_c + Psi_w w`` with ``X = [x_1..x_N]``."""
    A, B, c = model.A, model.B, model.c
    Phi = np.zeros((N * NX, NX))
    Gam = np.zeros((N * NX, N))
    Psi_c = np.zeros(N * NX)
    Psi_w = np.zeros((N * NX, NX))
    Ak = np.eye(NX)
    powers = [np.eye(NX)]
    for _ in range(N):
        Ak = A @ Ak
        powers.append(Ak)
    for k in range(1, N + 1):
        rows = slice((k - 1) * NX, k * NX)
        Phi[rows] = powers[k]
        for j in range(k):
            Gam[rows, j] = powers[k - 1 - j] @ B
        prev = slice((k - 2) * NX, (k - 1) * NX)
        Psi_c[rows] = (A @ Psi_c[prev] if k > 1 else 0.0) + c
        Psi_w[rows] = (A @ Psi_w[prev] if k > 1 else 0.0) + np.eye(NX)
    return Phi, Gam, Psi_c, Psi_w


def _steps(name: str, steps: tuple[int, ...] | None, N: int) -> tuple[int, ...]:
    out = tuple(range(1, N + 1)) if steps is None else tuple(sorted(set(steps)))
    if not out or out[0] < 1 or out[-1] > N:
        raise ValueError(f"{name} must lie in 1..{N}, got {steps!r}")
    return out


_SHARED: dict[tuple, ca.Function] = {}


def _shared_solve(
    name: str, nz: int, na: int, npar: int, opts: dict, compile: bool
) -> BufferedFunction:
    """:func:`_qp_step_function` on its own buffers; with ``compile`` (daqp) as compiled C
    where a compiler is at hand."""
    f = _qp_step_function(name, nz, na, npar, opts)
    return BufferedFunction(f, compile=compile and name == "daqp")


def _qp_step_function(name: str, nz: int, na: int, npar: int, opts: dict) -> ca.Function:
    """One control step's QP work as one function: the vectors of the dense QP with ``nz``
    variables and ``na`` constraints from the parameters ``p`` (``g = Gp p + g0``, ``lba =
    a_lo - Ap p + shift``, ``uba = a_hi - Ap p + shift``), its ``casadi.conic`` solve and the
    solution's largest bound violation: ``(packed, Gp, g0, Ap, a_lo, a_hi, H, A, lbx, ubx) ->
    [x; lam_x; lam_a; viol]`` with ``packed = [p, shift, x0, lam_x0, lam_a0]``. Built once per
    shape and options in a process and shared by every QP of that shape (their matrices are
    inputs, bound once: :meth:`BufferedFunction.fix`); with ``compile`` (daqp) it runs as
    compiled C where a compiler is at hand."""
    key = (name, nz, na, npar, repr(sorted(opts.items())))
    f = _SHARED.get(key)
    if f is None:
        solver = ca.conic(
            "mpc_qp", name, {"h": ca.Sparsity.dense(nz, nz), "a": ca.Sparsity.dense(na, nz)}, opts
        )
        packed = ca.MX.sym("packed", npar + na + 2 * nz + na)
        mats = [
            ca.MX.sym(n, r, c)
            for n, r, c in (
                ("Gp", nz, npar),
                ("g0", nz, 1),
                ("Ap", na, npar),
                ("a_lo", na, 1),
                ("a_hi", na, 1),
                ("h", nz, nz),
                ("a", na, nz),
                ("lbx", nz, 1),
                ("ubx", nz, 1),
            )
        ]
        Gp, g0, Ap, a_lo, a_hi, h, a, lbx, ubx = mats
        parts, o = [], 0
        for n in (npar, na, nz, nz, na):
            parts.append(packed[o : o + n])
            o += n
        p, shift, z0, lx, la = parts
        g = ca.mtimes(Gp, p) + g0
        ap = ca.mtimes(Ap, p)
        lba, uba = a_lo - ap + shift, a_hi - ap + shift
        out = solver(h=h, a=a, g=g, lbx=lbx, ubx=ubx, lba=lba, uba=uba, x0=z0, lam_x0=lx, lam_a0=la)
        x = out["x"]
        az = ca.mtimes(a, x)
        viol = ca.mmax(ca.vertcat(lbx - x, x - ubx, lba - az, az - uba))
        f = _SHARED[key] = ca.Function(
            f"qp_step_{name}_{nz}x{na}x{npar}",
            [packed, *mats],
            [ca.vertcat(x, out["lam_x"], out["lam_a"], viol)],
        )
    return f


_SHARED_FILTERED: dict[tuple, ca.Function] = {}


def _filtered_step_function(
    kf: ca.Function, name: str, nz: int, na: int, npar: int, N: int, opts: dict, fill: bool
) -> ca.Function:
    """The Kalman filter's measurement update and a QP's step on its result as one function
    (one call per decision: :meth:`CondensedQP.solve_filtered`): ``(xi, P, y, H, off, m, R,
    rest, B, scale, lo, Gp, g0, Ap, a_lo, a_hi, h, a, lbx, ubx) -> (xi+, P+, [x; lam_x;
    lam_a; viol])``. ``kf`` is the filter's update ``(xi, P, y, H, off, m, R) -> (xi+, P+)``
    on the augmented state ``[xr (4), d_u, d_F]``; ``rest = [u_prev, r (N), shift, x0,
    lam_x0, lam_a0]``. The QP's parameters are, tracking, ``p = [xr+, B d_u+, u_prev, (r -
    d_F+) / scale]`` (the input disturbance through the slip's input column ``B``, the
    reference ``r`` [N] less the force offset, in QP units) and, with ``fill``, ``p = [xr+
    (its wedge angle at least lo: the end stop), 0, u_prev, r]``. The QP step is
    :func:`_qp_step_function`'s (the same numbers as the two calls apart)."""
    key = (kf.name(), name, nz, na, npar, N, repr(sorted(opts.items())), fill)
    f = _SHARED_FILTERED.get(key)
    if f is None:
        step = _qp_step_function(name, nz, na, npar, opts)
        kin = [ca.MX.sym(kf.name_in(i), kf.sparsity_in(i)) for i in range(kf.n_in())]
        rest = ca.MX.sym("rest", 1 + N + na + 2 * nz + na)
        B, scale, lo = ca.MX.sym("B", NX), ca.MX.sym("scale"), ca.MX.sym("lo")
        mats = [ca.MX.sym(step.name_in(i), step.sparsity_in(i)) for i in range(1, step.n_in())]
        xn, Pn = kf(*kin)
        if fill:
            x = ca.vertcat(xn[0], xn[1], ca.fmax(xn[2], lo), xn[3])  # REDUCED: theta_wb third
            p = ca.vertcat(x, ca.DM.zeros(NX), rest[0], rest[1 : 1 + N])
        else:
            p = ca.vertcat(xn[:NX], B * xn[NX], rest[0], (rest[1 : 1 + N] - xn[NX + 1]) / scale)
        out = step(ca.vertcat(p, rest[1 + N :]), *mats)
        kind = "fill" if fill else "filtered"
        f = _SHARED_FILTERED[key] = ca.Function(
            f"{kind}_{name}_{nz}x{na}x{npar}", [*kin, rest, B, scale, lo, *mats], [xn, Pn, out]
        )
    return f


class CondensedQP:
    """The parametric QP of one linear MPC (see the module docstring). Keyword arguments only.

    Args:
        model: prediction model (step ``model.h``).
        N: horizon [steps].
        out_row, out_off: tracked output ``y = out_row xr + out_off`` (scaled to order 1).
        target_map: ``(S (5, 5), s0 (5,))`` with ``[xr_ss; I_ss] = S [r, w] + s0`` (``r`` in the
            units of ``y``).
        weights: :class:`QPWeights`.
        i_max: current limit [A].
        bounds: ``(con_lo, con_hi)``: soft bounds on the tracked output ``y`` (either may be
            infinite); ``None`` = no output constraint.
        solver: one of :data:`QP_SOLVERS` or :data:`NLP_SOLVERS`.
        max_iter: iteration limit handed to the solver (small values force failures in tests).
        con_steps: horizon steps (1..N) at which the output bounds are imposed (default all;
            fewer rows make the active-set solvers much faster).
        guards: ``(row (4,), off, ref_coef)`` triples: the soft constraints ``row xr_k + off +
            ref_coef r_k >= 0`` (scaled to order 1) at ``guard_steps`` (default ``con_steps``),
            sharing one slack; empty = none.
        shift_warm: warm-start from the previous plan shifted by one step (for a model step
            equal to the call period) or unshifted (for a coarse model step).
        compile: run the daqp solve as compiled C (:mod:`mpc.compiled`) where a compiler is at
            hand (else, and for the other solvers, through CasADi: the same numbers).
        block: move blocking: the current is held over blocks of ``block`` model steps (one
            decision variable per block, ``nu = ceil(N / block)`` of them; the last block may
            be shorter); the cost and the constraints stay on every model step. 1: none.
    """

    def __init__(
        self,
        *,
        model: DiscreteModel,
        N: int,
        out_row: np.ndarray,
        out_off: float,
        target_map: tuple[np.ndarray, np.ndarray],
        weights: QPWeights,
        i_max: float,
        bounds: tuple[float, float] | None = None,
        solver: str = "daqp",
        max_iter: int | None = None,
        con_steps: tuple[int, ...] | None = None,
        shift_warm: bool = True,
        guards: tuple[tuple[np.ndarray, float, float], ...] = (),
        guard_steps: tuple[int, ...] | None = None,
        compile: bool = False,
        block: int = 1,
    ) -> None:
        if N < 1:
            raise ValueError(f"horizon N must be >= 1, got {N}")
        if solver not in QP_SOLVERS + NLP_SOLVERS:
            raise ValueError(f"solver must be one of {QP_SOLVERS + NLP_SOLVERS}, got {solver!r}")
        if not i_max > 0:
            raise ValueError(f"i_max must be > 0, got {i_max!r}")
        self.model, self.N, self.solver_name, self.i_max = model, N, solver, float(i_max)
        self.shift_warm = bool(shift_warm)
        self.compile = bool(compile)
        if not (isinstance(block, int) and 1 <= block <= N):
            raise ValueError(f"block must be an integer in 1..{N}, got {block!r}")
        self.block = block
        self.nz = N + 2 + bool(guards)
        self.np_ = 2 * NX + 1 + N
        self._build_cost(out_row, out_off, target_map, weights)
        self.con_steps = _steps("con_steps", con_steps, N)
        if bounds is None:
            self._build_constraints(None, 0.0, -np.inf, np.inf)
        else:
            self._build_constraints(np.asarray(out_row, float), float(out_off), *map(float, bounds))
        self.guard_steps: tuple[int, ...] = ()
        if guards:
            steps = _steps("guard_steps", self.con_steps if guard_steps is None else guard_steps, N)
            for row, off, ref_coef in guards:
                self._add_guard(steps, np.asarray(row, dtype=float), float(off), float(ref_coef))
            self.guard_steps = steps * len(guards)  # the horizon step of each guard row
        self.nu = N
        if block > 1:
            self._block_moves()
        self._build_solver(max_iter)
        self.reset()

    # ------------------------------------------------------------------ construction
    def _build_cost(self, out_row, out_off, target_map, w: QPWeights) -> None:
        N, nz, npar = self.N, self.nz, self.np_
        Phi, Gam, Psi_c, Psi_w = _prediction(self.model, N)
        S, s0 = target_map
        # parameter index helpers
        ix0, i_w, i_up, ir = slice(0, NX), slice(NX, 2 * NX), 2 * NX, 2 * NX + 1
        blocks_z, blocks_p, blocks_0 = [], [], []

        def add(rz, rp, r0):
            blocks_z.append(np.atleast_2d(rz))
            blocks_p.append(np.atleast_2d(rp))
            blocks_0.append(np.atleast_1d(r0))

        def state_k(k):  # x_k (k = 1..N) as (Lz, Lp, l0)
            rows = slice((k - 1) * NX, k * NX)
            Lz = np.zeros((NX, nz))
            Lz[:, :N] = Gam[rows]
            Lp = np.zeros((NX, npar))
            Lp[:, ix0] = Phi[rows]
            Lp[:, i_w] = Psi_w[rows]
            return Lz, Lp, Psi_c[rows].copy()

        def target_k(k):  # [xr_ss; I_ss] for reference r_k (k = 1..N) as (Lp, l0)
            Lp = np.zeros((NX + 1, npar))
            Lp[:, ir + k - 1] = S[:, 0]
            Lp[:, i_w] = S[:, 1:]
            return Lp, s0.copy()

        sq = np.sqrt
        for k in range(1, N + 1):
            Lz, Lp, l0 = state_k(k)
            # output tracking
            rp = out_row @ Lp
            rp[ir + k - 1] -= 1.0
            add(sq(w.q_y) * (out_row @ Lz), sq(w.q_y) * rp, sq(w.q_y) * (out_row @ l0 + out_off))
            # state regularisation around the equilibrium
            Tp, t0 = target_k(k)
            for i in np.flatnonzero(w.q_x > 0):
                a = sq(w.q_x[i])
                add(a * Lz[i], a * (Lp[i] - Tp[i]), a * (l0[i] - t0[i]))
            # input around the equilibrium input, and input moves
            rz = np.zeros(nz)
            rz[k - 1] = 1.0
            add(sq(w.r_u) * rz, -sq(w.r_u) * Tp[NX], -sq(w.r_u) * t0[NX])
            if w.r_du > 0:
                rz = np.zeros(nz)
                rz[k - 1] = 1.0
                rp = np.zeros(npar)
                if k == 1:
                    rp[i_up] = -1.0
                else:
                    rz[k - 2] = -1.0
                add(sq(w.r_du) * rz, sq(w.r_du) * rp, 0.0)
        # terminal cost
        L = np.linalg.cholesky(w.P + 1e-12 * np.eye(NX)).T  # P = L^T L
        Lz, Lp, l0 = state_k(N)
        Tp, t0 = target_k(N)
        add(L @ Lz, L @ (Lp - Tp[:NX]), L @ (l0 - t0[:NX]))
        # slacks
        for j in range(N, nz):
            rz = np.zeros(nz)
            rz[j] = sq(w.w_s)
            add(rz, np.zeros(npar), 0.0)
        Lz = np.vstack(blocks_z)
        Lp = np.vstack(blocks_p)
        l0 = np.concatenate(blocks_0)
        self.H = 2.0 * Lz.T @ Lz
        self.H = 0.5 * (self.H + self.H.T)
        self.Gp = 2.0 * Lz.T @ Lp
        self.g0 = 2.0 * Lz.T @ l0
        self.g0[N:] += w.w_s1
        self._pred = (Phi, Gam, Psi_c, Psi_w)

    def _build_constraints(self, con_row, con_off, con_lo, con_hi) -> None:
        N, nz, npar = self.N, self.nz, self.np_
        Phi, Gam, Psi_c, Psi_w = self._pred
        self._has_con = con_row is not None
        if con_row is None:  # a dummy row keeps one code path: 0 <= s_hi <= inf
            self.A = np.zeros((1, nz))
            self.A[0, N] = 1.0
            self.Ap_lo = self.Ap_hi = np.zeros((1, npar))
            self.a_lo, self.a_hi = np.array([0.0]), np.array([np.inf])
        else:
            rows_z, rows_p, off = [], [], []
            for k in self.con_steps:
                r = slice((k - 1) * NX, k * NX)
                rz = np.zeros(nz)
                rz[:N] = con_row @ Gam[r]
                rp = np.zeros(npar)
                rp[:NX] = con_row @ Phi[r]
                rp[NX : 2 * NX] = con_row @ Psi_w[r]
                rows_z.append(rz)
                rows_p.append(rp)
                off.append(con_row @ Psi_c[r] + con_off)
            Az, Ap, off = np.array(rows_z), np.array(rows_p), np.array(off)
            hi = Az.copy()
            hi[:, N] = -1.0  # y_k - s_hi <= con_hi
            lo = Az.copy()
            lo[:, N + 1] = 1.0  # y_k + s_lo >= con_lo
            self.A = np.vstack([hi, lo])
            # bounds: lo_vec - Ap p <= A z <= hi_vec - Ap p
            self.Ap_lo = self.Ap_hi = np.vstack([Ap, Ap])
            inf = np.full(len(self.con_steps), np.inf)
            self.a_lo = np.concatenate([-inf, con_lo - off])
            self.a_hi = np.concatenate([con_hi - off, inf])
        self.lbx = np.concatenate([np.full(N, -self.i_max), np.zeros(nz - N)])
        self.ubx = np.concatenate([np.full(N, self.i_max), np.full(nz - N, np.inf)])

    def _add_guard(self, steps, row: np.ndarray, off: float, ref_coef: float) -> None:
        """Rows of ``row xr_k + off + ref_coef r_k + s_g >= 0`` at ``steps`` (slack
        ``z[N + 2]``)."""
        N, nz, npar = self.N, self.nz, self.np_
        Phi, Gam, Psi_c, Psi_w = self._pred
        rows_z, rows_p, lo = [], [], []
        for k in steps:
            r = slice((k - 1) * NX, k * NX)
            rz = np.zeros(nz)
            rz[:N] = row @ Gam[r]
            rz[N + 2] = 1.0
            rp = np.zeros(npar)
            rp[:NX] = row @ Phi[r]
            rp[NX : 2 * NX] = row @ Psi_w[r]
            rp[2 * NX + k] = ref_coef  # r_k
            rows_z.append(rz)
            rows_p.append(rp)
            lo.append(-(row @ Psi_c[r] + off))
        self.A = np.vstack([self.A, rows_z])
        self.Ap_lo = self.Ap_hi = np.vstack([self.Ap_lo, rows_p])
        self.a_lo = np.concatenate([self.a_lo, lo])
        self.a_hi = np.concatenate([self.a_hi, np.full(len(lo), np.inf)])

    def _block_moves(self) -> None:
        """Substitute ``z_full = E z`` (each block's current held over its model steps, the
        slacks kept) into the cost and the constraints."""
        N, b = self.N, self.block
        nu = -(-N // b)
        ns = self.nz - N
        E = np.zeros((self.nz, nu + ns))
        E[np.arange(N), np.arange(N) // b] = 1.0
        E[N:, nu:] = np.eye(ns)
        H = E.T @ self.H @ E
        self.H = 0.5 * (H + H.T)
        self.Gp, self.g0 = E.T @ self.Gp, E.T @ self.g0
        self.A = self.A @ E
        self.lbx, self.ubx = self.lbx[N - nu :], self.ubx[N - nu :]
        self._expand = E[:N, :nu]
        self.nu, self.nz = nu, nu + ns

    def _build_solver(self, max_iter: int | None) -> None:
        self._H_dm = ca.DM(self.H)
        self._A_dm = ca.DM(self.A)
        self._lbx_dm = ca.DM(self.lbx)
        self._ubx_dm = ca.DM(self.ubx)
        name = self.solver_name
        if name in QP_SOLVERS:
            opts: dict = {"error_on_fail": False}
            if name == "qrqp":
                opts.update(print_iter=False, print_header=False, print_info=False)
                if max_iter is not None:
                    opts["max_iter"] = int(max_iter)
            elif name == "osqp":
                o = {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "polishing": True}
                if max_iter is not None:
                    o["max_iter"] = int(max_iter)
                opts.update(osqp=o, warm_start_primal=True, warm_start_dual=True)
            elif name == "daqp" and max_iter is not None:
                opts["daqp"] = {"iter_limit": int(max_iter)}
            na = self.A.shape[0]
            self._opts = opts
            self._filtered = None  # bind_filter
            self._step = _shared_solve(name, self.nz, na, self.np_, opts, self.compile)
            mats = (self.Gp, self.g0, self.Ap_lo, self.a_lo, self.a_hi, self.H, self.A)
            for i, value in enumerate((*mats, self.lbx, self.ubx), start=1):
                self._step.fix(i, value)
            self._step.warm()
            self._packed = None
        else:  # the same QP, as an NLP for IPOPT
            z = ca.SX.sym("z", self.nz)
            g = ca.SX.sym("g", self.nz)
            f = 0.5 * ca.mtimes([z.T, self._H_dm, z]) + ca.dot(g, z)
            opts = {
                "print_time": False,
                "error_on_fail": False,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "hessian_constant": "yes",
                    "jac_c_constant": "yes",
                    "jac_d_constant": "yes",
                    "tol": 1e-8,
                    "warm_start_init_point": "yes",
                    "mu_strategy": "adaptive",
                },
            }
            if max_iter is not None:
                opts["ipopt"]["max_iter"] = int(max_iter)
            nlp = {"x": z, "p": g, "f": f, "g": ca.mtimes(self._A_dm, z)}
            self._solver = ca.nlpsol("mpc_nlp", "ipopt", nlp, opts)
            self._packed = self._pack(
                lambda g, lba, uba, z0, lx, la: self._solver(
                    x0=z0,
                    p=g,
                    lbx=self._lbx_dm,
                    ubx=self._ubx_dm,
                    lbg=lba,
                    ubg=uba,
                    lam_x0=lx,
                    lam_g0=la,
                ),
                "lam_g",
            )

    def _pack(self, call, lam_key: str) -> BufferedFunction:  # the NLP path
        """``call`` (the solver on ``g, lba, uba, x0, lam_x0, lam_a0``) as one CasADi function of
        one stacked vector returning ``[x; lam_x; lam_a]``, called on bound numpy arrays
        (:class:`~mpc.buffered.BufferedFunction`: no conversion to or from ``casadi.DM``, which
        cost more than the daqp solve). Same solver, same inputs: the same answer, bit for
        bit."""
        nz, na = self.nz, self.A.shape[0]
        packed = ca.MX.sym("packed", 3 * nz + 3 * na)
        parts, o = [], 0
        for n in (nz, na, na, nz, nz, na):
            parts.append(packed[o : o + n])
            o += n
        out = call(*parts)
        return BufferedFunction(
            ca.Function(
                "packed_solve", [packed], [ca.vertcat(out["x"], out["lam_x"], out[lam_key])]
            )
        )

    # ------------------------------------------------------------------ solving
    def reset(self) -> None:
        """Forget the warm start."""
        self._z = np.zeros(self.nz)
        self._lam_x = np.zeros(self.nz)
        self._lam_a = np.zeros(self.A.shape[0])
        self._have_warm = False

    def parameters(
        self, x0: np.ndarray, w: np.ndarray, u_prev: float, ref: np.ndarray
    ) -> np.ndarray:
        """Assemble ``p`` (``ref`` holds ``N`` values; shorter previews repeat the last)."""
        if type(ref) is not np.ndarray or ref.ndim != 1 or ref.size < self.N:
            ref = np.asarray(ref, dtype=float).ravel()
            if ref.size < self.N:
                fill = np.full(self.N - ref.size, ref[-1] if ref.size else 0.0)
                ref = np.concatenate([ref, fill])
        p = np.empty(self.np_)
        p[:NX] = x0
        p[NX : 2 * NX] = w
        p[2 * NX] = u_prev
        p[2 * NX + 1 :] = ref[: self.N]
        return p

    def solve(self, p: np.ndarray, bound_shift: float | np.ndarray = 0.0) -> SolveResult:
        """Solve for parameters ``p`` (see :meth:`parameters`), warm-started from the previous
        solution; a failed warm-started solve is retried once from a cold start.
        ``bound_shift`` (scalar, or one value per step of ``con_steps``) moves both soft output
        bounds (in output units) for this call."""
        N = self.nu
        shifted = self._has_con and (
            bound_shift != 0.0 if type(bound_shift) is float else np.any(bound_shift)
        )
        if self._packed is None:  # the conic path: set-up, solve and check in one call
            return self._solve_step(p, bound_shift if shifted else None)
        shift = 0.0
        if shifted:
            shift = np.broadcast_to(bound_shift, (len(self.con_steps),))
            shift = np.concatenate([shift, shift, np.zeros(len(self.guard_steps))])
        # the NLP path
        g = self.Gp @ p + self.g0
        Ap = self.Ap_lo @ p
        lba, uba = self.a_lo - Ap + shift, self.a_hi - Ap + shift
        call = functools.partial(self._call, g, lba, uba)
        warm = self._have_warm
        if warm and not self.shift_warm:
            start = (self._z, self._lam_x, self._lam_a)
        elif warm:
            start = (
                np.concatenate([self._z[1:N], self._z[N - 1 : N], self._z[N:]]),
                np.concatenate([self._lam_x[1:N], self._lam_x[N - 1 : N], self._lam_x[N:]]),
                self._lam_a,
            )
        else:
            start = self._cold()
        z, lam_x, lam_a, st, wall, cpu, success = call(*start)
        iters = int(st.get("iter_count", -1))
        if not success and warm:
            z, lam_x, lam_a, st, wall2, cpu2, success = call(*self._cold())
            wall += wall2
            cpu += cpu2
            iters = max(iters, 0) + int(st.get("iter_count", -1))
        if success:
            self._z, self._lam_x, self._lam_a = z, lam_x, lam_a
            self._have_warm = True
        else:
            self.reset()
        return SolveResult(
            plan=np.minimum(
                np.maximum(z[:N] if success else np.nan_to_num(z[:N]), -self.i_max), self.i_max
            ),
            slack=z[N:],
            status=str(st.get("return_status", "")),
            iterations=iters,
            wall_s=wall,
            success=success,
            cpu_s=cpu,
        )

    def _solve_step(self, p: np.ndarray, bound_shift) -> SolveResult:
        """:meth:`solve` on the conic path: the packed input ``[p, shift, x0, lam_x0, lam_a0]``
        of :func:`_shared_solve` written in place into its bound buffer, one call (a cold
        retry if a warm-started solve failed: :meth:`_run`)."""
        fn = self._step
        buf = fn.ins[0]
        npar, na = self.np_, self.A.shape[0]
        buf[:npar] = p
        self._write_shift(buf, npar, bound_shift is not None, bound_shift)
        return self._run(fn, buf, npar + na, fn.outs[0])

    def _write_shift(self, buf: np.ndarray, o: int, shifted: bool, bound_shift) -> None:
        """The ``na`` bound-shift entries of a packed QP input at offset ``o``: ``bound_shift``
        on the lower and upper rows of the constrained steps, 0 elsewhere (all 0 unless
        ``shifted``)."""
        na = self.A.shape[0]
        if not shifted:
            buf[o : o + na] = 0.0
            return
        nc = len(self.con_steps)
        buf[o : o + nc] = bound_shift
        buf[o + nc : o + 2 * nc] = bound_shift
        buf[o + 2 * nc : o + na] = 0.0

    def bind_filter(
        self,
        kf: ca.Function,
        H: np.ndarray,
        off: np.ndarray,
        rows: np.ndarray,
        B: np.ndarray,
        scale: float,
        fill: bool = False,
    ) -> bool:
        """Prepare :meth:`solve_filtered`: the Kalman filter's update ``kf`` with the
        measurement rows ``H xi + off`` (rows ``rows`` measured) of the slip this QP predicts
        with, its input column ``B`` and the force scale ``scale`` [N] of the QP's output
        (:func:`_filtered_step_function`; ``fill``: the fill QP's parameters, ``B`` and
        ``scale`` unused). Only for a daqp QP run as compiled C (where the
        solver's return code is the call's: through CasADi the update and :meth:`solve` stay
        two calls, the same numbers); returns whether it was bound."""
        self._filtered = None
        if self._packed is not None or not (self.compile and self.solver_name == "daqp"):
            return False
        na = self.A.shape[0]
        f = _filtered_step_function(
            kf, self.solver_name, self.nz, na, self.np_, self.N, self._opts, fill
        )
        bf = BufferedFunction(f, compile=True)
        if not bf.is_compiled:  # no compiler: the two calls apart
            return False
        for i, value in ((3, H), (4, off), (5, rows), (8, B), (9, scale)):
            bf.fix(i, value)
        mats = (self.Gp, self.g0, self.Ap_lo, self.a_lo, self.a_hi, self.H, self.A)
        for i, value in enumerate((*mats, self.lbx, self.ubx), start=11):
            bf.fix(i, value)
        bf.ins[1][...] = np.eye(bf.ins[1].shape[0])  # a well-posed warm-up call
        bf.ins[6][:] = 1.0
        bf.warm()
        self._filtered = bf
        return True

    def solve_filtered(
        self,
        xi: np.ndarray,
        P: np.ndarray,
        y: np.ndarray,
        R: np.ndarray,
        u_prev: float,
        ref,
        bound_shift: float | np.ndarray = 0.0,
        lo: float = 0.0,
    ) -> tuple[SolveResult, np.ndarray, np.ndarray]:
        """The Kalman update of ``(xi, P)`` with reading ``y`` (noise variances ``R``) and the
        solve on the updated estimate (:meth:`bind_filter`) with the last current ``u_prev``
        [A] and the reference ``ref`` (``N`` values; a shorter one repeats its last; [N] in
        tracking), ``bound_shift`` as in :meth:`solve` and, for the fill, the end stop ``lo``
        [rad] of the wedge angle: ``(result, xi+, P+)``, the same numbers as the update and
        :meth:`solve` apart."""
        fn = self._filtered
        ins = fn.ins
        ins[0][:] = xi
        ins[1][...] = P
        ins[2][:] = y
        ins[6][:] = R
        N, na = self.N, self.A.shape[0]
        buf = ins[7]
        buf[0] = u_prev
        if len(ref) < N:
            ref = np.concatenate([ref, np.full(N - len(ref), ref[-1])])
        buf[1 : 1 + N] = ref
        ins[10][0] = lo
        o = 1 + N
        shifted = self._has_con and (
            bound_shift != 0.0 if type(bound_shift) is float else np.any(bound_shift)
        )
        self._write_shift(buf, o, shifted, bound_shift)
        res = self._run(fn, buf, o + na, fn.outs[2])
        return res, fn.outs[0].copy(), fn.outs[1].copy()

    def _run(self, fn: BufferedFunction, buf: np.ndarray, o: int, out: np.ndarray) -> SolveResult:
        """Write the warm start into ``buf[o:]`` (the last solution, shifted by one step with
        ``shift_warm``; zeros when cold), run ``fn`` (result ``out = [x; lam_x; lam_a; viol]``)
        and retry cold once if a warm-started solve failed."""
        N, nz, na = self.nu, self.nz, self.A.shape[0]
        warm = self._have_warm
        if warm:
            z, lx = self._z, self._lam_x
            if self.shift_warm:
                buf[o : o + N - 1] = z[1:N]
                buf[o + N - 1 : o + nz] = z[N - 1 :]
                o2 = o + nz
                buf[o2 : o2 + N - 1] = lx[1:N]
                buf[o2 + N - 1 : o2 + nz] = lx[N - 1 :]
            else:
                buf[o : o + nz] = z
                buf[o + nz : o + 2 * nz] = lx
            buf[o + 2 * nz :] = self._lam_a
        else:
            buf[o:] = 0.0
        c0 = time.process_time()
        t0 = time.perf_counter()
        fn.run()
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        success, iters = self._step_ok(fn, out, nz)
        if not success and warm:
            buf[o:] = 0.0
            c0 = time.process_time()
            t0 = time.perf_counter()
            fn.run()
            wall += time.perf_counter() - t0
            cpu += time.process_time() - c0
            success, more = self._step_ok(fn, out, nz)
            iters = max(iters, 0) + more
        z = out[:nz].copy()
        if success:
            self._z, self._lam_x = z, out[nz : 2 * nz].copy()
            self._lam_a = out[2 * nz : 2 * nz + na].copy()
            self._have_warm = True
            plan = np.minimum(np.maximum(z[:N], -self.i_max), self.i_max)
        else:
            self.reset()
            plan = np.minimum(np.maximum(np.nan_to_num(z[:N]), -self.i_max), self.i_max)
        if fn.is_compiled:
            status = "success" if self._ret == 0 else "failed (compiled)"
        else:
            status = str(fn.stats().get("return_status", ""))
        return SolveResult(
            plan=plan,
            slack=z[N:],
            status=status,
            iterations=iters,
            wall_s=wall,
            success=success,
            cpu_s=cpu,
        )

    def _step_ok(self, fn: BufferedFunction, out: np.ndarray, nz: int) -> tuple[bool, int]:
        """``(success, iterations)`` of the conic path's last call: success is the solver's
        flag and a finite solution within :data:`FEAS_TOL` of every bound (the output's last
        entry: the largest violation); iterations -1 where not reported (compiled daqp)."""
        if fn.is_compiled:
            self._ret = fn._buf.ret()  # the return code (read once: a SWIG call)
            ok, iters = self._ret == 0, -1
        else:
            st = fn.stats()
            ok, iters = bool(st.get("success", False)), int(st.get("iter_count", -1))
        ok = ok and bool(out[-1] <= FEAS_TOL) and math.isfinite(float(out[:nz].sum()))
        return ok, iters

    def warm_state(self) -> tuple:
        """The warm start (restored with :meth:`set_warm_state`: a solve replaces, never
        changes, its arrays)."""
        return self._z, self._lam_x, self._lam_a, self._have_warm

    def set_warm_state(self, state: tuple) -> None:
        self._z, self._lam_x, self._lam_a, self._have_warm = state

    def _cold(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.zeros(self.nz), np.zeros(self.nz), np.zeros(self.A.shape[0])

    def _ok(self, st: dict, z: np.ndarray, lba: np.ndarray, uba: np.ndarray) -> bool:
        """Solver success AND a primal-feasible answer (some plugins report success on an
        ill-conditioned problem with violated bounds)."""
        if not (st.get("success", False) and np.all(np.isfinite(z))):
            return False
        az = self.A @ z
        viol = max(np.max(self.lbx - z), np.max(z - self.ubx), np.max(lba - az), np.max(az - uba))
        return bool(viol <= FEAS_TOL)

    def _call(self, g, lba, uba, z0, lx, la):
        """The NLP path: the solve on the QP's vectors, then :meth:`_ok` in numpy."""
        nz, na = self.nz, self.A.shape[0]
        packed = np.concatenate([g, lba, uba, z0, lx, la])
        c0 = time.process_time()
        t0 = time.perf_counter()
        (out,) = self._packed(packed)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        st = self._packed.stats()
        z = out[:nz]
        return (
            z,
            out[nz : 2 * nz],
            out[2 * nz : 2 * nz + na],
            st,
            wall,
            cpu,
            self._ok(st, z, lba, uba),
        )

    def predict_output(self, p: np.ndarray, plan: np.ndarray, row: np.ndarray, off: float):
        """Predicted ``row xr_k + off`` for ``k = 1..N`` under ``plan`` (for checks/plots)."""
        Phi, Gam, Psi_c, Psi_w = self._pred
        if self.block > 1:
            plan = self._expand @ plan
        X = Phi @ p[:NX] + Gam @ plan + Psi_c + Psi_w @ p[NX : 2 * NX]
        return X.reshape(self.N, NX) @ row + off
