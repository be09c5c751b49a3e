"""Train an agent on a wedge-clutch scenario: PPO, or SAC / TQC / RecurrentPPO by ``--algo``.

``python -m agents.train --env WedgeClutchUnstable-v0 --timesteps 1000000 --seed 0 --out runs/u``

``--out`` must be new or empty (``--overwrite`` replaces an earlier training run there); the run
holds it (``.wedge-env.lock``, :func:`wedge_env.atomic.claim_folder`) until it ends. It gets,
in this order: ``run.json`` (command, seeds, hyperparameters; ``"status": "running"``); the
checkpoints ``best/`` (EvalCallback's best mean reward), ``best_rmse/`` (lowest tracking rmse_pct
without terminations) and ``final/``, each written atomically (:mod:`agents.checkpoint`:
``policy.pt`` + ``vecnormalize.json``, plus SB3's ``model.zip`` + ``vecnormalize.pkl``);
``eval_log.csv`` (rmse_pct over timesteps and wall time, rewritten atomically) and
``evaluations.npz`` (EvalCallback's rewards); at the end
``run.json`` again with ``"status": "complete"`` and the results (``"interrupted"`` if the run
raised, e.g. Ctrl-C). ``--variant plain`` reads the yml entry ``<env>-plain`` (no physics prior).
``--export DIR`` then writes the numpy policy (:mod:`agents.export`) of ``best_rmse`` there.
``--init-from RUN_DIR`` reads only the safe checkpoint files unless ``--trust-pickle`` is given.
Invalid arguments exit with code 2 and one line naming the argument. The command line (parser,
argument checks, ``run``, ``main``) is :mod:`agents.train_cli`; this module is the training.

From Python: ``train(env="WedgeClutch-v0", out="runs/x", timesteps=10_000, algo="sac",
hyperparams={"n_envs": 2}, no_progress=True)`` (keywords = the command-line options) or
``train(build_parser().parse_args([...]))``; both return a :class:`TrainingRun`.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shlex
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .train_cli import (  # noqa: F401  (re-exported: the command line of this module)
    DEFAULT_EVAL_FREQ,
    DEFAULT_EVAL_FREQ_DECISIONS,
    build_parser,
    check_args,
    main,
    make_argv,
    run,
    split_init_from,
)

RL_MODULES = ("yaml", "torch", "stable_baselines3")
RL_HINT = 'pip install "wedge-env[rl]"'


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


@dataclass
class RunConfig:
    """The settings of one training, resolved from the arguments and the yml entry."""

    algo: Any  # agents.algos.Algo
    hp_key: str
    hp_file: str  # the yml the entry came from (the algorithm's own file, or ppo.yml)
    hp: dict[str, Any]
    algo_kwargs: dict[str, Any]  # constructor arguments from --hyperparams beyond the yml
    n_envs: int
    timesteps: int
    frame_stack: int
    env_kwargs: dict[str, Any]  # of the training envs
    eval_kwargs: dict[str, Any]  # of every evaluation: without the training-only kwargs
    gamma: float
    prior: Any
    train_seeds: list[int]  # first-reset seeds of the training envs (agents.seeds)
    eval_seed: int
    track_seeds: list[int]
    curve_seeds: list[int]


# --------------------------------------------------------------------------- checks
def check_requirements() -> None:
    """ValueError naming ``pip install "wedge-env[rl]"`` if a module of the extra is missing."""
    missing = [m for m in RL_MODULES if importlib.util.find_spec(m) is None]
    if missing:
        raise ValueError(f"training needs the rl extra (missing: {', '.join(missing)}): {RL_HINT}")


def _int_setting(hp: dict[str, Any], key: str, lo: int, hi: int) -> int:
    v = hp.get(key)
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"hyperparameter {key} must be an integer in [{lo}, {hi}], got {v!r}")
    return v


#: hyperparameters that must be numbers (None allowed for the optional ones), integers, or
#: numbers / "lin_<number>" schedules
FLOAT_KEYS = ("gamma", "gae_lambda", "ent_coef", "vf_coef", "max_grad_norm")
OPTIONAL_FLOAT_KEYS = ("target_kl", "clip_range_vf")
INT_KEYS = ("n_steps", "batch_size", "n_epochs", "sde_sample_freq")
SCHEDULE_KEYS = ("learning_rate", "clip_range")
_INF = float("inf")
#: value ranges (low, low excluded, high) of the numeric hyperparameters (a schedule's start)
RANGES: dict[str, tuple[float, bool, float]] = {
    "gamma": (0.0, True, 1.0),
    "gae_lambda": (0.0, True, 1.0),
    "tau": (0.0, True, 1.0),
    "learning_rate": (0.0, True, _INF),
    "clip_range": (0.0, True, _INF),
    "clip_range_vf": (0.0, True, _INF),
    "target_kl": (0.0, True, _INF),
    "max_grad_norm": (0.0, True, _INF),
    "ent_coef": (0.0, False, _INF),
    "vf_coef": (0.0, False, _INF),
    "n_steps": (1, False, _INF),
    "batch_size": (1, False, _INF),
    "n_epochs": (1, False, _INF),
    "sde_sample_freq": (-1, False, _INF),
}


def check_numbers(hp: dict[str, Any]) -> None:
    """ValueError naming the first hyperparameter whose value has the wrong type or lies outside
    its range (:data:`RANGES`)."""
    import math

    def number(v: Any) -> bool:
        return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)

    for key, given in hp.items():
        value = given
        if key in SCHEDULE_KEYS and isinstance(value, str) and value.startswith("lin_"):
            value = _float_or_none(value[4:])
        if key in INT_KEYS and not (number(value) and float(value).is_integer()):
            raise ValueError(f"hyperparameter {key} must be an integer, got {given!r}")
        if key in FLOAT_KEYS + SCHEDULE_KEYS and not number(value):
            raise ValueError(f"hyperparameter {key} must be a number, got {given!r}")
        if key in OPTIONAL_FLOAT_KEYS and not (value is None or number(value)):
            raise ValueError(f"hyperparameter {key} must be a number or null, got {given!r}")
        if key in RANGES and number(value):
            lo, lo_open, hi = RANGES[key]
            if not ((lo < value if lo_open else lo <= value) and value <= hi):
                where = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]".replace("inf]", "inf)")
                raise ValueError(f"hyperparameter {key} must lie in {where}, got {given!r}")


def _float_or_none(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


# --------------------------------------------------------------------------- pieces
def evaluation_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``env_kwargs`` without the kwargs that shape training only (a curriculum:
    :data:`wedge_env.task.TRAINING_ONLY_KWARGS`); evaluations and exported policies use the
    id's own value."""
    from wedge_env.task import TRAINING_ONLY_KWARGS

    return {k: v for k, v in env_kwargs.items() if k not in TRAINING_ONLY_KWARGS}


