"""A privileged (asymmetric) critic: during training the value network also sees the episode's
true plant parameters; the actor never does (issue 22's moonshot lever, the variant
``privileged-critic``).

Training-only information: the parameters reach the critic only. :class:`VecPrivileged`
appends to each (normalised, stacked) observation one entry per named field, the episode's true
value scaled to [-1, 1] over (lo, hi); :class:`PrivilegedCriticPolicy` (PPO's actor-critic with
separate feature extractors) gives its actor the observation without those entries
(:class:`ActorFeatures`) and its critic all of them. The exported numpy policy
(:mod:`agents.export`) is the actor alone: its input is the stacked normalised observation, no
parameter. Evaluations pass zeros for the entries (:func:`pad`): the actor does not read them.

The yml key (``agents/hyperparams/project.yml``): ``privileged_critic: {alpha_deg: [6, 10],
mu_c: [0.10, 0.14]}`` (field -> (lo, hi), fields of :class:`wedge_env.params.WedgeClutchParams`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

from wedge_env.params import WedgeClutchParams

#: most privileged entries (a handful of plant parameters)
MAX_FIELDS = 8


def check_fields(spec: Any) -> tuple[tuple[str, float, float], ...]:
    """``privileged_critic``'s mapping field -> (lo, hi) as a tuple of (name, lo, hi); ValueError
    naming the culprit for an unknown field, a bad pair or lo >= hi."""
    if not isinstance(spec, Mapping) or not 1 <= len(spec) <= MAX_FIELDS:
        raise ValueError(
            f"privileged_critic must map 1 to {MAX_FIELDS} parameter fields to (lo, hi), "
            f"got {spec!r}"
        )
    fields = WedgeClutchParams.field_names()
    out = []
    for name, rng in spec.items():
        if name not in fields:
            raise ValueError(f"privileged_critic: unknown WedgeClutchParams field {name!r}")
        try:
            lo, hi = (float(v) for v in rng)
        except (TypeError, ValueError):
            msg = f"privileged_critic[{name!r}] must be a pair (lo, hi), got {rng!r}"
            raise ValueError(msg) from None
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(
                f"privileged_critic[{name!r}] must be finite with lo < hi, got {rng!r}"
            )
        out.append((name, lo, hi))
    return tuple(out)


def _base(venv: VecEnv):
    """The innermost SB3 vec env of a wrapper stack."""
    env = venv
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    return env


def episode_params(venv: VecEnv) -> list[WedgeClutchParams]:
    """The current episode's parameters of every env of ``venv`` (after an auto-reset: the new
    episode's): the native vector env's ``params``, or each single env's."""
    base = _base(venv)
    if isinstance(base, DummyVecEnv):
        return [e.unwrapped.params for e in base.envs]
    gvec = getattr(base, "venv", None)  # agents.sb3_vec.SB3VecEnv
    if isinstance(gvec, gym.vector.VectorEnv):
        inner = gvec.unwrapped
        if isinstance(getattr(inner, "params", None), np.ndarray):  # the native vector env
            return list(inner.params)
        if hasattr(inner, "envs"):  # SyncVectorEnv
            return [e.unwrapped.params for e in inner.envs]
    raise ValueError(f"cannot read the episode parameters of {type(base).__name__}")


class VecPrivileged(VecEnvWrapper):
    """Appends the episode's true ``fields`` (scaled to [-1, 1] over (lo, hi)) to every
    observation, the outermost wrapper (after VecNormalize and VecFrameStack). A terminal
    observation (``infos[i]["terminal_observation"]``) gets the values of the episode it ends."""

    def __init__(self, venv: VecEnv, fields: Any) -> None:
        self.fields = check_fields(fields)
        space = venv.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError("VecPrivileged needs a flat Box observation space")
        k = len(self.fields)
        low = np.concatenate([space.low, np.full(k, -np.inf, dtype=space.dtype)])
        high = np.concatenate([space.high, np.full(k, np.inf, dtype=space.dtype)])
        super().__init__(venv, observation_space=gym.spaces.Box(low, high, dtype=space.dtype))
        self._lo = np.array([lo for _, lo, _ in self.fields])
        self._span = np.array([hi - lo for _, lo, hi in self.fields])
        self._values = np.zeros((venv.num_envs, k), dtype=space.dtype)

    def privileged(self) -> np.ndarray:
        """(n_envs, k) scaled true values of the current episodes."""
        raw = np.array([[getattr(p, n) for n, _, _ in self.fields] for p in episode_params(self)])
        return (2.0 * (raw - self._lo) / self._span - 1.0).astype(self._values.dtype)

    def reset(self):
        obs = self.venv.reset()
        self._values = self.privileged()
        return np.concatenate([obs, self._values], axis=1)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = self._values
        self._values = self.privileged()
        for i in np.flatnonzero(dones):
            term = infos[i].get("terminal_observation")
            if term is not None:
                infos[i]["terminal_observation"] = np.concatenate([term, ended[i]])
        return np.concatenate([obs, self._values], axis=1), rewards, dones, infos


