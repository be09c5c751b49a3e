"""Export a trained SB3 PPO model + its VecNormalize statistics to a numpy policy directory.

``python -m agents.export RUN_DIR --out agents/policies/WedgeClutch-v0 [--which best_rmse]``

Reads a checkpoint of a complete PPO training run (:mod:`agents.train` output) from its safe
files (:mod:`agents.checkpoint`: ``policy.pt`` read with ``torch.load(weights_only=True)``,
``vecnormalize.json``); SB3's pickle files (``model.zip``, ``vecnormalize.pkl``, which can run
code when read) only with ``--trust-pickle``. The exported ``policy.json`` + ``policy.npz`` are
written atomically and are safe to load anywhere (:mod:`agents.policy`). Bad arguments exit 2
with one line naming the problem.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wedge_env.atomic import atomic_path, write_text

from .checkpoint import CHECKPOINTS, is_complete, load_run
from .policy import FORMAT_VERSION, JSON_NAME, NPZ_NAME, load_policy

__all__ = ["CHECKPOINTS", "export_policy", "export_run", "load_run"]
#: evaluation episodes stored with a shipped policy
N_TEST_EPISODES = 20
_ACT_NAMES = {"Tanh": "tanh", "ReLU": "relu", "ELU": "elu", "LeakyReLU": "leaky_relu"}


def actor_arrays(model) -> tuple[list[np.ndarray], list[np.ndarray], str]:
    """Weights, biases (action head last) and activation of an SB3 MlpPolicy actor."""
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from torch import nn

    policy = model.policy
    if not isinstance(policy.pi_features_extractor, FlattenExtractor):
        raise ValueError("only MlpPolicy with the flatten features extractor can be exported")
    if getattr(policy, "squash_output", False):
        raise ValueError("squashed (tanh) outputs are not supported by the numpy policy")
    ws, bs, acts = [], [], set()
    for m in policy.mlp_extractor.policy_net:
        if isinstance(m, nn.Linear):
            ws.append(m.weight.detach().cpu().numpy().astype(np.float32))
            bs.append(m.bias.detach().cpu().numpy().astype(np.float32))
        elif type(m).__name__ in _ACT_NAMES:
            acts.add(_ACT_NAMES[type(m).__name__])
        else:
            raise ValueError(f"unsupported layer {m!r} in the actor")
    head = policy.action_net
    ws.append(head.weight.detach().cpu().numpy().astype(np.float32))
    bs.append(head.bias.detach().cpu().numpy().astype(np.float32))
    if len(acts) > 1:
        raise ValueError(f"mixed activations {acts} are not supported")
    return ws, bs, acts.pop() if acts else "tanh"


def export_policy(
    model, vecnorm, out_dir: str | Path, frame_stack: int, meta: dict[str, Any]
) -> Path:
    """Write ``policy.npz`` (weights, obs mean/var) and ``policy.json`` (``meta`` + layout)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ws, bs, act = actor_arrays(model)
    rms = vecnorm.obs_rms
    arrays = {f"W{i}": w for i, w in enumerate(ws)}
    arrays.update({f"b{i}": b for i, b in enumerate(bs)})
    arrays["obs_mean"] = np.asarray(rms.mean, dtype=np.float64)
    arrays["obs_var"] = np.asarray(rms.var, dtype=np.float64)
    with atomic_path(out / NPZ_NAME) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    full = {
        "format_version": FORMAT_VERSION,
        **meta,
        "architecture": [int(w.shape[0]) for w in ws[:-1]],
        "input_dim": int(ws[0].shape[1]),
        "n_layers": len(ws),
        "activation": act,
        "action_mode": "direct",
        "action": "deterministic mean of the Gaussian policy, clipped to [-1, 1]; "
        "current = max_current * action",
        "prior": None,
        "frame_stack": int(frame_stack),
        "obs_normalization": {
            "clip_obs": float(vecnorm.clip_obs),
            "epsilon": float(vecnorm.epsilon),
            "count": float(rms.count),
            "order": "normalise each observation, then stack (oldest first, zeros before the "
            "first observation of an episode)",
        },
    }
    if meta.get("prior"):
        full["action_mode"] = "residual_prior"
        full["prior"] = meta["prior"]
        full["action"] = (
            f"RESIDUAL on a physics prior (agents/prior.py: {describe_prior(meta['prior'])}): "
            "applied action = clip(u_prior(raw obs) + clip(mean, -1, 1), -1, 1); "
            "current = max_current * applied action"
        )
    write_text(out / JSON_NAME, json.dumps(full, indent=2, default=str) + "\n")
    return out


def describe_prior(prior: dict[str, Any]) -> str:
    """One line saying what a prior (``PriorSpec.as_dict()``) does."""
    parts = ["braked fill"]
    if prior.get("creep_speed"):
        parts[0] += f" then a creep at >= {prior['creep_speed']:g} rad/s until contact"
    if prior.get("k_p") or prior.get("k_d"):
        parts.append(
            f"PD force feedback (k_p {prior.get('k_p', 0):g} A/N, k_d {prior.get('k_d', 0):g} "
            "A/(N/s)), i.e. a PD controller plus feedforward"
        )
    ff = "static" + (" + ramp" if prior.get("k_rate") else "") + " feedforward"
    parts.append(ff + " of the nominal parameters")
    return "; ".join(parts)


