"""Train SB3 PPO from scratch on the learnable task design (:mod:`agents.learnable`).

``python -m agents.learnable_train --env WedgeClutch-v0 --minutes 10 --out runs/l_wc0``

Every ``--eval-every`` decisions the deterministic policy is scored (TASK.md ``rmse_pct`` from
the 1 ms force) on validation seeds (the tracking block, 2 000 000 + i); the best by validation
mean rmse is kept (``best.zip`` + ``best_vecnormalize.pkl``); at the end the best one is scored
on the 20 held-out seeds 3 000 000 + i. ``log.csv``: env-steps (1 ms plant steps), wall time,
validation mean / max rmse and terminations.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

VAL_SEED = 2_000_000
TEST_SEED = 3_000_000

PPO_DEFAULTS: dict[str, Any] = {
    "n_steps": 128,
    "batch_size": 1024,
    "n_epochs": 10,
    "gamma": 0.98,
    "gae_lambda": 0.95,
    "learning_rate": 3e-4,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "use_sde": False,
}


def evaluate(
    model,
    obs_rms,
    env_id: str,
    seeds_from: int,
    n: int,
    env_kwargs: dict,
    design: dict,
    clip_obs: float = 10.0,
) -> dict[str, Any]:
    """Deterministic episodes on seeds ``seeds_from .. +n-1``: rmse mean / max, terminations."""
    from .learnable import LearnableVecEnv

    venv = LearnableVecEnv(env_id, n, env_kwargs=env_kwargs, record=True, **design)
    venv.seed(seeds_from)
    obs = venv.reset()
    for _ in range(venv.n_decisions):
        z = np.clip((obs - obs_rms.mean) / np.sqrt(obs_rms.var + 1e-8), -clip_obs, clip_obs)
        act, _ = model.predict(z.astype(np.float32), deterministic=True)
        venv.step_async(act)
        obs, _, _, _ = venv.step_wait()
    m = venv.metrics()
    rmse = np.array([x.rmse_pct for x in m])
    return {
        "rmse_mean": float(rmse.mean()),
        "rmse_max": float(rmse.max()),
        "terminations": int(sum(bool(x.termination) for x in m)),
        "rmse": rmse.round(3).tolist(),
    }


def _command(cfg: dict[str, Any]) -> str:
    """The training command of a run (its argv, else rebuilt from the parsed arguments)."""
    argv = cfg.get("argv")
    if argv is None:
        argv = []
        for key, val in cfg["args"].items():
            if key in ("ppo",):
                argv += ["--ppo", *val] if val else []
            elif val is not None:
                argv += [f"--{key.replace('_', '-')}", str(val)]
    return "python -m agents.learnable_train " + " ".join(argv)


def export_run(run: str | Path, out: str | Path) -> Path:
    """Export a run's best-by-validation policy (numpy files) with its command, seed, steps,
    wall time, the first evaluation at or below 5 % held-out mean, and its held-out numbers."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from .learnable import LearnableVecEnv, export_policy
    from .learnable_plot import first_below, read_log

    run = Path(run)
    cfg = json.loads((run / "config.json").read_text())
    summary = json.loads((run / "summary.json").read_text())
    a = cfg["args"]
    model = PPO.load(run / "best.zip", device="cpu")
    stats = VecNormalize.load(
        str(run / "best_vecnormalize.pkl"), LearnableVecEnv(a["env"], 1, repeat=a["repeat"])
    )
    log = read_log(run / "log.csv")
    reach = first_below(log, 5.0)
    best = summary["best"]
    meta = {
        "env_id": a["env"],
        "label": "PPO from scratch (learnable design: no prior, no plant parameters)",
        "command": _command(cfg),
        "seed": a["seed"],
        "design": {**cfg["design"], "w_fill": a["w_fill"], "p_contact": a["p_contact"]}
        | {"fill_force": a.get("fill_force", 0.0), "w_pre": a.get("w_pre", 1.0)},
        "env_kwargs": cfg["env_kwargs"],
        "ppo": cfg["ppo"],
        "best_at_decisions": best["at"],
        "best_at_env_steps": best["at"] * a["repeat"],
        "best_at_wall_s": round(best["wall"], 1),
        "total_env_steps": summary["total_env_steps"],
        "wall_s": summary["wall_s"],
        "first_heldout_mean_le_5pct": None
        if reach is None
        else {"env_steps": reach[0], "wall_s": reach[1]},
        "validation": {k: best[k] for k in ("rmse_mean", "rmse_max", "terminations")},
        "heldout_seeds": [TEST_SEED, TEST_SEED + 19],
        "heldout": summary["test"],
    }
    return export_policy(model, stats.obs_rms, out, meta)


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["export"]:
        if len(argv) != 3:
            raise SystemExit("usage: python -m agents.learnable_train export RUN_DIR OUT_DIR")
        print(export_run(argv[1], argv[2]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--env", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--timesteps", type=int, default=10**9, help="decisions x envs")
    ap.add_argument("--n-envs", type=int, default=32)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--p-contact", type=float, default=0.0)
    ap.add_argument("--cost-clip", type=float, default=2.0)
    ap.add_argument("--w-rate", type=float, default=0.01)
    ap.add_argument("--w-fill", type=float, default=0.0)
    ap.add_argument("--fill-force", type=float, default=0.0)
    ap.add_argument("--w-pre", type=float, default=1.0)
    ap.add_argument("--sensor-noise", type=float, default=20.0)
    ap.add_argument("--eval-every", type=int, default=100_000, help="decisions x envs")
    ap.add_argument("--n-val", type=int, default=10)
    ap.add_argument("--net", default="64,64")
    ap.add_argument("--log-std-init", type=float, default=-1.0)
    ap.add_argument("--init-from", default=None, help="a run dir: warm start from its best")
    ap.add_argument("--ppo", nargs="*", default=[], help="key=value PPO overrides")
    ap.add_argument("--export", default=None, help="export the best policy to this directory")
    args = ap.parse_args(argv)

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from .learnable import LearnableVecEnv

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ppo_kw = dict(PPO_DEFAULTS)
    for item in args.ppo:
        key, _, val = item.partition("=")
        if key not in ppo_kw and key not in ("sde_sample_freq", "target_kl"):
            raise ValueError(f"unknown PPO override {key!r}")
        ppo_kw[key] = (
            val == "True"
            if val in ("True", "False")
            else (float(val) if "." in val or "e" in val else int(val))
        )
    env_kwargs = {"sensor_noise": args.sensor_noise}
    design = {"repeat": args.repeat, "cost_clip": args.cost_clip, "w_rate": args.w_rate}
    train_env = LearnableVecEnv(
        args.env,
        args.n_envs,
        env_kwargs=env_kwargs,
        p_contact=args.p_contact,
        w_fill=args.w_fill,
        fill_force=args.fill_force,
        w_pre=args.w_pre,
        gamma=ppo_kw["gamma"],
        **design,
    )
    train_env.seed(args.seed)
    venv = VecNormalize(
        train_env,
        norm_obs=True,
        norm_reward=True,
        clip_obs=10.0,
        clip_reward=1000.0,
        gamma=ppo_kw["gamma"],
    )
    net = [int(x) for x in args.net.split(",")]
    policy_kwargs = {
        "net_arch": {"pi": net, "vf": [max(net[0], 128)] * 2},
        "activation_fn": torch.nn.Tanh,
        "log_std_init": args.log_std_init,
    }
    if args.init_from:
        src = Path(args.init_from)
        model = PPO.load(src / "best.zip", env=None, device="cpu")
        old = VecNormalize.load(str(src / "best_vecnormalize.pkl"), train_env)
        venv.obs_rms = old.obs_rms
        venv.ret_rms = old.ret_rms
        model.set_env(venv)
        for k, v in ppo_kw.items():
            if k in ("learning_rate",):
                model.learning_rate = v
                model._setup_lr_schedule()
    else:
        model = PPO(
            "MlpPolicy",
            venv,
            seed=args.seed,
            device="cpu",
            verbose=0,
            policy_kwargs=policy_kwargs,
            **ppo_kw,
        )
    meta = {"args": vars(args), "ppo": ppo_kw, "design": design, "env_kwargs": env_kwargs}
    meta["argv"] = list(argv if argv is not None else sys.argv[1:])
    (out / "config.json").write_text(json.dumps(meta, indent=1, default=str))

    t0 = time.time()
    log_f = open(out / "log.csv", "w", newline="")
    log = csv.writer(log_f)
    log.writerow(
        ["decisions", "env_steps", "wall_s", "val_mean", "val_max", "val_term"]
        + ["test_mean", "test_max", "test_term"]
    )
    best = {"val_mean": float("inf")}
    deadline = t0 + 60.0 * args.minutes

    class Cb(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next_eval = 0

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += args.eval_every
                r = evaluate(
                    self.model, venv.obs_rms, args.env, VAL_SEED, args.n_val, env_kwargs, design
                )
                wall = time.time() - t0
                # held-out numbers for the learning curve only (never used to choose)
                h = evaluate(self.model, venv.obs_rms, args.env, TEST_SEED, 20, env_kwargs, design)
                steps = self.num_timesteps * args.repeat
                log.writerow(
                    [self.num_timesteps, steps, round(wall, 1), round(r["rmse_mean"], 3)]
                    + [round(r["rmse_max"], 3), r["terminations"], round(h["rmse_mean"], 3)]
                    + [round(h["rmse_max"], 3), h["terminations"]]
                )
                log_f.flush()
                print(
                    f"{self.num_timesteps:>9d} dec {steps:>10d} steps {wall:7.1f}s "
                    f"val {r['rmse_mean']:6.2f} / {r['rmse_max']:6.2f} % term {r['terminations']} "
                    f"test {h['rmse_mean']:6.2f} / {h['rmse_max']:6.2f} % {h['terminations']}",
                    flush=True,
                )
                score = r["rmse_mean"] + 100.0 * r["terminations"]
                if score < best["val_mean"]:
                    best.update(val_mean=score, at=self.num_timesteps, wall=wall, **r)
                    self.model.save(out / "best.zip")
                    venv.save(str(out / "best_vecnormalize.pkl"))
            return time.time() < deadline

    model.learn(total_timesteps=args.timesteps, callback=Cb(), reset_num_timesteps=True)
    wall = time.time() - t0
    model.save(out / "last.zip")
    venv.save(str(out / "last_vecnormalize.pkl"))
    log_f.close()
    best_model = PPO.load(out / "best.zip", device="cpu")
    stats = VecNormalize.load(str(out / "best_vecnormalize.pkl"), train_env)
    test = evaluate(best_model, stats.obs_rms, args.env, TEST_SEED, 20, env_kwargs, design)
    summary = {
        "total_decisions": int(model.num_timesteps),
        "total_env_steps": int(model.num_timesteps * args.repeat),
        "wall_s": round(wall, 1),
        "best": {k: v for k, v in best.items() if k != "rmse"},
        "test": test,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    if args.export:
        export_run(out, args.export)
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
