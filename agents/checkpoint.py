"""Checkpoints of a training run in files that run no code when read.

A run directory (:mod:`agents.train` output) holds ``run.json`` and one sub-directory per
checkpoint (:data:`CHECKPOINTS`), each with

- ``policy.pt``: ``torch.save(policy.state_dict())``, read with ``torch.load(weights_only=True)``
  (tensors only: a pickle naming any other object is refused);
- ``vecnormalize.json``: the ``VecNormalize`` settings and running statistics as JSON numbers;
- ``checkpoint.json``: algorithm and timesteps of the checkpoint;
- ``model.zip`` + ``vecnormalize.pkl``: SB3's own files, for SB3 / rl-zoo3 users. They unpickle
  Python objects (a crafted file runs code): :func:`load_run` reads them only with
  ``trust_pickle=True`` (``--trust-pickle``), and warns.

The model is rebuilt from ``run.json`` (algorithm, hyperparameters, frame stack: JSON) and the
weights are loaded into it, so a checkpoint must match its run's architecture.
"""

from __future__ import annotations

import inspect
import json
import math
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from wedge_env.atomic import atomic_dir, write_text
from wedge_env.files import read_json
from wedge_env.registration import checked_env_id

RUN_JSON = "run.json"
WEIGHTS = "policy.pt"
VECNORM_JSON = "vecnormalize.json"
INFO_JSON = "checkpoint.json"
SB3_MODEL = "model.zip"
SB3_VECNORM = "vecnormalize.pkl"
#: checkpoints of a run: which -> sub-directory
CHECKPOINTS = {"best_rmse": "best_rmse", "best": "best", "final": "final"}
#: pickle files of runs written before the safe format: which -> (model, VecNormalize)
LEGACY_PICKLES = {
    "best_rmse": ("best_rmse/model.zip", "best_rmse/vecnormalize.pkl"),
    "best": ("best/best_model.zip", "best/vecnormalize.pkl"),
    "final": ("final_model.zip", "final_vecnormalize.pkl"),
}
VECNORM_FORMAT = "wedge-env vecnormalize 1"


def vecnorm_to_dict(vn) -> dict[str, Any]:
    """The settings and statistics of a ``VecNormalize`` as JSON-native values."""
    return {
        "format": VECNORM_FORMAT,
        "norm_obs": bool(vn.norm_obs),
        "norm_reward": bool(vn.norm_reward),
        "clip_obs": float(vn.clip_obs),
        "clip_reward": float(vn.clip_reward),
        "gamma": float(vn.gamma),
        "epsilon": float(vn.epsilon),
        "obs_rms": {
            "mean": np.asarray(vn.obs_rms.mean, dtype=float).tolist(),
            "var": np.asarray(vn.obs_rms.var, dtype=float).tolist(),
            "count": float(vn.obs_rms.count),
        },
        "ret_rms": {
            "mean": float(vn.ret_rms.mean),
            "var": float(vn.ret_rms.var),
            "count": float(vn.ret_rms.count),
        },
    }


def _positive(d: dict, key: str, source: str) -> float:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise ValueError(f"{source}: {key} must be a finite number > 0, got {v!r}")
    return float(v)


def _rms(d: Any, name: str, source: str, shape: tuple[int, ...] | None) -> tuple:
    if not isinstance(d, dict):
        raise ValueError(f"{source}: {name} must be an object")
    try:
        mean = np.asarray(d["mean"], dtype=np.float64)
        var = np.asarray(d["var"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {name} needs numeric mean and var ({exc})") from None
    if shape is not None and mean.shape != shape:
        raise ValueError(f"{source}: {name}.mean shape {mean.shape}, expected {shape}")
    if var.shape != mean.shape or not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var))):
        raise ValueError(f"{source}: {name} mean/var must be finite with equal shapes")
    if np.any(var < 0):
        raise ValueError(f"{source}: {name}.var must be >= 0")
    return mean, var, _positive(d, "count", f"{source}: {name}")


