"""``wedge-env sweep``: training of any algorithm (``--algo ppo|sac|tqc|recurrentppo``) over
seeds and a small hyperparameter grid, one trial per task on an executor (``serial``,
``process`` or ``ray``, as the benchmark), each trial scored on validation episodes (the
``select`` block of :mod:`agents.seeds`; never the test block).

A trial trains with :func:`agents.train.run` (the ``wedge-env train`` command line:
``--env``, ``--algo``, ``--variant``, ``--seed``, ``--timesteps``, ``--hyperparams K=V ...``,
``--export``), then runs its exported policy on ``--eval-episodes`` seeded episodes from
``--eval-seed0`` (default 5,000,000; never the training or test block) and reports their
``rmse_pct`` (docs/task.md). Without ``--timesteps`` a trial is exactly the yml recipe's
``wedge-env train`` run (its budget, evaluation frequency and validation episodes); with it, a
short trial with :data:`EVALS_PER_TRIAL` evaluations of :data:`TRACK_EPISODES` episodes.
Outputs in ``--out``: ``trials/<trial>/`` (one training run folder per seed and grid point, as
``wedge-env train`` writes it, for ``python -m experiments.rl.rl_results collect`` and
``cell``; ``policy/``; ``trial.json`` written last: the trial is done), ``sweep.csv`` (one row
per trial),
``sweep.md`` (mean and spread over seeds per hyperparameter group) and ``curve_<group>.png``
(the training-time tracking RMSE of every seed of the group against the steps). ``--resume``
skips finished trials.
"""

from __future__ import annotations

import argparse
import itertools
import json
import re
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wedge_env.atomic import FolderError, claim_folder, folder_entries
from wedge_env.atomic import write_text as write_text_atomic
from wedge_env.files import read_json
from wedge_env.registration import checked_env_id

from ..benchmark.executors import (
    EXECUTORS,
    ExecutorUnavailable,
    check_ray_address,
    execute,
    import_ray,
)
from ..benchmark.report import write_csv

#: first evaluation seed: the shared validation block (agents.seeds ``select``): a sweep
#: compares hyperparameters, a choice, so it never reads the test block
EVAL_SEED0 = 5_000_000
#: training-time tracking evaluations per trial (the learning curve's points)
EVALS_PER_TRIAL = 4
#: episodes of each of those evaluations
TRACK_EPISODES = 4


@dataclass(frozen=True)
class Trial:
    """One training: env id (and variant), seed, hyperparameter overrides, budget (None: the yml
    recipe's), validation evaluation, algorithm; ``out``: its folder."""

    env_id: str
    variant: str | None
    seed: int
    hyperparams: tuple[tuple[str, str], ...]
    timesteps: int | None
    eval_episodes: int
    eval_seed0: int
    out: str
    algo: str = "ppo"

    @property
    def group(self) -> str:
        """The hyperparameter group (all seeds of one grid point)."""
        return ",".join(f"{k}={v}" for k, v in self.hyperparams) or "default"

    @property
    def name(self) -> str:
        return re.sub(r"[^A-Za-z0-9_.=-]+", "_", f"{self.group}_seed{self.seed}")


def parse_grid(items: Sequence[str]) -> list[tuple[tuple[str, str], ...]]:
    """``["learning_rate=1e-4,3e-4", "n_epochs=5"]`` -> every combination (ValueError naming
    ``--grid``)."""
    axes = []
    for item in items:
        key, sep, values = item.partition("=")
        vals = [v.strip() for v in values.split(",") if v.strip()]
        if not sep or not key.strip() or not vals:
            raise ValueError(f"--grid: expected KEY=V1,V2,..., got {item!r}")
        axes.append([(key.strip(), v) for v in vals])
    return [tuple(combo) for combo in itertools.product(*axes)] if axes else [()]


def make_trials(args: argparse.Namespace) -> list[Trial]:
    out = Path(args.out) / "trials"
    trials = []
    for hp in parse_grid(args.grid):
        for seed in args.seeds:
            t = Trial(
                args.env,
                args.variant,
                seed,
                hp,
                args.timesteps,
                args.eval_episodes,
                args.eval_seed0,
                "",
                args.algo,
            )
            trials.append(Trial(**{**asdict(t), "out": str(out / t.name)}))
    return trials


