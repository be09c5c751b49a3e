"""Export a trained SB3 / sb3-contrib model (PPO, SAC, TQC, RecurrentPPO) + its VecNormalize
statistics to a numpy policy directory.

``python -m agents.export RUN_DIR --out agents/policies/WedgeClutch-v0 [--which best_rmse]``

Reads a checkpoint of a complete training run (:mod:`agents.train` output) from its safe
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
from wedge_env.files import read_json

from .checkpoint import CHECKPOINTS, is_complete, load_run
from .policy import FORMAT_VERSION, JSON_NAME, NPZ_NAME, load_policy

__all__ = ["CHECKPOINTS", "export_policy", "export_run", "load_run"]
#: evaluation episodes stored with a shipped policy
N_TEST_EPISODES = 20
_ACT_NAMES = {"Tanh": "tanh", "ReLU": "relu", "ELU": "elu", "LeakyReLU": "leaky_relu"}


def _linear_stack(seq, where: str) -> tuple[list[np.ndarray], list[np.ndarray], set[str]]:
    """Weights, biases and activation names of an ``nn.Sequential`` of Linear + activations."""
    from torch import nn

    ws, bs, acts = [], [], set()
    for m in seq:
        if isinstance(m, nn.Linear):
            ws.append(m.weight.detach().cpu().numpy().astype(np.float32))
            bs.append(m.bias.detach().cpu().numpy().astype(np.float32))
        elif type(m).__name__ in _ACT_NAMES:
            acts.add(_ACT_NAMES[type(m).__name__])
        else:
            raise ValueError(f"unsupported layer {m!r} in the {where}")
    return ws, bs, acts


def actor_arrays(model) -> dict[str, Any]:
    """The deterministic actor of an SB3 / sb3-contrib model as plain arrays.

    ``weights``/``biases`` (action head last), ``activation``, ``output`` (``"identity"``: the
    Gaussian mean of PPO / RecurrentPPO, clipped to [-1, 1]; ``"tanh"``: the squashed mean of
    SAC / TQC) and ``lstm`` (RecurrentPPO's actor LSTM as ``W_ih, W_hh, b_ih, b_hh`` in PyTorch's
    gate order i, f, g, o; ``None`` otherwise)."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    lstm = None
    if hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):  # SAC, TQC
        actor = policy.actor
        if not isinstance(actor.features_extractor, FlattenExtractor):
            raise ValueError("only MlpPolicy with the flatten features extractor can be exported")
        if getattr(actor, "use_sde", False):
            raise ValueError("gSDE actors (use_sde=True) are not supported by the numpy policy")
        ws, bs, acts = _linear_stack(actor.latent_pi, "actor")
        head, output = actor.mu, "tanh"
    else:  # PPO, RecurrentPPO
        if not isinstance(policy.pi_features_extractor, FlattenExtractor):
            raise ValueError("only MlpPolicy with the flatten features extractor can be exported")
        if getattr(policy, "squash_output", False):
            raise ValueError("squashed (tanh) PPO outputs are not supported by the numpy policy")
        if hasattr(policy, "lstm_actor"):
            net = policy.lstm_actor
            if net.num_layers != 1 or net.bidirectional or getattr(net, "proj_size", 0):
                raise ValueError("only a one-layer, one-directional LSTM can be exported")
            lstm = {
                k: getattr(net, f"{k}_l0").detach().cpu().numpy().astype(np.float32)
                for k in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")
            }
        ws, bs, acts = _linear_stack(policy.mlp_extractor.policy_net, "actor")
        head, output = policy.action_net, "identity"
    ws.append(head.weight.detach().cpu().numpy().astype(np.float32))
    bs.append(head.bias.detach().cpu().numpy().astype(np.float32))
    if len(acts) > 1:
        raise ValueError(f"mixed activations {acts} are not supported")
    return {
        "weights": ws,
        "biases": bs,
        "activation": acts.pop() if acts else "tanh",
        "output": output,
        "lstm": lstm,
    }


