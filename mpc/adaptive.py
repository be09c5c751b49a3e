"""``AdaptiveMPC``: the mode-aware MPC from the sensors on a plant whose angle and friction it
does not know (the benchmark's ``mpc``; contract ``observes="sensors"``, ``knows="nominal"``).

It is :class:`mpc.controller.MPCController` in the sensors setting (mode-aware Kalman filter with
offset-free disturbance estimates, condensed QP on the exact 1 ms model of the slip, fill QP)
plus the CasADi EKF of :mod:`mpc.ekf`, which estimates ``(alpha_deg, mu_c)`` online from the
measured force and motor angle and speed. In contact the EKF's contact mode (``slip+``,
``slip-`` or ``stick``, with the estimated angle and friction) is the mode of the Kalman
filter and of the QP. The MPC predicts with the estimate: once the estimate is
confident (std below ``switch_std``) and off the current model's grid cell, the models and QPs
are switched to the estimate snapped to a grid (``grid`` steps, anchored at the nominal, so a
plant equal to the nominal keeps the nominal model). Every grid point of ``model_range`` is
built at construction (models, both slips' QPs, fill QP), and with the default range coarse
points beyond its angles out to ``alpha_range`` (``outer_alpha_step``, plants outside the
family): ``act`` builds nothing; an estimate outside the prepared points predicts with the
nearest one (the disturbance estimates take up the rest). Construction ends with
``gc.freeze()`` (process-wide: the objects built so far leave the garbage collector's passes,
which otherwise took milliseconds inside an act). At a switch the Kalman filter's state is
carried over into the new model's coordinates (its contact anchor moves with the new contact
angle) and its disturbance estimates restart at zero.

Construction needs only the nominal parameters (``AdaptiveMPC(params)``) or an env id
(:meth:`AdaptiveMPC.for_env`: the id's parameters, centred in its randomisation ranges).
"""

from __future__ import annotations

import gc
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from wedge_env.modes import IN_CONTACT, TH_M, TH_WB
from wedge_env.params import WedgeClutchParams

from .config import MPCConfig
from .controller import MPCController
from .ekf import ParameterEKF
from .estimator import ModeAwareKalmanFilter
from .machinery import _Machinery
from .measure import from_observation, plausible
from .model import NX, REDUCED

_I_THWB = REDUCED.index(TH_WB)
_I_THM = REDUCED.index(TH_M)
#: force-sensor noise std [N] the filters are tuned for (a load cell at 1 kHz)
SENSOR_NOISE = 20.0
#: the fill's target follows the estimated angle only beyond this fraction of a grid step
#: from the model's grid point (within it the grid point's own contact angle: on a plant at a
#: grid point the estimate's noise moved the touch-down for the worse)
FILL_TRIM_BAND = 0.5
#: default half-widths (alpha [deg], mu_c) of the prepared model grid around the nominal
MODEL_SPAN = (2.0, 0.03)


