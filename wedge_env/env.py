"""``WedgeClutchEnv``: the Gymnasium env of clamp-force tracking with self-lock termination."""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import task
from .decide import Plant, at, decide, observe, potential
from .drive import DriveKernel, uses_drive
from .modes import MODE_KEYS, output_force
from .params import WedgeClutchParams
from .stepping import BatchKernel, Discretisation
from .task import INFO_PREVIEW_STEPS, Episode, TaskConfig, make_config, observation_space
from .threads import limit_blas_threads

#: parameter sets whose discretisation an env keeps (nominal + a few randomised ones)
DISC_CACHE_SIZE = 8
#: dtype kinds accepted as actions: bool, complex, strings and objects are refused
REAL_KINDS = ("f", "i", "u")


def action_to_unit(action: Any) -> float:
    """The action as a float in ``[-1, 1]`` (clipped); not real, non-finite or misshaped ->
    ValueError."""
    if type(action) is np.ndarray and action.size == 1 and action.dtype.kind in REAL_KINDS:
        a = float(action.item())
    else:
        arr = np.asarray(action) if not isinstance(action, str | bytes) else None
        if arr is None or arr.dtype.kind not in REAL_KINDS:
            raise ValueError(f"action must be a real number or shape (1,) array, got {action!r}")
        if arr.size != 1:
            raise ValueError(f"action must have shape (1,), got {np.shape(action)}")
        a = float(arr.reshape(-1)[0])
    if not (-np.inf < a < np.inf):
        raise ValueError(f"action must be finite, got {action!r}")
    return -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)


def _rows(rows: list[tuple], d: int) -> np.ndarray:
    """``rows`` (the plant steps' readings) as a (d, 3) array, NaN rows after the last one."""
    out = np.array(rows)
    if len(rows) == d:
        return out
    pad = np.full((d, 3), np.nan)
    pad[: len(rows)] = out
    return pad


