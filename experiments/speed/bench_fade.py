"""CPU per plant step of the varying-friction plant (issue 24), before and after its fast path,
and CPU / wall per decision of its vector env.

Run: ``python -m experiments.speed.bench_fade [--episodes N] [--steps S] [--sizes 1 32 256]
[--decisions D] [--out DIR] [--speed-csv docs/results/speed.csv]``.
Prints two markdown tables and writes ``results/bench_fade.md``. The first: the single env
(``gymnasium.make``) of ``WedgeClutchFade-v0`` and ``WedgeClutchFadeRandom-v0`` on the fast path
(:class:`wedge_env.drive.HeldDiscretisation`) and on the rebuild of every mode per step
(``DriveKernel(fast=False)``, the stepping before it), beside ``WedgeClutch-v0`` (constant
friction), all in one run and one process. Every row steps the same episodes (seeds 0..N-1) with
the noisy force P controller of :mod:`experiments.speed.bench_env` (contact, slip, lock-up) and
times only ``env.step()`` in process CPU time (``time.process_time``: the machine's load does
not count); one env step is one 1 ms plant step on these ids. The second: the native vector env
(``make_vec(..., vectorization_mode="vector_entry_point")``, full info) of every fade id and of
``WedgeClutch-v1`` at ``--sizes`` envs over ``--decisions`` env steps from ``reset(seed=0)``
(default: ``--steps`` plant steps, one episode by default; envs that end earlier are autoreset)
with the same policy: CPU (process time) and wall time of ``step()`` per env and decision (a
decision is ``decision_steps`` plant steps: 10 on the -v1 ids, 1 on the -v0 ids).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import wedge_env  # noqa: F401  (registers the ids)

from .bench_env import _engaging_policy
from .speed_csv import add_speed_csv_argument, csv_row, update_speed_csv

#: (id, fast path): the rows of the table, the reference first
ROWS = (
    ("WedgeClutch-v0", None),
    ("WedgeClutchFade-v0", False),
    ("WedgeClutchFade-v0", True),
    ("WedgeClutchFadeRandom-v0", False),
    ("WedgeClutchFadeRandom-v0", True),
)
#: the vector env's rows (ids), the constant-friction reference first
VECTOR_IDS = (
    "WedgeClutch-v1",
    "WedgeClutchFade-v1",
    "WedgeClutchFadeRandom-v1",
    "WedgeClutchFade-v0",
    "WedgeClutchFadeRandom-v0",
)
SIZES = (1, 32, 256)


def cpu_per_step(env_id: str, fast: bool | None, episodes: int, steps: int) -> tuple[float, int]:
    """(CPU seconds per plant step, plant steps) of ``episodes`` episodes of at most ``steps``."""
    env = gym.make(env_id)
    busy, n = 0.0, 0
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        if fast is not None:
            env.unwrapped._engine.fast = fast
        rng = np.random.default_rng(seed)
        for _ in range(steps):
            a = _engaging_policy(obs[None], rng)[0]
            t0 = time.process_time()
            obs, _, term, trunc, _ = env.step(a)
            busy += time.process_time() - t0
            n += 1
            if term or trunc:
                break
    env.close()
    return busy / n, n


def vector_per_decision(env_id: str, n: int, decisions: int) -> tuple[float, float]:
    """(CPU seconds, wall seconds) of ``step()`` per env and decision of ``make_vec(env_id, n)``
    over ``decisions`` env steps from ``reset(seed=0)``."""
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    cpu = wall = 0.0
    for _ in range(decisions):
        a = _engaging_policy(obs, rng)
        c0, w0 = time.process_time(), time.perf_counter()
        obs, *_ = env.step(a)
        cpu += time.process_time() - c0
        wall += time.perf_counter() - w0
    env.close()
    return cpu / (n * decisions), wall / (n * decisions)


def vector_table(sizes, decisions: int | None, steps: int) -> list[str]:
    """The markdown lines of the vector env's table (``decisions`` None: ``steps`` plant
    steps' worth)."""
    span = f"{steps} plant steps" if decisions is None else f"{decisions} decisions"
    lines = [
        f"## Vector env, {span} from reset, CPU / wall of `step()` per env and decision",
        "",
        "| env | decision_steps | decisions | " + " | ".join(f"N = {n}" for n in sizes) + " |",
        "|---|---:|---:|" + "---:|" * len(sizes),
    ]
    for env_id in VECTOR_IDS:
        d = gym.spec(env_id).kwargs.get("decision_steps", 1)
        count = decisions if decisions is not None else -(-steps // d)
        cells = []
        for n in sizes:
            cpu, wall = vector_per_decision(env_id, n, count)
            cells.append(f"{cpu * 1e6:,.1f} / {wall * 1e6:,.1f} us")
        lines.append(f"| {env_id} | {d} | {count} | " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=2, help="episodes per row (seeds 0..N-1)")
    ap.add_argument("--steps", type=int, default=1500, help="most plant steps per episode")
    ap.add_argument("--sizes", type=int, nargs="*", default=list(SIZES), help="vector env sizes")
    ap.add_argument(
        "--decisions", type=int, default=None, help="vector env steps (default: --steps' worth)"
    )
    ap.add_argument("--out", type=Path, default=Path("results"))
    add_speed_csv_argument(ap, "row (the fade plant's single env)")
    args = ap.parse_args(argv)
    if (
        args.episodes < 1
        or args.steps < 1
        or (args.decisions is not None and args.decisions < 1)
        or min(args.sizes, default=1) < 1
    ):
        ap.error("--episodes, --steps, --decisions and --sizes must be positive")
    res = {row: cpu_per_step(*row, args.episodes, args.steps) for row in ROWS}
    ref = res[ROWS[0]][0]
    lines = ["# CPU per plant step, varying-friction plant (one run, one process)", ""]
    lines += [
        f"{args.episodes} episode(s) of at most {args.steps} steps per row, engaging policy, "
        "`env.step()` in process CPU time.",
        "",
        "| env | stepping | plant steps | CPU per plant step | ratio to WedgeClutch-v0 |",
        "|---|---|---:|---:|---:|",
    ]
    for (env_id, fast), (sec, n) in res.items():
        how = "engine" if fast is None else ("fast path" if fast else "rebuild every mode")
        lines.append(f"| {env_id} | {how} | {n} | {sec * 1e6:,.0f} us | {sec / ref:.1f} |")
    if args.sizes:
        lines += ["", *vector_table(args.sizes, args.decisions, args.steps)]
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_fade.md").write_text(text)
    if args.speed_csv is not None:
        before, after = res[ROWS[1]][0], res[ROWS[2]][0]
        argv_used = sys.argv[1:] if argv is None else list(argv)
        row = csv_row(
            "bench_fade",
            "single",
            "single env plant step, `WedgeClutchFade-v0` (varying friction), CPU",
            f"{after * 1e6:.0f} us",
            f"rebuild of every mode per step, {before * 1e6:,.0f} us",
            f"{before / after:.0f}x faster",
            argv_used,
            note=f"`WedgeClutch-v0` {ref * 1e6:.0f} us in the same run",
        )
        update_speed_csv(args.speed_csv, [row])
        print(f"updated {args.speed_csv}", file=sys.stderr)
    return text


if __name__ == "__main__":
    main()
