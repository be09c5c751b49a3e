"""``MPCController``: mode-aware linear MPC of the wedge clutch (the benchmark's Controller).

Formulation (why: the plant is piecewise affine, and every mode has an exact 1 ms ZOH model
that the simulator itself uses, so a linear MPC per mode is exact inside a mode, convex, and
solvable in a fraction of a millisecond; the mode changes only at the contact):

* **Fill** (modes ``home``/``open``, no contact): a condensed QP on the exact open-mode model
  discretised at a coarse step (``fill_dt`` 10 ms, horizon 20 = 0.2 s, long enough to see the
  whole braking manoeuvre). It drives the wedge angle to the contact angle plus a small
  overtravel (``fill_overtravel`` of motor angle), with the wedge angle bounded by that target
  at every step (soft): the plan accelerates at the current limit and brakes in time, so the
  plate is touched at a low speed (a soft arrival). The fill cannot be timed to ``t_fill`` (the
  preview is only 50 ms), so the clutch closes as fast as it can (0.22 s at 10 deg, 0.29 s at
  6 deg) and then holds a small preload.
* **Engaged** (contact): a condensed tracking QP on the exact 1 ms model of the slip the plant
  is in (``slip+`` or ``slip-``) over ``horizon`` steps, tracking
  ``clip(F_ref, preload, force_margin * force_limit)`` from ``info["reference_preview"]``, with
  ``|I| <= max_current`` (hard), ``0 <= F_n <= force_margin * force_limit`` (soft: slacks with
  quadratic + linear penalty, imposed at ``con_steps``) and a terminal cost from the discrete
  Riccati equation of the same slip model, so a 30 ms horizon still stabilises the unstable mode
  below the critical angle (the unconstrained solution is the infinite-horizon LQR; the sign
  flip of the static gain below alpha* is in the model). Near a resting plate (``|slip_speed|
  <= guard_speed``, e.g. the bench) the plan is kept inside its slip by soft guards (the wedge
  does not pass the plate's speed) and, in a slip that cannot return (``slip-`` cannot lower
  the force on a plate at rest, ``slip+`` cannot raise it), its overshoot past the reference
  is soft-bounded by ``overshoot``. The QP of each slip sign is built once per parameter set
  (:meth:`MPCController.prepare` builds both). The mode is the true one in the oracle setting,
  the Kalman filter's (:func:`mpc.model.contact_mode`) from the sensors.
* **Stick** (``qp_mode`` "stick"): the force stays put whatever the current inside the static
  friction cone. While the reference stays within ``stick_band`` of the stuck force or moves
  by less over the horizon, the current is held, inside the cone (no QP is solved: a stuck
  error below the band stays, as breaking away to correct it costs more). Else the QP of the
  slip the stick breaks into (``slip-`` to raise the force) takes over, its model's holding
  current shifted to the static friction's breakaway current.
* **Offset-free**: additive disturbance estimates enter the prediction and the equilibrium
  target (see :mod:`mpc.estimator`): from the true state in the oracle setting, from a
  mode-aware Kalman filter on ``[F_n, theta_m, omega_m]`` in the sensors setting.
* **Solvers**: ``daqp`` (default: a dense active-set QP solver, the fastest and most robust
  here), ``qrqp``, ``osqp`` (all ``casadi.conic``), ``ipopt`` (the SAME QP through
  ``casadi.nlpsol``, for a like-for-like speed comparison) and ``ipopt-nlp``: the nonlinear
  variant of :mod:`mpc.nmpc` with a smoothed contact, which takes over from the fill QP once the
  fill plan reaches the plate within the NLP's horizon and so plans the touch-down itself.
  Every returned solution is checked for feasibility (one plugin reports success on violated
  bounds when badly conditioned); a failed warm-started solve is retried cold.
* **Unknown geometry** (``adapt_contact``): if the wedge stops at the fill target without
  touching the plate, the target creeps on at ``fill_creep_speed`` until contact; at the first
  contact the model's coordinates are shifted so that its contact angle is where the plate was
  met (:func:`mpc.estimator.contact_shift`); the rest is left to the disturbance estimates.
* **Information**: the reference preview comes from ``info["reference_preview"]`` in both
  settings (it is the command, not a measurement); the sensors setting reads nothing else
  from ``info`` (measurements decoded from the observation by :mod:`mpc.measure`) except
  ``info["params"]`` when ``MPCConfig.params`` is None (then the model is the episode's true
  parameter set: pass ``params`` to model a nominal clutch).
* **Fallback**: when the solver still fails (or raises), the rest of the last successful plan
  of the same phase is used, else the phase's LQR law (clipped); ``last_stats["fallback"]`` is
  set. No exception of the solver leaves ``act``.
* **Decisions of several plant steps** (``decision_steps`` d > 1, the -v1 ids' 10 ms, sensors
  setting): one call per d plant steps; the tracking plan holds one current per block of d
  steps (move blocking on the exact 1 ms model: the cost and the force bounds stay on every
  1 ms step, which the metrics score, and the horizon keeps its length, 3 moves over 30 ms by
  default), the fill plans at ``fill_dt`` as before; the Kalman filter (and the adaptive MPC's
  EKF) run at 1 ms on the decision's readings ``info["plant_sensors"]`` and currents
  ``info["plant_current"]``, the last reading being the observation.
* **Per call** (sensors setting, daqp compiled): in a slip the Kalman update and the QP step
  (vectors from the updated estimate, solve, bound check) are one compiled call
  (:meth:`mpc.qp.CondensedQP.solve_filtered`); elsewhere (fill, stick, through CasADi) the two
  calls apart, the same numbers. The garbage collector is paused for the duration of
  ``act``. With ``decision_steps`` d > 1 in the oracle setting the true state is read at each
  decision and the disturbance observer compares it with the d-step prediction.
* **Bad samples**: a non-finite (NaN/inf) measurement, oracle state or reference preview is
  rejected at the input: the last good sample is held (the estimators skip the update), and
  ``last_stats["rejected"]`` names what was rejected (empty tuple otherwise).
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wedge_env.modes import (
    HOME,
    IN_CONTACT,
    MODE_KEYS,
    OM_WB,
    OPEN,
    SLIP_NEG,
    SLIP_POS,
    STICK,
    TH_M,
    TH_WB,
)
from wedge_env.params import WedgeClutchParams

from .config import INFORMATION, SOLVERS, MPCConfig
from .estimator import DisturbanceObserver, ModeAwareKalmanFilter, contact_shift
from .machinery import _build, _Machinery
from .measure import from_observation, plausible3
from .model import ENGAGED, NX, REDUCED, reduce_state
from .qp import SolveResult

__all__ = ["INFORMATION", "LOST_TRACK", "SOLVERS", "MPCConfig", "MPCController"]

#: the loss-of-track monitor (sensors setting): after ``after`` [s], while the reference's mean
#: (first-order filter, time constant ``tau`` [s]) exceeds ``min_ref`` [N], a mean measured
#: force error above ``fraction`` of it for ``hold`` [s] in a row means the loop lost track
LOST_TRACK = {"after": 0.5, "tau": 0.05, "min_ref": 200.0, "fraction": 0.5, "hold": 0.1}
_I_THWB = REDUCED.index(TH_WB)
_I_OMWB = REDUCED.index(OM_WB)
_I_THM = REDUCED.index(TH_M)


def _oracle_sample(info: dict[str, Any]) -> tuple[np.ndarray, int, float] | None:
    """``(xr, mode, F_n)`` from the oracle's ``info``, or None if any is not finite."""
    try:
        x = reduce_state(np.asarray(info["state"], dtype=float))
        force = float(info["F_n"])
        mode = MODE_KEYS.index(info["mode"])
    except (TypeError, ValueError, IndexError, KeyError):
        return None
    if not (np.all(np.isfinite(x)) and math.isfinite(force)):
        return None
    return x, mode, force


