"""Render speed benchmark: ``rgb_array`` frames per second, as ``RecordVideo`` would ask for them.

Run: ``python -m experiments.speed.bench_render [--steps 1500] [--every 1] [--out DIR]
[--speed-csv CSV]``.
One ``WedgeClutch-v0`` episode under the PI baseline; a frame of the episode so far is drawn
every ``--every`` steps (1 = every step, what ``RecordVideo`` does) by

- ``EpisodeRenderer``: one reused figure, data lines blitted over a cached background;
- ``render_episode``: a new figure per frame (the one-shot form, timed on a few frames);
- ``env.render()``: whatever the env calls (timed on a few frames).

Prints a markdown table (wall and CPU frames/s: the CPU rate is less sensitive to other jobs on
a shared machine) and writes ``results/bench_render.md``. Target: the ``render_fps`` the env
declares in its metadata (30).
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

import wedge_env  # noqa: F401
from wedge_env.baselines import PIController
from wedge_env.modes import MODE_KEYS
from wedge_env.render import EpisodeRenderer, render_episode

from .speed_csv import add_speed_csv_argument, csv_row, update_speed_csv

ENV_ID = "WedgeClutch-v0"


def _episode(steps: int, seed: int = 0) -> tuple[list[dict], object, float]:
    """Per-step history entries (``t``, ``F``, ``ref``, ``I``, ``mode``), params, t_end."""
    env = gym.make(ENV_ID)
    ctrl = PIController()
    ctrl.reset(seed)
    obs, info = env.reset(seed=seed)
    rows = [dict(t=0.0, F=info["F_n"], ref=info["reference"], I=0.0, mode=info["mode"])]
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
        rows.append(
            dict(
                t=info["t"],
                F=info["F_n"],
                ref=info["reference"],
                I=info["current"],
                mode=info["mode"],
            )
        )
        if term or trunc:
            break
    env.close()
    return rows, info["params"], env.unwrapped.episode_seconds


def _rate(frames: int, wall: float, cpu: float) -> tuple[float, float, float]:
    return frames / wall, frames / max(cpu, 1e-9), 1e3 * wall / frames


def _time_frames(draw, rows: list[dict], every: int, limit: int | None = None):
    """Frames drawn at every ``every``-th step of a growing history: (n, wall s, cpu s, frame)."""
    hist: dict[str, list] = {"t": [], "F": [], "ref": [], "I": [], "mode": []}
    n, wall, cpu, frame = 0, 0.0, 0.0, None
    for k, row in enumerate(rows):
        for key in ("t", "F", "ref", "I"):
            hist[key].append(row[key])
        hist["mode"].append(MODE_KEYS.index(row["mode"]))
        if k % every:
            continue
        w0, c0 = time.perf_counter(), time.process_time()
        frame = draw(hist)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        n += 1
        if limit is not None and n >= limit:
            break
    return n, wall, cpu, frame


def _env_render(frames: int, steps_between: int) -> tuple[int, float, float]:
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    wall = cpu = 0.0
    for _ in range(frames):
        for _ in range(steps_between):
            env.step(np.array([0.6], np.float32))
        w0, c0 = time.perf_counter(), time.process_time()
        env.render()
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
    env.close()
    return frames, wall, cpu


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=1500, help="episode steps (1500 = whole)")
    ap.add_argument("--every", type=int, default=1, help="draw a frame every N steps")
    ap.add_argument("--slow-frames", type=int, default=5, help="frames of the slow paths")
    ap.add_argument("--out", type=Path, default=Path("results"))
    add_speed_csv_argument(ap)
    args = ap.parse_args(argv)
    for name in ("steps", "every", "slow_frames"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    rows, params, t_end = _episode(args.steps)
    fps_target = gym.make(ENV_ID).metadata["render_fps"]

    renderer = EpisodeRenderer()
    n, wall, cpu, frame = _time_frames(lambda h: renderer(h, params, t_end), rows, args.every)
    assert frame is not None and frame.shape[2] == 3
    results = [("EpisodeRenderer (reused figure, new segments only)", n, *_rate(n, wall, cpu))]
    ns, ws, cs, _ = _time_frames(
        lambda h: render_episode(h, params, t_end),
        rows,
        max(len(rows) // args.slow_frames, 1),
        limit=args.slow_frames,
    )
    results.append(("render_episode (new figure per frame)", ns, *_rate(ns, ws, cs)))
    ne, we, ce = _env_render(args.slow_frames, max(args.steps // args.slow_frames, 1))
    results.append(("env.render() as env.py calls it", ne, *_rate(ne, we, ce)))

    lines = [
        f"# Render speed ({ENV_ID}, {len(rows) - 1} steps, a frame every {args.every} step(s))",
        "",
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"frame {frame.shape[1]}x{frame.shape[0]} px; background redraws of the reused "
        f"figure: {renderer.full_draws}; target {fps_target} frames/s (metadata render_fps).",
        "",
        "| renderer | frames | frames/s (wall) | frames/s (CPU) | ms per frame (wall) |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, frames, fps, cpu_fps, ms in results:
        lines.append(f"| {name} | {frames} | {fps:.1f} | {cpu_fps:.1f} | {ms:.1f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_render.md").write_text(text)
    if args.speed_csv is not None:
        argv_used = sys.argv[1:] if argv is None else list(argv)
        new = speed_row(results, len(rows) - 1, args.every, fps_target, argv_used)
        update_speed_csv(args.speed_csv, [new])
        print(f"updated {args.speed_csv}", file=sys.stderr)
    return text


def speed_row(
    results: list[tuple], steps: int, every: int, fps_target: float, argv: list[str]
) -> dict[str, str]:
    """This script's row of docs/results/speed.csv: ``EpisodeRenderer`` (``results[0]``)
    against a new figure per frame (``results[1]``), in frames per CPU second."""
    (_, _, fps, cpu_fps, _), (_, _, _, slow_cpu, _) = results[0], results[1]
    drawn = "at every step" if every == 1 else f"every {every} steps"
    return csv_row(
        "bench_render",
        "frame",
        f"`render()` frame, one {steps}-step episode drawn {drawn} "
        "(`EpisodeRenderer`, figure reused)",
        f"{cpu_fps:.0f} frames per CPU s, {fps:.0f} frames/s wall",
        f"a new figure per frame: {slow_cpu:.1f} frames per CPU s",
        f"about {cpu_fps / slow_cpu:.0f}x (target >= {fps_target:g} fps)",
        argv,
    )


if __name__ == "__main__":
    main()
