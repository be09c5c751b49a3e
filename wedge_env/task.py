"""The clamp-force tracking task: ONE functional core shared by the single and the vector env.

Split like gymnasium's functional envs. :class:`TaskConfig` (built from the env kwargs by
:func:`make_config`) holds everything but the random draws; then

* :func:`initial`: an episode's draws (parameters, reference, initial state, sensor noise);
* :func:`transition`: the exact hybrid step of one clutch or of ``N`` (the stepping engine
  :class:`wedge_env.stepping.BatchKernel`: one kernel product, located switches);
* :func:`observation`, :func:`terminal`, :func:`info`: what the agent sees after a step;
* the reward and the decision level (``decision_steps`` plant steps per env step, 1 for the -v0
  ids): :func:`plant_cost` per plant step and :func:`decision_reward` per env step, the feature
  observation (:data:`FEATURE_OBS`) from the sensor readings with its memory
  :class:`FeatureMemory` (:func:`force_reading`, :func:`feature_add`, :func:`features`), also
  used by :class:`wedge_env.decision.DecisionAdapter` on a 1 ms env.

Every function takes Python floats (one env) or numpy arrays over envs (the vector env) alike;
the envs only keep their state (scalars, or columns over envs) and call these. New observation
terms, reward terms and kwargs go here (and into :data:`_TASK_KWARGS` / :class:`TaskConfig`).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from .limits import check_plant_steps
from .modes import MODE_KEYS, build_modes, enter_contact, initial_state, output_force
from .params import WedgeClutchParams
from .reference import (
    ENGAGEMENT_RANGES,
    CallableReference,
    check_engagement_ranges,
    draw_engagement,
    draw_random,
    draw_step,
)
from .stepping import ZenoError

# ----------------------------------------------------------------------------- observation
#: force scale of the observation [N] (the sensors' range is 0.5-6 kN)
FORCE_SCALE = 5000.0
#: scales of the state ``[theta_m, omega_m, theta_wb, omega_wb, S_cp, v_cp]`` in the observation
#: [rad, rad/s, rad, rad/s, m, m/s]: contact is at theta_m ~ 18-30 rad, theta_wb ~ 0.1-0.2 rad;
#: S_cp = 5e-4 m is 6.5 kN of plate force at the default k_wp
STATE_SCALE = (20.0, 200.0, 0.2, 2.0, 5e-4, 0.05)
#: reference preview offsets of the observation [s] (besides the reference at t itself)
PREVIEW_S = (0.005, 0.010, 0.020, 0.050)
#: number of future reference values in ``info["reference_preview"]``
INFO_PREVIEW_STEPS = 50
#: keys of ``info`` after reset and every step (see :func:`info`)
INFO_KEYS = (
    "t",
    "state",
    "mode",
    "F_n",
    "reference",
    "reference_preview",
    "current",
    "params",
    "termination",
)
#: every observation entry is clipped to [-OBS_BOUND, OBS_BOUND] (the Box bounds)
OBS_BOUND = 100.0
#: observation layouts, by name
SENSOR_OBS = ("F_n", "theta_m", "omega_m", "current", "F_ref") + tuple(
    f"F_ref+{int(round(s * 1e3))}ms" for s in PREVIEW_S
)
STATE_OBS = (
    "theta_m",
    "omega_m",
    "theta_wb",
    "omega_wb",
    "S_cp",
    "v_cp",
    "current",
    "F_ref",
) + SENSOR_OBS[5:]
#: the decision-level feature observation (``observation="features"``), built from the sensor
#: readings of the decision's plant steps by :func:`features`
FEATURE_OBS = (
    (
        "F_avg/5kN",
        "e/1kN",
        "de/1kN",
        "int_e/(1kN s)",
        "theta_m/20rad",
        "omega_m/200rad/s",
        "u_prev",
        "F_ref/5kN",
    )
    + tuple(f"dF_ref+{int(round(s * 1e3))}ms/1kN" for s in PREVIEW_S)
    + ("t/1.5s",)
)
OBSERVATIONS = {"sensors": SENSOR_OBS, "state": STATE_OBS, "features": FEATURE_OBS}
#: force scale of the tracking error in the features [N]
ERROR_SCALE = 1000.0
#: the integral of the error in the features is clipped to +-INT_CLIP [kN s]
INT_CLIP = 0.5
#: motor angle [rad] at which the fill potential of the shaping saturates (a round scale below
#: the contact angles of 18-30 rad, not a plant-derived gain)
FILL_ANGLE = 15.0
#: tolerance [s] of "before t_fill" (as the tracking window of the metrics)
T_FILL_TOL = 1e-12
#: reference kinds drawn per episode
REFERENCES = ("engagement", "step", "random")
STARTS = ("home", "contact")
#: upper bounds of the task kwargs [A, N, s] (physical ranges: far beyond the prototype)
MAX_CURRENT = 1e3
MAX_FORCE_LIMIT = 1e7
MAX_EPISODE_SECONDS = 3600.0
#: smallest force used to normalise the tracking error [N]
MIN_FORCE_SCALE = 500.0

_INV_F = 1.0 / FORCE_SCALE
_INV_TH = 1.0 / STATE_SCALE[0]
_INV_OM = 1.0 / STATE_SCALE[1]
_INV_STATE = 1.0 / np.array(STATE_SCALE)

_TASK_KWARGS = (
    "params",
    "reference",
    "reference_ranges",
    "observation",
    "max_current",
    "control_dt",
    "episode_seconds",
    "force_limit",
    "start",
    "randomize",
    "w_track",
    "w_current",
    "w_rate",
    "reward_clip",
    "termination_penalty",
    "sensor_noise",
    "on_zeno",
    "encoder_counts",
    "decision_steps",
    "contact_start_prob",
    "w_abs",
    "fill_force",
    "w_pre",
    "w_fill",
    "shaping_gamma",
)
#: what the envs do when the integrator raises ZenoError (too many switches in one step)
ON_ZENO = ("raise", "truncate")


@dataclass(frozen=True)
class RewardWeights:
    """Reward per env step ``-min(mean_k cost_k + w_rate (u - u_prev)^2, clip) + shaping`` over
    the decision's plant steps ``k`` with ``cost_k = w_abs |e_k| + w_track e_k^2 + w_current
    u^2``, ``e_k = (F_n - F_ref) / max(F_final, 500 N)`` (true force) and ``u`` the action
    (current / max_current); with one plant step per env step and ``w_abs = 0`` the v0 reward
    ``-min(w_track e^2 + w_current u^2 + w_rate (u - u_prev)^2, clip)``.

    ``fill_force`` > 0 [N]: before ``t_fill`` (where ``F_ref = 0``) ``cost_k = w_pre
    min(|F_n - fill_force| / fill_force, 1)`` instead (arrive at contact with a light preload).
    ``fill`` > 0: potential-based shaping ``shaping_gamma Phi(s') - Phi(s)`` with ``Phi = fill
    min(max(theta_m, 0) / FILL_ANGLE, 1)`` of the observed motor angle, ``Phi = 0`` after a
    termination (a potential: the optimal policy is unchanged). On termination
    ``termination_penalty`` is subtracted; ``None`` means ``clip`` times the env steps left (a
    crash costs as much as the worst reward for the rest of the episode, so it never pays)."""

    track: float = 1.0
    current: float = 1e-3
    rate: float = 1e-2
    clip: float = 4.0
    termination_penalty: float | None = None
    abs: float = 0.0
    fill_force: float = 0.0
    pre: float = 1.0
    fill: float = 0.0
    shaping_gamma: float = 0.99


@dataclass(frozen=True)
class TaskConfig:
    """Everything an episode of the task depends on (all but the random draws)."""

    params: WedgeClutchParams
    reference: str | Callable
    reference_ranges: Mapping[str, tuple[float, float]] | None
    observation: str
    max_current: float
    control_dt: float
    episode_seconds: float
    force_limit: float
    start: str
    randomize: tuple[tuple[str, float, float], ...]
    weights: RewardWeights
    sensor_noise: float
    on_zeno: str = "raise"
    #: counts per motor revolution of the incremental encoder of the sensor observation
    #: (None: the exact angle and speed)
    encoder_counts: int | None = None
    #: plant steps of ``control_dt`` per env step (the action is held over them)
    decision_steps: int = 1
    #: fraction of the resets that start at rest at contact instead of ``start``
    contact_start_prob: float = 0.0

    @property
    def n_steps(self) -> int:
        """Control (plant) steps per episode."""
        return int(round(self.episode_seconds / self.control_dt))

    @property
    def n_decisions(self) -> int:
        """Env steps per episode: ``ceil(n_steps / decision_steps)``."""
        return -(-self.n_steps // self.decision_steps)

    @property
    def preview_steps(self) -> tuple[int, ...]:
        """Reference preview offsets of the observation, in control steps."""
        return tuple(max(1, int(round(s / self.control_dt))) for s in PREVIEW_S)

    @property
    def grid_length(self) -> int:
        """Length of the per-episode reference grid ``F_ref(k control_dt)``."""
        return self.n_steps + 1 + max(INFO_PREVIEW_STEPS, *self.preview_steps)

    @property
    def obs_dim(self) -> int:
        return len(OBSERVATIONS[self.observation])


def _real(value: Any) -> bool:
    """A real number (numpy scalars included), not a bool."""
    return not isinstance(value, bool | np.bool_) and isinstance(value, numbers.Real)


def _positive(name: str, value: Any) -> float:
    if not _real(value) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if value <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return float(value)


def _nonnegative(name: str, value: Any) -> float:
    if not _real(value) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return float(value)


def _counts(name: str, value: Any) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be a positive int or None, got {value!r}")
    if not 1 <= value <= 2**31:
        raise ValueError(f"{name} must be in [1, 2**31], got {value!r}")
    return int(value)


def _int_in(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an int, got {value!r}")
    if not lo <= value <= hi:
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")
    return int(value)


def _unit(name: str, value: Any) -> float:
    if not _real(value) or not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a number in [0, 1], got {value!r}")
    return float(value)


def _choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    if value not in options:
        raise ValueError(f"{name} must be one of {options}, got {value!r}")
    return value


def _randomize(base: WedgeClutchParams, spec: Any) -> tuple[tuple[str, float, float], ...]:
    if spec is None:
        return ()
    if not isinstance(spec, Mapping):
        raise ValueError(f"randomize must be a dict field -> (lo, hi) or None, got {spec!r}")
    fields = WedgeClutchParams.field_names()
    out = []
    for name, rng in spec.items():
        if name not in fields:
            raise ValueError(f"randomize: unknown WedgeClutchParams field {name!r}")
        try:
            lo, hi = (float(v) for v in rng)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"randomize[{name!r}] must be a pair (lo, hi), got {rng!r}") from exc
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"randomize[{name!r}] must be finite with lo <= hi, got {rng!r}")
        out.append((name, lo, hi))
    for corner in ("lo", "hi"):
        draws = {n: (lo if corner == "lo" else hi) for n, lo, hi in out}
        try:
            base.replace(**draws)
        except ValueError as exc:
            raise ValueError(
                f"randomize range gives invalid parameters at its {corner}: {exc}"
            ) from exc
    return tuple(out)


def _explicit_params(base: WedgeClutchParams, overrides: dict, randomize: Any) -> dict:
    """The field keywords (an id's registered ones or given) next to an explicit ``params``: each
    must agree with it (else ValueError naming both values); a randomized field's keyword is
    dropped (drawn per episode) and ``params`` must hold a value in its range."""
    fields = WedgeClutchParams.field_names()
    drawn = (
        {k: v for k, v in randomize.items() if k in fields}
        if isinstance(randomize, Mapping)
        else {}
    )
    for name, value in overrides.items():
        if name in drawn:
            continue
        mine = getattr(base, name)
        if getattr(base.replace(**{name: value}), name) != mine:
            raise ValueError(
                f"params.{name} = {mine!r} conflicts with {name} = {value!r} (the env id's "
                f"registered value or a keyword): give {name}={mine!r} as well to run at it"
            )
    for name, rng in drawn.items():
        try:
            lo, hi = (float(v) for v in rng)
        except (TypeError, ValueError):
            continue  # _randomize names the bad range
        mine = getattr(base, name)
        if not lo <= mine <= hi:
            raise ValueError(
                f"params.{name} = {mine!r} lies outside randomize[{name!r}] = [{lo:g}, {hi:g}], "
                f"drawn per episode: give randomize=None (or a range holding it) to run at it"
            )
    return {k: v for k, v in overrides.items() if k not in drawn}


def make_config(**kwargs: Any) -> TaskConfig:
    """Validate the env kwargs (see :class:`wedge_env.env.WedgeClutchEnv`) into a config.

    Unknown names and invalid values raise ``ValueError`` naming them.
    """
    fields = set(WedgeClutchParams.field_names())
    unknown = set(kwargs) - fields - set(_TASK_KWARGS)
    if unknown:
        raise ValueError(f"unknown WedgeClutchEnv argument(s): {sorted(unknown)}")
    base = kwargs.get("params")
    if base is None:
        base = WedgeClutchParams()
    elif not isinstance(base, WedgeClutchParams):
        raise ValueError(f"params must be a WedgeClutchParams, got {type(base).__name__}")
    # numpy scalars (np.float32(...), np.int64(...)) as the Python numbers they stand for
    overrides = {
        k: (v.item() if isinstance(v, np.generic) else v) for k, v in kwargs.items() if k in fields
    }
    if kwargs.get("params") is not None:
        overrides = _explicit_params(base, overrides, kwargs.get("randomize"))
    params = base.replace(**overrides) if overrides else base

    reference = kwargs.get("reference", "engagement")
    if isinstance(reference, str):
        if reference not in REFERENCES:
            raise ValueError(f"reference must be one of {REFERENCES} or a callable t -> F [N]")
    elif not callable(reference):
        raise ValueError(f"reference must be one of {REFERENCES} or a callable, got {reference!r}")
    observation = kwargs.get("observation", "sensors")
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation must be one of {tuple(OBSERVATIONS)}, got {observation!r}")
    start = kwargs.get("start", "home")
    if start not in STARTS:
        raise ValueError(f"start must be one of {STARTS}, got {start!r}")
    control_dt = _positive("control_dt", kwargs.get("control_dt", 1e-3))
    episode_seconds = _positive("episode_seconds", kwargs.get("episode_seconds", 1.5))
    if episode_seconds < control_dt:
        raise ValueError(f"episode_seconds ({episode_seconds}) < control_dt ({control_dt})")
    if control_dt > 0.1:
        raise ValueError(f"control_dt must be <= 0.1 s, got {control_dt}")
    force_limit = _positive("force_limit", kwargs.get("force_limit", 25e3))
    if force_limit > MAX_FORCE_LIMIT:
        raise ValueError(f"force_limit must be <= {MAX_FORCE_LIMIT:g} N, got {force_limit!r}")
    max_current = _positive("max_current", kwargs.get("max_current", 5.0))
    if max_current > MAX_CURRENT:
        raise ValueError(f"max_current must be <= {MAX_CURRENT:g} A, got {max_current!r}")
    if episode_seconds > MAX_EPISODE_SECONDS:
        raise ValueError(
            f"episode_seconds must be <= {MAX_EPISODE_SECONDS:g} s, got {episode_seconds!r}"
        )
    ranges = kwargs.get("reference_ranges")
    if ranges is not None:
        ranges = check_engagement_ranges(ranges, episode_seconds, force_limit)
    penalty = kwargs.get("termination_penalty")
    weights = RewardWeights(
        track=_nonnegative("w_track", kwargs.get("w_track", RewardWeights.track)),
        current=_nonnegative("w_current", kwargs.get("w_current", RewardWeights.current)),
        rate=_nonnegative("w_rate", kwargs.get("w_rate", RewardWeights.rate)),
        clip=_positive("reward_clip", kwargs.get("reward_clip", RewardWeights.clip)),
        termination_penalty=None
        if penalty is None
        else _nonnegative("termination_penalty", penalty),
        abs=_nonnegative("w_abs", kwargs.get("w_abs", RewardWeights.abs)),
        fill_force=_nonnegative("fill_force", kwargs.get("fill_force", RewardWeights.fill_force)),
        pre=_nonnegative("w_pre", kwargs.get("w_pre", RewardWeights.pre)),
        fill=_nonnegative("w_fill", kwargs.get("w_fill", RewardWeights.fill)),
        shaping_gamma=_unit(
            "shaping_gamma", kwargs.get("shaping_gamma", RewardWeights.shaping_gamma)
        ),
    )
    n_steps = int(round(episode_seconds / control_dt))
    check_plant_steps(n_steps, episode_seconds, control_dt)  # before any per-step allocation
    return TaskConfig(
        params=params,
        reference=reference,
        reference_ranges=ranges,
        observation=observation,
        max_current=max_current,
        control_dt=control_dt,
        episode_seconds=episode_seconds,
        force_limit=force_limit,
        start=start,
        randomize=_randomize(params, kwargs.get("randomize")),
        weights=weights,
        sensor_noise=_nonnegative("sensor_noise", kwargs.get("sensor_noise", 0.0)),
        on_zeno=_choice("on_zeno", kwargs.get("on_zeno", "raise"), ON_ZENO),
        encoder_counts=_counts("encoder_counts", kwargs.get("encoder_counts")),
        decision_steps=_int_in("decision_steps", kwargs.get("decision_steps", 1), 1, n_steps),
        contact_start_prob=_unit("contact_start_prob", kwargs.get("contact_start_prob", 0.0)),
    )


def observation_space(config: TaskConfig) -> spaces.Box:
    """``Box(-OBS_BOUND, OBS_BOUND, (dim,), float32)`` of the configured observation."""
    return spaces.Box(-OBS_BOUND, OBS_BOUND, (config.obs_dim,), np.float32)


# ----------------------------------------------------------------------------- episode draw
@dataclass
class Episode:
    """One episode's draws and precomputed reference arrays.

    ``grid[k]`` is ``F_ref(k control_dt)`` [N] for ``k = 0 .. grid_length-1`` (read-only);
    ``ref_obs[k]`` the reference part of the observation after ``k`` steps (float32).
    """

    params: WedgeClutchParams
    reference: Any
    grid: np.ndarray
    ref_obs: np.ndarray | None
    inv_scale: float
    x0: np.ndarray
    mode0: int
    termination: str
    noise: np.ndarray | None


def sample_params(config: TaskConfig, rng: np.random.Generator) -> WedgeClutchParams:
    """The episode's parameters: the nominal ones with the ``randomize`` fields drawn."""
    if not config.randomize:
        return config.params
    draws = {name: float(rng.uniform(lo, hi)) for name, lo, hi in config.randomize}
    return config.params.replace(**draws)


def sample_reference(config: TaskConfig, rng: np.random.Generator):
    """The episode's reference profile (drawn from ``rng`` unless a callable was given)."""
    ref = config.reference
    if ref == "engagement":
        return draw_engagement(rng, config.reference_ranges)
    if ref == "step":
        return draw_step(rng)
    if ref == "random":
        return draw_random(rng, config.episode_seconds)
    if all(hasattr(ref, a) for a in ("t_fill", "F_final", "t_ramp_end")):
        return ref
    return CallableReference.from_callable(ref, config.episode_seconds, config.control_dt)


def reference_grid(config: TaskConfig, reference) -> np.ndarray:
    """``F_ref(k control_dt)`` [N] on the episode's step grid plus the preview tail, read-only."""
    t = np.arange(config.grid_length) * config.control_dt
    grid = np.asarray(reference(t), dtype=float).reshape(-1)
    if grid.shape != t.shape or not np.all(np.isfinite(grid)):
        raise ValueError("the reference must return a finite force for every time")
    grid.flags.writeable = False
    return grid


def reference_observation(config: TaskConfig, grid: np.ndarray) -> np.ndarray:
    """Reference part of the observation after ``k`` steps, ``(n_steps+1, 1+len(PREVIEW_S))``."""
    k = np.arange(config.n_steps + 1)[:, None] + np.array((0, *config.preview_steps))
    block = ref_obs_values(grid[k])
    block.flags.writeable = False
    return block


def ref_obs_values(forces: np.ndarray) -> np.ndarray:
    """Reference forces [N] as observation entries (over 5 kN, clipped, float32)."""
    return np.clip(forces * _INV_F, -OBS_BOUND, OBS_BOUND).astype(np.float32)


def initial_condition(
    params: WedgeClutchParams, start: str, options: Mapping[str, Any] | None = None
) -> tuple[np.ndarray, int]:
    """Initial state and mode from ``start`` or the reset ``options``.

    Options: ``"start"`` ("home" | "contact"), ``"initial_force"`` [N] (at rest in the slip
    equilibrium holding that force, see ``WedgeClutchParams.equilibrium_state``), or
    ``"initial_state"`` (6,) with ``"initial_mode"`` (a :data:`MODE_KEYS` name).
    """
    if options is not None and not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict or None, got {options!r}")
    opts = dict(options or {})
    opts.pop("reset_mask", None)  # a vector env's option, passed on by SyncVectorEnv
    unknown = set(opts) - {"start", "initial_force", "initial_state", "initial_mode"}
    if unknown:
        raise ValueError(f"unknown reset option(s): {sorted(unknown)}")
    if "initial_state" in opts:
        x = np.array(opts["initial_state"], dtype=float).reshape(-1)
        if x.shape != (6,) or not np.all(np.isfinite(x)):
            raise ValueError("reset option initial_state must be 6 finite numbers")
        key = opts.get("initial_mode")
        if key not in MODE_KEYS:
            raise ValueError(f"reset option initial_mode must be one of {MODE_KEYS}, got {key!r}")
        return x, MODE_KEYS.index(key)
    if opts.get("initial_force") is not None:
        force = _positive("reset option initial_force", opts["initial_force"])
        x, _ = params.equilibrium_state(force, params.slip_sign)
        mode, y, _ = enter_contact(params, build_modes(params), np.array(x), False)
        return y, mode
    start = opts.get("start", start)
    if start not in STARTS:
        raise ValueError(f"reset option start must be one of {STARTS}, got {start!r}")
    return initial_state(params, start)


def initial(
    config: TaskConfig,
    rng: np.random.Generator,
    options: Mapping[str, Any] | None = None,
    with_ref_obs: bool = True,
) -> Episode:
    """Draw an episode from ``rng``: parameters, then the reference, then the sensor noise, then
    (``contact_start_prob`` > 0) whether it starts at contact (reset ``options`` with a start
    of their own win; the draw is made anyway). ``with_ref_obs=False`` leaves ``ref_obs`` None
    (the vector env builds its own)."""
    params = sample_params(config, rng)
    reference = sample_reference(config, rng)
    grid = reference_grid(config, reference)
    x0, mode0 = initial_condition(params, config.start, options)
    noise = None
    if config.sensor_noise > 0:
        noise = rng.standard_normal(config.n_steps + 1) * config.sensor_noise
    if config.contact_start_prob > 0:
        contact = rng.random() < config.contact_start_prob
        own = options is not None and any(k != "reset_mask" for k in options)
        if contact and not own:
            x0, mode0 = initial_condition(params, "contact")
    scale = max(float(reference.F_final), MIN_FORCE_SCALE)
    return Episode(
        params=params,
        reference=reference,
        grid=grid,
        ref_obs=reference_observation(config, grid) if with_ref_obs else None,
        inv_scale=1.0 / scale,
        x0=x0,
        mode0=mode0,
        termination=termination_kind(params),
        noise=noise,
    )


# ----------------------------------------------------------------------------- transition
def transition(engine, z: np.ndarray, mode, t0: float = 0.0, on_zeno: str = "raise", **batch):
    """Advance the plant by one control step at the current held in ``z[6]``.

    One clutch: ``z = [x, I, 1]`` (8,) and an int ``mode``: returns ``(x, mode, F_n, zeno)``
    with ``zeno`` True if the engine raised ``ZenoError`` and ``on_zeno="truncate"`` (the
    state is then held). ``N`` clutches: ``z`` (8, N) columns and ``mode`` (N,) (updated in
    place); ``batch`` goes to :meth:`~wedge_env.stepping.BatchKernel.step` (``uniform``,
    ``skip``); returns ``(Z, mode, F_n, zeno_envs)``. ``engine`` is the
    :class:`~wedge_env.stepping.BatchKernel` of the episode's parameters and step."""
    if z.ndim == 2:
        Z, F = engine.step(z, mode, **batch)
        return Z, mode, F, engine.last_zeno
    try:
        x, mode, force = engine.step_one(z, mode, t0)
    except ZenoError:
        if on_zeno == "raise":
            raise
        x = z[:6].copy()  # hold the state of the step's start; the episode ends (truncated)
        return x, mode, output_force(engine.modes(0), mode, x), True
    return x, mode, force, False


# ----------------------------------------------------------------------------- observation
def observation(config: TaskConfig, out: np.ndarray, force, x, u, ref_obs, encoder=None):
    """Fill ``out`` (``(d,)`` or ``(N, d)`` float32) with the configured observation.

    ``force`` [N] (as measured: noise added), ``x`` the state ((6,) or (N, 6)), ``u`` the
    last action, ``ref_obs`` the reference part (:func:`ref_obs_values`). ``encoder``:
    ``(theta_m, omega_m)`` as the encoder measures them (:func:`encoder_reading`) when
    ``config.encoder_counts`` is set. ``observation="features"`` has a memory: see
    :func:`features` (from this function's sensor observation)."""
    if config.observation == "features":
        raise ValueError("observation='features' is built by task.features(), not observation()")
    if config.observation == "sensors":
        xt = x.T  # (6,) or (6, N): state i is xt[i]
        th, om = (xt[0], xt[1]) if encoder is None else encoder
        return observe_sensors(out, force, th, om, u, ref_obs)
    return observe_state(out, x, u, ref_obs)


def encoder_angle(config: TaskConfig, theta_m):
    """The motor angle [rad] an incremental encoder of ``config.encoder_counts`` counts per
    revolution reports: ``theta_m`` floored to the count grid (floats or arrays)."""
    pitch = 2.0 * math.pi / config.encoder_counts
    return np.floor(theta_m / pitch) * pitch


def encoder_reading(config: TaskConfig, theta_m, theta_prev):
    """``(angle, speed)`` from the encoder: the quantised angle [rad] and the speed [rad/s]
    from the quantised angle difference to ``theta_prev`` (the last reading) over the control
    step."""
    q = encoder_angle(config, theta_m)
    return q, (q - theta_prev) / config.control_dt


def observe_sensors(out: np.ndarray, force, theta_m, omega_m, u, ref_obs) -> np.ndarray:
    """Fill ``out`` (``(..., 9)`` float32) with the sensor observation :data:`SENSOR_OBS`:
    ``F_n / 5 kN``, ``theta_m / 20 rad``, ``omega_m / 200 rad/s``, ``I / max_current`` (the
    clipped action), and the reference at ``t, t+5, +10, +20, +50 ms`` over 5 kN (``ref_obs``,
    from :func:`ref_obs_values`, already inside the bounds). Clipped to the bounds."""
    out[..., 0] = force * _INV_F
    out[..., 1] = theta_m * _INV_TH
    out[..., 2] = omega_m * _INV_OM
    _clip_obs(out[..., :3])
    out[..., 3] = u
    out[..., 4:] = ref_obs
    return out


def observe_state(out: np.ndarray, x, u, ref_obs) -> np.ndarray:
    """Fill ``out`` (``(..., 12)`` float32) with :data:`STATE_OBS`: the state over
    :data:`STATE_SCALE`, ``I / max_current`` and the reference part as in the sensors."""
    out[..., :6] = x * _INV_STATE
    _clip_obs(out[..., :6])
    out[..., 6] = u
    out[..., 7:] = ref_obs
    return out


def _clip_obs(out: np.ndarray) -> np.ndarray:
    """Clip to the observation bounds in place (two ufuncs: cheaper than ``np.clip``)."""
    np.minimum(out, OBS_BOUND, out=out)
    return np.maximum(out, -OBS_BOUND, out=out)


# ----------------------------------------------------------------------------- reward, end
def plant_cost(force, f_ref, inv_scale, u, w: RewardWeights, pre=False):
    """``cost_k`` of one plant step (see :class:`RewardWeights`): the clamp force ``force`` [N]
    after it, the reference ``f_ref`` [N] then, ``inv_scale = 1 / max(F_final, 500 N)``, the
    action ``u``; ``pre``: whether the step ends before ``t_fill`` (the fill cost replaces the
    tracking cost there when ``w.fill_force`` > 0). Floats or arrays."""
    e = (force - f_ref) * inv_scale
    cost = w.track * e * e + w.current * u * u
    if w.abs:
        cost = cost + w.abs * abs(e)
    if w.fill_force > 0 and (pre is True or (pre is not False and np.any(pre))):
        miss = abs(force - w.fill_force) / w.fill_force
        c_pre = w.pre * np.minimum(miss, 1.0)
        cost = np.where(pre, c_pre, cost) if np.ndim(cost) else float(c_pre)
    return cost


def before_fill(t, t_fill):
    """Whether a plant step ending at ``t`` [s] is before the episode's ``t_fill`` [s] (outside
    the tracking window of the metrics); floats or arrays."""
    return t < t_fill - T_FILL_TOL


def decision_reward(
    config: TaskConfig, cost_sum, count, u, u_prev, terminated, plant_steps_left, shaping=None
):
    """Reward of an env step: ``-min(cost_sum / count + w_rate (u - u_prev)^2, reward_clip)``
    (``cost_sum`` the sum of :func:`plant_cost` over the ``count`` plant steps of the decision),
    less :func:`termination_penalty` where it ``terminated`` (``plant_steps_left``: plant steps
    left in the episode, over ``decision_steps`` = env steps left), plus ``shaping`` (None: no
    term). Floats or arrays; ``count = 1``: the reward of one plant step (the -v0 ids)."""
    w = config.weights
    cost = cost_sum if type(count) is int and count == 1 else cost_sum / count
    du = u - u_prev
    cost = cost + w.rate * du * du
    r = (
        -(cost if cost < w.clip else w.clip)
        if isinstance(cost, float)
        else -np.minimum(cost, w.clip)
    )
    if terminated is True or (terminated is not False and terminated.any()):
        d = config.decision_steps
        left = plant_steps_left if d == 1 else plant_steps_left / d
        r = r - termination_penalty(left, w) * terminated
    if shaping is not None:
        r = r + shaping
    return r


def termination_penalty(steps_left, w: RewardWeights):
    """Penalty [reward units] subtracted on the terminating step (see :class:`RewardWeights`);
    ``steps_left`` (env steps left) is a number or an array."""
    if w.termination_penalty is not None:
        return w.termination_penalty * np.ones_like(steps_left, dtype=float)
    return w.clip * steps_left


def fill_potential(w: RewardWeights, theta_m):
    """The shaping potential ``w.fill min(max(theta_m, 0) / FILL_ANGLE, 1)`` of the observed
    motor angle ``theta_m`` [rad]; floats or arrays."""
    return w.fill * np.clip(theta_m / FILL_ANGLE, 0.0, 1.0)


def fill_shaping(w: RewardWeights, phi_prev, phi, terminated):
    """``shaping_gamma Phi(s') - Phi(s)`` with ``Phi(s') = 0`` where the step terminated."""
    return w.shaping_gamma * np.where(terminated, 0.0, phi) - phi_prev


# ----------------------------------------------------------------------------- features
@dataclass
class FeatureMemory:
    """What :data:`FEATURE_OBS` remembers between decisions, of one env (floats) or ``N``
    (arrays): the sum [N] and number of the force readings since the last decision, the last
    error ``e_prev`` [kN] and the clipped integral of the error [kN s]."""

    f_sum: Any = 0.0
    count: Any = 0
    e_prev: Any = 0.0
    integral: Any = 0.0

    @classmethod
    def zeros(cls, n: int | None = None) -> FeatureMemory:
        """A fresh memory (episode start) of one env (``n`` None) or of ``n``."""
        if n is None:
            return cls()
        return cls(np.zeros(n), np.zeros(n, dtype=np.intp), np.zeros(n), np.zeros(n))

    def clear(self, idx) -> None:
        """Start new episodes in envs ``idx`` (arrays)."""
        for f in dataclasses.fields(self):
            getattr(self, f.name)[idx] = 0

    def take(self, idx) -> FeatureMemory:
        """The memory of envs ``idx`` (copies)."""
        return FeatureMemory(*(getattr(self, f.name)[idx] for f in dataclasses.fields(self)))

    def put(self, idx, other: FeatureMemory) -> None:
        """Write ``other`` (from :meth:`take`) back into envs ``idx``."""
        for f in dataclasses.fields(self):
            getattr(self, f.name)[idx] = getattr(other, f.name)


def force_reading(force):
    """The clamp force [N] as the sensor observation reports it: entry 0 of :data:`SENSOR_OBS`
    (``F / 5 kN`` as float32, clipped to the bounds) times 5 kN; ``force`` as measured (noise
    added). Equals ``float(obs[0]) * 5000`` of the sensor observation. Floats or arrays."""
    if isinstance(force, float):  # (one env: Python scalars, the per-plant-step hot path)
        q = float(np.float32(force * _INV_F))
        return (-OBS_BOUND if q < -OBS_BOUND else (OBS_BOUND if q > OBS_BOUND else q)) * FORCE_SCALE
    q = np.asarray(force * _INV_F, dtype=np.float32)
    q = np.minimum(np.maximum(q, -OBS_BOUND), OBS_BOUND).astype(float) * FORCE_SCALE
    return float(q) if q.ndim == 0 else q


def feature_add(mem: FeatureMemory, reading) -> None:
    """Add one plant step's force reading [N] (:func:`force_reading`) to the decision's sum."""
    mem.f_sum += reading
    mem.count += 1


def features(config: TaskConfig, out: np.ndarray, mem: FeatureMemory, sensors, t) -> np.ndarray:
    """Fill ``out`` (``(13,)`` or ``(N, 13)`` float32) with :data:`FEATURE_OBS` at a decision
    and update ``mem``. ``sensors``: the sensor observation (:data:`SENSOR_OBS`, float32) after
    the decision's last plant step, ``t`` [s] the time then.

    The force is the mean of the decision's readings (``mem``; at the episode start, the reset
    reading), ``e = (F_ref - F_avg) / 1 kN``, ``de = e - e_prev``, the integral ``+= e count dt``
    clipped to :data:`INT_CLIP`, then ``theta_m / 20 rad``, ``omega_m / 200 rad/s``, the last
    action and ``F_ref / 5 kN`` as in the sensors, the preview as ``(F_ref(t + h) - F_ref(t)) /
    1 kN`` for the :data:`PREVIEW_S` offsets, and ``t / episode_seconds``; clipped to the bounds.
    Floats or arrays (``mem`` of one env or of ``N``)."""
    r = sensors
    scalar = not isinstance(mem.count, np.ndarray)
    f_now = np.asarray(r[..., 0], dtype=float) * FORCE_SCALE
    ref = np.asarray(r[..., 4], dtype=float) * FORCE_SCALE
    count = mem.count
    f_avg = np.where(count > 0, mem.f_sum / np.maximum(count, 1), f_now)
    e = (ref - f_avg) / ERROR_SCALE
    integral = np.clip(mem.integral + e * count * config.control_dt, -INT_CLIP, INT_CLIP)
    out[..., 0] = f_avg / FORCE_SCALE
    out[..., 1] = e
    out[..., 2] = e - mem.e_prev
    out[..., 3] = integral
    out[..., 4:8] = r[..., 1:5]
    out[..., 8:12] = (r[..., 5:9] - r[..., 4:5]) * np.float32(FORCE_SCALE / ERROR_SCALE)
    out[..., 12] = t / config.episode_seconds
    _clip_obs(out)
    if scalar:
        mem.e_prev, mem.integral, mem.f_sum, mem.count = float(e), float(integral), 0.0, 0
    else:
        mem.e_prev, mem.integral = e, integral
        mem.f_sum[...] = 0.0
        mem.count[...] = 0
    return out


def terminal(config: TaskConfig, force):
    """Whether the episode terminates: the clamp force [N] exceeds ``force_limit``."""
    return force > config.force_limit


def termination_kind(params: WedgeClutchParams) -> str:
    """``"self_lock"`` if the episode's slip model is unstable, else ``"overload"``."""
    return "overload" if params.slip_stable else "self_lock"


def info(t, x, mode, force, reference, preview, current, params, termination) -> dict[str, Any]:
    """The ``info`` dict (:data:`INFO_KEYS`) of one env, or of ``N`` as arrays: time [s] after
    the step, state (6,) [SI], mode key, ``F_n`` [N], ``F_ref(t)`` [N], the reference preview
    ``F_ref(t + k control_dt)``, ``k = 1..INFO_PREVIEW_STEPS`` [N], the current over the last
    step [A], the episode's parameters and the termination (``""``, ``"overload"`` or
    ``"self_lock"``)."""
    return {
        "t": t,
        "state": x,
        "mode": mode,
        "F_n": force,
        "reference": reference,
        "reference_preview": preview,
        "current": current,
        "params": params,
        "termination": termination,
    }


__all__ = [
    "ENGAGEMENT_RANGES",
    "FEATURE_OBS",
    "FILL_ANGLE",
    "FORCE_SCALE",
    "INFO_KEYS",
    "INFO_PREVIEW_STEPS",
    "INT_CLIP",
    "OBSERVATIONS",
    "PREVIEW_S",
    "SENSOR_OBS",
    "STATE_OBS",
    "STATE_SCALE",
    "Episode",
    "FeatureMemory",
    "RewardWeights",
    "TaskConfig",
    "before_fill",
    "decision_reward",
    "encoder_angle",
    "encoder_reading",
    "feature_add",
    "features",
    "fill_potential",
    "fill_shaping",
    "force_reading",
    "info",
    "initial",
    "make_config",
    "observation",
    "observation_space",
    "observe_sensors",
    "observe_state",
    "plant_cost",
    "terminal",
    "termination_kind",
    "termination_penalty",
    "transition",
]
