"""Decision-level policies on a sensors env: :class:`DecisionAdapter`.

A policy of a ``decision_steps`` > 1 id (e.g. ``WedgeClutch-v1``: one action per 10 ms on the
:data:`~wedge_env.task.FEATURE_OBS`) runs as a :class:`wedge_env.rollout.Controller` on a sensors
env of the same physics and sensors: the adapter builds the features from the sensor readings of
every plant step (``info["plant_sensors"]``, :data:`wedge_env.decide.PLANT_SENSORS`), the sensor
observation and ``info["t"]`` with the task core's own :func:`~wedge_env.task.features` (the same
memory, the same float32 rounding). On an env deciding at the policy's period
(:func:`sensors_env`: one ``act`` per decision, the benchmark's way) it decides at every call;
on an env of shorter steps (the 1 ms env, :func:`plant_env`) it decides once the readings of a
decision period have come in and holds the action in between. Either way, for the same seed, it
gives the v1 env's features, actions and 1 ms metrics exactly.

The adapter runs on the controller side of the env: it never holds the plant state (the engine,
the held current, the cost, the termination: those stay inside the env); it sees the readings
the env reports. What it shares with :func:`wedge_env.decide.decide` is the per-plant-step piece
(the force reading added to the features' memory: :func:`~wedge_env.sensors.force_reading` of
the measured force, :func:`~wedge_env.sensors.feature_add`) and the features at a decision
(:func:`~wedge_env.sensors.features`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from . import task
from .task import (
    DECISION_KWARGS,
    FEATURE_OBS,
    SENSOR_OBS,
    FeatureMemory,
    config_kwargs,
    feature_add,
    force_reading,
    make_config,
)


class DecisionAdapter:
    """A decision-level ``policy`` as a sensors controller (``observes="sensors"``,
    ``knows="nominal"``).

    Args:
        policy: a callable ``features (13,) float32 -> action``, or an object with
            ``act(features, info)`` (and optionally ``reset(seed)``); the action is anything
            of one real number (clipped by the env).
        decision_steps: plant steps per decision.
        control_dt: the plant step [s] (the env's).
        episode_seconds: the episode length [s] (the time feature is ``t / episode_seconds``).

    ``act`` reads the sensor observation, ``info["t"]`` and the env step's readings
    ``info["plant_sensors"]`` (absent after a reset); it decides when the readings since the
    last decision make up ``decision_steps`` plant steps (and at the episode's first call), else
    holds the action. An env step longer than the decision period raises ``ValueError``.
    ``last_features`` holds the features of the last decision. It runs on a sensors env
    (``env_observation_shape``: :func:`wedge_env.rollout.check_fits`); ``name`` names the
    policy (its own ``name`` if it has one).
    """

    observes = "sensors"
    knows = "nominal"
    env_observation_shape = (len(SENSOR_OBS),)

    def __init__(
        self,
        policy: Callable[[np.ndarray], Any] | Any,
        decision_steps: int = 10,
        control_dt: float = 1e-3,
        episode_seconds: float = 1.5,
    ) -> None:
        if not (callable(policy) or hasattr(policy, "act")):
            raise ValueError(f"policy must be callable or have act(), got {policy!r}")
        self.policy = policy
        self.name = f"DecisionAdapter({getattr(policy, 'name', None) or type(policy).__name__})"
        self.config = make_config(
            observation="features",
            decision_steps=decision_steps,
            control_dt=control_dt,
            episode_seconds=episode_seconds,
        )
        self.decision_steps = self.config.decision_steps
        self.reset()

    @classmethod
    def for_env(cls, policy: Callable[[np.ndarray], Any] | Any, env_id: str = "WedgeClutch-v1"):
        """The adapter of ``policy`` trained on ``env_id`` (its decision period and times)."""
        cfg = make_config(**gym.spec(env_id).kwargs)
        return cls(policy, cfg.decision_steps, cfg.control_dt, cfg.episode_seconds)

    def reset(self, seed: int | None = None) -> None:
        self._started = False
        self._mem = FeatureMemory.zeros()
        self._action = np.zeros(1, np.float32)
        self.last_features: np.ndarray | None = None
        reset = getattr(self.policy, "reset", None)
        if reset is not None:
            reset(seed)

    def act(self, observation: np.ndarray, info: Any) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        if obs.shape != (len(SENSOR_OBS),):
            raise ValueError(
                f"DecisionAdapter needs the sensor observation ({len(SENSOR_OBS)},), got "
                f"shape {obs.shape}: make the env with observation='sensors'"
            )
        mem = self._mem
        if self._started:  # the readings of the plant steps just made
            if "plant_sensors" not in info:
                raise ValueError(
                    "DecisionAdapter needs info['plant_sensors'] (the readings of every plant "
                    "step) after each env step"
                )
            for f_meas in np.asarray(info["plant_sensors"], dtype=float)[:, 0].tolist():
                if f_meas == f_meas:  # (NaN rows: after the env step's last plant step)
                    feature_add(mem, force_reading(f_meas))
            if mem.count > self.decision_steps:
                raise ValueError(
                    f"DecisionAdapter decides every {self.decision_steps} plant steps; the env "
                    f"made {mem.count} since its last decision (make the env with "
                    f"decision_steps dividing {self.decision_steps})"
                )
        if not self._started or mem.count == self.decision_steps:
            self._started = True
            out = np.empty(len(FEATURE_OBS), np.float32)
            task.features(self.config, out, mem, obs, float(info["t"]))
            self.last_features = out
            act = getattr(self.policy, "act", None)
            a = act(out, info) if act is not None else self.policy(out)
            a = np.asarray(a, dtype=np.float32).reshape(-1)
            if a.shape != (1,):
                raise ValueError(f"the policy must give one action, got shape {a.shape}")
            self._action = a
        return self._action.copy()


class SensorsFromFeatures:
    """A sensors controller on an env of the feature observation (the -v1 ids): ``act`` gets the
    sensor observation (:data:`~wedge_env.task.SENSOR_OBS`) that the same env made with
    ``observation="sensors"`` would give, rebuilt bit for bit: the measured force of the last
    plant step's readings (``info["plant_sensors"]``; after a reset the features' force entry,
    the reset reading), the motor angle, speed, last action and reference from the features
    (entries 4-7 are sensor entries 1-4) and the reference preview from
    ``info["reference_preview"]``. The controller's contract, ``name`` and ``last_stats`` are
    its own.

    Args:
        controller: the sensors controller (:class:`wedge_env.rollout.Controller`).
        config: the env's :class:`~wedge_env.task.TaskConfig` (its preview offsets).
    """

    def __init__(self, controller: Any, config: Any) -> None:
        self.controller = controller
        self.observes = getattr(controller, "observes", "sensors")
        self.knows = getattr(controller, "knows", "nominal")
        self.name = getattr(controller, "name", None) or type(controller).__name__
        self.env_observation_shape = (len(FEATURE_OBS),)
        self.env_decision_steps = None  # (any: the controller acts once per env step)
        #: indices of the preview offsets in ``info["reference_preview"]`` (``F_ref(t + k dt)``,
        #: ``k = 1..``)
        self._preview = np.array(config.preview_steps) - 1

    def __getattr__(self, name: str) -> Any:  # last_stats, policy_name, env_id, ...
        if name == "controller":
            raise AttributeError(name)
        return getattr(self.controller, name)

    def reset(self, seed: int | None = None) -> None:
        self.controller.reset(seed)

    def sensors(self, features: np.ndarray, info: Any) -> np.ndarray:
        """The sensor observation (9,) float32 of the env step that gave ``features``."""
        feat = np.asarray(features, dtype=np.float32)
        if feat.shape != (len(FEATURE_OBS),):
            raise ValueError(
                f"SensorsFromFeatures needs the feature observation ({len(FEATURE_OBS)},), got "
                f"shape {feat.shape}"
            )
        out = np.empty(len(SENSOR_OBS), np.float32)
        rows = info["plant_sensors"] if "plant_sensors" in info else None
        if rows is None:  # after a reset: the features' force is the reset reading
            force = float(feat[0]) * task.FORCE_SCALE
        else:
            rows = np.asarray(rows, dtype=float)
            force = float(rows[np.isfinite(rows[:, 0])][-1, 0])
        preview = np.asarray(info["reference_preview"], dtype=float)[self._preview]
        ref = np.concatenate((feat[7:8], task.ref_obs_values(preview)))
        th = float(feat[4]) * task.STATE_SCALE[0]
        om = float(feat[5]) * task.STATE_SCALE[1]
        out = task.observe_sensors(out, force, th, om, feat[6], ref)
        out[1:4] = feat[4:7]  # (exactly the sensor entries, not a round trip through SI)
        if rows is None:
            out[0] = feat[0]
        return out

    def act(self, observation: np.ndarray, info: Any) -> np.ndarray:
        return self.controller.act(self.sensors(observation, info), info)


def plant_env_kwargs(env_id: str = "WedgeClutch-v1", **overrides: Any) -> dict[str, Any]:
    """Kwargs of the 1 ms sensors env of ``env_id``: its kwargs without
    :data:`DECISION_KWARGS` (the physics, sensors, ``on_zeno``... stay), then ``overrides``."""
    kwargs = {k: v for k, v in gym.spec(env_id).kwargs.items() if k not in DECISION_KWARGS}
    kwargs.update(overrides)
    return kwargs


def plant_env(env_id: str = "WedgeClutch-v1", **overrides: Any) -> gym.Env:
    """The 1 ms sensors env of ``env_id`` with :func:`plant_env_kwargs` (``gym.make`` of its
    -v0 twin, or of the id itself with the decision kwargs at their 1 ms defaults): the same
    episodes (parameters, reference, noise) for the same seeds."""
    return _make_plant(env_id, plant_env_kwargs(env_id, **overrides))


def sensors_env(env_id: str = "WedgeClutch-v1", **overrides: Any) -> gym.Env:
    """The sensors env of ``env_id`` deciding at its decision period: :func:`plant_env` with
    the ``decision_steps`` of ``env_id`` (10 for the -v1 ids) and the episode's length in env
    steps; the env a :class:`DecisionAdapter` of a policy trained on ``env_id`` runs on with
    one call per decision. ``overrides`` as in :func:`plant_env_kwargs`."""
    d = make_config(**gym.spec(env_id).kwargs).decision_steps
    return _make_plant(env_id, plant_env_kwargs(env_id, **{"decision_steps": d, **overrides}))


def _make_plant(env_id: str, kwargs: dict[str, Any]) -> gym.Env:
    """``gym.make`` of the -v0 twin of ``env_id`` (or of ``env_id`` with the decision kwargs at
    their defaults) with ``kwargs``, truncated after the episode's env steps."""
    twin = env_id.replace("-v1", "-v0")
    full = {**_plant_defaults(), **kwargs}
    cfg = make_config(**full)
    steps = -(-cfg.n_steps // cfg.decision_steps)
    if twin != env_id and twin in gym.registry:
        return gym.make(twin, max_episode_steps=steps, **kwargs)
    return gym.make(env_id, max_episode_steps=steps, **full)


def _plant_defaults() -> dict[str, Any]:
    """The :data:`DECISION_KWARGS` at their defaults (one plant step per env step)."""
    return {k: v for k, v in config_kwargs(make_config()).items() if k in DECISION_KWARGS}


__all__ = [
    "DECISION_KWARGS",
    "DecisionAdapter",
    "SensorsFromFeatures",
    "plant_env",
    "plant_env_kwargs",
    "sensors_env",
]