def vecnorm_from_dict(d: Any, venv, source: str = VECNORM_JSON):
    """A ``VecNormalize`` over ``venv`` (evaluation mode) with the statistics of ``d``."""
    from stable_baselines3.common.vec_env import VecNormalize

    if not isinstance(d, dict) or d.get("format") != VECNORM_FORMAT:
        raise ValueError(f"{source}: not a {VECNORM_FORMAT!r} file")
    for key in ("norm_obs", "norm_reward"):
        if not isinstance(d.get(key), bool):
            raise ValueError(f"{source}: {key} must be true or false")
    obs_shape = tuple(venv.observation_space.shape)
    mean, var, count = _rms(d.get("obs_rms"), "obs_rms", source, obs_shape)
    r_mean, r_var, r_count = _rms(d.get("ret_rms"), "ret_rms", source, ())
    vn = VecNormalize(
        venv,
        training=False,
        norm_obs=d["norm_obs"],
        norm_reward=False,
        clip_obs=_positive(d, "clip_obs", source),
        clip_reward=_positive(d, "clip_reward", source),
        gamma=_positive(d, "gamma", source),
        epsilon=_positive(d, "epsilon", source),
    )
    vn.obs_rms.mean, vn.obs_rms.var, vn.obs_rms.count = mean, var, count
    vn.ret_rms.mean, vn.ret_rms.var, vn.ret_rms.count = r_mean, r_var, r_count
    return vn


def save_checkpoint(model, vecnorm, directory: str | Path, algo: str) -> Path:
    """Write a checkpoint directory (see the module docstring) atomically: all files or none."""
    import torch

    directory = Path(directory)
    with atomic_dir(directory) as tmp:
        torch.save(model.policy.state_dict(), tmp / WEIGHTS)
        write_text(tmp / VECNORM_JSON, json.dumps(vecnorm_to_dict(vecnorm), indent=1))
        model.save(tmp / SB3_MODEL)
        vecnorm.save(str(tmp / SB3_VECNORM))
        info = {"algo": algo, "timesteps": int(model.num_timesteps)}
        write_text(tmp / INFO_JSON, json.dumps(info))
    return directory


def load_weights(path: str | Path) -> dict[str, Any]:
    """A state dict of tensors from ``path`` (``torch.load(weights_only=True)``)."""
    import torch

    path = Path(path)
    try:
        sd = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # UnpicklingError, RuntimeError, EOFError, ... from torch
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        why = next((ln for ln in lines if "Unsupported global" in ln), type(exc).__name__)
        raise ValueError(f"{path}: refused, not a plain tensor weights file ({why})") from None
    if not isinstance(sd, dict) or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise ValueError(f"{path}: not a state dict of tensors")
    return sd


def read_record(run_dir: str | Path) -> dict[str, Any]:
    """The checked ``run.json`` of a run directory (JSON only)."""
    from .hyperparams import check_policy_kwargs

    path = Path(run_dir) / RUN_JSON
    if not path.is_file():
        raise FileNotFoundError(f"not a training run (no {RUN_JSON}): {run_dir}")
    rec = read_json(path, "training run record")
    checked_env_id(rec.get("env_id"), f"training run record {path}")
    fs = rec.get("frame_stack")
    if isinstance(fs, bool) or not isinstance(fs, int) or not 1 <= fs <= 64:
        raise ValueError(f"{path}: frame_stack must be an integer in [1, 64], got {fs!r}")
    if not isinstance(rec.get("hyperparams"), dict):
        raise ValueError(f"{path}: hyperparams must be an object")
    if not isinstance(rec.get("env_kwargs") or {}, dict):
        raise ValueError(f"{path}: env_kwargs must be an object")
    check_policy_kwargs(rec["hyperparams"].get("policy_kwargs"), f"{path}: field 'hyperparams'")
    return rec


def is_complete(record: dict[str, Any]) -> bool:
    """Whether the run finished (records written before ``status`` existed count as complete:
    they were written only at the end of a run)."""
    return record.get("status", "complete") == "complete"