def export_policy(
    model, vecnorm, out_dir: str | Path, frame_stack: int, meta: dict[str, Any]
) -> Path:
    """Write ``policy.npz`` (weights, obs mean/var) and ``policy.json`` (``meta`` + layout)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    actor = actor_arrays(model)
    ws, bs, act = actor["weights"], actor["biases"], actor["activation"]
    rms = vecnorm.obs_rms
    arrays = {f"W{i}": w for i, w in enumerate(ws)}
    arrays.update({f"b{i}": b for i, b in enumerate(bs)})
    lstm = actor["lstm"]
    if lstm is not None:
        arrays.update({f"lstm_{k}": v for k, v in lstm.items()})
    arrays["obs_mean"] = np.asarray(rms.mean, dtype=np.float64)
    arrays["obs_var"] = np.asarray(rms.var, dtype=np.float64)
    with atomic_path(out / NPZ_NAME) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    full = {
        "format_version": FORMAT_VERSION,
        **meta,
        "architecture": [int(w.shape[0]) for w in ws[:-1]],
        "input_dim": int(ws[0].shape[1]) if lstm is None else int(lstm["weight_ih"].shape[1]),
        "n_layers": len(ws),
        "activation": act,
        "output": actor["output"],
        "lstm_hidden": None if lstm is None else int(lstm["weight_hh"].shape[1]),
        "action_mode": "direct",
        "action": (
            "deterministic mean of the Gaussian policy, clipped to [-1, 1]"
            if actor["output"] == "identity"
            else "tanh of the mean of the squashed Gaussian policy (SAC / TQC)"
        )
        + ("; after a one-layer LSTM (state reset at each episode)" if lstm is not None else "")
        + "; current = max_current * action",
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
    from .evaluate import rollout_policy, summarize

    metrics = rollout_policy(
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


def evaluate_export(
    out_dir: str | Path, n_episodes: int = N_TEST_EPISODES, seeds: Sequence[int] | None = None
) -> dict[str, Any]:
    """Score the exported policy on ``seeds`` (default: the first ``n_episodes`` of the shared
    validation block, :meth:`agents.seeds.SeedProtocol.select`; never the test block unless a
    report opened it and passes its seeds); store the numbers in policy.json (``evaluation``,
    with ``block`` naming the seeds)."""
    from .evaluate import evaluate_controller
    from .seeds import SEEDS

    ctrl = load_policy(out_dir)
    seeds = SEEDS.select(n_episodes) if seeds is None else [int(s) for s in seeds]
    summary, metrics = evaluate_controller(ctrl, ctrl.env_id, seeds, ctrl.spec.env_kwargs)
    summary["seeds"] = [seeds[0], seeds[-1]]
    summary["block"] = SEEDS.label(seeds)
    summary["reference"] = "engagement"
    summary["rmse_pct_per_episode"] = [round(m.rmse_pct, 3) for m in metrics]
    path = Path(out_dir) / JSON_NAME
    meta = read_json(path, "policy metadata file")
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
    n_episodes: int = N_TEST_EPISODES,
) -> dict[str, Any]:
    """Export a complete run's checkpoint (PPO, SAC, TQC or RecurrentPPO) and (optionally)
    evaluate it on ``n_episodes`` of the shared validation block (:func:`evaluate_export`);
    returns the metadata written. ``ValueError`` for an unfinished run or unsafe files."""
    import stable_baselines3
    import torch

    from .checkpoint import read_record

    record = read_record(run_dir)
    if not is_complete(record):
        raise ValueError(
            f"{run_dir}: run status {record.get('status')!r}, not 'complete' (an interrupted "
            "or running training): nothing exported"
        )
    from .algos import get_algo

    algo = get_algo(record.get("algo", "ppo"))
    model, vn, rec = load_run(run_dir, which, trust_pickle=trust_pickle)
    meta = {
        "env_id": rec["env_id"],
        "env_kwargs": rec.get("env_kwargs") or {},
        "prior": rec.get("prior"),
        "algo": algo.name,
        "algorithm": f"{algo.cls} ({algo.module.replace('_', '-')})",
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
        meta["evaluation"] = evaluate_export(out_dir, n_episodes)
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