def decision_steps(env_id: str, env_kwargs: dict[str, Any]) -> int:
    """Plant steps (1 ms) per env step of ``env_id`` with ``env_kwargs`` (1 for the -v0 ids)."""
    import gymnasium as gym

    from wedge_env.task import make_config

    return make_config(**{**gym.spec(env_id).kwargs, **env_kwargs}).decision_steps


def hyperparams_file_for(args: argparse.Namespace) -> Path:
    """``--hyperparams-file``, else the algorithm's own ``agents/hyperparams/<algo>.yml`` when it
    has an entry for the env, else ``ppo.yml`` (whose task settings the algorithm then takes)."""
    from .hyperparams import DEFAULT_FILE, algo_file, has_entry

    if args.hyperparams_file is not None:
        return Path(args.hyperparams_file)
    own = algo_file(args.algo)
    if own.is_file() and has_entry(own, hyperparams_key(args.env, args.variant)):
        return own
    return DEFAULT_FILE


def load_config(args: argparse.Namespace) -> RunConfig:
    """Hyperparameters (yml entry + overrides), seeds and the prior of a training."""
    from .algos import get_algo, split_overrides
    from .hyperparams import load_hyperparams, parse_overrides
    from .seeds import MAX_ENVS, SEEDS

    algo = get_algo(args.algo)
    hp_key = hyperparams_key(args.env, args.variant)
    hp_file = hyperparams_file_for(args)
    own_file = Path(hp_file).stem == algo.name
    own, extra = split_overrides(algo, list(args.hyperparams), own_file)
    hp = load_hyperparams(
        hp_key, parse_overrides(own), hp_file, algo=algo.name if own_file else None
    )
    check_numbers(hp)
    n_envs = _int_setting(hp, "n_envs", 1, MAX_ENVS)
    frame_stack = _int_setting(hp, "frame_stack", 1, 64)
    if args.timesteps is not None:
        timesteps = args.timesteps
    else:
        try:
            timesteps = int(float(hp["n_timesteps"]))
        except (KeyError, TypeError, ValueError):
            msg = f"--timesteps not given and no valid n_timesteps for {hp_key}"
            raise ValueError(msg) from None
        if timesteps < 1:
            raise ValueError(f"n_timesteps of {hp_key} must be >= 1, got {timesteps}")
    env_kwargs = dict(hp["env_kwargs"])
    eval_kwargs = evaluation_kwargs(env_kwargs)
    wider = hp.get("train_randomize")
    if wider is not None:  # the training envs only: evaluations keep the id's own family
        if not isinstance(wider, dict) or "randomize" in env_kwargs:
            raise ValueError(
                f"train_randomize of {hp_key} must be a mapping field -> (lo, hi) and "
                f"env_kwargs must not set randomize too, got {wider!r}"
            )
        env_kwargs["randomize"] = dict(wider)
        try:
            decision_steps(args.env, env_kwargs)  # make_config checks the ranges
        except ValueError as exc:
            raise ValueError(f"train_randomize of {hp_key}: {exc}") from None
    prior = None
    if hp["residual"]:
        from .prior import PriorSpec

        prior = PriorSpec.for_env(args.env, env_kwargs, hp["prior"])
    eval_seeds = SEEDS.eval_callback(args.seed, args.eval_episodes)
    return RunConfig(
        algo=algo,
        hp_key=hp_key,
        hp_file=str(hp_file),
        hp=hp,
        algo_kwargs=extra,
        n_envs=n_envs,
        timesteps=timesteps,
        frame_stack=frame_stack,
        env_kwargs=env_kwargs,
        eval_kwargs=eval_kwargs,
        gamma=float(hp.get("gamma", 0.99)),
        prior=prior,
        train_seeds=SEEDS.train(args.seed, n_envs),
        eval_seed=eval_seeds[0],
        track_seeds=SEEDS.tracking(args.seed, args.track_episodes),
        curve_seeds=SEEDS.curve(args.curve_episodes),
    )