def build_model(record: dict[str, Any], venv, seed: int = 0):
    """A fresh model of the run's algorithm and hyperparameters on ``venv`` (no weights)."""
    from .algos import algo_kwargs, get_algo
    from .privileged import policy_and_kwargs

    algo = get_algo(record.get("algo", "ppo"))
    hp = record["hyperparams"]
    kw = algo_kwargs(algo, hp, record.get("algo_kwargs") or {})
    policy, kw = policy_and_kwargs(algo, hp, kw)
    cls = algo.load()
    if not algo.on_policy:
        kw["buffer_size"] = 1  # a loaded model is not trained further from its buffer
    else:  # nor from its rollouts: one mini-batch of the whole buffer of this (smaller) venv,
        # which SB3 does not warn about as it does for a batch_size the buffer does not divide
        n_steps = kw.get("n_steps", inspect.signature(cls).parameters["n_steps"].default)
        kw["batch_size"] = int(n_steps) * venv.num_envs
    return cls(policy, venv, seed=seed, device="cpu", **kw)


def _eval_venv(record: dict[str, Any]):
    from .envs import make_base_vec

    return make_base_vec(record["env_id"], 1, 0, record.get("env_kwargs") or {}, "dummy")


def _load_safe(record: dict[str, Any], sub: Path):
    from stable_baselines3.common.vec_env import VecFrameStack

    vpath = sub / VECNORM_JSON
    data = read_json(vpath, "normalisation file")
    sd = load_weights(sub / WEIGHTS)
    vn = vecnorm_from_dict(data, _eval_venv(record), str(vpath))
    from .privileged import wrap_privileged

    fs = record["frame_stack"]
    venv = wrap_privileged(VecFrameStack(vn, fs) if fs > 1 else vn, record["hyperparams"])
    model = build_model(record, venv)
    try:
        model.policy.load_state_dict(sd)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        msg = f"{sub / WEIGHTS}: does not match the run's architecture ({first})"
        raise ValueError(msg) from None
    return model, vn


def _load_pickled(record: dict[str, Any], run_dir: Path, which: str):
    from stable_baselines3.common.vec_env import VecNormalize

    from .algos import get_algo

    sub = run_dir / CHECKPOINTS[which]
    legacy = tuple(run_dir / f for f in LEGACY_PICKLES[which])
    pairs = [(sub / SB3_MODEL, sub / SB3_VECNORM), legacy]
    for mfile, vfile in pairs:
        if mfile.is_file() and vfile.is_file():
            msg = f"unpickling {mfile} and {vfile} (--trust-pickle): this runs any code they hold"
            warnings.warn(msg, stacklevel=3)
            print(f"warning: {msg}", file=sys.stderr)
            model = get_algo(record.get("algo", "ppo")).load().load(str(mfile), device="cpu")
            vn = VecNormalize.load(str(vfile), _eval_venv(record))
            return model, vn
    raise FileNotFoundError(f"checkpoint {which!r} not found in {run_dir}")


def load_run(run_dir: str | Path, which: str = "best_rmse", trust_pickle: bool = False):
    """(model, VecNormalize, run record) of a checkpoint of a training run.

    Reads ``policy.pt`` + ``vecnormalize.json`` (no code runs). Without them, SB3's pickle files
    are read only with ``trust_pickle=True`` (a warning is printed); else ``ValueError``."""
    if which not in CHECKPOINTS:
        raise ValueError(f"which must be one of {tuple(CHECKPOINTS)}, got {which!r}")
    run_dir = Path(run_dir)
    record = read_record(run_dir)
    sub = run_dir / CHECKPOINTS[which]
    if (sub / WEIGHTS).is_file() and (sub / VECNORM_JSON).is_file():
        model, vn = _load_safe(record, sub)
    elif trust_pickle:
        model, vn = _load_pickled(record, run_dir, which)
    else:
        has_pickle = (sub / SB3_MODEL).is_file() or (run_dir / LEGACY_PICKLES[which][0]).is_file()
        if has_pickle:
            raise ValueError(
                f"{sub}: no {WEIGHTS} + {VECNORM_JSON}; its pickle files (model.zip, "
                "vecnormalize.pkl) can run code when read: pass --trust-pickle "
                "(trust_pickle=True) only for a run of your own"
            )
        raise FileNotFoundError(f"checkpoint {which!r} not found in {run_dir} (no {sub})")
    vn.training = False
    vn.norm_reward = False
    return model, vn, record
