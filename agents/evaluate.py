"""Evaluation of policies on held-out seeds: episode metrics (docs/task.md) and their summary."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import wedge_env  # noqa: F401
from wedge_env.metrics import EpisodeMetrics
from wedge_env.rollout import run_batch, run_episode


def summarize(metrics: Sequence[EpisodeMetrics]) -> dict[str, Any]:
    """Mean/max of the scores over episodes and the termination counts."""
    rmse = np.array([m.rmse_pct for m in metrics])
    over = np.array([m.overshoot_pct for m in metrics])
    terms = [m.termination for m in metrics]
    out = {
        "episodes": len(metrics),
        "rmse_pct_mean": float(rmse.mean()),
        "rmse_pct_median": float(np.median(rmse)),
        "rmse_pct_max": float(rmse.max()),
        "overshoot_pct_mean": float(over.mean()),
        "self_lock": terms.count("self_lock"),
        "overload": terms.count("overload"),
        "success_rate": float(np.mean([m.success for m in metrics])),
        "effort_mean": float(np.mean([m.effort for m in metrics])),
    }
    cu = np.array([m.compute_us_median for m in metrics])
    if np.all(np.isfinite(cu)):
        out["compute_us_median"] = float(np.median(cu))
    return out


def evaluate_controller(
    controller, env_id: str, seeds: Sequence[int], env_kwargs: dict[str, Any] | None = None
) -> tuple[dict[str, Any], list[EpisodeMetrics]]:
    """``wedge_env.rollout.run_episode`` over ``seeds`` (one env, reset with each seed)."""
    env = gym.make(env_id, **(env_kwargs or {}))
    metrics = [run_episode(env, controller, seed=int(s)).metrics for s in seeds]
    env.close()
    return summarize(metrics), metrics


def policy_actions(
    policy: Callable[[np.ndarray, np.ndarray], np.ndarray],
    normalize: Callable[[np.ndarray], np.ndarray],
    n_episodes: int,
    frame_stack: int = 1,
    prior=None,
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``act(obs, idx)`` for :func:`wedge_env.rollout.run_batch` from an SB3-style policy.

    ``normalize`` maps raw observations ``(k, d)`` to normalised ones; ``policy`` maps the
    stacked normalised observations ``(k, frame_stack*d)`` of the episodes ``idx`` (indices into
    the ``n_episodes`` seeds, ``policy(obs, idx)``) to actions ``(k, 1)``, clipped to
    ``[-1, 1]``. The stack is ``VecFrameStack``'s (oldest first, zeros before the first
    observation). With a ``prior`` (:class:`agents.prior.PriorSpec`) the policy's action is a
    residual on top of it."""
    from .prior import residual_action

    stack: list[np.ndarray] = []

    def act(obs: np.ndarray, idx: np.ndarray) -> np.ndarray:
        d = obs.shape[1]
        if not stack:
            stack.append(np.zeros((n_episodes, frame_stack * d)))
        s = stack[0]
        s[idx, :-d] = s[idx, d:]
        s[idx, -d:] = normalize(obs)
        a = np.clip(np.asarray(policy(s[idx], idx), dtype=np.float32), -1.0, 1.0)
        return a if prior is None else residual_action(prior, obs, a)

    return act


def rollout_policy(
    env_id: str,
    seeds: Sequence[int],
    policy: Callable[[np.ndarray, np.ndarray], np.ndarray],
    normalize: Callable[[np.ndarray], np.ndarray],
    frame_stack: int = 1,
    env_kwargs: dict[str, Any] | None = None,
    prior=None,
    native: bool = False,
) -> list[EpisodeMetrics]:
    """Deterministic episodes of ``policy`` on ``seeds`` (:func:`policy_actions`), scored by
    :func:`wedge_env.rollout.run_batch` (``native``: on the native vector env, else one single
    env per seed: the numbers of ``run_episode``)."""
    act = policy_actions(policy, normalize, len(seeds), frame_stack, prior)
    return run_batch(env_id, seeds, act, env_kwargs, native)
