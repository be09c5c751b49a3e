"""Vectorised training and evaluation envs for SB3: native vector env, normalisation, history.

Wrapper order (training, evaluation and the exported numpy controller all follow it):
``vector env [-> VecResidual] -> VecMonitor -> VecNormalize -> VecFrameStack``, i.e. each
observation is normalised first and the last ``frame_stack`` normalised observations are
concatenated (oldest first; zeros before the first observation, as ``VecFrameStack`` does).

Seeds: the training envs of a run with ``--seed S`` are seeded ``1000 S + i`` once (later
episodes continue their generators); evaluation uses disjoint seed blocks (:mod:`agents.seeds`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    VecEnv,
    VecEnvWrapper,
    VecFrameStack,
    VecMonitor,
    VecNormalize,
)

import wedge_env  # noqa: F401  (registers the ids)

from .seeds import MAX_SEED

#: ``--seed`` must lie below this (agents.seeds: each run owns 1000 seeds of the validation blocks)
MAX_TRAIN_SEED = MAX_SEED

BACKENDS = ("auto", "native", "dummy", "sync")


class VecResidual(VecEnvWrapper):
    """Residual actions: the env gets ``clip(u_prior(raw obs) + a, -1, 1)`` (agents.prior)."""

    def __init__(self, venv: VecEnv, prior) -> None:
        super().__init__(venv)
        self.prior = prior
        self._obs = None

    def reset(self):
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions) -> None:
        from .prior import residual_action

        self.venv.step_async(residual_action(self.prior, self._obs, actions))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs  # after an auto-reset: the new episode's first observation
        return obs, rewards, dones, infos


def native_available() -> bool:
    """Whether the env package ships its native vector env (the SB3 adapter is
    :mod:`agents.sb3_vec`)."""
    try:
        import wedge_env.vector_env  # noqa: F401
    except ImportError:
        return False
    return True


def make_base_vec(
    env_id: str,
    n_envs: int,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    backend: str = "auto",
    prior=None,
) -> VecEnv:
    """``n_envs`` copies of ``env_id`` as an SB3 ``VecEnv`` (VecMonitor on top), seeded ``seed+i``.

    ``backend``: ``"native"`` (the batched ``gymnasium.make_vec`` env through
    :mod:`agents.sb3_vec`), ``"sync"`` (gymnasium ``SyncVectorEnv`` of the single env through
    the same adapter), ``"dummy"`` (SB3 ``DummyVecEnv`` of single envs, ``on_zeno="truncate"``
    unless ``env_kwargs`` says otherwise) or ``"auto"`` (native if available, else dummy).
    ``prior``: a :class:`agents.prior.PriorSpec` for residual actions.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    kwargs = dict(env_kwargs or {})
    if backend == "auto":
        backend = "native" if native_available() else "dummy"
    if backend == "dummy":
        single = {"on_zeno": "truncate", **kwargs}
        venv: VecEnv = DummyVecEnv([lambda: gym.make(env_id, **single) for _ in range(n_envs)])
    else:
        if not native_available():
            raise ValueError(f"backend {backend!r} needs wedge_env.vector_env")
        from .sb3_vec import SB3VecEnv  # the bare adapter: the one VecMonitor is added below

        if backend == "native":
            gvec = gym.make_vec(
                env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **kwargs
            )
        else:
            gvec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="sync", **kwargs)
        venv = SB3VecEnv(gvec)
    venv.seed(seed)
    if prior is not None:
        venv = VecResidual(venv, prior)
    return VecMonitor(venv)


def wrap(
    venv: VecEnv,
    normalize: dict[str, Any] | None,
    frame_stack: int,
    gamma: float,
    training: bool,
) -> VecEnv:
    """``VecNormalize`` (obs always, reward if asked), then ``VecFrameStack`` if stacking."""
    norm = dict(normalize or {})
    norm.setdefault("norm_obs", True)
    norm.setdefault("norm_reward", False)
    if not training:
        norm["norm_reward"] = False
    out: VecEnv = VecNormalize(venv, training=training, gamma=gamma, **norm)
    if frame_stack > 1:
        out = VecFrameStack(out, n_stack=int(frame_stack))
    return out


def find_vec_normalize(venv: VecEnv) -> VecNormalize:
    """The ``VecNormalize`` inside a wrapper stack."""
    env = venv
    while not isinstance(env, VecNormalize):
        if not hasattr(env, "venv"):
            raise ValueError("no VecNormalize in the env stack")
        env = env.venv
    return env
