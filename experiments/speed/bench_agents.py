"""Speed of the PPO agents: training throughput, time to the test RMSE, inference per action.

``python -m experiments.speed.bench_agents [--steps 16384] [--backends native sync dummy]
[--out results/bench_agents.md] [--speed-csv docs/results/speed.csv]``

1. Training throughput [env steps/s] of the same PPO settings (the WedgeClutchUnstable-v0 entry
   of ``agents/hyperparams/ppo.yml``) on the native vectorised env vs gymnasium
   ``SyncVectorEnv`` of the single env (both through the SB3 adapter) and SB3 ``DummyVecEnv``;
   one run each, ``--steps`` steps (rollouts and updates included).
2. Wall-clock time to reach the test's RMSE on each shipped policy's training run, read from the
   tracking log stored in its ``policy.json`` (first evaluation with all tracking episodes below
   5 % and no termination).
3. Inference time per action: SB3 ``predict`` (deterministic, one observation, through
   ``VecNormalize.normalize_obs``) vs the numpy :class:`agents.PolicyController` ``act``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from .speed_csv import add_speed_csv_argument, csv_row, update_speed_csv

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

ENV_ID = "WedgeClutchUnstable-v0"


def throughput(backend: str, steps: int, seed: int = 0) -> float:
    """Env steps per second of PPO.learn on ``backend`` (rollouts + updates)."""
    import torch
    from stable_baselines3 import PPO

    from agents.envs import make_base_vec, wrap
    from agents.hyperparams import load_hyperparams, ppo_kwargs

    torch.set_num_threads(1)
    hp = load_hyperparams(ENV_ID)
    kw = ppo_kwargs(hp)
    venv = wrap(
        make_base_vec(ENV_ID, int(hp["n_envs"]), seed, hp["env_kwargs"], backend),
        hp["normalize"],
        int(hp["frame_stack"]),
        kw.get("gamma", 0.99),
        training=True,
    )
    model = PPO(hp["policy"], venv, seed=seed, device="cpu", **kw)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    dt = time.perf_counter() - t0
    venv.close()
    return model.num_timesteps / dt


def time_to_target(meta: dict, target: float = 5.0) -> tuple[float, int] | None:
    """(wall s, steps) of the first tracking evaluation with max rmse_pct < target, no crash."""
    for row in meta.get("tracking_history", []):
        ok = row["self_lock"] == 0 and row["overload"] == 0
        if ok and row["rmse_pct_max"] < target:
            return float(row["wall_s"]), int(row["timesteps"])
    return None


def inference_us(policy_dir: Path, run_dir: Path | None, n: int = 3000) -> dict[str, float]:
    """Median per-call time [us] of the numpy controller and (if the run exists) SB3 predict."""
    import gymnasium as gym

    import wedge_env  # noqa: F401
    from agents import load_policy

    ctrl = load_policy(policy_dir)
    env = gym.make(ctrl.env_id, **ctrl.spec.env_kwargs)
    obs, info = env.reset(seed=0)
    ctrl.reset(0)
    out = {}
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        ctrl.act(obs, info)
        ts[i] = time.perf_counter() - t0
    out["numpy_us"] = float(np.median(ts) * 1e6)
    if run_dir is not None and (run_dir / "run.json").is_file():
        from agents.export import load_run

        model, vn, _ = load_run(run_dir, ctrl.spec.meta.get("checkpoint", "best_rmse"))
        x = np.tile(vn.normalize_obs(obs[None]), (1, ctrl.spec.frame_stack)).astype(np.float32)
        for i in range(n):
            t0 = time.perf_counter()
            model.predict(x, deterministic=True)
            ts[i] = time.perf_counter() - t0
        out["sb3_us"] = float(np.median(ts) * 1e6)
    return out


def main(argv: list[str] | None = None) -> str:
    from agents.envs import native_available
    from agents.policy import POLICY_ROOT, shipped_policies

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=16384, help="PPO steps per throughput run")
    ap.add_argument(
        "--run", nargs="*", default=[], metavar="ENV_ID=RUN_DIR", help="training runs (SB3 timing)"
    )
    ap.add_argument(
        "--backends",
        nargs="*",
        default=None,
        choices=("native", "sync", "dummy"),
        help="vector envs of the throughput runs (default: every available one; none: skip them)",
    )
    ap.add_argument("--out", default="results/bench_agents.md", help="report file (markdown)")
    add_speed_csv_argument(ap)
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error(f"--steps must be >= 1, got {args.steps}")

    lines = ["# PPO agents: speed", ""]
    lines += [
        f"Machine: 2 shared cores, torch threads 1. PPO settings: `{ENV_ID}` entry of ppo.yml.",
        "",
    ]
    lines += [
        "## Training throughput (one run each)",
        "",
        "| vector env | env steps/s |",
        "|---|---|",
    ]
    backends = (["native", "sync"] if native_available() else []) + ["dummy"]
    if args.backends is not None:
        backends = [b for b in args.backends if b in backends]
    names = {
        "native": "native WedgeClutchVectorEnv (SB3 adapter)",
        "sync": "gymnasium SyncVectorEnv (SB3 adapter)",
        "dummy": "SB3 DummyVecEnv",
    }
    for b in backends:
        sps = throughput(b, args.steps)
        lines.append(f"| {names[b]} | {sps:.0f} |")
        print(lines[-1], flush=True)
    lines += ["", "## Time to reach the test RMSE (all tracking episodes < 5 %, no crash)", ""]
    lines += [
        "| policy | wall s | steps | best tracking rmse_pct mean / max | training s | steps |",
        "|---|---|---|---|---|---|",
    ]
    metas = {}
    for env_id in shipped_policies("residual"):
        from wedge_env.files import read_json

        meta = read_json(POLICY_ROOT / "residual" / env_id / "policy.json", "policy metadata file")
        metas[env_id] = meta
        hit = time_to_target(meta)
        cell = f"{hit[0]:.0f} | {hit[1]}" if hit else "not reached | -"
        hist = meta.get("tracking_history") or [{"rmse_pct_mean": np.nan, "rmse_pct_max": np.nan}]
        best = min(hist, key=lambda r: r["rmse_pct_mean"])
        b = f"{best['rmse_pct_mean']:.1f} / {best['rmse_pct_max']:.1f}"
        lines.append(f"| {env_id} | {cell} | {b} | {meta['wall_s']:.0f} | {meta['timesteps']} |")
    lines += ["", "## Inference time per action (median)", ""]
    lines += ["| policy | numpy act [us] | SB3 predict [us] |", "|---|---|---|"]
    timings = []
    for env_id in metas:
        runs = dict(item.split("=", 1) for item in args.run)
        run_dir = Path(runs[env_id]) if env_id in runs else None
        r = inference_us(POLICY_ROOT / "residual" / env_id, run_dir)
        timings.append(r)
        sb3 = f"{r['sb3_us']:.0f}" if "sb3_us" in r else "(no run dir)"
        lines.append(f"| {env_id} | {r['numpy_us']:.1f} | {sb3} |")
    lines += ["", "## Notes", ""]
    lines += [
        "Time to target: first evaluation of the training's tracking log (8-12 held-out seeds, "
        "every 50-100k steps) with every episode below 5 % rmse and no termination; wall time "
        "since the start of learning, evaluations included. numpy act includes the residual "
        "prior and the normalisation.",
        "",
        "Throughput: with the current Unstable entry (32 envs, n_steps 256, batch 2048, 10 epochs, "
        "target_kl 0.03) the PPO update takes most of the time and target_kl's early stop "
        "varies it between runs, so the backends come out close; with 16 envs and batch 1024 "
        "(the earlier entry) the native env gave 10.8k vs 5.7k steps/s for SyncVectorEnv. The "
        "machine was shared with other jobs (load ~2 on 2 cores).",
        "",
    ]
    for env_id, meta in metas.items():
        lines.append(f"- {env_id}: action_mode `{meta.get('action_mode')}`. {meta.get('notes')}")
    text = "\n".join(lines) + "\n"
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    if args.speed_csv is not None and timings:
        argv_used = sys.argv[1:] if argv is None else list(argv)
        update_speed_csv(args.speed_csv, [speed_row(timings, argv_used)])
        print(f"updated {args.speed_csv}", file=sys.stderr)
    return text


def speed_row(timings: list[dict[str, float]], argv: list[str]) -> dict[str, str]:
    """This script's row of docs/results/speed.csv: the numpy forward pass per action (mean of
    the shipped policies' medians) against SB3 ``predict`` where a ``--run`` gave one."""
    numpy_us = float(np.mean([t["numpy_us"] for t in timings]))
    sb3 = [t["sb3_us"] for t in timings if "sb3_us" in t]
    ref, ratio = "SB3 `predict`: needs --run (a training run)", ""
    if sb3:
        ref = f"SB3 `predict`, about {np.mean(sb3):.0f} us"
        ratio = f"{np.mean(sb3) / numpy_us:.0f}x faster"
    return csv_row(
        "bench_agents",
        "forward",
        "PPO policy, numpy forward pass per action",
        f"about {numpy_us:.0f} us",
        ref,
        ratio,
        argv,
    )


if __name__ == "__main__":
    main()