class ActorFeatures(FlattenExtractor):
    """The actor's input: the flattened observation without its last ``n_privileged`` entries."""

    def __init__(self, observation_space: gym.Space, n_privileged: int) -> None:
        super().__init__(observation_space)
        self.n_privileged = int(n_privileged)
        self._features_dim = self._features_dim - self.n_privileged
        if self.n_privileged < 1 or self._features_dim < 1:
            raise ValueError(f"n_privileged must lie in [1, obs dim), got {n_privileged!r}")

    def forward(self, observations):
        return self.flatten(observations)[:, : self._features_dim]


class PrivilegedCriticPolicy(ActorCriticPolicy):
    """PPO's ``MlpPolicy`` with an actor that reads the observation without its last
    ``n_privileged`` entries (:class:`ActorFeatures`) and a critic that reads all of it."""

    def __init__(self, *args: Any, n_privileged: int = 1, **kwargs: Any) -> None:
        self.n_privileged = int(n_privileged)
        kwargs["share_features_extractor"] = False
        super().__init__(*args, **kwargs)

    def make_features_extractor(self):
        if getattr(self, "_actor_made", False):  # the second call: the critic's
            return FlattenExtractor(self.observation_space)
        self._actor_made = True
        return ActorFeatures(self.observation_space, self.n_privileged)

    def _build_mlp_extractor(self) -> None:
        super()._build_mlp_extractor()  # both nets on the actor's input: the critic's is rebuilt
        critic = MlpExtractor(
            self.vf_features_extractor.features_dim,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            device=self.device,
        )
        self.mlp_extractor.value_net = critic.value_net
        self.mlp_extractor.latent_dim_vf = critic.latent_dim_vf

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "n_privileged": self.n_privileged}


def policy_and_kwargs(algo, hp: dict[str, Any], kw: dict[str, Any]):
    """(policy, constructor kwargs) of a run: ``PrivilegedCriticPolicy`` with ``n_privileged``
    in ``policy_kwargs`` if ``hp`` sets ``privileged_critic`` (PPO's MlpPolicy only), else the
    policy's name (:func:`agents.algos.policy_name`) and ``kw`` unchanged."""
    from .algos import policy_name

    name = policy_name(algo, hp)
    spec = hp.get("privileged_critic")
    if spec is None:
        return name, kw
    fields = check_fields(spec)
    if algo.name != "ppo" or name != "MlpPolicy":
        raise ValueError(f"privileged_critic needs --algo ppo with MlpPolicy, got {algo.name}")
    pk = {**(kw.get("policy_kwargs") or {}), "n_privileged": len(fields)}
    return PrivilegedCriticPolicy, {**kw, "policy_kwargs": pk}


def wrap_privileged(venv: VecEnv, hp: dict[str, Any]) -> VecEnv:
    """``venv`` with :class:`VecPrivileged` on top if ``hp`` sets ``privileged_critic``."""
    spec = hp.get("privileged_critic")
    return venv if spec is None else VecPrivileged(venv, spec)


def pad(model, obs: np.ndarray) -> np.ndarray:
    """``obs`` (the actor's input) with zeros for the privileged entries of ``model``'s policy
    (the actor ignores them), unchanged for any other policy."""
    k = int(getattr(model.policy, "n_privileged", 0))
    if not k:
        return obs
    return np.concatenate([obs, np.zeros((len(obs), k), dtype=obs.dtype)], axis=1)
