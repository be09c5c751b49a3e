"""What :class:`mpc.controller.MPCController` builds from one parameter set (``_Machinery``):
the prediction models, the tracking QP of each slip, the fill QP and the fallback LQR gains."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from wedge_env.modes import OM_WB, OPEN, SLIP_POS, TH_WB
from wedge_env.params import WedgeClutchParams

from .config import MPCConfig
from .estimator import _ROWS_OPEN, kf_matrices, kf_update_function, measurement_rows
from .model import ENGAGED, NX, REDUCED, PredictionModels, lqr, steady_state_map
from .nmpc import SmoothedContactNLP
from .qp import QP_SOLVERS, CondensedQP, QPWeights

_I_THWB = REDUCED.index(TH_WB)
_I_OMWB = REDUCED.index(OM_WB)


def _default_con_steps(N: int) -> tuple[int, ...]:
    steps, k = [], 1
    while k < N:
        steps.append(k)
        k *= 2
    return (*steps, N)


@dataclass(frozen=True)
class _Track:
    """The tracking QP of one slip model, its equilibrium map and its LQR gain (fallback)."""

    qp: Any  # CondensedQP, or SmoothedContactNLP in the "ipopt-nlp" variant
    tmap: tuple[np.ndarray, np.ndarray]
    K: np.ndarray


@dataclass
class _Machinery:
    """Everything built from one parameter set: models, QPs, fallback gains. The tracking QP of
    each slip sign is built on first use (:meth:`track_for`)."""

    cfg: MPCConfig
    models: PredictionModels
    tracks: dict[int, _Track]
    fill: CondensedQP
    fill_map: tuple[np.ndarray, np.ndarray]
    K_fill: np.ndarray
    fill_target: float  # wedge angle [units of theta_contact]
    theta_c: float
    nonlinear: bool  # the engaged phase is the smoothed-contact NLP (it also sees contact)
    static: WedgeClutchParams  # the parameters with mu_c = mu_s (the static friction cone)
    kf_per_mode: tuple | None = None  # the Kalman filter's matrices (sensors setting)

    def track_for(self, mode: int) -> _Track:
        """The tracking QP of slip ``mode`` (the NLP variant has one, on slip+, for both)."""
        if self.nonlinear:
            mode = SLIP_POS
        t = self.tracks.get(mode)
        if t is None:
            t = self.tracks[mode] = _build_track(self.cfg, self.models, mode)
        return t

    @property
    def track(self):
        """The slip+ tracking QP."""
        return self.track_for(SLIP_POS).qp

    def reset_tracks(self) -> None:
        for t in self.tracks.values():
            t.qp.reset()


def _build_track(cfg: MPCConfig, models: PredictionModels, mode: int) -> _Track:
    """Tracking QP on the slip model ``mode``, force output in units of force_scale."""
    if mode not in ENGAGED:
        raise ValueError(f"the tracking QP predicts with slip+ or slip-, got mode {mode!r}")
    Fs = cfg.force_scale
    m = models.for_mode(mode)
    row, off = m.C / Fs, m.f0 / Fs
    qx = np.asarray(cfg.q_state, dtype=float)
    Q = cfg.q_force * np.outer(row, row) + np.diag(qx)
    P, K = lqr(m, Q, cfg.r_current)
    tmap = steady_state_map(m, row, off)
    N = cfg.horizon
    steps = cfg.con_steps if cfg.con_steps is not None else _default_con_steps(N)
    weights = QPWeights(
        cfg.q_force, qx, cfg.r_current, cfg.r_rate, P, cfg.slack_weight, cfg.slack_weight / 100
    )
    if cfg.solver == "ipopt-nlp":
        qp = SmoothedContactNLP(
            open_model=models.open_dt,
            slip_model=m,
            N=N,
            force_scale=Fs,
            target_map=tmap,
            weights=weights,
            force_hi=cfg.force_margin * cfg.force_limit,
            i_max=cfg.max_current,
            eps=cfg.contact_smoothing,
            max_iter=cfg.max_iter,
        )
    else:
        guards = []
        ss = models.params.slip_speed
        if cfg.mode_guard and abs(ss) <= cfg.guard_speed:
            # s (slip_speed - omega_wb) >= 0, in force_scale per step
            s = 1.0 if mode == SLIP_POS else -1.0
            scale = models.params.force_per_wedge_rad * cfg.control_dt / Fs
            g_row = np.zeros(NX)
            g_row[_I_OMWB] = -s * scale
            guards.append((g_row, s * scale * ss, 0.0))
            if s * ss <= 0.0:  # one way: the force cannot return (slip- cannot lower it)
                margin = cfg.overshoot / Fs  # s (y_k - r_k) + margin >= 0
                guards.append((s * row, s * off + margin, -s))
        qp = CondensedQP(
            model=m,
            N=N,
            out_row=row,
            out_off=off,
            target_map=tmap,
            weights=weights,
            i_max=cfg.max_current,
            bounds=(0.0, cfg.force_margin * cfg.force_limit / Fs),
            solver=cfg.solver,
            max_iter=cfg.max_iter,
            con_steps=steps,
            guards=tuple(guards),
            compile=cfg.compile,
            block=cfg.decision_steps,
        )
        if cfg.information == "sensors" and cfg.solver in QP_SOLVERS:
            # the Kalman update of this slip and the QP on its estimate in one call
            H, off = measurement_rows(models, mode)
            qp.bind_filter(kf_update_function(), H, off, np.ones(3), m.B, Fs)
    return _Track(qp, tmap, K)


def _build_fill(cfg: MPCConfig, models: PredictionModels, theta_c: float, nonlinear: bool):
    """``(fill QP, its equilibrium map, LQR gain, target)``: the open model at the coarse step,
    wedge angle in units of ``theta_c`` (the contact angle [rad])."""
    p = models.params
    mf = models.open_fill
    frow = np.zeros(NX)
    frow[_I_THWB] = 1.0 / theta_c
    qfx = np.asarray(cfg.q_fill_state, dtype=float)
    Qf = cfg.q_fill * np.outer(frow, frow) + np.diag(qfx)
    Pf, Kf = lqr(mf, Qf, cfg.r_fill)
    fmap = steady_state_map(mf, frow, 0.0)
    target = 1.0 + cfg.fill_overtravel / (p.n * theta_c)
    fill = CondensedQP(
        model=mf,
        N=cfg.fill_horizon,
        out_row=frow,
        out_off=0.0,
        target_map=fmap,
        weights=QPWeights(
            cfg.q_fill, qfx, cfg.r_fill, 0.0, Pf, cfg.slack_weight, cfg.slack_weight / 100
        ),
        i_max=cfg.max_current,
        bounds=(-np.inf, target),
        solver="ipopt" if nonlinear else cfg.solver,
        max_iter=cfg.max_iter,
        con_steps=None,  # the braking bound is needed at every step
        shift_warm=False,
        compile=cfg.compile,
    )
    if cfg.information == "sensors" and cfg.solver in QP_SOLVERS:
        # the Kalman update out of contact and the fill QP on its estimate in one call
        H, off = measurement_rows(models, OPEN)
        fill.bind_filter(kf_update_function(), H, off, _ROWS_OPEN, np.zeros(NX), 1.0, fill=True)
    return fill, fmap, Kf, target


def _build(
    cfg: MPCConfig,
    p: WedgeClutchParams,
    engaged: tuple[int, ...] = (SLIP_POS,),
    fill_of: _Machinery | None = None,
):
    """The machinery of ``p`` with the tracking QPs of the slips ``engaged`` built. ``fill_of``:
    a machinery of the same geometry (the open mode does not see the friction) whose fill QP
    is shared (the adaptive MPC's grid points of one angle)."""
    models = PredictionModels.build(p, cfg.control_dt, cfg.fill_dt)
    nonlinear = cfg.solver == "ipopt-nlp"
    theta_c = p.theta_contact
    frictionless = {"mu_c": 0.0, "mu_s": 0.0}
    if fill_of is not None and fill_of.models.params.replace(**frictionless) == p.replace(
        **frictionless
    ):
        fill, fmap, Kf, target = fill_of.fill, fill_of.fill_map, fill_of.K_fill, fill_of.fill_target
    else:
        fill, fmap, Kf, target = _build_fill(cfg, models, theta_c, nonlinear)
    static = p.replace(mu_c=p.mu_s)
    mach = _Machinery(cfg, models, {}, fill, fmap, Kf, target, theta_c, nonlinear, static)
    if cfg.information == "sensors":
        mach.kf_per_mode = kf_matrices(models)
    for mode in engaged:
        mach.track_for(mode)
    return mach
