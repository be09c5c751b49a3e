"""Env speed benchmark: single-env step rate vs Pendulum-v1, vector env vs CartPoleVectorEnv.

Run: ``python -m experiments.bench_env [--seconds S] [--sizes 1 64 1024 4096] [--out DIR]``.
Prints a markdown table and writes ``results/bench_env.md``. All numbers come from one run in
one process (ratios are taken within it); both sides step uniformly random actions and are
built the same way (``gymnasium.make`` with its default wrappers for the single envs,
``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` for the vector envs).
The wedge vector env is timed with its full info (every key of the single env's info) and
with ``full_info=False`` (what the SB3 adapter uses). Episodes reset inside the timing.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import wedge_env

SIZES = (1, 64, 1024, 4096)


def _single_rate(env_id: str, seconds: float, **kwargs) -> float:
    """env.step() calls per second (random actions, resets included)."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(4096)]
    n = 0
    t0 = time.perf_counter()
    while True:
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        n += len(actions)
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n / dt


def _vector_rate(env_id: str, num_envs: int, seconds: float, **kwargs) -> tuple[float, float]:
    """(env-steps per second, fraction of env-steps redone by ``advance``) of make_vec."""
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(64)]
    kernel = getattr(env.unwrapped, "kernel", None)
    steps = 0
    slow0 = kernel.n_slow if kernel is not None else 0
    t0 = time.perf_counter()
    while True:
        for a in actions:
            env.step(a)
        steps += len(actions)
        dt = time.perf_counter() - t0
        if dt >= seconds:
            break
    slow = (kernel.n_slow - slow0) / (steps * num_envs) if kernel is not None else float("nan")
    env.close()
    return steps * num_envs / dt, slow


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="timing per measurement [s]")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--out", type=Path, default=Path("results"))
    args = ap.parse_args(argv)
    if args.seconds <= 0 or any(s < 1 for s in args.sizes):
        ap.error("--seconds and --sizes must be positive")

    lines = ["# Env speed (one run, one process)", ""]
    lines.append(
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"numpy {np.__version__}, gymnasium {gym.__version__}, wedge-env {wedge_env.__version__}; "
        f"{args.seconds:g} s per measurement, random actions, resets included."
    )
    lines += ["", "## Single env `step()` (gymnasium.make, default wrappers)", ""]
    lines += ["| env | steps/s | ratio to Pendulum-v1 |", "|---|---:|---:|"]
    pend = _single_rate("Pendulum-v1", args.seconds)
    lines.append(f"| Pendulum-v1 | {pend:,.0f} | 1.00 |")
    for env_id in ("WedgeClutch-v0", "WedgeClutchUnstable-v0", "WedgeClutchRandom-v0"):
        r = _single_rate(env_id, args.seconds)
        lines.append(f"| {env_id} | {r:,.0f} | {r / pend:.2f} |")

    lines += ["", "## Vector env (make_vec, vector_entry_point), env-steps/s", ""]
    lines += [
        "| envs | CartPoleVectorEnv | WedgeClutch-v0 | ratio | without info | ratio "
        "| redone by advance | WedgeClutchRandom-v0 |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n in args.sizes:
        cart, _ = _vector_rate("CartPole-v1", n, args.seconds)
        full, slow = _vector_rate("WedgeClutch-v0", n, args.seconds)
        lean, _ = _vector_rate("WedgeClutch-v0", n, args.seconds, full_info=False)
        rand, _ = _vector_rate("WedgeClutchRandom-v0", n, args.seconds, full_info=False)
        lines.append(
            f"| {n} | {cart:,.0f} | {full:,.0f} | {full / cart:.2f} | {lean:,.0f} | "
            f"{lean / cart:.2f} | {100 * slow:.2f} % | {rand:,.0f} |"
        )
    lines += [
        "",
        "Targets (issue 3): single env >= 1x Pendulum-v1; vector env >= 1x CartPoleVectorEnv at "
        "1024 envs and >= 2e6 env-steps/s at 4096 envs. 'redone by advance': share of env-steps "
        "whose sampled guards flagged a possible switch, stepped by the exact event-locating "
        "integrator one env at a time.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_env.md").write_text(text)
    return text


if __name__ == "__main__":
    main()