@dataclass
class AdaptiveMPC(MPCController):
    """MPC with online estimates of the wedge angle and the friction (module docstring).

    ``AdaptiveMPC(params, grid=..., ...)``; the remaining ``MPCController`` options go in
    ``config`` (its ``information`` is forced to ``"sensors"``, its ``params`` to ``params``).
    ``last_stats`` adds ``alpha_hat`` [deg], ``mu_hat`` and ``model`` (the grid point in use).
    """

    params: WedgeClutchParams = field(default_factory=WedgeClutchParams)
    #: grid of the MPC's models: (alpha [deg], mu_c [-]) steps
    grid: tuple[float, float] = (0.1, 0.01)
    #: ranges ((alpha lo, hi) [deg], (mu_c lo, hi)) of the grid points prepared at
    #: construction; None: the nominal +- :data:`MODEL_SPAN`, inside the estimates' bounds
    model_range: tuple[tuple[float, float], tuple[float, float]] | None = None
    #: with the default ``model_range``: coarse wedge-angle step [deg] of further grid points
    #: prepared beyond its angles out to ``alpha_range`` (plants outside the family: predicting
    #: with the nearest fine point left 4-7 % RMSE at 5.5 and 12 deg); None: none
    outer_alpha_step: float | None = 0.5
    #: the estimate's std (alpha [deg], mu_c) under which the model is switched to it
    switch_std: tuple[float, float] = (0.05, 0.002)
    #: before contact: the angle's std [deg] under which the fill's model is switched to it
    fill_switch_std: float = 0.3
    #: bounds of the estimates (alpha [deg], mu_c)
    alpha_range: tuple[float, float] = (5.0, 12.0)
    mu_range: tuple[float, float] = (0.06, 0.18)
    #: force-sensor noise std [N] the filters assume
    sensor_noise: float = SENSOR_NOISE
    #: measurement noise std of the motor angle [rad] and speed [rad/s] the filters assume
    motor_std: tuple[float, float] = (1e-4, 1e-2)
    #: the same for the parameter EKF: it leans on the angle, as a speed differenced from an
    #: encoder's counts (about 1.5 rad/s per count at 4096 counts/rev and 1 ms) misleads it
    ekf_motor_std: tuple[float, float] = (5e-4, 10.0)
    #: before contact: the fill aims at the contact angle of the estimated wedge angle itself
    #: (once its std is below ``fill_switch_std``), not of the model's grid point
    fill_trim: bool = True
    #: the fill approaches the contact angle of this wedge angle [deg] (the nearest plate
    #: the controller allows for) and then creeps on until contact; None: the nominal angle
    fill_alpha_deg: float | None = None
    ekf_options: dict[str, Any] = field(default_factory=dict)

    observes = "sensors"
    knows = "nominal"

    def __post_init__(self) -> None:
        if not isinstance(self.params, WedgeClutchParams):
            raise ValueError(f"params must be a WedgeClutchParams, got {self.params!r}")
        if not (self.grid[0] > 0 and self.grid[1] > 0):
            raise ValueError(f"grid steps must be > 0, got {self.grid!r}")
        if not self.sensor_noise > 0:
            raise ValueError(f"sensor_noise must be > 0 N, got {self.sensor_noise!r}")
        r_std = (float(self.sensor_noise), *map(float, self.motor_std))
        self.config = replace(
            self.config, information="sensors", params=self.params, kf_r_std=r_std
        )
        from threadpoolctl import threadpool_limits

        # small matrices: a multi-threaded BLAS only spins (6 ms per 8x8 solve when shared)
        with threadpool_limits(1, user_api="blas"):
            self.ekf = ParameterEKF(
                self.params,
                self.config.control_dt,
                self.alpha_range,
                self.mu_range,
                r_std=(float(self.sensor_noise), *map(float, self.ekf_motor_std)),
                **{
                    "speed_band": self.config.speed_band,
                    "compile": self.config.compile,
                    **self.ekf_options,
                },
            )
            super().__post_init__()
            self._prepare_grid()
        # the thousands of objects built above are moved out of the garbage collector's passes
        # (a full pass over them took milliseconds inside an act)
        gc.collect()
        gc.freeze()

    @classmethod
    def for_env(cls, env_id: str, decision_steps: int | None = None, **options: Any) -> AdaptiveMPC:
        """The adaptive MPC for a registered env id (-v0 or -v1) made with ``env_kwargs`` (an
        option): its nominal parameters are the id's, with randomised fields at the centre of
        their ranges (:func:`wedge_env.registration.nominal_params`), and its filters assume the
        id's force-sensor noise (``sensor_noise``, at least :data:`SENSOR_NOISE`). It decides
        every ``decision_steps`` plant steps (None: the id's, e.g. 10 for a -v1 id: run it on
        ``gym.make(env_id, observation="sensors")``; 1: on the id's 1 ms sensors plant,
        :func:`wedge_env.decision.plant_env`), set into ``config`` (an option)."""
        import gymnasium as gym

        from wedge_env.registration import nominal_params, registered_ids

        if env_id not in registered_ids():
            raise ValueError(f"unknown env id {env_id!r}; choose from {sorted(registered_ids())}")
        env_kwargs = options.pop("env_kwargs", None)
        params, max_current = nominal_params(env_id, env_kwargs)
        kwargs = {**gym.spec(env_id).kwargs, **(env_kwargs or {})}
        if "sensor_noise" not in options:  # the id's force-noise spec, at least the tuned 20 N
            noise = kwargs.get("sensor_noise") or 0.0
            options["sensor_noise"] = max(float(noise), SENSOR_NOISE)
        if decision_steps is None:
            decision_steps = kwargs.get("decision_steps", 1)
        config = options.pop("config", None) or MPCConfig()
        options["config"] = replace(config, information="sensors", decision_steps=decision_steps)
        return cls(params=params, **options)

    # ------------------------------------------------------------------ protocol
    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.ekf.reset()
        self._model_key = (0, 0)
        self._ekf_failed = False
        if self.fill_alpha_deg is not None:  # start the fill target at the nearest plate
            near = self.params.replace(alpha_deg=self.fill_alpha_deg)
            self._fill_extra = near.theta_contact / self.params.theta_contact - 1.0

    def _after_act(self, observation: np.ndarray, info: Any) -> None:
        """The parameter EKF's step and the model switch, after the MPC's own step (inside
        the timed ``act``)."""
        y = self._y_last  # the reading _act decoded from this observation
        if y is None:
            y = np.asarray((self.measure or from_observation)(observation, info), dtype=float)
            self._y_ok = False
        self._y_last = None
        if not self._y_ok:
            y = np.where(plausible(y), y, np.nan)  # the EKF skips an out-of-range entry
        if not self._ekf_step(y, float(self._u_prev)) or self._ekf_failed:
            self.last_stats["rejected"] = (*self.last_stats["rejected"], "ekf")
        self._ekf_failed = False
        self.last_stats["alpha_hat"] = self.ekf.alpha_deg
        self.last_stats["mu_hat"] = self.ekf.mu_c
        p = self._mach.models.params
        self.last_stats["model"] = (p.alpha_deg, p.mu_c)

    def _after_substep(self, y: np.ndarray | None, current: float) -> None:
        """The parameter EKF's 1 ms step inside a decision (d > 1), and the model switch."""
        if not self._ekf_step(np.full(3, np.nan) if y is None else y, current):
            self._ekf_failed = True

    def _ekf_step(self, y: np.ndarray, current: float) -> bool:
        """The parameter EKF's step on reading ``y`` (NaN entries skipped) with ``current``
        [A] held over the next plant step, then the model switch; False if the EKF failed
        (its last good estimate kept)."""
        contact = self._kf is not None and IN_CONTACT[self._kf.mode]
        if self._kf is not None and self.ekf.R[0] != self._kf.noise_std**2:
            self.ekf.R[0] = self._kf.noise_std**2  # the online estimate of the force noise
        ok = True
        try:
            self.ekf.step(y, contact, current, self._kf.mode if contact else None)
        except (np.linalg.LinAlgError, FloatingPointError):  # keep the last good estimate
            ok = False
        self._maybe_switch()
        return ok

    # ------------------------------------------------------------------ internals
    def _contact_hint(self) -> int:
        """In contact the Kalman filter and the QP use the EKF's contact mode."""
        return self.ekf.contact_mode()

    def _prepare_grid(self) -> None:
        """Build the machinery of every grid point of ``model_range`` (:meth:`_grid_params`)."""
        from .machinery import _build
        from .model import ENGAGED

        rng = self.model_range
        if rng is None:
            (sa, sm), p = MODEL_SPAN, self.params
            rng = (
                (
                    max(p.alpha_deg - sa, self.alpha_range[0]),
                    min(p.alpha_deg + sa, self.alpha_range[1]),
                ),
                (max(p.mu_c - sm, self.mu_range[0]), min(p.mu_c + sm, self.mu_range[1])),
            )
        (a_lo, a_hi), (m_lo, m_hi) = rng
        if not (a_lo <= a_hi and m_lo <= m_hi):
            raise ValueError(f"model_range must be ((lo, hi), (lo, hi)), got {rng!r}")
        ga, gm = self.grid
        self._key_lo = (
            math.ceil((a_lo - self.params.alpha_deg) / ga - 1e-9),
            math.ceil((m_lo - self.params.mu_c) / gm - 1e-9),
        )
        self._key_hi = (
            math.floor((a_hi - self.params.alpha_deg) / ga + 1e-9),
            math.floor((m_hi - self.params.mu_c) / gm + 1e-9),
        )
        self._key_lo = tuple(min(k, 0) for k in self._key_lo)
        self._key_hi = tuple(max(k, 0) for k in self._key_hi)
        lo_m, hi_m = self._key_lo[1], self._key_hi[1]
        inner = list(range(self._key_lo[0], self._key_hi[0] + 1))
        outer: list[int] = []
        if self.outer_alpha_step is not None and self.model_range is None:
            if not self.outer_alpha_step > 0:
                raise ValueError(f"outer_alpha_step must be > 0 deg, got {self.outer_alpha_step!r}")
            n = max(int(round(self.outer_alpha_step / ga)), 1)
            nominal = self.params.alpha_deg
            k = self._key_lo[0] - n
            while nominal + k * ga >= self.alpha_range[0] - 1e-9:
                outer.append(k)
                k -= n
            k = self._key_hi[0] + n
            while nominal + k * ga <= self.alpha_range[1] + 1e-9:
                outer.append(k)
                k += n
        self._alpha_keys = sorted(inner + outer)
        for ka in self._alpha_keys:
            row = [self._grid_params((ka, km)) for km in range(lo_m, hi_m + 1)]
            # the fill QP is shared along the friction axis (the open mode has no friction)
            first = next((self._cache[p] for p in row if p in self._cache), None)
            for p in row:
                if p not in self._cache:
                    self._cache[p] = _build(self.config, p, ENGAGED, fill_of=first)
                else:
                    self._cache[p].track_for(ENGAGED[-1])  # both slips built
                first = first or self._cache[p]

    def _grid_params(self, key: tuple[int, int]) -> WedgeClutchParams:
        if key == (0, 0):
            return self.params
        a = self.params.alpha_deg + key[0] * self.grid[0]
        mu = self.params.mu_c + key[1] * self.grid[1]
        return self.params.with_changes(alpha_deg=a, mu_c=mu)

    def _maybe_switch(self) -> None:
        if self._kf is None:
            return
        sa, sm = self.ekf.std
        if self.fill_trim and not self._kf._anchored:
            if self._kf.noise_std <= self._kf.force_std:
                self._trim_fill(sa)
            else:  # a force sensor noisier than its spec (estimated): the grid point's target
                self._fill_trim = 0.0  # (at 60 and 100 N the trim cost more than it gave)
        ka = self._key_of(self.ekf.alpha_deg, self.params.alpha_deg, self.grid[0], 0)
        km = self._key_of(self.ekf.mu_c, self.params.mu_c, self.grid[1], 1)
        if not self._kf._anchored:  # before contact only the angle is observable
            if sa > self.fill_switch_std:
                return
            km = self._model_key[1]
        elif sa > self.switch_std[0] or sm > self.switch_std[1]:
            return
        if (ka, km) == self._model_key:
            return
        self._model_key = (ka, km)
        self._switch(self._grid_params((ka, km)))

    def _trim_fill(self, sa: float) -> None:
        """Before contact, once the angle's std ``sa`` [deg] is below ``fill_switch_std``: the
        fill target moves to the contact angle of the estimated wedge angle (the model's grid
        point is up to half a grid step off: 0.4 % of the contact angle at 0.07 deg, which
        the wedge met at speed); within :data:`FILL_TRIM_BAND` of a step of it, none."""
        if sa > self.fill_switch_std:
            return
        mach = self._mach
        alpha_hat = self.ekf.alpha_deg
        if abs(alpha_hat - mach.models.params.alpha_deg) <= FILL_TRIM_BAND * self.grid[0]:
            self._fill_trim = 0.0  # at the grid point: its own contact angle
            return
        tan_hat = math.tan(math.radians(alpha_hat))
        ratio = mach.models.params.tan_alpha / tan_hat  # theta_c(estimate) / theta_c(model)
        self._fill_trim = (ratio - 1.0) * mach.fill_target

    def _key_of(self, value: float, nominal: float, step: float, i: int) -> int:
        """Grid index of ``value`` with a hysteresis of 0.15 steps around the current one."""
        cur = self._model_key[i]
        off = (value - nominal) / step
        lo, hi = self._key_lo[i], self._key_hi[i]
        if i == 0 and not lo <= cur <= hi:  # at a coarse outer point: its own hysteresis
            n = max(int(round(self.outer_alpha_step / step)), 1)
            if abs(off - cur) < 0.65 * n:
                return cur
        elif abs(off - cur) < 0.65:
            return cur
        key = int(round(off))
        if i == 0 and not lo <= key <= hi and len(self._alpha_keys) > hi - lo + 1:
            return min(self._alpha_keys, key=lambda k: abs(k - off))  # the nearest outer point
        return min(max(key, lo), hi)

    def _switch(self, p: WedgeClutchParams) -> None:
        """Predict with ``p`` from now on; carry the Kalman filter over."""
        old: ModeAwareKalmanFilter = self._kf
        old_mach: _Machinery = self._mach
        mach = self._cache[p]  # prepared at construction (_prepare_grid)
        mach.reset_tracks()
        mach.fill.reset()
        kf = ModeAwareKalmanFilter(
            mach.models,
            np.asarray(self.config.kf_q_std),
            np.asarray(self.config.kf_r_std),
            adapt_contact=self.config.adapt_contact,
            speed_band=self.config.speed_band,
            compile=self.config.compile,
            per_mode=mach.kf_per_mode,
        )
        # once anchored at the contact, the anchor moves with the model's contact angle
        delta = mach.theta_c - old_mach.theta_c if old._anchored else 0.0
        kf.xi = old.xi.copy()
        kf.xi[_I_THWB] += delta
        kf.xi[_I_THM] += p.n * delta
        kf.xi[NX:] = 0.0  # disturbances of the old model's error: restart
        kf.P = old.P.copy()
        kf.P[NX:, :] = 0.0
        kf.P[:, NX:] = 0.0
        kf.P[NX:, NX:] = np.diag([1e-6, 1e2])
        kf.mode, kf._started, kf._anchored = old.mode, old._started, old._anchored
        kf.shift = old.shift + delta
        kf._evidence, kf._pre, kf._post = old._evidence, list(old._pre), list(old._post)
        kf.revisions = old.revisions
        kf._set_noise(old.noise_std)
        self._kf = kf
        self._mach = self._mach_for_episode = mach
        self._plan = None