def _plant_field(info: Any, key: str, shape: tuple[int, ...]) -> np.ndarray | None:
    """``info[key]`` as a float array of ``shape``, or None if absent or of another shape."""
    try:
        a = np.asarray(info[key], dtype=float)
    except (KeyError, TypeError, ValueError, IndexError):
        return None
    return a if a.shape == shape else None


def _keys(info: Any) -> list[str]:
    try:
        return [str(k) for k in info]
    except TypeError:
        return []


@dataclass
class MPCController:
    """Mode-aware linear MPC (see the module docstring); implements the benchmark's Controller.

    ``act(observation, info)`` returns the action ``I / max_current`` in ``[-1, 1]``, shape
    (1,). ``last_stats`` after each call: ``status``, ``iterations``, ``wall_s`` (solver wall
    time [s]), ``cpu_s`` (its CPU time [s], not counting time the OS gave to other
    processes), ``act_s`` (whole call [s], wall), ``act_cpu_s`` (its CPU time [s]),
    ``fallback`` (bool), ``phase`` ("fill"/"track"),
    ``mode`` (the plant's mode: true in the oracle setting, estimated from the sensors),
    ``qp_mode`` (the mode of the model the QP predicted with: "open" in the fill, "slip+" or
    "slip-" in tracking, "stick" for a held stick without a QP), ``current`` [A], ``solver``,
    ``rejected`` (names of the inputs rejected as non-finite, or out of range
    (:data:`mpc.measure.MEASUREMENT_LIMITS`), at this call: ``"state"``, ``"observation"``,
    ``"reference_preview"``), ``lost_track`` (the loss-of-track monitor handed over to the PI
    baseline, :data:`LOST_TRACK`; then ``phase`` is "rescue"), and with ``decision_steps`` d > 1
    ``plant_readings`` (the 1 ms readings of ``info["plant_sensors"]`` the filters took before
    the observation's: d - 1 in a full decision, 0 without the field).

    In the sensors setting ``measure(observation, info) -> [F_n, theta_m, omega_m]`` extracts
    the measurements (default: :func:`mpc.measure.from_observation`).
    """

    config: MPCConfig = field(default_factory=MPCConfig)
    measure: Callable[[np.ndarray, dict], np.ndarray] | None = None
    last_stats: dict[str, Any] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        self._cache: dict[WedgeClutchParams, _Machinery] = {}
        self._mach: _Machinery | None = None
        self._forced_failures = 0
        self._rescue = None
        cfg = self.config
        if cfg.rescue and cfg.information == "sensors" and cfg.params is not None:
            from wedge_env.baselines import PIController

            self._rescue = PIController(
                cfg.params,
                cfg.max_current,
                dt=cfg.control_dt * cfg.decision_steps,
                information="sensors",
            )
        if self.config.params is not None:
            self.prepare()
        self.reset()

    @property
    def observes(self) -> str:
        """Information contract (:mod:`wedge_env.rollout`): "state" for the oracle setting."""
        return "state" if self.config.information == "oracle" else "sensors"

    @property
    def env_decision_steps(self) -> int:
        """Plant steps per env step the MPC is made for (``MPCConfig.decision_steps``; its
        models and filters step ``control_dt``): an env of another period is refused up front
        (:func:`wedge_env.rollout.check_fits`)."""
        return self.config.decision_steps

    @property
    def env_observation_shape(self) -> tuple[int, ...] | None:
        """The 9-entry ``"sensors"`` observation in the sensors setting with the default
        ``measure`` (a -v1 feature observation is refused up front); else any."""
        if self.config.information == "sensors" and self.measure is None:
            from wedge_env.task import SENSOR_OBS

            return (len(SENSOR_OBS),)
        return None

    @property
    def knows(self) -> str:
        """Information contract: "true" (info["params"]) when ``MPCConfig.params`` is None."""
        return "true" if self.config.params is None else "nominal"

    @classmethod
    def make(cls, **options: Any) -> MPCController:
        """``MPCController.make(solver="osqp", information="sensors", ...)``."""
        measure = options.pop("measure", None)
        return cls(MPCConfig(**options), measure)

    # ------------------------------------------------------------------ protocol
    def reset(self, seed: int | None = None) -> None:
        """Clear estimator, warm starts and the plan (the controller is deterministic)."""
        self._u_prev = 0.0
        self._plan: tuple[str, np.ndarray, int] | None = None
        self._phase = "fill"
        self._approach = False  # NLP variant: took over the last part of the fill
        self._shift = 0.0  # wedge-angle shift into the model's coordinates [rad]
        self._anchored = False
        self._fill_extra = 0.0  # creep of the fill target [units of theta_contact]
        self._fill_trim = 0.0  # the target's correction for the estimated plate [same units]
        self._creeping = False
        self._observer: DisturbanceObserver | None = None
        self._kf: ModeAwareKalmanFilter | None = None
        if self._mach is not None:
            self._mach.reset_tracks()
            self._mach.fill.reset()
        self._engaged: int | None = None  # the slip model of the last tracking solve
        self._slips_used: set[int] = set()  # the slip models tracked with in this episode
        self._mach_for_episode: _Machinery | None = None
        self._held: tuple[np.ndarray, int, float] | None = None  # last good oracle sample
        self._held_preview: np.ndarray | None = None
        self._y_force: float | None = None  # the last good measured force [N]
        self._lost = False  # the loop lost track: the PI baseline drives (_rescue_act)
        self._decided = False  # a decision was made in this episode (d > 1: _substeps)
        self._y_last: np.ndarray | None = None  # the last reading decoded by _estimate
        self._y_ok = False  # ... and it was plausible (every entry)
        self._pending: tuple | None = None  # a Kalman update prepared for the fused solve
        self._sub_rejected: tuple[str, ...] = ()
        self._steps, self._bad, self._e_ema, self._r_ema = 0, 0, 0.0, 0.0
        self.last_stats = {}
        if self.config.params is not None:  # the episode's filter, prepared here, not in act
            self._machinery({})

    def prepare(self, params: WedgeClutchParams | None = None) -> None:
        """Build (and cache) the models and solvers for ``params`` (default: the configured
        ones) ahead of the first ``act``, so that its wall time is not counted in the loop."""
        p = params if params is not None else self.config.params
        if p is None:
            raise ValueError("prepare() needs params when MPCConfig.params is None")
        if p not in self._cache:
            self._cache[p] = _build(self.config, p, ENGAGED)

    def force_failures(self, n: int = 1) -> None:
        """Test hook: the next ``n`` solves are treated as solver failures."""
        self._forced_failures = int(n)

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The action of this step (class docstring); ``last_stats["act_s"]`` and
        ``["act_cpu_s"]`` time the whole call, :meth:`_after_act` included."""
        t_start = time.perf_counter()
        c_start = time.process_time()
        # no collector pass inside the call: act makes no cyclic garbage of its own, and a
        # pass scans the caller's objects too (milliseconds once an episode's records pile up)
        collecting = gc.isenabled()
        if collecting:
            gc.disable()
        try:
            if self._lost:
                action = self._rescue_act(observation, info)
            else:
                self._sub_rejected = ()
                self._readings = 0
                if self.config.decision_steps > 1 and self._decided and self._kf is not None:
                    self._substeps(info)  # the sensors setting's 1 ms filter steps
                self._decided = True
                action = self._act(observation, info)
                self._after_act(observation, info)
                self._watch()
        finally:
            if collecting:
                gc.enable()
        self.last_stats["lost_track"] = self._lost
        if self.config.decision_steps > 1:
            self.last_stats["plant_readings"] = self._readings
        self.last_stats["act_cpu_s"] = time.process_time() - c_start
        self.last_stats["act_s"] = time.perf_counter() - t_start
        return action

    def _substeps(self, info: dict[str, Any]) -> None:
        """Decisions of d > 1 plant steps: the filters' 1 ms steps over the decision's plant
        steps but the last (whose reading is the observation, taken by :meth:`_act`), on its
        readings ``info["plant_sensors"]`` ((d, 3): ``[F_n, theta_m, omega_m]`` per plant step,
        NaN rows after the env's last) and currents ``info["plant_current"]`` (d,). Without
        them, the filters predict over the d - 1 steps with the held current."""
        d = self.config.decision_steps
        rows = _plant_field(info, "plant_sensors", (d, 3))
        currents = _plant_field(info, "plant_current", (d,))
        made = d
        if currents is not None:
            made = int(np.sum(np.isfinite(currents)))
        elif rows is not None:
            made = int(np.sum(np.any(np.isfinite(rows), axis=1)))
        bad = False
        for j in range(made - 1):
            u = self._u_prev
            if currents is not None and math.isfinite(currents[j + 1]):
                u = float(
                    np.clip(currents[j + 1], -self.config.max_current, self.config.max_current)
                )
            y = None if rows is None else rows[j]
            if y is not None and plausible3(y):
                self._kf.update(y, self._contact_hint())
                self._y_force = float(y[0])
            else:
                bad = bad or rows is not None
                y = None
            self._kf.predict(u)
            self._after_substep(y, u)
        if bad:
            self._sub_rejected = ("plant_sensors",)
        self._readings = 0 if rows is None else made - 1

    def _after_substep(self, y: np.ndarray | None, current: float) -> None:
        """Hook after a 1 ms filter step inside a decision (:meth:`_substeps`; the adaptive
        MPC's parameter EKF): reading ``y`` (None: rejected or absent), ``current`` [A] held
        over the next plant step."""

    def _rescue_act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The PI baseline's action once the loop has lost track (stats flag it)."""
        action = self._rescue.act(observation, info)
        u = float(action[0]) * self.config.max_current
        self._u_prev = u
        self.last_stats = {
            **self.last_stats,
            "status": "lost track: PI baseline",
            "iterations": 0,
            "wall_s": 0.0,
            "cpu_s": 0.0,
            "fallback": True,
            "phase": "rescue",
            "current": u,
            "rejected": (),
        }
        return action

    def _watch(self) -> None:
        """The loss-of-track monitor (:data:`LOST_TRACK`) on the measured force."""
        if self._rescue is None or self._y_force is None or self._held_preview is None:
            return
        lt, dt = LOST_TRACK, self.config.control_dt * self.config.decision_steps
        self._steps += 1
        a = min(dt / lt["tau"], 1.0)
        ref = float(self._held_preview[0])
        self._e_ema += a * (ref - self._y_force - self._e_ema)
        self._r_ema += a * (ref - self._r_ema)
        bad = (
            self._steps * dt > lt["after"]
            and self._r_ema > lt["min_ref"]
            and abs(self._e_ema) > lt["fraction"] * self._r_ema
        )
        self._bad = self._bad + 1 if bad else 0
        if self._bad * dt >= lt["hold"]:
            self._lost = True
            self._rescue.reset()

    def _after_act(self, observation: np.ndarray, info: dict[str, Any]) -> None:
        """Hook after the step's solve (the adaptive MPC's parameter EKF), timed in ``act``."""

    def _act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        cfg = self.config
        mach = self._machinery(info)
        rejected: list[str] = list(self._sub_rejected)
        x, mode, force = self._estimate(mach, observation, info, rejected)
        preview = self._preview(info, rejected)
        phase = "track" if IN_CONTACT[mode] or self._approach else "fill"
        wall, cpu, iters = 0.0, 0.0, 0
        w = np.zeros(NX)
        f_hi = cfg.force_margin * cfg.force_limit  # never ask for more than the bound
        engaged = OPEN
        for _ in range(2):  # a second pass only when the NLP variant takes over the approach
            if phase == "track":
                ref_n = np.minimum(np.maximum(preview[: cfg.horizon], cfg.preload), f_hi)
                engaged, breakaway = self._engaged_model(mach, mode, force, ref_n)
            if phase != self._phase:
                mach.reset_tracks() if phase == "track" else mach.fill.reset()
                self._plan = None
                self._phase = phase
            if phase == "track" and engaged == STICK:  # the force cannot move and need not
                u_hold = self._stick_hold(mach, force)
                qp, p = None, None
                res = SolveResult(
                    np.full(cfg.horizon, u_hold), np.zeros(2), "stick hold", 0, 0.0, True, 0.0
                )
                self._engaged = STICK
                break
            if phase == "track":
                track = mach.track_for(engaged)
                if self._engaged is not None and engaged != self._engaged:
                    track.qp.reset()  # its warm start is from an earlier stretch of contact
                self._engaged = engaged
                self._slips_used.add(engaged)
                qp = track.qp
                if x is None:  # the Kalman update fused with this QP (_estimate)
                    res, p, x = self._solve_filtered(qp, ref_n)
                    wall, cpu, iters = res.wall_s, res.cpu_s, max(res.iterations, 0)
                    break
                w, d_F = self._disturbance(mach, engaged)
                if breakaway:  # the plan must first overcome the static friction
                    w = w + mach.models.for_mode(engaged).B * breakaway
                ref = (ref_n - d_F) / cfg.force_scale
                p = qp.parameters(x, w, self._u_prev, ref)
            else:
                qp = mach.fill
                if x is None:  # the Kalman update fused with the fill QP (_estimate)
                    res, p, x = self._fill_filtered(mach, qp)
                    if res is not None:
                        wall, cpu, iters = res.wall_s, res.cpu_s, max(res.iterations, 0)
                        break
                    wall, cpu = self._fused_time  # the target began to creep: solved anew
                target, ramp = self._fill_target(mach, x)
                p = qp.parameters(x, np.zeros(NX), self._u_prev, target + ramp)
            try:
                if phase == "track":
                    res = qp.solve(p)
                else:
                    extra = float(self._fill_extra + self._fill_trim)
                    if self._creeping:  # the target ramps on: one shift per bounded step
                        extra = extra + ramp[np.asarray(qp.con_steps) - 1]
                    res = qp.solve(p, extra)
            except Exception as exc:  # any solver error goes to the fallback, never out of act
                res = SolveResult(
                    np.zeros(qp.N), np.zeros(2), f"error: {exc!r}"[:200], -1, 0.0, False
                )
                qp.reset()
            wall += res.wall_s
            cpu += res.cpu_s
            iters += max(res.iterations, 0)
            if phase == "fill" and mach.nonlinear and res.success and self._reaches(mach, p, res):
                self._approach = True  # the fill plan touches the plate within the NLP horizon
                phase = "track"
                continue
            break
        if self._forced_failures > 0:
            self._forced_failures -= 1
            res.success, res.status = False, "forced failure"
            if qp is not None:
                qp.reset()
        fallback = not res.success
        if not fallback:
            u = float(res.plan[0])
            self._plan = (phase, res.plan.copy(), 0)
        else:
            if p is None and phase == "track" and qp is not None:  # the fused path's
                w, d_F = self._disturbance(mach, engaged)
                p = qp.parameters(x, w, self._u_prev, (ref_n - d_F) / cfg.force_scale)
            u = self._fallback(mach, phase, engaged, x, w, p)
            if not math.isfinite(u):  # a corrupted estimate: hold the last current
                u = self._u_prev
        u = min(max(float(u), -cfg.max_current), cfg.max_current)
        self._u_prev = u
        if self._observer is not None:
            self._observer.applied(u)
        if self._kf is not None:
            self._kf.predict(u)
        self.last_stats = {
            "status": res.status,
            "iterations": iters if res.iterations >= 0 else -1,
            "wall_s": wall,
            "cpu_s": cpu,
            "fallback": fallback,
            "phase": phase,
            "mode": MODE_KEYS[mode],
            "qp_mode": MODE_KEYS[engaged],
            "current": u,
            "solver": cfg.solver,
            "rejected": tuple(rejected),
        }
        return np.array([u / cfg.max_current], dtype=np.float32)

    def _fill_filtered(self, mach: _Machinery, qp) -> tuple[SolveResult | None, None, np.ndarray]:
        """The fill's fused call (:meth:`_solve_filtered`) on the target of this step:
        ``(result, None, xr)``. Its target does not depend on the estimate unless the target
        begins to creep at this step (:meth:`_fill_target` on the updated estimate): then the
        QP's warm start is restored and the result is None (the caller solves anew, as the
        two calls apart would; ``_fused_time`` holds the fused call's wall and CPU time)."""
        if self._creeping:  # the ramp does not depend on the estimate
            target, ramp = self._fill_target(mach, None)
            extra = float(self._fill_extra + self._fill_trim) + ramp[np.asarray(qp.con_steps) - 1]
            return self._solve_filtered(qp, target + ramp, extra)
        target = mach.fill_target + self._fill_extra + self._fill_trim
        extra = float(self._fill_extra + self._fill_trim)
        warm = qp.warm_state()
        res, p, x = self._solve_filtered(qp, np.full(qp.N, target), extra)
        before = self._fill_extra
        self._fill_target(mach, x)  # may start the creep (then the target moves on)
        if not self._creeping:
            return res, p, x
        qp.set_warm_state(warm)
        self._fill_extra = before  # _fill_target is called again by the caller (creeping)
        self._fused_time = (res.wall_s, res.cpu_s)
        return None, p, x

    def _solve_filtered(
        self, qp, ref: np.ndarray, bound_shift: float | np.ndarray = 0.0
    ) -> tuple[SolveResult, None, np.ndarray]:
        """The Kalman update prepared by :meth:`_estimate` and the solve on its estimate in
        one call (:meth:`mpc.qp.CondensedQP.solve_filtered`): ``(result, None, xr)``. A
        solver error leaves the update done apart and the result failed (the fallback)."""
        kf = self._kf
        mode, yv = self._pending
        self._pending = None
        try:
            res, xi, P = qp.solve_filtered(
                kf.xi, kf.P, yv, kf.noise_variances, self._u_prev, ref, bound_shift, kf.shift
            )
        except Exception as exc:  # any solver error goes to the fallback, never out of act
            kf.finish(mode, yv)
            res = SolveResult(np.zeros(qp.N), np.zeros(2), f"error: {exc!r}"[:200], -1, 0.0, False)
            qp.reset()
        else:
            kf.take(mode, xi, P)
        return res, None, kf.x

    # ------------------------------------------------------------------ internals
    def _machinery(self, info: dict[str, Any]) -> _Machinery:
        if self._mach_for_episode is not None:
            return self._mach_for_episode
        p = self.config.params if self.config.params is not None else info["params"]
        mach = self._cache.get(p)
        if mach is None:
            mach = _build(self.config, p, ENGAGED)
            self._cache[p] = mach
        mach.reset_tracks()
        mach.fill.reset()
        self._mach = self._mach_for_episode = mach
        if self.config.information == "oracle":
            cfg = self.config
            self._observer = DisturbanceObserver(
                mach.models, cfg.disturbance_gain, cfg.decision_steps
            )
        else:
            self._kf = ModeAwareKalmanFilter(
                mach.models,
                np.asarray(self.config.kf_q_std),
                np.asarray(self.config.kf_r_std),
                adapt_contact=self.config.adapt_contact,
                speed_band=self.config.speed_band,
                compile=self.config.compile,
                per_mode=mach.kf_per_mode,
            )
        return mach

    def _engaged_model(
        self, mach: _Machinery, mode: int, force: float, ref: np.ndarray
    ) -> tuple[int, float]:
        """``(slip, breakaway)``: the slip model of the tracking QP for ``mode`` (module
        docstring) and an input offset [A] for it; slip ``STICK`` = no QP (the current held,
        :meth:`_stick_hold`). In slip its own model and no offset. In stick, when the reference
        ``ref`` [N] moves within the horizon (or the stick's own force drift ``k_wp R t
        slip_speed`` does) by more than ``stick_band``, the slip it breaks into to reach
        ``ref[-1]`` from the force ``force`` [N], with the offset that puts the model's holding
        current at the static friction's breakaway current; else ``STICK``."""
        if mode in ENGAGED:
            return mode, 0.0
        if mode != STICK:  # the NLP variant's approach
            return SLIP_POS, 0.0
        p, band = mach.models.params, self.config.stick_band
        drift = p.force_per_wedge_rad * p.slip_speed * len(ref) * self.config.control_dt
        gap = float(ref[-1]) - (force + drift)
        if abs(float(ref[-1] - ref[0])) + abs(drift) <= band or abs(gap) <= band:
            return STICK, 0.0
        s = -1 if gap > 0 else 1  # up: the wedge must outrun the plate (slip-)
        offset = p.equilibrium_current(force, s) - mach.static.equilibrium_current(force, s)
        return (SLIP_POS if s > 0 else SLIP_NEG), offset

    def _stick_hold(self, mach: _Machinery, force: float) -> float:
        """The current [A] of a stick with a steady reference: the force cannot follow small
        current changes, so the last current is held, kept inside the static friction cone of
        ``force`` [N] at rest (at least ``stick_margin`` of its width from either edge)."""
        lo = mach.static.equilibrium_current(force, 1)  # below: breaks into slip+
        hi = mach.static.equilibrium_current(force, -1)  # above: breaks into slip-
        m = self.config.stick_margin * (hi - lo)
        return float(np.clip(self._u_prev, lo + m, hi - m))

    def _disturbance(self, mach: _Machinery, engaged: int) -> tuple[np.ndarray, float]:
        """``(w, d_F)``: additive state disturbance and force offset [N] of slip ``engaged``."""
        if self._observer is not None:
            return self._observer.estimate(engaged)
        return mach.models.for_mode(engaged).B * self._kf.d_u, self._kf.d_F

    def _estimate(self, mach: _Machinery, observation, info, rejected: list[str]) -> tuple:
        """``(xr, mode, F_n)``: reduced state, mode, clamp force [N] (measured in the oracle
        setting, the filter's estimate from the sensors). A non-finite sample (or an unknown
        mode) is rejected: its name is appended to ``rejected``, the last good sample is held
        and the estimators are not updated."""
        if self.config.information == "oracle":
            sample = _oracle_sample(info)
            if sample is None:
                rejected.append("state")
                self._observer.skip()
                if self._held is None:  # nothing good seen yet: at rest at home
                    return np.zeros(NX), HOME, 0.0
                x, mode, force = self._held
                return x.copy(), mode, force
            x, mode, force = sample
            if IN_CONTACT[mode] and not self._anchored:
                self._anchored = True
                if self.config.adapt_contact:
                    self._shift = contact_shift(mach.models, x[_I_THWB], force)
            if self._shift:
                x[_I_THWB] += self._shift
                x[_I_THM] += mach.models.params.n * self._shift
            self._held = (x.copy(), mode, force)
            self._observer.update(x, mode, force)
            return x, mode, force
        measure = self.measure or from_observation
        y = np.asarray(measure(observation, info), dtype=float)
        self._y_last = y  # the step's reading (the adaptive MPC's EKF takes it too)
        self._y_ok = y.shape == (3,) and plausible3(y)  # finite and in range
        if self._y_ok:
            mode, yv = self._kf.prepare(y, self._contact_hint())
            self._y_force = float(y[0])
            if not self._approach and (mode in ENGAGED or not IN_CONTACT[mode]):
                qp = mach.track_for(mode).qp if mode in ENGAGED else mach.fill
                if getattr(qp, "_filtered", None) is not None:
                    # in a slip or the fill: the update runs fused with the QP (_act)
                    self._pending = (mode, yv)
                    return None, mode, None
            self._kf.finish(mode, yv)
        else:  # hold: the filter keeps its prediction from the last good sample
            rejected.append("observation")
            mode = self._kf.mode
        x = self._kf.x
        m = mach.models.for_mode(mode)
        return x, mode, float(m.C @ x + m.f0 + self._kf.d_F)

    def _contact_hint(self) -> int | None:
        """The contact mode the Kalman filter is told to use if in contact (None: its own
        estimate); :class:`mpc.adaptive.AdaptiveMPC` passes its parameter EKF's."""
        return None

    def _preview(self, info: dict[str, Any], rejected: list[str]) -> np.ndarray:
        """The reference preview [N]; a non-finite one is rejected (the last good one held).
        ValueError naming the field if ``info`` has none (not an env of this project's)."""
        try:
            field = info["reference_preview"]
        except (KeyError, TypeError, IndexError):
            raise ValueError(
                "info has no 'reference_preview' field (the MPC needs the reference preview "
                f"[N] of a wedge-clutch env; got fields {sorted(_keys(info))})"
            ) from None
        try:
            preview = np.asarray(field, dtype=float).ravel()
            good = preview.size > 0 and (
                math.isfinite(float(preview.sum())) or bool(np.isfinite(preview).all())
            )
        except (TypeError, ValueError):
            good = False
        if good:
            self._held_preview = preview
            return preview
        rejected.append("reference_preview")
        if self._held_preview is None:
            return np.full(self.config.horizon, self.config.preload)
        return self._held_preview

    def _fill_target(self, mach: _Machinery, x: np.ndarray) -> tuple[float, np.ndarray]:
        """The fill target [units of theta_contact] and its ramp over the fill horizon.

        Once the wedge has (nearly) stopped at the target without touching the plate (the
        plate is further than the model says), the target moves on at ``fill_creep_speed``
        (of the motor) until contact."""
        cfg = self.config
        N = cfg.fill_horizon
        creep = cfg.fill_creep_speed / mach.models.params.n / mach.theta_c  # [theta_c / s]
        if not self._creeping:
            target = mach.fill_target + self._fill_extra + self._fill_trim
            near = x[_I_THWB] / mach.theta_c >= target - 0.5 * (mach.fill_target - 1.0)
            self._creeping = bool(near and x[_I_OMWB] / mach.theta_c < creep)
        if not self._creeping:
            return mach.fill_target + self._fill_extra + self._fill_trim, np.zeros(N)
        self._fill_extra += creep * cfg.control_dt * cfg.decision_steps
        target = mach.fill_target + self._fill_extra + self._fill_trim
        return target, creep * cfg.fill_dt * np.arange(1, N + 1)

    def _reaches(self, mach: _Machinery, p: np.ndarray, res) -> bool:
        """NLP variant: the fill plan reaches the contact angle within the NLP's horizon."""
        cfg = self.config
        k = max(int(cfg.horizon * cfg.control_dt / cfg.fill_dt), 1)
        frow = np.zeros(NX)
        frow[_I_THWB] = 1.0
        theta = mach.fill.predict_output(p, res.plan, frow, 0.0)[:k]
        return bool(np.max(theta) >= mach.theta_c)

    def _fallback(self, mach: _Machinery, phase: str, engaged: int, x, w, p) -> float:
        """Rest of the last plan of this phase, else the phase's LQR law."""
        if self._plan is not None and self._plan[0] == phase:
            _, plan, age = self._plan
            age += 1
            period = self.config.control_dt * self.config.decision_steps
            per = 1 if phase == "track" else max(int(round(self.config.fill_dt / period)), 1)
            idx = age // per
            if idx < plan.size:
                self._plan = (phase, plan, age)
                return float(plan[idx])
        if phase == "track" and engaged == STICK:
            return self._u_prev  # a stick holds its current
        if phase == "track":
            track = mach.track_for(engaged)
            S, s0 = track.tmap
            r = p[2 * NX + 1]
            K = track.K
        else:
            S, s0 = mach.fill_map
            r = mach.fill_target + self._fill_extra + self._fill_trim
            K = mach.K_fill
        ss = S @ np.concatenate([[r], w]) + s0
        return float(ss[NX] - K @ (x - ss[:NX]))