def run_trial(trial: Trial) -> dict[str, Any]:
    """Train, export, evaluate on held-out seeds; writes ``trial.json`` last and returns it."""
    from agents import load_policy
    from agents.policy import make_env
    from agents.train import run
    from wedge_env.rollout import run_episode

    out = Path(trial.out)
    shutil.rmtree(out, ignore_errors=True)  # a trial interrupted before its trial.json
    argv = ["--env", trial.env_id, "--algo", trial.algo, "--seed", str(trial.seed)]
    argv += ["--out", str(out), "--no-progress", "--export", str(out / "policy")]
    if trial.timesteps is not None:
        # a short trial: a few training-time evaluations (the learning curve, and the
        # checkpoint that is exported); without --timesteps the recipe's own settings
        argv += ["--timesteps", str(trial.timesteps)]
        argv += ["--eval-freq", str(max(trial.timesteps // EVALS_PER_TRIAL, 1))]
        argv += ["--track-episodes", str(TRACK_EPISODES)]
    if trial.variant:
        argv += ["--variant", trial.variant]
    if trial.hyperparams:
        argv += ["--hyperparams", *(f"{k}={v}" for k, v in trial.hyperparams)]
    t0 = time.perf_counter()
    result = run(argv)
    train_s = time.perf_counter() - t0
    ctrl = load_policy(out / "policy")
    env = make_env(ctrl)
    rmse, terms = [], 0
    for k in range(trial.eval_episodes):
        rec = run_episode(env, ctrl, trial.eval_seed0 + k)
        rmse.append(rec.metrics.rmse_pct)
        terms += bool(rec.termination)
    env.close()
    curve = [
        {"timesteps": int(h["timesteps"]), "rmse_pct_mean": float(h["rmse_pct_mean"])}
        for h in result.record.get("tracking_history", [])
    ]
    doc = {
        "trial": asdict(trial),
        "algo": trial.algo,
        "group": trial.group,
        "seed": trial.seed,
        "timesteps": int(result.record["timesteps"]),
        "train_s": train_s,
        "heldout_rmse_pct_mean": float(np.mean(rmse)),
        "heldout_rmse_pct_max": float(np.max(rmse)),
        "heldout_terminations": terms,
        "heldout_seeds": [trial.eval_seed0, trial.eval_seed0 + trial.eval_episodes - 1],
        "curve": curve,
    }
    write_text_atomic(out / "trial.json", json.dumps(doc, indent=2))
    return doc


#: fields of a trial record read back by ``--resume`` and their types
TRIAL_FIELDS = {
    "group": str,
    "seed": int,
    "timesteps": int,
    "train_s": float,
    "heldout_rmse_pct_mean": float,
    "heldout_rmse_pct_max": float,
    "heldout_terminations": int,
    "heldout_seeds": list,
    "curve": list,
}


def load_trial(trial: Trial) -> dict[str, Any] | None:
    """The finished record of ``trial`` (``None``: none, or one of another configuration);
    ``ValueError`` naming the file and the field for a record that is not a safe trial record
    (:func:`wedge_env.files.read_json`: bounded, env ids registered by wedge_env)."""
    path = Path(trial.out) / "trial.json"
    if not path.is_file():
        return None
    doc = read_json(path, "sweep trial record")
    if not isinstance(doc.get("trial"), dict):
        raise ValueError(f"sweep trial record {path}: field 'trial' must be an object")
    checked_env_id(doc["trial"].get("env_id"), f"sweep trial record {path}", "trial.env_id")
    if doc["trial"] != json.loads(json.dumps(asdict(trial))):
        return None
    for key, kind in TRIAL_FIELDS.items():
        v = doc.get(key)
        ok = isinstance(v, int | float) if kind is float else isinstance(v, kind)
        if isinstance(v, bool) or not ok:
            raise ValueError(f"sweep trial record {path}: field {key!r} must be {kind.__name__}")
    return doc


def summary(docs: Sequence[dict[str, Any]]) -> str:
    """Markdown: per group, held-out RMSE mean over seeds, std, worst, terminations."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for d in docs:
        groups.setdefault(d["group"], []).append(d)
    lines = [
        "| hyperparameters | seeds | validation RMSE % mean over seeds ± std | worst seed mean "
        "| worst episode | terminations | steps |",
        "|---|---:|---|---:|---:|---:|---:|",
    ]
    for g, ds in groups.items():
        m = np.array([d["heldout_rmse_pct_mean"] for d in ds])
        lines.append(
            f"| {g} | {len(ds)} | {m.mean():.2f} ± {m.std():.2f} | {m.max():.2f} "
            f"| {max(d['heldout_rmse_pct_max'] for d in ds):.2f} "
            f"| {sum(d['heldout_terminations'] for d in ds)} | {ds[0]['timesteps']} |"
        )
    return "\n".join(lines)


def curves(docs: Sequence[dict[str, Any]], out: Path) -> list[Path]:
    """``curve_<group>.png``: training-time tracking RMSE vs steps, one line per seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[dict[str, Any]]] = {}
    for d in docs:
        groups.setdefault(d["group"], []).append(d)
    files = []
    for g, ds in groups.items():
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for d in sorted(ds, key=lambda d: d["seed"]):
            c = d["curve"]
            if c:
                x = [p["timesteps"] for p in c]
                ax.plot(
                    x, [p["rmse_pct_mean"] for p in c], marker="o", ms=3, label=f"seed {d['seed']}"
                )
        ax.set_yscale("log")
        ax.set_xlabel("training steps")
        ax.set_ylabel("tracking RMSE % (training-time evaluation)")
        ax.set_title(g, fontsize=9)
        ax.grid(alpha=0.3, which="both")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / f"curve_{re.sub(r'[^A-Za-z0-9_.=-]+', '_', g)}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        files.append(path)
    return files


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(prog: str = "wedge-env sweep") -> argparse.ArgumentParser:
    ap = _Parser(prog=prog, description=__doc__.split("\n\n")[0])
    from agents.algos import ALGOS

    ap.add_argument("--env", default="WedgeClutch-v0", help="registered env id")
    ap.add_argument("--algo", default="ppo", choices=tuple(ALGOS), help="default: ppo")
    ap.add_argument("--variant", help="ppo.yml entry <env>-<variant> (e.g. plain)")
    ap.add_argument("--seeds", default="0,1", help="comma-separated training seeds (default 0,1)")
    ap.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="a hyperparameter axis, repeatable (every combination is a group)",
    )
    ap.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="steps per trial (default: the yml recipe's n_timesteps and evaluation settings)",
    )
    ap.add_argument("--eval-episodes", type=int, default=10, help="held-out episodes per trial")
    ap.add_argument(
        "--eval-seed0", type=int, default=EVAL_SEED0, help="first validation seed (agents.seeds)"
    )
    ap.add_argument("--out", default="runs/sweep", help="output folder")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--overwrite", action="store_true", help="replace the sweep in --out")
    g.add_argument("--resume", action="store_true", help="finish the sweep in --out")
    ap.add_argument("--executor", choices=EXECUTORS, default="process")
    ap.add_argument("--workers", type=int, help="processes (process) or local Ray CPUs (ray)")
    ap.add_argument("--ray-address", metavar="ADDR", help="auto or HOST:PORT; implies ray")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def _check(args: argparse.Namespace) -> None:
    import wedge_env
    from agents.train import check_requirements

    ids = [*wedge_env.SCENARIOS, *wedge_env.SCENARIOS_V1]
    if args.env not in ids:
        raise ValueError(f"--env: not a wedge-env id {args.env!r}; choose from {ids}")
    try:
        args.seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        raise ValueError(f"--seeds: expected integers like 0,1, got {args.seeds!r}") from None
    if not args.seeds or min(args.seeds) < 0:
        raise ValueError(f"--seeds: need seeds >= 0, got {args.seeds}")
    twice = sorted({s for s in args.seeds if args.seeds.count(s) > 1})
    if twice:
        raise ValueError(f"--seeds: seed(s) {twice} given twice (each trial needs its own seed)")
    for flag, v, lo in (
        ("--timesteps", 1 if args.timesteps is None else args.timesteps, 1),
        ("--eval-episodes", args.eval_episodes, 1),
        ("--eval-seed0", args.eval_seed0, 0),
    ):
        if v < lo:
            raise ValueError(f"{flag} must be >= {lo}, got {v}")
    from agents.seeds import MAX_SEED, SEEDS

    if max(args.seeds) >= MAX_SEED:
        raise ValueError(f"--seeds: need seeds < {MAX_SEED} (agents.seeds), got {args.seeds}")
    last = args.eval_seed0 + args.eval_episodes - 1
    for s in (args.eval_seed0, last):
        if SEEDS.blocks["test"].start <= s or s < SEEDS.blocks["eval_cb"].start:
            raise ValueError(
                f"--eval-seed0/--eval-episodes: seeds {args.eval_seed0}-{last} must lie in "
                f"[{SEEDS.blocks['eval_cb'].start}, {SEEDS.blocks['test'].start}) (agents.seeds: "
                "not the training or the test block)"
            )
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    check_requirements()  # the rl extra: 'pip install "wedge-env[rl]"', before --out is made
    for combo in parse_grid(args.grid):
        check_hyperparams(args.env, args.variant, combo, args.algo)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory")
    busy = bool(folder_entries(out))  # a run's claim marker does not count
    if busy and not (args.overwrite or args.resume):
        raise ValueError(f"--out {out} is not empty; pass --overwrite or --resume")
    if args.resume and not (out / "trials").is_dir():
        raise ValueError(f"--resume: {out} holds no sweep to resume (no trials/)")


