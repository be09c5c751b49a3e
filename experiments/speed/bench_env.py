"""Env speed benchmark: single-env step rate vs Pendulum-v1, vector env vs CartPoleVectorEnv.

Run: ``python -m experiments.speed.bench_env [--seconds S] [--sizes 1 64 1024 4096] [--out DIR]
[--speed-csv docs/results/speed.csv]``.
Prints a markdown table and writes ``results/bench_env.md``. All numbers come from one run in
one process (ratios are taken within it); both sides step uniformly random actions and are
built the same way (``gymnasium.make`` with its default wrappers for the single envs,
``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` for the vector envs).
The wedge vector env is timed over one whole episode (1500 steps and the autoreset step, which
resets every env), with its full info (every key of the single env's info) and with
``full_info=False`` (what the SB3 adapter uses); CartPole over ``--seconds``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import wedge_env

from .speed_csv import add_speed_csv_argument, csv_row, update_speed_csv

SIZES = (1, 64, 1024, 4096)
#: the vector-env sizes with a row in docs/results/speed.csv
SPEED_SIZES = (1024, 4096)
#: the 4096-env target of issue 3 [env-steps/s]
TARGET_4096 = 2e6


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


def _engaging_policy(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A crude force P controller with noise on the sensor observation (vectorised): closes the
    clearance, makes contact and tracks roughly, like a policy early in training."""
    u = 0.25 + 4.0 * (obs[:, 4] - obs[:, 0]) - 0.4 * obs[:, 2]
    u += 0.1 * rng.standard_normal(len(obs))
    return np.clip(u, -1.0, 1.0).astype(np.float32)[:, None]