class WedgeClutchEnv(gym.Env):
    """Clamp-force tracking with a self-reinforcing wedge clutch (exact hybrid simulation).

    ## Description

    A DC motor drives, through a worm gear, a wedge that clamps a slipping clutch pack
    (docs/model.md). Starting at rest on the home stop, the current must close the 2 mm clearance,
    make contact and then track a clamp-force reference while the plate slips. The friction on
    the wedge reinforces the actuation: below the critical angle ``alpha* = arctan(mu_c)``
    (6.84 deg for ``mu_c = 0.12``) the slipping clutch is open-loop unstable and the force runs
    away (self-lock) unless the controller holds it. The plant is simulated exactly: every mode
    is affine, each 1 ms step is a matrix exponential, and mode switches (release, contact,
    separation, stick/slip) are located inside the step.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the motor current over the next step is
    ``action * max_current`` (default 5 A). Out-of-range actions are clipped; non-finite,
    non-real (bool, complex, string, object) or misshaped actions raise ``ValueError``.

    ## Observation Space

    ``Box(-100, 100, (d,), float32)``, every entry scaled to order 1 (scales in
    :mod:`wedge_env.task`) and clipped to the bounds.

    ``observation="sensors"`` (default, d = 9; what the prototype measures):

    | Num | Observation | Scale |
    |-----|-------------|-------|
    | 0 | clamp force ``F_n`` (+ optional sensor noise) | 5 kN |
    | 1 | motor angle ``theta_m`` | 20 rad |
    | 2 | motor speed ``omega_m`` | 200 rad/s |
    | 3 | last current / ``max_current`` | 1 |
    | 4 | reference ``F_ref(t)`` | 5 kN |
    | 5-8 | reference at ``t + 5, 10, 20, 50 ms`` | 5 kN |

    With ``encoder_counts=N`` the motor angle (entry 1) is what an incremental encoder of ``N``
    counts per revolution reports, ``floor(theta_m / p) p`` with ``p = 2 pi / N`` [rad], and
    the motor speed (entry 2) is the difference of two readings over ``control_dt`` (0 at
    reset); None (default) gives the exact angle and speed.

    ``observation="state"`` (d = 12, for oracle controllers): ``theta_m`` (20 rad), ``omega_m``
    (200 rad/s), ``theta_wb`` (0.2 rad), ``omega_wb`` (2 rad/s), ``S_cp`` (0.5 mm), ``v_cp``
    (0.05 m/s), last current / ``max_current``, then the reference and its preview as above.

    ``observation="features"`` (d = 13, :data:`wedge_env.task.FEATURE_OBS`, the v1 ids; built
    from the sensor observation of each plant step by :func:`wedge_env.task.features`):

    | Num | Observation | Scale |
    |-----|-------------|-------|
    | 0 | measured force, mean over the env step's plant steps (at reset: the reading) | 5 kN |
    | 1 | error ``e = F_ref - F_avg`` | 1 kN |
    | 2 | its change since the last env step | 1 kN |
    | 3 | its integral, ``+= e count control_dt``, clipped to ``INT_CLIP`` = 0.5 kN s | 1 kN s |
    | 4-7 | motor angle, motor speed, last action, ``F_ref(t)``: sensor entries 1-4 | as there |
    | 8-11 | ``F_ref(t + 5, 10, 20, 50 ms) - F_ref(t)`` | 1 kN |
    | 12 | ``t / episode_seconds`` | 1 |

    ``info`` (after reset and every step): ``"t"`` [s] (time after the step), ``"state"`` (6,)
    true state [SI], ``"mode"`` (``"home"``, ``"open"``, ``"slip+"``, ``"slip-"``, ``"stick"``),
    ``"F_n"`` [N], ``"reference"`` [N] (``F_ref(t)``), ``"reference_preview"`` (50,) [N]
    (``F_ref(t + k control_dt)``, ``k = 1..50``), ``"current"`` [A] (over the last step, 0 at
    reset), ``"params"`` (the episode's ``WedgeClutchParams``), ``"termination"`` (``""``,
    ``"self_lock"`` or ``"overload"``); these at the env step's last plant step. With
    ``decision_steps`` > 1 a step's info also has its plant steps: ``"plant_t"`` [s],
    ``"plant_F_n"`` [N] (noise-free) and ``"plant_current"`` [A], arrays of length
    ``decision_steps`` on every step (so gymnasium's vector envs can stack them), NaN after the
    step's last plant step (a step that ends the episode early): ``np.isfinite(info["plant_t"])``
    marks the plant steps made (the 1 ms metrics come from these). Every step's info has
    ``"plant_sensors"``, (``decision_steps``, 3): per plant step the sensor readings the
    observation and the features are built from, [measured ``F_n`` with the sensor noise [N],
    encoder angle ``theta_m`` [rad], encoder speed ``omega_m`` [rad/s]] (the exact angle and
    speed without ``encoder_counts``), NaN rows after the step's last plant step
    (:data:`wedge_env.decide.PLANT_SENSORS`; what a sensors controller's estimator may run on
    at 1 ms while it decides every ``decision_steps`` ms).
    A plant whose friction varies (``params.friction_varies``: the fade ids, docs/model.md) also
    has ``"mu_c"`` (the friction in effect over the next plant step), ``"slip_speed"`` [rad/s]
    (the driveline's, a state), ``"slip_stable"`` (whether the slip model is stable now,
    ``tan(alpha) > mu_c``) and ``"temperature"`` [K] (the pack's); true information
    (``observes="state"`` fields of :mod:`wedge_env.rollout`).

    ## Rewards

    Per step ``r = -min(w_track e^2 + w_current u^2 + w_rate (u - u_prev)^2, reward_clip)`` with
    ``e = (F_n - F_ref) / max(F_final, 500 N)`` (the episode's holding force, as in the RMSE
    metric of docs/task.md) and ``u`` the clipped action. Defaults: ``w_track = 1``,
    ``w_current = 1e-3``, ``w_rate = 1e-2``, ``reward_clip = 4``, so ``r`` lies in ``[-4, 0]``.
    On termination ``termination_penalty`` is subtracted; by default ``reward_clip`` times the
    steps left, so crashing never beats any continuation.

    In general (the v1 ids), per env step over its plant steps ``k``: ``r = -min(mean_k cost_k +
    w_rate (u - u_prev)^2, reward_clip) + shaping`` with ``cost_k = w_abs |e_k| + w_track e_k^2
    + w_current u^2`` (v0: one plant step, ``w_abs = 0``: the formula above, bit for bit).
    ``fill_force`` > 0 [N]: before ``t_fill`` (``F_ref = 0``) ``cost_k = w_pre min(|F_n -
    fill_force| / fill_force, 1)`` instead. ``w_fill`` > 0: ``shaping = shaping_gamma Phi(s') -
    Phi(s)``, ``Phi = w_fill min(max(theta_m, 0) / 15 rad, 1)`` of the observed motor angle and
    ``Phi = 0`` after a termination. The default penalty is ``reward_clip`` times the env steps
    left (plant steps left / ``decision_steps``). See :class:`wedge_env.task.RewardWeights`.

    ## Starting State

    ``start="home"`` (default): all zero, the wedge on its home stop. ``start="contact"``: at
    rest at the contact angle. Reset options: ``{"start": ...}``, ``{"initial_force": F}`` (at
    rest in the slip equilibrium holding ``F`` [N]), or ``{"initial_state": x, "initial_mode":
    key}``. ``contact_start_prob`` (0 by default) is the fraction of resets (drawn from
    ``np_random`` after the episode's other draws) that start at contact instead of ``start``
    (reset options with a start of their own win). The reference is drawn at reset:
    ``"engagement"`` (default, paper Fig. 7: zero during the fill until ``t_fill`` in [0.25,
    0.35] s, a ramp to ``F_1`` in [0.5, 2] kN, from ``t_2`` in [0.6, 0.9] s a ramp to ``F_2`` in
    [3, 6] kN, ramps at 5-20 kN/s), ``"step"``, ``"random"`` (piecewise constant) or a user
    callable ``t -> F_ref`` [N].

    ## Episode End

    Terminated when ``F_n > force_limit`` (default 25 kN); ``info["termination"]`` is
    ``"self_lock"`` if the episode's slip model is unstable (``params.slip_stable`` False; with
    varying friction: at that instant, ``info["slip_stable"]``), else ``"overload"``; ``step()``
    then raises ``RuntimeError`` until ``reset()``. Truncated after
    ``episode_seconds`` (1.5 s = 1500 plant steps; the registered -v0 ids also have
    ``max_episode_steps=1500``). With ``decision_steps`` > 1 an env step ends at the plant step
    that terminates (or truncates), and the episode has ``ceil(1500 / decision_steps)`` env
    steps (the -v1 ids: 150, registered as their ``max_episode_steps``; give
    ``max_episode_steps`` to ``gym.make`` with another ``decision_steps``).

    ## Arguments

    Any ``WedgeClutchParams`` field (e.g. ``alpha_deg=6.5``), or ``params=`` a
    ``WedgeClutchParams``: an explicit ``params`` is used as given, and a field keyword that
    disagrees with it (an id's registered ``alpha_deg`` included) raises ``ValueError`` naming
    both values (give the keyword equal to it to override an id's value); with ``randomize``
    (the random ids) its randomized fields are drawn per episode and must lie in their ranges;
    ``reference`` ("engagement" | "step" | "random" | callable),
    ``reference_ranges`` (engagement draw ranges), ``observation`` ("sensors" | "state"),
    ``max_current`` [A] (5), ``control_dt`` [s] (1e-3), ``episode_seconds`` [s] (1.5),
    ``force_limit`` [N] (25e3), ``start`` ("home"), ``randomize`` (dict field -> (lo, hi) drawn
    uniformly per episode, or None), ``w_track``, ``w_current``, ``w_rate``, ``reward_clip``,
    ``termination_penalty``, ``w_abs``, ``fill_force`` [N], ``w_pre``, ``w_fill``,
    ``shaping_gamma`` (in [0, 1]; the agent's gamma) (see Rewards), ``decision_steps`` (int in
    ``[1, episode steps]``, plant steps of ``control_dt`` per env step, the action held; 1),
    ``contact_start_prob`` (in [0, 1]; 0), ``sensor_noise`` (std of the force sensor noise [N],
    0 = off),
    ``encoder_counts`` (int counts per motor revolution of the angle sensor, None = exact),
    ``on_zeno`` ("raise" | "truncate": if the integrator raises ``ZenoError``, too many switches
    in one step, hold the state and truncate the episode with ``info["zeno"] = True``),
    ``render_mode`` (None | "rgb_array": a plot of force vs reference, current and mode, at
    the plant steps),
    ``blas_threads`` (numpy's and scipy's OpenBLAS threads, set at construction, default 1, see
    :mod:`wedge_env.threads`; None leaves them alone).
    Invalid values raise ``ValueError`` naming the argument (``max_current`` <= 1 kA,
    ``force_limit`` <= 10 MN, ``control_dt`` <= 0.1 s, ``episode_seconds`` <= 1 h, at most
    ``MAX_PLANT_STEPS`` = 3.6e6 plant steps per episode, :mod:`wedge_env.limits`;
    ``reference_ranges`` forces in ``[0, force_limit)``, rates in ``(0, 2e6]`` N/s, times inside
    the episode; a step too long for the parameters' fastest mode, more than
    ``MAX_SUB_INTERVALS`` guard sub-intervals, is refused when the env is made).

    ## Version History

    * v0 and v1, the fade ids (issue 24): ``WedgeClutchFade-v1`` and
      ``WedgeClutchFadeRandom-v1``, the v1 design on a plant whose friction changes inside an
      engagement (docs/model.md), and their 1 ms twins ``WedgeClutchFade-v0`` and
      ``WedgeClutchFadeRandom-v0`` (v0 design):
      at 7.0 deg a driveline of 0.5 kg m^2 slipping at 100 rad/s is braked by the clutch, and
      the mu-v curve raises ``mu`` from 0.118 (``alpha*`` 6.73 deg, stable) through tan(7 deg)
      = 0.1228 as the slip speed falls below about 60 rad/s (self-locking before the end of
      the engagement); the pack heats and ``mu`` falls by 3e-4 per K. The random family draws
      ``mu_c``, ``dmu_v``, ``J_d`` and ``slip_speed`` per episode. New params fields (default
      off: every other id unchanged, bit for bit): ``J_d``, ``c_d``, ``n_faces``, ``dmu_v``,
      ``omega_v``, ``dmu_dT``, ``C_th``, ``h_th``, ``T_amb``, ``T_0``; new info fields
      ``mu_c``, ``slip_speed``, ``slip_stable``, ``temperature`` on these plants only.
    * v1: the task design for RL from scratch (issue 10), same physics as v0 and the same
      metrics (at 1 ms): ``decision_steps=10`` (10 ms decisions: the credit for the fill is 20
      decisions away, not 200), ``observation="features"`` (what a tracking controller needs;
      the averaging divides the 20 N noise by about 3), the reward ``|e| + e^2`` (a gradient
      near zero error) with ``reward_clip=2``, ``w_rate=0.01``, ``w_current=0``, the preload
      target before ``t_fill`` (``fill_force=100``, ``w_pre=0.2``: without it policies arrived
      0.2-0.3 s late), the fill shaping (``w_fill=2``, ``shaping_gamma=0.98``), the prototype's
      sensors (``sensor_noise=20``, ``encoder_counts=4096``), ``on_zeno="truncate"``.
      Kwargs: :data:`wedge_env.registration.DESIGN_V1`.
    * v0: initial version (``encoder_counts`` added later, default off: results unchanged);
      unchanged by v1 (its new kwargs default to v0's behaviour, bit for bit).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self, render_mode: str | None = None, blas_threads: int | None = 1, **kwargs: Any
    ) -> None:
        if blas_threads is not None:
            limit_blas_threads(blas_threads)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.config: TaskConfig = make_config(**kwargs)
        cfg = self.config
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = observation_space(cfg)
        self.control_dt = cfg.control_dt
        self.max_current = cfg.max_current
        self.force_limit = cfg.force_limit
        self.episode_seconds = cfg.episode_seconds
        self.n_steps = cfg.n_steps
        self.params: WedgeClutchParams = cfg.params
        self.reference = None
        self.episode: Episode | None = None
        self._discs: OrderedDict = OrderedDict()
        self._engine_for(cfg.params)  # the nominal discretisation: bad step sizes fail here
        #: varying friction (docs/model.md): a DriveKernel per episode holds omega_s and T
        self._drive = uses_drive(cfg.params, cfg.randomize)
        self._s = Plant(np.array([0.0] * 7 + [1.0]), 0, n_ref=cfg.n_steps)
        self._features = cfg.observation == "features"
        self._history: dict[str, list] = {}
        self._renderer = None  # wedge_env.render.EpisodeRenderer, made by the first render()

    # ------------------------------------------------------------------ discretisation cache
    def _engine_for(self, params: WedgeClutchParams) -> BatchKernel:
        """The stepping engine (one clutch) of ``params`` (cached, least recently used)."""
        engine = self._discs.get(params)
        if engine is None:
            engine = BatchKernel(1, self.control_dt, Discretisation(params), self.config.on_zeno)
            self._discs[params] = engine
            if len(self._discs) > DISC_CACHE_SIZE:
                self._discs.popitem(last=False)
        else:
            self._discs.move_to_end(params)
        return engine

    @property
    def state(self) -> np.ndarray:
        """Current true state (6,) [SI] (a copy)."""
        return self._s.z[:6].copy()

    @property
    def mode(self) -> str:
        """Current mode key."""
        return MODE_KEYS[self._s.mode]

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        cfg = self.config
        ep = task.initial(cfg, self.np_random, options)
        self.episode = ep
        self.params = ep.params
        self.reference = ep.reference
        if self._drive:
            self._engine = DriveKernel(1, self.control_dt, cfg.on_zeno)
            self._engine.set_envs(np.zeros(1, dtype=np.intp), [ep.params])
        else:
            self._engine = self._engine_for(ep.params)
        z = np.zeros(8)
        z[:6] = ep.x0
        z[7] = 1.0
        s = self._s = Plant(
            z,
            ep.mode0,
            grid=ep.grid.tolist(),
            noise=None if ep.noise is None else ep.noise.tolist(),
            inv_scale=ep.inv_scale,
            t_fill=float(ep.reference.t_fill),
            n_ref=cfg.n_steps,
        )
        s.x = ep.x0.copy()
        s.force = output_force(self._engine.modes(0), ep.mode0, s.x)
        if self._drive:
            self._engine.force[0] = s.force
        if cfg.encoder_counts is not None:
            s.enc = task.encoder_angle(cfg, z[0])  # no earlier reading: speed 0
        if self._features:
            s.mem = task.FeatureMemory.zeros()
        self._done = False
        self._grid = ep.grid
        self._ref_obs = ep.ref_obs
        self._term_kind = ep.termination
        if cfg.weights.fill > 0:
            s.phi = potential(cfg, s)
        obs = self._observe()
        info = self._info(0.0, 0, s.x, s.force, 0.0, "")
        if self.render_mode is not None:
            self._history = {"t": [0.0], "F": [s.force], "ref": [info["reference"]], "I": [0.0]}
            self._history["mode"] = [s.mode]
        return obs, info

    def step(self, action: Any):
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode terminated: call reset() before step()")
        cfg = self.config
        a = action_to_unit(action)
        current = a * self.max_current
        s = self._s
        s.z[6] = current
        d = cfg.decision_steps
        trace = np.full((3, d), np.nan) if d > 1 else None
        sensors: list[tuple] = []
        record = self._record if self.render_mode is not None else None
        r, terminated, truncated, zeno, _ = decide(
            cfg, self._engine, s, a, self.n_steps, traces=trace, record=record, sensors=sensors
        )
        obs = self._observe()
        termination = ""
        if terminated:
            termination = self._term_kind
            if self._drive:  # the slip model's stability at that instant
                termination = "overload" if self._engine.slip_stable()[0] else "self_lock"
            self._done = True
        k = s.k
        info = self._info(k * self.control_dt, min(k, s.n_ref), s.x, s.force, current, termination)
        info["plant_sensors"] = _rows(sensors, d)
        if trace is not None:
            info["plant_t"], info["plant_F_n"], info["plant_current"] = trace
        if zeno:
            info["zeno"] = True
        return obs, float(r), bool(terminated), bool(truncated), info

    # ------------------------------------------------------------------ views of the task core
    def _observe(self) -> np.ndarray:
        """The observation now (after ``k`` plant steps)."""
        s = self._s
        out = np.empty(self.observation_space.shape, np.float32)
        return observe(self.config, s, self._ref_obs[min(s.k, s.n_ref)], out)

    def _record(self, s: Plant) -> None:
        """Add a plant step to the render history."""
        h = self._history
        h["t"].append(s.k * self.control_dt)
        h["F"].append(s.force)
        h["ref"].append(at(s, s.grid))
        h["I"].append(float(s.z[6]))
        h["mode"].append(s.mode)

    def _info(self, t: float, k: int, x: np.ndarray, force: float, current: float, term: str):
        preview = self._grid[k + 1 : k + 1 + INFO_PREVIEW_STEPS].copy()
        mode = MODE_KEYS[self._s.mode]
        out = task.info(t, x, mode, force, self._s.grid[k], preview, current, self.params, term)
        if self._drive:
            out.update(self._engine.info(0))
        return out

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from .render import EpisodeRenderer

            self._renderer = EpisodeRenderer()
        return self._renderer(self._history, self.params, self.episode_seconds)

    def close(self) -> None:
        self._history = {}