def evaluate_prior_alone(ctrl, seeds) -> dict[str, Any]:
    """The residual policy's prior without the PPO residual, on the same seeds (for honesty)."""
    from .evaluate import rollout_batch, summarize

    metrics = rollout_batch(
        ctrl.env_id,
        seeds,
        lambda x, idx: np.zeros((len(x), 1)),
        lambda o: o,
        1,
        ctrl.spec.env_kwargs,
        ctrl.spec.prior,
    )
    s = summarize(metrics)
    keys = ("rmse_pct_mean", "rmse_pct_max", "self_lock", "overload", "success_rate")
    return {k: s[k] for k in keys} | {"seeds": [seeds[0], seeds[-1]]}


def evaluate_export(out_dir: str | Path, n_episodes: int = N_TEST_EPISODES) -> dict[str, Any]:
    """Score the exported policy on the test seed block; store the numbers in policy.json."""
    from .envs import SEED_BLOCKS
    from .evaluate import evaluate_controller

    ctrl = load_policy(out_dir)
    seeds = [SEED_BLOCKS["test"] + i for i in range(n_episodes)]
    summary, metrics = evaluate_controller(ctrl, ctrl.env_id, seeds, ctrl.spec.env_kwargs)
    summary["seeds"] = [seeds[0], seeds[-1]]
    summary["reference"] = "engagement"
    summary["rmse_pct_per_episode"] = [round(m.rmse_pct, 3) for m in metrics]
    path = Path(out_dir) / JSON_NAME
    meta = json.loads(path.read_text())
    meta["evaluation"] = summary
    if ctrl.spec.prior is not None:
        meta["prior_alone_evaluation"] = evaluate_prior_alone(ctrl, seeds)
    write_text(path, json.dumps(meta, indent=2, default=str) + "\n")
    return summary


def export_run(
    run_dir: str | Path,
    out_dir: str | Path,
    which: str = "best_rmse",
    evaluate: bool = True,
    notes: str = "",
    trust_pickle: bool = False,
) -> dict[str, Any]:
    """Export a complete PPO run's checkpoint and (optionally) evaluate it; returns the metadata
    written. ``ValueError`` for an unfinished run, another algorithm or unsafe files."""
    import stable_baselines3
    import torch

    from .checkpoint import read_record

    record = read_record(run_dir)
    if not is_complete(record):
        raise ValueError(
            f"{run_dir}: run status {record.get('status')!r}, not 'complete' (an interrupted "
            "or running training): nothing exported"
        )
    if record.get("algo", "ppo") != "ppo":
        raise ValueError(f"{run_dir}: only PPO runs can be exported, got {record['algo']!r}")
    model, vn, rec = load_run(run_dir, which, trust_pickle=trust_pickle)
    meta = {
        "env_id": rec["env_id"],
        "env_kwargs": rec.get("env_kwargs") or {},
        "prior": rec.get("prior"),
        "algorithm": "PPO (stable-baselines3)",
        "checkpoint": which,
        "notes": notes,
        "training_command": rec["command"],
        "seed": rec["seed"],
        "init_from": rec.get("init_from"),
        "train_seeds": rec["train_seeds"],
        "timesteps": rec["timesteps"],
        "wall_s": round(rec["wall_s"], 1),
        "hyperparams": rec["hyperparams"],
        "tracking_history": rec.get("tracking_history", []),
        "versions": {
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
            "python": platform.python_version(),
        },
    }
    export_policy(model, vn, out_dir, rec["frame_stack"], meta)
    if evaluate:
        meta["evaluation"] = evaluate_export(out_dir)
    return meta


def main(argv: Sequence[str] | None = None, prog: str = "agents.export") -> int:
    """Command-line entry: 0 after an export, 2 with one line on stderr for a bad argument."""
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--out", required=True)
    ap.add_argument("--which", default="best_rmse", choices=tuple(CHECKPOINTS))
    ap.add_argument("--no-eval", action="store_true")
    ap.add_argument("--notes", default="", help="free text stored in policy.json")
    ap.add_argument(
        "--trust-pickle",
        action="store_true",
        help="read SB3 pickle files (model.zip, vecnormalize.pkl), which can run code: only for "
        "runs of your own",
    )
    args = ap.parse_args(argv)
    try:
        meta = export_run(
            args.run_dir, args.out, args.which, not args.no_eval, args.notes, args.trust_pickle
        )
    except (ValueError, FileNotFoundError) as exc:
        print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    ev = meta.get("evaluation")
    if ev:
        print(json.dumps({k: v for k, v in ev.items() if k != "rmse_pct_per_episode"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