def make_envs(cfg: RunConfig, args: argparse.Namespace):
    """(training env, EvalCallback env), both wrapped as :func:`agents.envs.wrap` does."""
    from .envs import make_base_vec, wrap
    from .privileged import wrap_privileged

    def stack(n: int, seed: int, training: bool):
        kwargs = cfg.env_kwargs if training else cfg.eval_kwargs
        base = make_base_vec(args.env, n, seed, kwargs, args.backend, cfg.prior)
        out = wrap(base, cfg.hp["normalize"], cfg.frame_stack, cfg.gamma, training=training)
        return wrap_privileged(out, cfg.hp)

    train_env = stack(cfg.n_envs, cfg.train_seeds[0], True)
    return train_env, stack(args.eval_episodes, cfg.eval_seed, False)


def make_model(cfg: RunConfig, args: argparse.Namespace, venv):
    """The algorithm's model on ``venv`` (warm-started from ``--init-from`` if given)."""
    from .algos import algo_kwargs
    from .privileged import policy_and_kwargs

    tb = None
    if args.tensorboard:
        if importlib.util.find_spec("tensorboard") is None:
            print("tensorboard not installed: --tensorboard ignored", file=sys.stderr)
        else:
            tb = args.tensorboard
    kw = algo_kwargs(cfg.algo, cfg.hp, cfg.algo_kwargs, Path(cfg.hp_file).stem == cfg.algo.name)
    policy, kw = policy_and_kwargs(cfg.algo, cfg.hp, kw)
    try:
        model = cfg.algo.load()(
            policy,
            venv,
            seed=args.seed,
            verbose=args.verbose,
            tensorboard_log=tb,
            device="cpu",
            **kw,
        )
    except (TypeError, AssertionError) as exc:
        raise ValueError(f"--hyperparams rejected by {cfg.algo.cls}: {exc}") from None
    if args.init_from:
        _warm_start(model, venv, args.init_from, kw.get("policy_kwargs", {}), args.trust_pickle)
    return model


