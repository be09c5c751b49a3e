"""Evaluation of policies on held-out seeds: episode metrics (docs/task.md) and their summary."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import wedge_env  # noqa: F401
from wedge_env.metrics import EpisodeMetrics, episode_metrics
from wedge_env.rollout import run_episode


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


def rollout_batch(
    env_id: str,
    seeds: Sequence[int],
    policy: Callable[[np.ndarray, np.ndarray], np.ndarray],
    normalize: Callable[[np.ndarray], np.ndarray],
    frame_stack: int = 1,
    env_kwargs: dict[str, Any] | None = None,
    prior=None,
) -> list[EpisodeMetrics]:
    """Episodes on ``seeds`` in lock-step, the policy called once per step on the whole batch.

    ``normalize`` maps raw observations ``(k, d)`` to normalised ones; ``policy`` maps the
    stacked normalised observations ``(k, frame_stack*d)`` of the episodes ``idx`` (indices into
    ``seeds``, ``policy(obs, idx)``) to actions ``(k, 1)``. The same
    samples as ``run_episode`` are recorded (every 1 ms plant step, also where an env step holds
    the action for several), so the metrics are the same. With a ``prior``
    (:class:`agents.prior.PriorSpec`) the policy's action is a residual on top of it.
    """
    from .prior import residual_action

    envs = [gym.make(env_id, **(env_kwargs or {})) for _ in seeds]
    first = [e.reset(seed=int(s))[0] for e, s in zip(envs, seeds, strict=True)]
    k, d = len(envs), first[0].shape[0]
    stack = np.zeros((k, frame_stack * d))
    raw = np.stack(first)
    stack[:, -d:] = normalize(raw)
    rec: list[dict[str, list]] = [{"t": [], "F": [], "I": []} for _ in envs]
    term = [""] * k
    alive = list(range(k))
    obs = np.zeros((k, d), np.float32)
    while alive:
        actions = np.asarray(policy(stack[alive], np.asarray(alive)), dtype=np.float32)
        actions = np.clip(actions, -1.0, 1.0)
        if prior is not None:
            actions = residual_action(prior, raw[alive], actions)
        still = []
        for j, i in enumerate(alive):
            o, _, terminated, truncated, info = envs[i].step(actions[j])
            obs[i] = o
            raw[i] = o
            if "plant_t" in info:  # an env step of several 1 ms plant steps (-v1 ids)
                made = np.isfinite(info["plant_t"])  # (NaN after an early end)
                rec[i]["t"].extend(np.asarray(info["plant_t"], dtype=float)[made].tolist())
                rec[i]["F"].extend(np.asarray(info["plant_F_n"], dtype=float)[made].tolist())
                rec[i]["I"].extend(np.asarray(info["plant_current"], dtype=float)[made].tolist())
            else:
                rec[i]["t"].append(info["t"])
                rec[i]["F"].append(info["F_n"])
                rec[i]["I"].append(info["current"])
            if terminated:
                term[i] = info.get("termination", "")
            if not (terminated or truncated):
                still.append(i)
        if still:
            z = normalize(obs[still])
            stack[still, :-d] = stack[still, d:]
            stack[still, -d:] = z
        alive = still
    out = []
    for i, e in enumerate(envs):
        base = e.unwrapped
        r = rec[i]
        out.append(
            episode_metrics(
                np.asarray(r["t"]),
                np.asarray(r["F"]),
                np.asarray(r["I"]),
                base.reference,
                base.episode_seconds,
                term[i],
            )
        )
        e.close()
    return out


def rollout_vector(
    env_id: str,
    seeds: Sequence[int],
    policy: Callable[[np.ndarray, np.ndarray], np.ndarray],
    normalize: Callable[[np.ndarray], np.ndarray],
    env_kwargs: dict[str, Any] | None = None,
) -> list[EpisodeMetrics]:
    """:func:`rollout_batch` on the native vector env (one batched step for all episodes; no
    frame stack, no prior): the same episodes and metrics, seeded per env, much faster for the
    -v1 ids. Each env's first episode is recorded; the steps after its end are ignored."""
    import gymnasium as gym

    k = len(seeds)
    kwargs = {"blas_threads": None, **(env_kwargs or {})}  # the caller's thread limits stand
    venv = gym.make_vec(env_id, num_envs=k, vectorization_mode="vector_entry_point", **kwargs)
    base = venv.unwrapped
    obs, info = venv.reset(seed=[int(s) for s in seeds])
    refs = list(base.references)
    rec: list[dict[str, list]] = [{"t": [], "F": [], "I": []} for _ in range(k)]
    term = [""] * k
    alive = np.ones(k, dtype=bool)
    while alive.any():
        idx = np.flatnonzero(alive)
        actions = np.zeros((k, 1), np.float32)
        actions[idx] = np.clip(np.asarray(policy(normalize(obs[idx]), idx)), -1.0, 1.0)
        obs, _, terminated, truncated, info = venv.step(actions)
        traces = "plant_t" in info
        for i in idx.tolist():
            if traces:
                ok = np.isfinite(info["plant_t"][i])
                rec[i]["t"].extend(info["plant_t"][i][ok].tolist())
                rec[i]["F"].extend(info["plant_F_n"][i][ok].tolist())
                rec[i]["I"].extend(info["plant_current"][i][ok].tolist())
            else:
                rec[i]["t"].append(float(info["t"][i]))
                rec[i]["F"].append(float(info["F_n"][i]))
                rec[i]["I"].append(float(info["current"][i]))
            if terminated[i]:
                term[i] = str(info["termination"][i])
        alive &= ~(terminated | truncated)
    venv.close()
    return [
        episode_metrics(
            np.asarray(r["t"]),
            np.asarray(r["F"]),
            np.asarray(r["I"]),
            refs[i],
            base.episode_seconds,
            term[i],
        )
        for i, r in enumerate(rec)
    ]