def check_hyperparams(
    env_id: str, variant: str | None, combo: tuple[tuple[str, str], ...], algo: str = "ppo"
):
    """ValueError naming ``--grid`` if ``wedge-env train`` would refuse these hyperparameters
    (unknown key, wrong type, out of range): checked before any trial starts."""
    from agents.train import build_parser, load_config

    argv = ["--env", env_id, "--algo", algo, "--out", "unused", "--timesteps", "1"]
    argv += ["--variant", variant] if variant else []
    argv += ["--hyperparams", *(f"{k}={v}" for k, v in combo)] if combo else []
    try:
        load_config(build_parser(raise_errors=True).parse_args(argv))
    except ValueError as exc:
        given = ",".join(f"{k}={v}" for k, v in combo) or "(no overrides)"
        raise ValueError(f"--grid {given}: {' '.join(str(exc).split())}") from None


def main(argv: Sequence[str] | None = None, prog: str = "wedge-env sweep") -> int:
    ap = build_parser(prog)
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 0
    executor = "ray" if args.ray_address else args.executor
    try:
        _check(args)
        if executor == "ray":
            import_ray()
            check_ray_address(args.ray_address)
    except (ValueError, ExecutorUnavailable) as exc:
        print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    try:
        claim = claim_folder(args.out)
    except FolderError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    with claim:
        return _run(args, executor, prog)


