"""The clamp-force tracking task: ONE functional core shared by the single and the vector env.

Split like gymnasium's functional envs. :class:`TaskConfig` (built from the env kwargs by
:func:`make_config`) holds everything but the random draws; then

* :func:`initial`: an episode's draws (parameters, reference, initial state, sensor noise);
* :func:`transition`: the exact hybrid step of one clutch or of ``N`` (the stepping engine
  :class:`wedge_env.stepping.BatchKernel`: one kernel product, located switches);
* :func:`wedge_env.decide.decide`: ONE env step (``decision_steps`` plant steps at the held
  action, the cost summed, the sensors read, the reward), of one env or of ``N``, on the state
  :class:`wedge_env.decide.Plant`; :func:`wedge_env.decide.observe` the observation after it;
* :func:`terminal`, :func:`info`; the reward (:mod:`wedge_env.rewards`: :class:`RewardWeights`,
  :func:`plant_cost` per plant step, :func:`decision_reward` per env step) and what the agent
  observes (:mod:`wedge_env.sensors`: the layouts, the sensor models, the features
  :data:`FEATURE_OBS` with their memory :class:`FeatureMemory`, the fill potential), both
  re-exported here.

Every function takes Python floats (one env) or numpy arrays over envs (the vector env) alike;
the envs only keep their state (a :class:`~wedge_env.decide.Plant` of scalars, or of columns
over envs) and call these. New kwargs are :class:`TaskConfig` or :class:`RewardWeights` fields
(the kwarg lists :data:`_TASK_KWARGS`, :data:`DECISION_KWARGS` and
:data:`TRAINING_ONLY_KWARGS` are derived from them) validated in :func:`make_config`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from .kwarg_checks import (
    _choice,
    _counts,
    _explicit_params,
    _int_in,
    _nonnegative,
    _positive,
    _randomize,
    _real,  # noqa: F401 (re-exported: the old import path)
    _unit,
)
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
from .rewards import (
    REWARD_KWARGS,
    T_FILL_TOL,
    RewardWeights,
    before_fill,
    decision_reward,
    plant_cost,
    termination_penalty,
)
from .sensors import (
    ERROR_SCALE,
    FEATURE_OBS,
    FILL_ANGLE,
    FORCE_SCALE,
    INT_CLIP,
    OBS_BOUND,
    OBSERVATIONS,
    PREVIEW_S,
    SENSOR_OBS,
    STATE_OBS,
    STATE_SCALE,
    FeatureMemory,
    encoder_angle,
    encoder_reading,
    feature_add,
    features,
    fill_potential,
    fill_shaping,
    force_reading,
    observation,
    observe_sensors,
    observe_state,
    ref_obs_values,
)
from .stepping import ZenoError

# ----------------------------------------------------------------------------- observation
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
#: reference kinds drawn per episode
REFERENCES = ("engagement", "step", "random")
STARTS = ("home", "contact")
#: upper bounds of the task kwargs [A, N, s] (physical ranges: far beyond the prototype)
MAX_CURRENT = 1e3
MAX_FORCE_LIMIT = 1e7
MAX_EPISODE_SECONDS = 3600.0
#: smallest force used to normalise the tracking error [N]
MIN_FORCE_SCALE = 500.0

#: what the envs do when the integrator raises ZenoError (too many switches in one step)
ON_ZENO = ("raise", "truncate")


@dataclass(frozen=True)
class TaskConfig:
    """Everything an episode of the task depends on (all but the random draws)."""

    params: WedgeClutchParams
    reference: str | Callable
    reference_ranges: Mapping[str, tuple[float, float]] | None
    observation: str = dataclasses.field(metadata={"decision": True})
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
    decision_steps: int = dataclasses.field(default=1, metadata={"decision": True})
    #: fraction of the resets that start at rest at contact instead of ``start``
    contact_start_prob: float = dataclasses.field(
        default=0.0, metadata={"decision": True, "training_only": True}
    )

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


#: every env kwarg of the task: the :class:`TaskConfig` fields, the reward weights by their
#: kwargs (:data:`~wedge_env.rewards.REWARD_KWARGS`)
_TASK_KWARGS = tuple(f.name for f in dataclasses.fields(TaskConfig) if f.name != "weights") + (
    tuple(REWARD_KWARGS)
)
#: kwargs of the decision level (presentation, reward, curriculum): the fields marked
#: ``decision`` and the reward weights; the others are the physics, sensors and episode
DECISION_KWARGS = tuple(
    f.name for f in dataclasses.fields(TaskConfig) if f.metadata.get("decision")
) + tuple(REWARD_KWARGS)
#: kwargs that shape training only (a curriculum): evaluations and exported policies use the
#: id's own value (the fields marked ``training_only``)
TRAINING_ONLY_KWARGS = tuple(
    f.name for f in dataclasses.fields(TaskConfig) if f.metadata.get("training_only")
)


def config_kwargs(config: TaskConfig) -> dict[str, Any]:
    """The env kwargs (:data:`_TASK_KWARGS`) that make ``config`` (``make_config(**kw)``)."""
    out = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    weights = out.pop("weights")
    out["randomize"] = {name: (lo, hi) for name, lo, hi in config.randomize} or None
    out.update({kw: getattr(weights, name) for kw, name in REWARD_KWARGS.items()})
    return out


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
    # varying friction: the initial state of the plant with its friction at t = 0
    x0, mode0 = initial_condition(params.held(params.slip_speed, params.T_0), config.start, options)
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
    "DECISION_KWARGS",
    "REWARD_KWARGS",
    "TRAINING_ONLY_KWARGS",
    "ENGAGEMENT_RANGES",
    "ERROR_SCALE",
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
    "T_FILL_TOL",
    "Episode",
    "FeatureMemory",
    "RewardWeights",
    "TaskConfig",
    "before_fill",
    "config_kwargs",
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
