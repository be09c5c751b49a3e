"""Training throughput of every algorithm on the native vector env, side by side in one run.

``python -m experiments.speed.bench_rl [--env WedgeClutch-v1] [--algos ppo ppo-batched ...]
[--seconds 60] [--out docs/results/rl/throughput.csv]``

Each algorithm trains with its shipped yml entry through the same pipeline as ``wedge-env
train`` (native ``WedgeClutchVectorEnv`` through the SB3 adapter, ``VecNormalize``, torch 1
thread) for about ``--seconds`` of wall time, with no evaluation in between; the table gives env
steps (decisions) and plant steps (1 ms) per second, rollouts and updates included. The
algorithms run one after the other on the same machine, so their ratios are comparable; the
absolute numbers depend on the load (printed).

``ppo-batched`` is PPO with the yml entry and :data:`BATCHED` on top (more envs per rollout,
larger minibatches: the same 10 epochs over each rollout, 4x fewer gradient steps per decision):
other hyperparameters, so other results than the shipped policies' entry (the ``ppo`` row, the
"before"). The ``settings`` column names the overrides. More decisions per second is not more
learning per second: in 35-55 s runs on WedgeClutch-v1 (issue 22) the batched settings reached a
validation mean of 36 % where the yml entry reached 5-7 % in the same wall time; after batching
the PPO update (compute-bound MLP gradients), not the env, takes most of the time.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ALGOS = ("ppo", "sac", "tqc", "recurrentppo")
#: PPO throughput settings (``--hyperparams`` on top of the yml entry; profile: with the yml's
#: 32 envs the env's per-plant-step Python work and the 512-sample gradient steps dominate)
BATCHED = {"n_envs": 512, "n_steps": 16, "batch_size": 2048}
#: bench rows: name -> (algorithm, hyperparameter overrides)
ROWS = {
    "ppo": ("ppo", {}),
    "ppo-batched": ("ppo", BATCHED),
    **{a: (a, {}) for a in ALGOS[1:]},
}
FIELDS = (
    "algo",
    "settings",
    "env_id",
    "n_envs",
    "env_steps",
    "wall_s",
    "env_steps_per_s",
    "plant_steps_per_s",
    "load_avg",
)


def measure(env_id: str, row: str, seconds: float) -> dict[str, object]:
    """One short training of bench row ``row`` (:data:`ROWS`): a probe run sizes the timed one
    to ``seconds``."""
    from agents.train import train

    algo, overrides = ROWS[row]
    with tempfile.TemporaryDirectory() as tmp:
        common = dict(env=env_id, algo=algo, no_progress=True, eval_freq=10**9, curve_episodes=0)
        if overrides:
            common["hyperparams"] = overrides
        probe = train(out=f"{tmp}/probe", timesteps=max(2048, 2 * _rollout(overrides)), **common)
        probe = probe.record
        rate = probe["timesteps"] / probe["wall_s"]
        steps = max(int(rate * seconds), 4096)
        rec = train(out=f"{tmp}/run", timesteps=steps, **common).record
    return {
        "algo": row,
        "settings": " ".join(f"{k}={v}" for k, v in overrides.items()) or "yml",
        "env_id": env_id,
        "n_envs": int(rec["hyperparams"]["n_envs"]),
        "env_steps": int(rec["timesteps"]),
        "wall_s": round(rec["wall_s"], 1),
        "env_steps_per_s": round(rec["steps_per_s"]),
        "plant_steps_per_s": round(rec["plant_steps_per_s"]),
        "load_avg": round(os.getloadavg()[0], 1),
    }


def _rollout(overrides: dict[str, int]) -> int:
    """Decisions of one PPO rollout with ``overrides`` (0 without)."""
    return int(overrides.get("n_envs", 0)) * int(overrides.get("n_steps", 0))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.speed.bench_rl", description=__doc__)
    ap.add_argument("--env", default="WedgeClutch-v1")
    ap.add_argument("--algos", nargs="+", default=list(ROWS), choices=tuple(ROWS))
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "rl" / "throughput.csv"))
    args = ap.parse_args(argv)
    if args.seconds <= 0:
        ap.error(f"--seconds must be > 0, got {args.seconds}")
    rows = []
    for row in args.algos:
        t0 = time.perf_counter()
        rows.append(measure(args.env, row, args.seconds))
        print(rows[-1], f"({time.perf_counter() - t0:.0f} s)", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