def _run(args: argparse.Namespace, executor: str, prog: str) -> int:
    out = Path(args.out)
    if args.overwrite:
        shutil.rmtree(out / "trials", ignore_errors=True)
    trials = make_trials(args)
    try:
        docs = {t.name: load_trial(t) for t in trials} if args.resume else {}
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    todo = [t for t in trials if docs.get(t.name) is None]
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=len(trials), initial=len(trials) - len(todo), desc="sweep", unit="trial")

    def on_result(doc: dict[str, Any]) -> None:
        docs[Trial(**doc["trial"]).name] = doc
        if bar is not None:
            bar.update(1)

    try:
        execute(todo, on_result, executor, args.workers, args.ray_address, fn=run_trial)
    except ExecutorUnavailable as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if bar is not None:
            bar.close()
    ordered = [docs[t.name] for t in trials]
    rows = [
        {k: v for k, v in d.items() if k not in ("trial", "curve", "heldout_seeds")}
        for d in ordered
    ]
    write_csv(out / "sweep.csv", rows)
    table = summary(ordered)
    seeds = ordered[0]["heldout_seeds"]
    from agents.seeds import SEEDS

    write_text_atomic(
        out / "sweep.md",
        f"# Sweep: {args.algo} on {args.env}"
        f"{' (' + args.variant + ')' if args.variant else ''}\n\n"
        f"Validation episodes: seeds {seeds[0]}-{seeds[1]} "
        f"({SEEDS.block_of(seeds[0]).name} block, agents.seeds) per trial.\n\n{table}\n",
    )
    files = curves(ordered, out)
    print(table)
    print(
        f"{len(trials)} trials ({len(todo)} run now, {executor}); outputs in {out}/: sweep.csv, "
        f"sweep.md, {len(files)} learning-curve PNGs"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
