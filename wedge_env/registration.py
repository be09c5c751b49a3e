"""Gymnasium registration of the wedge-clutch scenarios: one env class, ids differing by kwargs."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym

from .params import WedgeClutchParams

ENTRY_POINT = "wedge_env.env:WedgeClutchEnv"
VECTOR_ENTRY_POINT = "wedge_env.vector_env:WedgeClutchVectorEnv"
#: control steps per episode (1.5 s at 1 ms)
MAX_EPISODE_STEPS = 1500

#: registered -v0 ids and their kwargs (JSON-native: lists, not tuples, so that
#: ``EnvSpec.from_json(spec.to_json()) == spec``)
SCENARIOS: dict[str, dict[str, Any]] = {
    "WedgeClutch-v0": {"alpha_deg": 10.0},
    "WedgeClutchNearCritical-v0": {"alpha_deg": 7.0},
    "WedgeClutchUnstable-v0": {"alpha_deg": 6.5},
    "WedgeClutchRandom-v0": {
        "alpha_deg": 10.0,
        "randomize": {"alpha_deg": [6.0, 10.0], "mu_c": [0.10, 0.14]},
    },
}

#: the v1 task design (issue 10: a task an RL agent learns from scratch): 10 ms decisions, the
#: feature observation, the |e| + e^2 cost with a preload target before t_fill and the fill
#: shaping, on the prototype's sensors (20 N force noise, 4096-count encoder)
DESIGN_V1: dict[str, Any] = {
    "decision_steps": 10,
    "observation": "features",
    "w_abs": 1.0,
    "w_track": 1.0,
    "w_current": 0.0,
    "w_rate": 0.01,
    "reward_clip": 2.0,
    "fill_force": 100.0,
    "w_pre": 0.2,
    "w_fill": 2.0,
    "shaping_gamma": 0.98,
    "sensor_noise": 20.0,
    "encoder_counts": 4096,
    "on_zeno": "truncate",
    "contact_start_prob": 0.0,
    "termination_penalty": None,
}

#: registered -v1 ids: the physics of their -v0 twin with :data:`DESIGN_V1`
SCENARIOS_V1: dict[str, dict[str, Any]] = {
    env_id.replace("-v0", "-v1"): {**kwargs, **DESIGN_V1} for env_id, kwargs in SCENARIOS.items()
}


#: the plant of the fade ids (issue 24, docs/model.md "Friction that changes during an
#: engagement"): at 7.0 deg a driveline of 0.5 kg m^2 slipping at 100 rad/s, a mu-v curve that
#: rises from 0.118 (alpha* = 6.73 deg) at 100 rad/s through tan(7 deg) = 0.1228 near 60 rad/s
#: to 0.146 at rest, and a pack that heats (mu falls by 3e-4 per K)
FADE_PLANT: dict[str, Any] = {
    "alpha_deg": 7.0,
    "mu_c": 0.1137,
    "dmu_v": 0.032,
    "omega_v": 50.0,
    "J_d": 0.5,
    "c_d": 0.02,
    "n_faces": 1.0,
    "dmu_dT": -3e-4,
    "C_th": 345.0,
    "h_th": 10.0,
}

#: the random fade family's draws per episode
FADE_RANDOMIZE: dict[str, list[float]] = {
    "mu_c": [0.110, 0.116],
    "dmu_v": [0.026, 0.038],
    "J_d": [0.4, 0.6],
    "slip_speed": [90.0, 110.0],
}

#: registered ids of plants whose friction changes inside an engagement (issue 24): the -v1
#: ids on the v1 task design, their -v0 twins the same plants as 1 ms sensors envs (the task
#: of docs/task.md: what ``wedge-env evaluate`` and the benchmark run every controller on)
SCENARIOS_FADE: dict[str, dict[str, Any]] = {
    "WedgeClutchFade-v0": {**FADE_PLANT},
    "WedgeClutchFadeRandom-v0": {**FADE_PLANT, "randomize": FADE_RANDOMIZE},
    "WedgeClutchFade-v1": {**FADE_PLANT, **DESIGN_V1},
    "WedgeClutchFadeRandom-v1": {**FADE_PLANT, "randomize": FADE_RANDOMIZE, **DESIGN_V1},
}


def max_episode_steps(kwargs: dict[str, Any]) -> int:
    """Env steps per episode of ids with ``kwargs``: ``ceil(1500 / decision_steps)``."""
    d = int(kwargs.get("decision_steps", 1))
    return -(-MAX_EPISODE_STEPS // d)


def nominal_params(
    env_id: str, env_kwargs: dict[str, Any] | None = None
) -> tuple[WedgeClutchParams, float]:
    """Nominal parameters and current limit [A] of the registered id ``env_id`` made with
    ``env_kwargs`` (no env built): its parameters with the ``randomize`` ranges at their centre.
    The one definition of an id's nominal model (the prior, the adaptive MPC, the benchmark)."""
    from .task import make_config

    if env_id not in gym.registry or gym.spec(env_id).entry_point != ENTRY_POINT:
        raise ValueError(f"{env_id!r} is not a registered wedge-clutch id")
    kwargs = {**gym.spec(env_id).kwargs, **(env_kwargs or {})}
    for key in ("render_mode", "blas_threads"):  # env options that are not task settings
        kwargs.pop(key, None)
    config = make_config(**kwargs)
    p = config.params
    centre = {name: 0.5 * (lo + hi) for name, lo, hi in config.randomize}
    if centre:
        p = p.replace(**centre)
    return p, float(config.max_current)


def register_envs() -> None:
    """Register every id of :data:`SCENARIOS`, :data:`SCENARIOS_V1` and :data:`SCENARIOS_FADE`
    (idempotent).

    The -v0 ids are not deprecated by their -v1 twins (v1 presents the same task differently;
    the benchmark stays on v0): gymnasium's "out of date, consider upgrading" warning of
    ``gym.make`` on a -v0 id is filtered (that message for these ids only)."""
    warnings.filterwarnings(
        "ignore",
        message=r".*The environment WedgeClutch\w*-v0 is out of date",
        category=DeprecationWarning,
    )
    for env_id, kwargs in {**SCENARIOS, **SCENARIOS_V1, **SCENARIOS_FADE}.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
            max_episode_steps=max_episode_steps(kwargs),
            kwargs=kwargs,
        )


def registered_ids() -> tuple[str, ...]:
    """Every id :mod:`wedge_env` registers (:data:`SCENARIOS`, :data:`SCENARIOS_V1` and
    :data:`SCENARIOS_FADE`)."""
    return (*SCENARIOS, *SCENARIOS_V1, *SCENARIOS_FADE)


def checked_env_id(value: Any, source: str, field: str = "env_id") -> str:
    """``value`` if it is an id :mod:`wedge_env` registers, written without a module part;
    else ``ValueError`` naming ``source`` (the file) and ``field``.

    For env ids read from files: gymnasium imports the part before ``:`` of
    ``"module:Name-v0"`` (``"this:WedgeClutch-v1"`` would run ``this``), and an id registered by
    another package runs that package's code."""
    if isinstance(value, str) and value in registered_ids():
        return value
    raise ValueError(
        f"{source}: field {field!r} must be an env id registered by wedge_env, without a module "
        f"part ({', '.join(registered_ids())}), got {value!r}"
    )
