"""Stable-baselines3 ``VecEnv`` adapter for gymnasium vector envs (the native one above all).

``SB3VecEnv(gymnasium.make_vec("WedgeClutch-v0", num_envs=64))`` lets SB3 (PPO...) train on
the native :class:`wedge_env.vector_env.WedgeClutchVectorEnv` directly. SB3's semantics:
``step_wait`` returns, for an env whose episode ended, the observation after its reset, with
the last observation in ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"]`` (truncated and not terminated); ``reset()`` uses the seeds
set by ``seed()`` (env ``i`` gets ``seed + i``) and the options of ``set_options()`` once.

The wrapped env is switched to gymnasium's ``SAME_STEP`` autoreset (the native env and
``SyncVectorEnv`` read that attribute every step; ``DISABLED`` envs are reset with a mask). Per
step only ``info_keys`` (default ``("termination",)``) are copied into the per-env info dicts,
plus every key of the final info for the envs that ended; for the native env the full info is
switched off unless asked for, which keeps the adapter cheap at thousands of envs.

:func:`make_sb3_vec` puts SB3's ``VecMonitor`` on top by default (``monitor=True``), so that
``model.ep_info_buffer`` fills and SB3 logs episode returns and lengths; pass ``monitor=False``
for the bare adapter (e.g. to add your own ``VecMonitor`` further out: never wrap two).

This module lives in ``agents`` because it imports stable_baselines3; ``import wedge_env`` never
imports it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

__all__ = ["SB3VecEnv", "make_sb3_vec"]


class SB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over a gymnasium ``VectorEnv`` (see the module docstring).

    Args:
        venv: the gymnasium vector env (``gymnasium.make_vec(...)``).
        info_keys: info keys copied into every env's info dict at every step.
        full_info: for the native env, whether it keeps building its full info.
    """

    def __init__(
        self,
        venv: gym.vector.VectorEnv,
        info_keys: Sequence[str] = ("termination",),
        full_info: bool | None = None,
    ) -> None:
        if not isinstance(venv, gym.vector.VectorEnv):
            raise ValueError(f"venv must be a gymnasium VectorEnv, got {type(venv).__name__}")
        self.venv = venv
        base = venv.unwrapped
        mode = AutoresetMode(base.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP))
        if mode == AutoresetMode.NEXT_STEP:
            if not hasattr(base, "autoreset_mode"):
                raise ValueError("the vector env's NEXT_STEP autoreset cannot be switched")
            base.autoreset_mode = AutoresetMode.SAME_STEP
            base.metadata = {**base.metadata, "autoreset_mode": AutoresetMode.SAME_STEP}
            mode = AutoresetMode.SAME_STEP
        self._mode = mode
        self.info_keys = tuple(info_keys)
        needs_full = bool(set(self.info_keys) - {"termination"})
        if full_info is None:
            full_info = needs_full
        if needs_full and not full_info:
            raise ValueError(f"info_keys {self.info_keys} need full_info=True")
        if hasattr(base, "full_info"):
            base.full_info = bool(full_info)
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # ------------------------------------------------------------------ SB3 API
    def reset(self) -> np.ndarray:
        seeds = self._seeds
        seed: Any = None if all(s is None for s in seeds) else list(seeds)
        opts = [o for o in self._options if o]
        options = None
        if opts:
            if len(opts) != self.num_envs or any(o != opts[0] for o in opts):
                raise ValueError("SB3VecEnv passes one options dict to every env: set them all")
            options = dict(opts[0])
        obs, info = self.venv.reset(seed=seed, options=options)
        self.reset_infos = [self._env_info(info, i) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(
            (self.num_envs, *self.action_space.shape)
        )

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        self._actions = None
        dones = np.logical_or(term, trunc)
        infos = self._step_infos(info)
        done = np.flatnonzero(dones)
        if done.size:
            if self._mode == AutoresetMode.SAME_STEP:
                final_obs, final_info = info["final_obs"], info.get("final_info", {})
                for i in done.tolist():
                    infos[i].update(self._env_info(final_info, i))
                    infos[i]["terminal_observation"] = final_obs[i]
            else:  # DISABLED: reset the ended envs here
                for i in done.tolist():
                    infos[i].update(self._env_info(info, i))
                    infos[i]["terminal_observation"] = obs[i].copy()
                obs = obs.copy()
                new_obs, _ = self.venv.reset(options={"reset_mask": dones})
                obs[done] = new_obs[done]
            for i in done.tolist():
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        return obs, np.asarray(rew, dtype=np.float32), dones, infos

    def _step_infos(self, info: dict[str, Any]) -> list[dict[str, Any]]:
        """The per-env info dicts of a step: the ``info_keys`` the vector info has, in one
        comprehension (one dict per env, no per-key loop over the envs)."""
        keys = [k for k in self.info_keys if k in info]
        if not keys:
            return [{} for _ in range(self.num_envs)]
        if len(keys) == 1:
            key = keys[0]
            return [{key: v} for v in _items(info[key])]
        columns = [_items(info[k]) for k in keys]
        return [dict(zip(keys, row, strict=True)) for row in zip(*columns, strict=True)]

    @staticmethod
    def _env_info(info: dict[str, Any], i: int) -> dict[str, Any]:
        """Env ``i``'s entries of a gymnasium vector info (those its masks mark)."""
        out = {}
        for key, value in info.items():
            if key.startswith("_") or key in ("final_obs", "final_info"):
                continue
            mask = info.get(f"_{key}")
            if mask is None or mask[i]:
                out[key] = value[i]
        return out

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds for the next ``reset()``: env ``i`` gets ``seed + i`` (all None: random)."""
        self._seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        return self._seeds

    def _sub_envs(self) -> list | None:
        return getattr(self.venv.unwrapped, "envs", None)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = list(self._get_indices(indices))
        envs = self._sub_envs()
        if envs is not None:
            return [envs[i].get_wrapper_attr(attr_name) for i in idx]
        value = getattr(self.venv.unwrapped, attr_name)
        per_env = isinstance(value, np.ndarray | list | tuple) and len(value) == self.num_envs
        return [value[i] if per_env else value for i in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        envs = self._sub_envs()
        if envs is not None:
            for i in self._get_indices(indices):
                setattr(envs[i], attr_name, value)
            return
        if indices is not None and len(list(self._get_indices(indices))) != self.num_envs:
            raise ValueError("the native vector env has no per-env attributes to set")
        setattr(self.venv.unwrapped, attr_name, value)

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        envs = self._sub_envs()
        idx = list(self._get_indices(indices))
        if envs is not None:
            return [
                envs[i].get_wrapper_attr(method_name)(*method_args, **method_kwargs) for i in idx
            ]
        result = getattr(self.venv.unwrapped, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        envs = self._sub_envs()
        idx = list(self._get_indices(indices))
        if envs is None:
            return [False] * len(idx)
        from stable_baselines3.common import env_util

        return [env_util.is_wrapped(envs[i], wrapper_class) for i in idx]


def _items(values: Any) -> list[Any]:
    """The per-env entries of a vector-info value as a list: the array's own elements (numpy
    scalars, or the objects of an object array), as ``values[i]`` gives them."""
    if isinstance(values, np.ndarray) and values.dtype == object:
        return values.tolist()  # the objects themselves (strings for "termination")
    return list(values)


def make_sb3_vec(
    env_id: str,
    num_envs: int,
    seed: int | None = None,
    monitor: bool = True,
    **kwargs: Any,
) -> VecEnv:
    """``SB3VecEnv`` over ``gymnasium.make_vec(env_id, num_envs, **kwargs)`` (the native env of
    the registered ids), seeded for its first reset, inside a ``VecMonitor`` unless
    ``monitor=False`` (then the bare :class:`SB3VecEnv`)."""
    venv = SB3VecEnv(gym.make_vec(env_id, num_envs=num_envs, **kwargs))
    venv.seed(seed)
    return VecMonitor(venv) if monitor else venv
