"""Train PPO on a wedge-clutch scenario.

``python -m agents.train --env WedgeClutchUnstable-v0 --timesteps 1000000 --seed 0 --out runs/u``

Writes into ``--out``: ``final_model.zip`` + ``final_vecnormalize.pkl``; ``best/`` (EvalCallback's
best mean reward: ``best_model.zip`` + ``vecnormalize.pkl``); ``best_rmse/`` (lowest tracking
rmse_pct without terminations: ``model.zip`` + ``vecnormalize.pkl``); ``eval_log.csv`` (rmse_pct
over timesteps and wall time); ``run.json`` (hyperparameters, command, seeds, wall time).
``--variant plain`` reads the yml entry ``<env>-plain`` (plain PPO, no physics prior).
``--export DIR`` then writes the numpy policy (:mod:`agents.export`) of ``best_rmse`` there.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .hyperparams import load_hyperparams, parse_overrides

#: rollout steps between evaluations (per env: divided by n_envs)
DEFAULT_EVAL_FREQ = 100_000


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="agents.train", description=__doc__.split("\n")[0])
    ap.add_argument("--env", required=True, help="registered env id, e.g. WedgeClutch-v0")
    ap.add_argument("--timesteps", type=int, default=None, help="default: n_timesteps of the yml")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--hyperparams-file", default=None, help="default: agents/hyperparams/ppo.yml")
    ap.add_argument(
        "--variant",
        default=None,
        help="use the yml entry '<env>-<variant>' instead of '<env>' (e.g. 'plain': plain PPO, "
        "no physics prior)",
    )
    ap.add_argument("--backend", default="auto", choices=("auto", "native", "dummy", "sync"))
    ap.add_argument("--eval-freq", type=int, default=DEFAULT_EVAL_FREQ, help="env steps")
    ap.add_argument("--eval-episodes", type=int, default=4, help="EvalCallback episodes")
    ap.add_argument("--track-episodes", type=int, default=8, help="rmse tracking episodes")
    ap.add_argument("--tensorboard", default=None, help="TensorBoard log dir (if installed)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--export", default=None, help="export the best_rmse policy to this dir")
    ap.add_argument(
        "--init-from",
        default=None,
        metavar="RUN_DIR[:which]",
        help="warm start: actor-critic weights and VecNormalize statistics of a run of your own "
        "(which: best_rmse|best|final; same architecture and frame stack); log_std is reset to "
        "log_std_init",
    )
    ap.add_argument("--verbose", type=int, default=0)
    return ap


def hyperparams_key(env_id: str, variant: str | None = None) -> str:
    """The ``ppo.yml`` entry of a training: ``env_id``, or ``<env_id>-<variant>``."""
    return f"{env_id}-{variant}" if variant else env_id


@dataclass
class TrainingRun:
    """What a training produced: the final model, its VecNormalize, the run record."""

    model: Any
    vecnormalize: Any
    record: dict[str, Any]
    out: Path


def train(args: argparse.Namespace) -> TrainingRun:
    """Run one training as configured by the parsed command line (:func:`build_parser`)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback

    from .callbacks import VECNORM_NAME, SaveVecNormalizeCallback, TrackingEvalCallback
    from .envs import MAX_TRAIN_SEED, SEED_BLOCKS, find_vec_normalize, make_base_vec, wrap
    from .hyperparams import ppo_kwargs

    torch.set_num_threads(1)
    if not 0 <= args.seed < MAX_TRAIN_SEED:
        raise ValueError(f"--seed must be in [0, {MAX_TRAIN_SEED}), got {args.seed}")
    hp_key = hyperparams_key(args.env, args.variant)
    hp = load_hyperparams(hp_key, parse_overrides(args.hyperparams), args.hyperparams_file)
    n_envs = int(hp["n_envs"])
    timesteps = int(args.timesteps if args.timesteps is not None else float(hp["n_timesteps"]))
    frame_stack = int(hp["frame_stack"])
    env_kwargs = dict(hp["env_kwargs"])
    kw = ppo_kwargs(hp)
    gamma = float(kw.get("gamma", 0.99))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    prior = None
    if hp["residual"]:
        from .prior import PriorSpec

        prior = PriorSpec.for_env(args.env, env_kwargs, hp["prior"])

    venv = wrap(
        make_base_vec(args.env, n_envs, args.seed, env_kwargs, args.backend, prior),
        hp["normalize"],
        frame_stack,
        gamma,
        training=True,
    )
    eval_seed = SEED_BLOCKS["eval_callback"] + 1000 * args.seed
    eval_env = wrap(
        make_base_vec(args.env, args.eval_episodes, eval_seed, env_kwargs, args.backend, prior),
        hp["normalize"],
        frame_stack,
        gamma,
        training=False,
    )
    tb = None
    if args.tensorboard:
        if importlib.util.find_spec("tensorboard") is None:
            print("tensorboard not installed: --tensorboard ignored", file=sys.stderr)
        else:
            tb = args.tensorboard
    model = PPO(
        hp["policy"],
        venv,
        seed=args.seed,
        verbose=args.verbose,
        tensorboard_log=tb,
        device="cpu",
        **kw,
    )
    if args.init_from:
        _warm_start(model, venv, args.init_from, kw.get("policy_kwargs", {}))
    t0 = time.perf_counter()
    track_seeds = [
        SEED_BLOCKS["tracking"] + 1000 * args.seed + i for i in range(args.track_episodes)
    ]
    tracking = TrackingEvalCallback(
        args.env,
        track_seeds,
        frame_stack,
        out / "eval_log.csv",
        out / "best_rmse",
        env_kwargs,
        t_start=t0,
        prior=prior,
    )
    (out / "eval_log.csv").unlink(missing_ok=True)
    eval_cb = EvalCallback(
        eval_env,
        n_eval_episodes=args.eval_episodes,
        eval_freq=max(args.eval_freq // n_envs, 1),
        best_model_save_path=str(out / "best"),
        log_path=str(out / "best"),
        deterministic=True,
        callback_on_new_best=SaveVecNormalizeCallback(out / "best"),
        callback_after_eval=tracking,
        verbose=0,
    )
    model.learn(
        total_timesteps=timesteps,
        callback=CallbackList([eval_cb]),
        progress_bar=not args.no_progress,
    )
    wall = time.perf_counter() - t0
    model.save(str(out / "final_model.zip"))
    find_vec_normalize(venv).save(str(out / f"final_{VECNORM_NAME}"))
    record = {
        "env_id": args.env,
        "command": "python -m agents.train " + shlex.join(args.argv),
        "seed": args.seed,
        "hyperparams_key": hp_key,
        "variant": args.variant,
        "init_from": args.init_from,
        "train_seeds": [args.seed, args.seed + n_envs - 1],
        "eval_callback_seeds": [eval_seed, eval_seed + args.eval_episodes - 1],
        "tracking_seeds": [track_seeds[0], track_seeds[-1]],
        "timesteps": int(model.num_timesteps),
        "wall_s": wall,
        "steps_per_s": model.num_timesteps / wall,
        "backend": args.backend,
        "vec_env": type(venv.unwrapped).__name__,
        "hyperparams": hp,
        "frame_stack": frame_stack,
        "env_kwargs": env_kwargs,
        "prior": None if prior is None else prior.as_dict(),
        "tracking_history": tracking.history,
        "best_tracking_score": tracking.best,
    }
    (out / "run.json").write_text(json.dumps(record, indent=2, default=str))
    venv.close()
    eval_env.close()
    if args.export:
        from .export import export_run

        export_run(out, args.export, which="best_rmse")
    return TrainingRun(model, find_vec_normalize(venv), record, out)


def _warm_start(model, venv, spec: str, policy_kwargs: dict[str, Any]) -> None:
    """Load weights and normalisation statistics of another run into ``model`` / ``venv``."""
    import torch

    from .envs import find_vec_normalize
    from .export import load_run

    run_dir, _, which = spec.partition(":")
    old, old_vn, _ = load_run(run_dir, which or "best_rmse")
    new_sd = model.policy.state_dict()
    sd = {}
    for key, w in old.policy.state_dict().items():
        target = new_sd[key]
        if w.shape != target.shape:
            # a longer observation history: the old first layer reads the newest frame,
            # the older frames start with zero weights (the same function at the start)
            if w.ndim != 2 or w.shape[0] != target.shape[0] or target.shape[1] % w.shape[1]:
                raise ValueError(f"--init-from {spec}: {key} shape {tuple(w.shape)} differs")
            pad = torch.zeros_like(target)
            pad[:, -w.shape[1] :] = w
            w = pad
        sd[key] = w
    model.policy.load_state_dict(sd)
    if hasattr(model.policy, "log_std") and "log_std_init" in policy_kwargs:
        with torch.no_grad():
            model.policy.log_std.fill_(float(policy_kwargs["log_std_init"]))
    vn = find_vec_normalize(venv)
    if old_vn.obs_rms.mean.shape != vn.obs_rms.mean.shape:
        raise ValueError(f"--init-from {spec}: observation shape differs")
    vn.obs_rms = old_vn.obs_rms.copy()
    vn.ret_rms = old_vn.ret_rms.copy()


def run(argv: Sequence[str]) -> TrainingRun:
    """Parse ``argv`` (the command line without the program name) and train."""
    argv = list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    return train(args)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    result = run(sys.argv[1:] if argv is None else argv)
    rec = result.record
    print(
        f"trained {rec['env_id']} seed {rec['seed']}: {rec['timesteps']} steps in "
        f"{rec['wall_s']:.0f} s ({rec['steps_per_s']:.0f} steps/s) -> {result.out}"
    )
    return rec


if __name__ == "__main__":
    main()