def make_callbacks(cfg: RunConfig, args: argparse.Namespace, out: Path, eval_env, t0: float):
    """(EvalCallback with the best-reward checkpoint, the tracking-RMSE callback inside it)."""
    from stable_baselines3.common.callbacks import EvalCallback

    from .callbacks import SaveCheckpointCallback, TrackingEvalCallback

    tracking = TrackingEvalCallback(
        args.env,
        cfg.track_seeds,
        cfg.frame_stack,
        out / "eval_log.csv",
        out / "best_rmse",
        cfg.eval_kwargs,
        t_start=t0,
        prior=cfg.prior,
        algo=cfg.algo.name,
        curve_seeds=cfg.curve_seeds,
        decision_steps=decision_steps(args.env, cfg.env_kwargs),
    )
    eval_cb = EvalCallback(
        eval_env,
        n_eval_episodes=args.eval_episodes,
        eval_freq=max(args.eval_freq // cfg.n_envs, 1),
        best_model_save_path=None,
        log_path=str(out),  # evaluations.npz (best/ is replaced whole at each new best)
        deterministic=True,
        callback_on_new_best=SaveCheckpointCallback(out / "best", cfg.algo.name),
        callback_after_eval=tracking,
        verbose=0,
    )
    return eval_cb, tracking


def prepare_out(args: argparse.Namespace) -> Path:
    """Create ``--out`` (emptied if ``--overwrite`` replaces an earlier run: checked before;
    the run's claim marker stays)."""
    from wedge_env.atomic import folder_entries

    out = Path(args.out)
    for entry in folder_entries(out):
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"--out {out}: cannot create ({exc.strerror or exc})") from None
    return out


def start_record(args: argparse.Namespace, cfg: RunConfig) -> dict[str, Any]:
    """The run's metadata, known before training starts."""
    return {
        "status": "running",
        "env_id": args.env,
        "algo": cfg.algo.name,
        "command": "python -m agents.train " + shlex.join(args.argv),
        "seed": args.seed,
        "hyperparams_key": cfg.hp_key,
        "hyperparams_file": cfg.hp_file,
        "variant": args.variant,
        "init_from": args.init_from,
        "train_seeds": [cfg.train_seeds[0], cfg.train_seeds[-1]],
        "eval_callback_seeds": [cfg.eval_seed, cfg.eval_seed + args.eval_episodes - 1],
        "tracking_seeds": [cfg.track_seeds[0], cfg.track_seeds[-1]],
        "curve_seeds": [cfg.curve_seeds[0], cfg.curve_seeds[-1]] if cfg.curve_seeds else None,
        "decision_steps": decision_steps(args.env, cfg.env_kwargs),
        "timesteps_planned": cfg.timesteps,
        "backend": args.backend,
        "hyperparams": cfg.hp,
        "algo_kwargs": cfg.algo_kwargs,
        "frame_stack": cfg.frame_stack,
        "env_kwargs": cfg.eval_kwargs,
        "train_env_kwargs": cfg.env_kwargs,
        "prior": None if cfg.prior is None else cfg.prior.as_dict(),
    }


