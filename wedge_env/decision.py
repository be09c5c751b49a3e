"""Decision-level policies on the 1 ms env: :class:`DecisionAdapter`.

A policy of a ``decision_steps`` > 1 id (e.g. ``WedgeClutch-v1``: one action per 10 ms on the
:data:`~wedge_env.task.FEATURE_OBS`) runs as a :class:`wedge_env.rollout.Controller` on the plain
1 ms sensors env: the adapter builds the features from the 1 ms sensor observation and
``info["t"]`` with the task core's own :func:`~wedge_env.task.features` (the same memory, the
same float32 rounding), decides every ``decision_steps`` steps and holds the action in between.
On the 1 ms env of the same physics and sensors (:func:`plant_env`) and the same seed it gives
the v1 env's actions and its 1 ms metrics exactly.

Why its "act every step, decide every ``decision_steps`` steps" is not
:func:`wedge_env.decide.decide`: the adapter runs on the controller side of a 1 ms env. It
never holds the plant state (the engine, the held current, the cost, the termination: those
stay inside the env, which makes one plant step per call); it sees one sensor observation per
step. What the two share is the per-plant-step piece: the force reading added to the features'
memory (:func:`wedge_env.decide.read_sensors`, :func:`~wedge_env.sensors.feature_add`: the
env's loop adds ``force_reading`` of the measured force, equal to sensor entry 0 times 5 kN)
and the features at a decision (:func:`~wedge_env.sensors.features`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from . import task
from .decide import read_sensors
from .task import (
    DECISION_KWARGS,
    FEATURE_OBS,
    SENSOR_OBS,
    FeatureMemory,
    config_kwargs,
    make_config,
)


class DecisionAdapter:
    """A decision-level ``policy`` as a 1 ms sensors controller (``observes="sensors"``,
    ``knows="nominal"``).

    Args:
        policy: a callable ``features (13,) float32 -> action``, or an object with
            ``act(features, info)`` (and optionally ``reset(seed)``); the action is anything
            of one real number (clipped by the env).
        decision_steps: plant steps per decision.
        control_dt: the plant step [s] (the env's).
        episode_seconds: the episode length [s] (the time feature is ``t / episode_seconds``).

    ``last_features`` holds the features of the last decision. It runs on a 1 ms sensors env
    only (``env_observation_shape``, ``env_decision_steps``: :func:`wedge_env.rollout.check_fits`);
    ``name`` names the policy (its own ``name`` if it has one).
    """

    observes = "sensors"
    knows = "nominal"
    env_observation_shape = (len(SENSOR_OBS),)
    env_decision_steps = 1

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
        self._k = 0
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
        if self._k > 0:  # the reading of the plant step just made
            read_sensors(self._mem, obs)
        if self._k % self.decision_steps == 0:
            out = np.empty(len(FEATURE_OBS), np.float32)
            task.features(self.config, out, self._mem, obs, float(info["t"]))
            self.last_features = out
            act = getattr(self.policy, "act", None)
            a = act(out, info) if act is not None else self.policy(out)
            a = np.asarray(a, dtype=np.float32).reshape(-1)
            if a.shape != (1,):
                raise ValueError(f"the policy must give one action, got shape {a.shape}")
            self._action = a
        self._k += 1
        return self._action.copy()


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
    kwargs = plant_env_kwargs(env_id, **overrides)
    twin = env_id.replace("-v1", "-v0")
    if twin != env_id and twin in gym.registry:
        return gym.make(twin, **kwargs)
    kwargs = {**_plant_defaults(), **kwargs}
    return gym.make(env_id, max_episode_steps=make_config(**kwargs).n_steps, **kwargs)


def _plant_defaults() -> dict[str, Any]:
    """The :data:`DECISION_KWARGS` at their defaults (one plant step per env step)."""
    return {k: v for k, v in config_kwargs(make_config()).items() if k in DECISION_KWARGS}


__all__ = ["DECISION_KWARGS", "DecisionAdapter", "plant_env", "plant_env_kwargs"]
