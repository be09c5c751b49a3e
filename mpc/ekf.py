"""Online estimate of the wedge angle and the friction from the sensors: an EKF in CasADi.

The augmented state is ``z = [theta_m, omega_m, theta_wb, omega_wb, alpha_deg, mu_c]`` (rad,
rad/s, rad, rad/s, deg, -) in the plant's own coordinates; the measurements are ``y = [F_n,
theta_m, omega_m]`` (force only in contact). The prediction is the simulator's exact 1 ms
zero-order-hold model of the estimated mode (from :func:`wedge_env.modes.build_modes`, no second
copy of the equations), re-linearised at the estimate each step: its matrices and their first
derivatives in ``(alpha_deg, mu_c)`` (central differences of the exact models on the grid) are
tabulated at construction on the grid :data:`GRID` over the estimates' ranges (nothing is built
while stepping); one CasADi function gives the expanded model's prediction, measurement
and their Jacobians in the augmented state, and one more the whole step on them (Joseph update,
first-order prediction: :func:`_ekf_step_function`), compiled where a C compiler is at hand.

Modes: ``open`` before contact (the friction is frozen; the angle acts, weakly, through the
return spring's torque ``R tan(alpha) F_rs`` and the wedge inertia and damping seen in the
motor's response), and in contact ``slip+``, ``slip-`` (wedge faster than the plate) or
``stick`` by the automaton's switch laws on the estimate (:func:`mpc.model.contact_mode`, with
the estimated angle and friction), or as told by the caller.

Identifiability: in slip at rest the motor equation gives the shaft twist from the current,
hence ``theta_wb`` from ``theta_m``; the plate spring ``F_n = k_wp (R tan(alpha) theta_wb -
S_wb0)`` then fixes the angle, and the wedge's torque balance ``n k_sc (theta_m - n theta_wb) =
R tan(alpha) F_rs + (tan(alpha) - mu_c) R F_n`` the friction.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from wedge_env.modes import (
    HOME,
    IN_CONTACT,
    OM_WB,
    OPEN,
    SLIP_NEG,
    SLIP_POS,
    STICK,
    build_modes,
)
from wedge_env.params import WedgeClutchParams

from .buffered import BufferedFunction
from .model import NX, REDUCED, contact_mode, reduced_model

_sum = np.add.reduce
#: grid steps of the tabulated linearisations: (alpha [deg], mu_c [-])
GRID = (0.25, 0.01)
#: the modes the EKF predicts with (the table's first axis)
EKF_MODES = (OPEN, SLIP_POS, SLIP_NEG, STICK)
NZ = NX + 2
_I_OMWB = REDUCED.index(OM_WB)


def _packed(p: WedgeClutchParams, h: float, mode: int, modes=None) -> np.ndarray:
    """The exact ZOH model of ``mode`` over ``h`` [s] reduced to the 4 states
    (:func:`mpc.model.reduced_model`), packed ``[A (row-major), B, c, C, f0]``; ``modes``:
    ``build_modes(p)`` if already built."""
    m = reduced_model((modes or build_modes(p))[mode], mode, h, p.slip_speed)
    return np.concatenate([m.A.ravel(), m.B, m.c, m.C, [m.f0]])


def _grid_axis(lo: float, hi: float, step: float) -> np.ndarray:
    """Grid values ``k step`` covering ``[lo, hi]`` (one point beyond each end if needed)."""
    return np.arange(math.floor(lo / step), math.ceil(hi / step) + 1) * step


_NPACK = NX * NX + 3 * NX + 1


def _unpack(v):
    A = ca.reshape(v[: NX * NX], NX, NX).T  # row-major packing
    o = NX * NX
    return A, v[o : o + NX], v[o + NX : o + 2 * NX], v[o + 2 * NX : o + 3 * NX], v[o + 3 * NX]


@functools.cache
def _ekf_function() -> ca.Function:
    """``(z, u, lin) -> (h, H, f, F)``: the predicted measurement ``h = [F_n, theta_m,
    omega_m]`` at ``z`` and its Jacobian ``H``, the prediction ``f`` over one step with current
    ``u`` and its Jacobian ``F`` (both in the full augmented state, parameters included).

    ``lin`` holds the packed model at a linearisation point ``(alpha_0, mu_0)`` (its last two
    entries), then its derivatives in alpha_deg and mu_c; the model at ``z`` is the first-order
    expansion. :func:`_ekf_step_function` does the Kalman algebra on these."""
    z = ca.SX.sym("z", NZ)
    u = ca.SX.sym("u")
    lin = ca.SX.sym("lin", 3 * _NPACK + 2)
    z0 = lin[3 * _NPACK :]
    da, dm = z[NX] - z0[0], z[NX + 1] - z0[1]
    v = lin[:_NPACK] + da * lin[_NPACK : 2 * _NPACK] + dm * lin[2 * _NPACK : 3 * _NPACK]
    A, B, c, C, f0 = _unpack(v)
    x = z[:NX]
    h = ca.vertcat(ca.dot(C, x) + f0, x[0], x[1])
    zn = ca.vertcat(A @ x + B * u + c, z[NX:])
    return ca.Function(
        "ekf_model", [z, u, lin], [h, ca.jacobian(h, z), zn, ca.jacobian(zn, z)], {"cse": True}
    )


@functools.cache
def _ekf_step_function() -> ca.Function:
    """The whole EKF step as one function ``(z, P, u, lin, y, m, R, Q, fz, lim) -> (zn, Pn,
    innov)``: the measurement update (Joseph form) on the rows ``m`` (1: measured; an
    unmeasured row has a zero Jacobian row, unit variance and zero innovation, so it changes
    nothing), then the prediction of the updated state to first order about the prior,
    ``zn = f(z) + F (zu - z)``, ``Pn = F Pu F^T + diag(Q)``. Frozen entries ``fz`` (1:
    frozen) neither take nor give correlation and keep their variance; ``lim = [end stop (1:
    clip theta_wb at 0), alpha lo, hi, mu lo, hi]``."""
    z = ca.SX.sym("z", NZ)
    P = ca.SX.sym("P", NZ, NZ)
    u = ca.SX.sym("u")
    lin = ca.SX.sym("lin", 3 * _NPACK + 2)
    y, m, R = ca.SX.sym("y", 3), ca.SX.sym("m", 3), ca.SX.sym("R", 3)
    Q, fz, lim = ca.SX.sym("Q", NZ), ca.SX.sym("fz", NZ), ca.SX.sym("lim", 5)
    h, H, f, F = _ekf_function()(z, u, lin)
    keep = 1 - fz
    Pf = P * (keep @ keep.T)
    Hm = ca.diag(m) @ H
    S = Hm @ Pf @ Hm.T + ca.diag(m * R + (1 - m))
    K = ca.solve(S, Hm @ Pf).T
    innov = m * (y - h)
    zu = z + K @ innov
    Ikh = ca.SX.eye(NZ) - K @ Hm
    Pu = Ikh @ Pf @ Ikh.T + K @ ca.diag(m * R) @ K.T
    zn = f + F @ (zu - z)
    Pn = F @ Pu @ F.T + ca.diag(Q * keep)
    Pn = Pn * (keep @ keep.T) + P * (fz @ fz.T)
    wb = ca.if_else(lim[0] > 0, ca.fmax(zn[2], 0), zn[2])
    al = ca.fmin(ca.fmax(zn[NX], lim[1]), lim[2])
    mu = ca.fmin(ca.fmax(zn[NX + 1], lim[3]), lim[4])
    zn = ca.vertcat(zn[:2], wb, zn[3:NX], al, mu)
    return ca.Function(
        "ekf_step",
        [z, P, u, lin, y, m, R, Q, fz, lim],
        [zn, 0.5 * (Pn + Pn.T), innov],
        {"cse": True},
    )


class ParameterEKF:
    """EKF of ``[xr (4), alpha_deg, mu_c]`` from ``y = [F_n, theta_m, omega_m]`` (module doc).

    Args:
        nominal: the nominal parameters (every field but alpha_deg and mu_c is taken as known).
        dt: control step [s].
        alpha_range, mu_range: bounds [deg], [-] the estimates are projected onto.
        alpha_std, mu_std: initial standard deviations of the estimates.
        q_std: process noise std per step of ``[theta_m, omega_m, theta_wb, omega_wb]``.
        q_param: random-walk std per step of ``(alpha_deg, mu_c)``: mu_c walks in a slip only
            (``mu_speed``), alpha_deg in contact and, with ``open_alpha``, before contact too.
        r_std: measurement noise std of ``[F_n [N], theta_m [rad], omega_m [rad/s]]``.
        open_alpha: also estimate the angle before contact (from the return spring's torque
            seen in the motor's response); else it is frozen until contact.
        speed_band: hysteresis [rad/s] of the relative wedge speed in the contact-mode choice.
        mu_speed: the friction is estimated only in a slip faster than this [rad/s] (relative
            to the plate).
        compile: run the model function as compiled C (:mod:`mpc.compiled`) where a compiler
            is at hand (else through CasADi: the same numbers).
    """

    def __init__(
        self,
        nominal: WedgeClutchParams,
        dt: float = 1e-3,
        alpha_range: tuple[float, float] = (5.0, 12.0),
        mu_range: tuple[float, float] = (0.06, 0.18),
        alpha_std: float = 1.5,
        mu_std: float = 0.015,
        q_std: tuple[float, ...] = (1e-6, 1e-2, 1e-7, 1e-2),
        q_param: tuple[float, float] = (1e-4, 2e-6),
        r_std: tuple[float, float, float] = (20.0, 1e-3, 0.1),
        open_alpha: bool = True,
        speed_band: float = 5e-3,
        mu_speed: float = 0.01,
        compile: bool = True,
    ) -> None:
        if not isinstance(nominal, WedgeClutchParams):
            raise ValueError(f"nominal must be a WedgeClutchParams, got {nominal!r}")
        for name, (lo, hi) in (("alpha_range", alpha_range), ("mu_range", mu_range)):
            if not lo < hi:
                raise ValueError(f"{name} must be (lo, hi) with lo < hi, got {(lo, hi)!r}")
        if not (0 < alpha_range[0] and alpha_range[1] < 90):
            raise ValueError(f"alpha_range must lie in (0, 90) deg, got {alpha_range!r}")
        if not speed_band >= 0:
            raise ValueError(f"speed_band must be >= 0 rad/s, got {speed_band!r}")
        self.speed_band = float(speed_band)
        if not mu_speed >= 0:
            raise ValueError(f"mu_speed must be >= 0 rad/s, got {mu_speed!r}")
        self.mu_speed = float(mu_speed)
        self.nominal = nominal
        self.open_alpha = bool(open_alpha)
        self.dt = float(dt)
        self.alpha_range = (float(alpha_range[0]), float(alpha_range[1]))
        self.mu_range = (float(mu_range[0]), float(mu_range[1]))
        self.P0 = np.diag([1e-4, 1e-2, 1e-8, 1e-4, alpha_std**2, mu_std**2])
        self.Q = np.concatenate([np.asarray(q_std, float) ** 2, np.asarray(q_param, float) ** 2])
        self.R = np.asarray(r_std, dtype=float) ** 2
        self._f = BufferedFunction(_ekf_step_function(), compile=compile)
        self._slip_speed = float(nominal.slip_speed)
        self._fz = np.zeros(NZ)
        self._lim = np.array([1.0, *self.alpha_range, *self.mu_range])
        self._tabulate()
        self.reset()

    # ------------------------------------------------------------------ public
    def reset(self) -> None:
        """At rest at home, parameters at the nominal values."""
        self.z = np.zeros(NZ)
        self.z[NX], self.z[NX + 1] = self.nominal.alpha_deg, self.nominal.mu_c
        self._cell_of: np.ndarray | None = None  # the estimate whose grid cell is _cell_at
        self._cell_at = (0, 0)
        self.P = self.P0.copy()
        self.mode = HOME
        self.started = False
        self.innovation = np.zeros(3)

    @property
    def alpha_deg(self) -> float:
        return float(self.z[NX])

    @property
    def mu_c(self) -> float:
        return float(self.z[NX + 1])

    @property
    def std(self) -> tuple[float, float]:
        """Standard deviations of ``(alpha_deg, mu_c)``."""
        va, vm = float(self.P[NX, NX]), float(self.P[NX + 1, NX + 1])
        return (math.sqrt(va) if va >= 0 else math.nan), (math.sqrt(vm) if vm >= 0 else math.nan)

    def params(self) -> WedgeClutchParams:
        """The nominal parameters with the estimated angle and friction."""
        mu = self.mu_c
        return self.nominal.with_changes(alpha_deg=self.alpha_deg, mu_c=mu)

    def step(self, y: np.ndarray, contact: bool, current: float, mode: int | None = None) -> None:
        """Measurement update with ``y = [F_n, theta_m, omega_m]`` (``contact``: the plate is
        touched, the force row is used and the friction is free; non-finite entries of ``y``
        are skipped), then the time update with ``current`` [A] held over the next step.
        ``mode``: the contact mode to use in contact (default: :meth:`contact_mode`)."""
        y0, y1, y2 = float(y[0]), float(y[1]), float(y[2])
        fin1, fin2 = math.isfinite(y1), math.isfinite(y2)
        if not self.started and fin1 and fin2:
            self.z[0], self.z[1] = y1, y2
            self.z[2] = max(y1 / self.nominal.n, 0.0)
            self.started = True
        if not contact:
            mode = OPEN
        elif mode is None:
            mode = self.contact_mode()
        elif not IN_CONTACT[mode]:
            raise ValueError(f"mode must be a contact mode in contact, got {mode!r}")
        in_contact = IN_CONTACT[mode]
        # without contact the friction does not act (frozen); the angle acts through the
        # return spring's torque R tan(alpha) F_rs and the wedge inertia and damping. In a
        # stick, or a slip slower than mu_speed (where a stick is easily mistaken for a slip),
        # the friction is frozen too (its torque is the static one, anywhere in the cone)
        fz_a = fz_m = 0.0
        if not in_contact:
            fz_m = 1.0
            if not self.open_alpha:
                fz_a = 1.0
        elif mode == STICK or abs(self._slip_speed - float(self.z[_I_OMWB])) <= self.mu_speed:
            fz_m = 1.0
        # rows measured now: the force only in contact; a non-finite sample is skipped
        m0 = 1.0 if in_contact and math.isfinite(y0) else 0.0
        f = self._f  # this filter's own buffers: every input is written
        ins = f.ins
        ins[0][:] = self.z
        ins[1][...] = self.P
        ins[2][0] = current
        key = (mode, self._cell())
        if getattr(f, "lin_key", None) != key:  # the table row changes with the cell only
            ins[3][:] = self._linearisation(mode)
            f.lin_key = key
        yb, mb = ins[4], ins[5]
        yb[0] = y0 if m0 else 0.0
        yb[1] = y1 if fin1 else 0.0
        yb[2] = y2 if fin2 else 0.0
        mb[0], mb[1], mb[2] = m0, float(fin1), float(fin2)
        ins[6][:] = self.R
        ins[7][:] = self.Q
        fz = ins[8]
        fz[:NX] = 0.0
        fz[NX], fz[NX + 1] = fz_a, fz_m
        ins[9][:] = self._lim
        ins[9][0] = 0.0 if in_contact else 1.0  # the wedge's end stop
        f.run()
        zn, Pn = f.outs[0], f.outs[1]
        if not math.isfinite(float(_sum(zn)) + float(_sum(f._out[1]))):
            raise FloatingPointError("ParameterEKF diverged (non-finite estimate)")
        self.z, self.P = zn.copy(), Pn.copy()
        self.innovation = f.outs[2].copy()
        self.mode = mode

    # ------------------------------------------------------------------ internals
    def contact_mode(self) -> int:
        """The contact mode (``SLIP_POS``, ``SLIP_NEG``, ``STICK``) at the current (prior)
        estimate, after the last one, with the estimated angle and friction (on the grid)."""
        ia, im = self._cell()
        p, modes = self._modes[ia][im]
        return contact_mode(p, modes, self.mode, self.z[:NX], self.speed_band)

    def _cell(self) -> tuple[int, int]:
        """Grid indices of the point nearest the estimate (clipped to the table)."""
        z = self.z
        if self._cell_of is z:  # the estimate is replaced (not changed in place) by a step
            return self._cell_at
        ga, gm = GRID
        ia = min(max(round(float(z[NX]) / ga - self._i0[0]), 0), self._na - 1)
        im = min(max(round(float(z[NX + 1]) / gm - self._i0[1]), 0), self._nm - 1)
        self._cell_of, self._cell_at = z, (ia, im)
        return ia, im

    def _tabulate(self) -> None:
        """The packed models of :data:`EKF_MODES` at every grid point over the estimates'
        ranges, their central-difference derivatives in ``(alpha_deg, mu_c)`` and the modes of
        each point (for :meth:`contact_mode`): all the EKF ever builds."""
        ga, gm = GRID
        self._alphas = _grid_axis(*self.alpha_range, ga)
        self._mus = _grid_axis(*self.mu_range, gm)
        self._i0 = (round(self._alphas[0] / ga), round(self._mus[0] / gm))
        na, nm = len(self._alphas), len(self._mus)
        self._na, self._nm = na, nm
        packs = np.empty((len(EKF_MODES), na, nm, _NPACK))
        self._modes = []
        for ia, a in enumerate(self._alphas):
            row = []
            for im, m in enumerate(self._mus):
                p = self.nominal.with_changes(alpha_deg=float(a), mu_c=float(m))
                modes = build_modes(p)
                row.append((p, modes))
                for k, mode in enumerate(EKF_MODES):
                    packs[k, ia, im] = _packed(p, self.dt, mode, modes)
            self._modes.append(row)
        d_a = np.gradient(packs, self._alphas, axis=1) if na > 1 else np.zeros_like(packs)
        d_m = np.gradient(packs, self._mus, axis=2) if nm > 1 else np.zeros_like(packs)
        grid = np.broadcast_to(
            np.stack(np.meshgrid(self._alphas, self._mus, indexing="ij"), axis=-1),
            (len(EKF_MODES), na, nm, 2),
        )
        self._table = np.concatenate([packs, d_a, d_m, grid], axis=-1)
        self._mode_index = {mode: k for k, mode in enumerate(EKF_MODES)}

    def _linearisation(self, mode: int) -> np.ndarray:
        """Packed model of ``mode`` at the grid point nearest the estimate and its derivatives
        in ``(alpha_deg, mu_c)``, plus that grid point (from the table)."""
        ia, im = self._cell()
        return self._table[self._mode_index[mode], ia, im]