def write_record(out: Path, record: dict[str, Any]) -> None:
    from wedge_env.atomic import write_text

    write_text(out / "run.json", json.dumps(record, indent=2, default=str))


# --------------------------------------------------------------------------- training
def train(args: argparse.Namespace | None = None, **options: Any) -> TrainingRun:
    """Run one training: ``args`` parsed by :func:`build_parser`, or the options as keywords."""
    if args is None:
        argv = make_argv(**options)
        args = build_parser(raise_errors=True).parse_args(argv)
        args.argv = argv
    elif options:
        raise TypeError("train() takes parsed args or keyword options, not both")
    if not hasattr(args, "argv"):
        args.argv = []
    check_requirements()
    check_args(args)
    import torch

    from wedge_env.atomic import claim_folder

    from .checkpoint import save_checkpoint
    from .envs import find_vec_normalize

    torch.set_num_threads(1)
    cfg = load_config(args)
    venv, eval_env = make_envs(cfg, args)
    claim = None  # --out is held by this run (wedge_env.atomic.claim_folder) until the end
    try:
        model = make_model(cfg, args, venv)
        # SB3's model seeds its env with ``--seed`` (envs S + i, shared by runs S and S + 1):
        # the first reset of the training envs uses the run's own seeds (agents.seeds) instead
        venv.seed(cfg.train_seeds[0])
        claim = claim_folder(args.out)
        out = prepare_out(args)
        record = start_record(args, cfg)
        write_record(out, record)
        try:
            t0 = time.perf_counter()
            eval_cb, tracking = make_callbacks(cfg, args, out, eval_env, t0)
            model.learn(cfg.timesteps, callback=eval_cb, progress_bar=not args.no_progress)
            wall = time.perf_counter() - t0
            vn = find_vec_normalize(venv)
            save_checkpoint(model, vn, out / "final", cfg.algo.name)
        except BaseException as exc:
            write_record(out, {**record, "status": "interrupted", "error": repr(exc)[:500]})
            raise
        record.update(
            status="complete",
            timesteps=int(model.num_timesteps),
            wall_s=wall,
            steps_per_s=model.num_timesteps / wall,
            plant_steps_per_s=model.num_timesteps * record["decision_steps"] / wall,
            vec_env=type(venv.unwrapped).__name__,
            tracking_history=tracking.history,
            best_tracking_score=tracking.best,
        )
        write_record(out, record)
    except BaseException:
        if claim is not None:
            claim.release()
        raise
    finally:
        venv.close()
        eval_env.close()
    with claim:
        if args.export:
            from .export import export_run

            export_run(out, args.export, which="best_rmse")
    return TrainingRun(model, vn, record, out)


def _warm_start(model, venv, spec: str, policy_kwargs: dict[str, Any], trust_pickle: bool):
    """Load weights and normalisation statistics of another run into ``model`` / ``venv``."""
    import torch

    from .checkpoint import load_run
    from .envs import find_vec_normalize

    run_dir, which = split_init_from(spec)
    try:
        old, old_vn, _ = load_run(run_dir, which, trust_pickle=trust_pickle)
    except (ValueError, FileNotFoundError) as exc:
        raise ValueError(f"--init-from {spec}: {exc}") from None
    new_sd = model.policy.state_dict()
    old_sd = old.policy.state_dict()
    if set(old_sd) != set(new_sd):
        raise ValueError(f"--init-from {spec}: a different policy architecture or algorithm")
    sd = {}
    for key, w in old_sd.items():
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


if __name__ == "__main__":
    sys.exit(main())
