"""The controller interface shared by every controller of the benchmark, and episode rollouts.

A controller (feedforward, PI, MPC, PPO, ...) implements :class:`Controller`: ``reset(seed)``
before an episode and ``act(observation, info) -> action`` each control step, where
``observation``/``info`` are what the env returned. It may expose ``last_stats`` (a dict with at
least ``status`` and ``wall_s`` of the last call).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .metrics import EpisodeMetrics, episode_metrics


@runtime_checkable
class Controller(Protocol):
    """What the benchmark needs of a controller."""

    def reset(self, seed: int | None = None) -> None:
        """Prepare for a new episode (clear estimator and integrator state)."""

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The action in ``[-1, 1]`` (shape ``(1,)``, current = action * max_current)."""


@dataclass
class EpisodeRecord:
    """One closed-loop episode: samples after each step, and its metrics."""

    t: np.ndarray  # [s]
    force: np.ndarray  # F_n [N]
    reference: np.ndarray  # F_ref [N]
    current: np.ndarray  # [A]
    mode: list[str]
    state: np.ndarray  # (n, 6)
    compute_s: np.ndarray  # wall time per act call [s]
    termination: str
    reward: float
    stats: list[dict]
    metrics: EpisodeMetrics


def run_episode(env, controller: Controller, seed: int | None = None) -> EpisodeRecord:
    """Run ``controller`` on ``env`` (a ``WedgeClutchEnv``, possibly wrapped) for one episode."""
    obs, info = env.reset(seed=seed)
    controller.reset(seed)
    base = env.unwrapped
    ts, fs, refs, cur, modes, states, comp, stats = [], [], [], [], [], [], [], []
    total = 0.0
    termination = ""
    while True:
        t0 = time.perf_counter()
        action = controller.act(obs, info)
        comp.append(time.perf_counter() - t0)
        st = getattr(controller, "last_stats", None)
        if st is not None:
            stats.append(dict(st))
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        ts.append(info["t"])
        fs.append(info["F_n"])
        refs.append(info["reference"])
        cur.append(info["current"])
        modes.append(info["mode"])
        states.append(info["state"])
        if terminated or truncated:
            termination = info.get("termination", "") if terminated else ""
            break
    t = np.asarray(ts)
    force = np.asarray(fs)
    current = np.asarray(cur)
    metrics = episode_metrics(
        t, force, current, base.reference, base.episode_seconds, termination, np.asarray(comp)
    )
    return EpisodeRecord(
        t,
        force,
        np.asarray(refs),
        current,
        modes,
        np.asarray(states),
        np.asarray(comp),
        termination,
        total,
        stats,
        metrics,
    )