def _vector_rate(
    env_id: str, num_envs: int, seconds: float, policy: str = "random", **kwargs
) -> tuple[float, float, float, float]:
    """(env-steps per second of ``step()`` alone, share of env-steps flagged by the kernel's
    screen, share with a switch located by the batched locator, share redone by ``advance``)
    of ``make_vec(env_id, num_envs)``."""
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    rng = np.random.default_rng(0)
    actions = [env.action_space.sample() for _ in range(64)]
    kernel = getattr(env.unwrapped, "kernel", None)
    steps, busy = 0, 0.0
    start = (kernel.n_flagged, kernel.n_batched, kernel.n_slow) if kernel is not None else None
    # the wedge envs run whole episodes (events cluster early in an episode), CartPole a budget
    episode = getattr(env.unwrapped, "max_episode_steps", 0) if kernel is not None else 0
    while busy < seconds if kernel is None else steps < episode + 1:
        for a in actions:
            if policy == "engaging":
                a = _engaging_policy(obs, rng)
            elif policy == "hold":
                a = np.zeros((num_envs, 1), np.float32)
            t0 = time.perf_counter()
            obs, *_ = env.step(a)
            busy += time.perf_counter() - t0
            steps += 1
            if kernel is not None and steps >= episode + 1:
                break
    env.close()
    if kernel is None:
        return steps * num_envs / busy, float("nan"), float("nan"), float("nan")
    total = steps * num_envs
    return (
        total / busy,
        (kernel.n_flagged - start[0]) / total,
        (kernel.n_batched - start[1]) / total,
        (kernel.n_slow - start[2]) / total,
    )


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="timing per measurement [s]")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--out", type=Path, default=Path("results"))
    add_speed_csv_argument(
        ap, "rows: the single env and the vector env at the sizes of --sizes among 1024 and 4096"
    )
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
    single: dict[str, float] = {}
    vector: dict[int, tuple[float, float, float]] = {}
    lines.append(f"| Pendulum-v1 | {pend:,.0f} | 1.00 |")
    for env_id in ("WedgeClutch-v0", "WedgeClutchUnstable-v0", "WedgeClutchRandom-v0"):
        r = single[env_id] = _single_rate(env_id, args.seconds)
        lines.append(f"| {env_id} | {r:,.0f} | {r / pend:.2f} |")

    lines += ["", "## Vector env (make_vec, vector_entry_point), env-steps/s of step()", ""]
    lines += [
        "| envs | CartPoleVectorEnv | random actions | ratio | no info | ratio "
        "| flagged / located / advance | engaging policy | ratio | flagged / located / advance "
        "| Random-v0 no info | no switches |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n in args.sizes:
        cart = _vector_rate("CartPole-v1", n, args.seconds)[0]
        full = _vector_rate("WedgeClutch-v0", n, args.seconds)[0]
        lean, flag, loc, slow = _vector_rate("WedgeClutch-v0", n, args.seconds, full_info=False)
        eng, eflag, eloc, eslow = _vector_rate(
            "WedgeClutch-v0", n, args.seconds, policy="engaging", full_info=False
        )
        rand = _vector_rate("WedgeClutchRandom-v0", n, args.seconds, full_info=False)[0]
        hold = _vector_rate("WedgeClutch-v0", n, args.seconds, "hold", full_info=False)[0]
        vector[n] = (cart, lean, eng)
        lines.append(
            f"| {n} | {cart:,.0f} | {full:,.0f} | {full / cart:.2f} | {lean:,.0f} | "
            f"{lean / cart:.2f} | {100 * flag:.2f} / {100 * loc:.2f} / {100 * slow:.3f} % | "
            f"{eng:,.0f} | {eng / cart:.2f} | "
            f"{100 * eflag:.2f} / {100 * eloc:.2f} / {100 * eslow:.3f} % | {rand:,.0f} | "
            f"{hold:,.0f} |"
        )
    lines += [
        "",
        "Targets (issue 3): single env >= 1x Pendulum-v1; vector env >= 1x CartPoleVectorEnv at "
        "1024 envs and >= 2e6 env-steps/s at 4096 envs. Random actions are uniform in [-1, 1] (the "
        "wedge chatters between its home stop and free motion: about 1 % of env-steps switch "
        "mode); 'engaging policy' is a noisy force P controller (contact, tracking, separations; "
        "'ratio' always to CartPoleVectorEnv at the same size). 'flagged': env-steps whose kernel "
        "screen saw a possible switch; 'located': those whose switch the batched event locator "
        "(`wedge_env.stepping.locator.EventLocator`, all flagged envs of a step at once) located; "
        "'advance': those left to the exact scalar integrator (`advance`, one env at a time: "
        "several switches in a step, grazes). 'no info': full_info=False (only "
        "info['termination'], what the SB3 adapter uses); the other column builds every key of the "
        "single env's info. 'no switches': zero current from home (the clutch stays on its stop: "
        "the kernel product alone, no event). Only env.step() is timed (not the "
        "policy).",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_env.md").write_text(text)
    if args.speed_csv is not None:
        argv_used = sys.argv[1:] if argv is None else list(argv)
        update_speed_csv(args.speed_csv, speed_rows(pend, single, vector, argv_used))
        print(f"updated {args.speed_csv}", file=sys.stderr)
    return text


def speed_rows(
    pend: float,
    single: dict[str, float],
    vector: dict[int, tuple[float, float, float]],
    argv: list[str],
) -> list[dict[str, str]]:
    """This script's rows of docs/results/speed.csv: ``WedgeClutch-v0``'s single env against
    Pendulum-v1, and per size of :data:`SPEED_SIZES` measured the vector env (``full_info=False``,
    random actions / engaging policy) against CartPoleVectorEnv (1024) or the 2 M target (4096)."""
    out = [
        csv_row(
            "bench_env",
            "single",
            "single env `step()`, `WedgeClutch-v0`",
            f"{single['WedgeClutch-v0'] / 1e3:.0f} k steps/s",
            "`Pendulum-v1`",
            f"{single['WedgeClutch-v0'] / pend:.1f}x",
            argv,
        )
    ]
    for n in SPEED_SIZES:
        if n not in vector:
            continue
        cart, lean, eng = vector[n]
        ref, scale = (f"`CartPoleVectorEnv` {cart / 1e6:.0f} M", cart)
        if n == 4096:
            ref, scale = (f"target {TARGET_4096 / 1e6:.0f} M", TARGET_4096)
        out.append(
            csv_row(
                "bench_env",
                f"vector-{n}",
                f"vector env, {n} envs, random actions / engaging policy",
                f"{lean / 1e6:.1f} M / {eng / 1e6:.1f} M env-steps/s",
                ref,
                f"{lean / scale:.2g}x / {eng / scale:.2g}x",
                argv,
            )
        )
    return out


if __name__ == "__main__":
    main()
