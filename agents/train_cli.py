"""The command line of :mod:`agents.train` (``python -m agents.train``, ``wedge-env train``):
the parser, the checks of the arguments (before any file is touched), keyword options as a
command line, and ``run`` / ``main``. The training itself is :func:`agents.train.train`.

Invalid arguments exit with code 2 and one line naming the argument (``main``); from Python,
``build_parser(raise_errors=True)`` and :func:`check_args` raise ``ValueError``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .train import TrainingRun

#: the parser's description (the first line of agents.train's docstring)
DESCRIPTION = (
    "Train an agent on a wedge-clutch scenario: PPO, or SAC / TQC / RecurrentPPO by ``--algo``."
)
#: rollout steps between evaluations (per env: divided by n_envs)
DEFAULT_EVAL_FREQ = 100_000
#: the same for ids whose env step holds the action for several plant steps (-v1: 250k plant steps)
DEFAULT_EVAL_FREQ_DECISIONS = 25_000
#: modules of the ``rl`` extra that training needs


class _Parser(argparse.ArgumentParser):
    """Errors as one line ``prog: error: message`` (exit 2), or ``ValueError`` if asked."""

    def __init__(self, *args, raise_errors: bool = False, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.raise_errors = raise_errors

    def error(self, message: str):
        if self.raise_errors:
            raise ValueError(message)
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser(prog: str = "agents.train", raise_errors: bool = False) -> argparse.ArgumentParser:
    from .algos import ALGOS

    ap = _Parser(prog=prog, description=DESCRIPTION, raise_errors=raise_errors)
    ap.add_argument("--env", required=True, help="registered env id, e.g. WedgeClutch-v0")
    ap.add_argument("--algo", default="ppo", choices=tuple(ALGOS), help="default: ppo")
    ap.add_argument("--timesteps", type=int, default=None, help="default: n_timesteps of the yml")
    ap.add_argument(
        "--seed",
        type=int,
        default=0,
        help="run seed in [0, 1000): its own training env seeds (1000 S + i) and validation seeds "
        "(agents.seeds)",
    )
    ap.add_argument("--out", required=True, help="output directory (new or empty)")
    ap.add_argument(
        "--overwrite", action="store_true", help="replace an earlier training run in --out"
    )
    ap.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--hyperparams-file", default=None, help="default: agents/hyperparams/ppo.yml")
    ap.add_argument(
        "--variant",
        default=None,
        help="use the yml entry '<env>-<variant>' instead of '<env>' (e.g. 'plain': plain PPO, "
        "no physics prior)",
    )
    ap.add_argument("--backend", default="auto", choices=("auto", "native", "dummy", "sync"))
    ap.add_argument(
        "--eval-freq",
        type=int,
        default=None,
        help=f"env steps between evaluations (default {DEFAULT_EVAL_FREQ}; "
        f"{DEFAULT_EVAL_FREQ_DECISIONS} for ids with decision_steps > 1)",
    )
    ap.add_argument("--eval-episodes", type=int, default=4, help="EvalCallback episodes")
    ap.add_argument(
        "--track-episodes",
        type=int,
        default=10,
        help="validation episodes scored every evaluation (they choose best_rmse)",
    )
    ap.add_argument(
        "--curve-episodes",
        type=int,
        default=20,
        help="curve-block episodes scored every evaluation for the learning curve only "
        "(0: none; agents.seeds)",
    )
    ap.add_argument("--tensorboard", default=None, help="TensorBoard log dir (if installed)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--export", default=None, help="export the best_rmse policy to this dir")
    ap.add_argument(
        "--init-from",
        default=None,
        metavar="RUN_DIR[:which]",
        help="warm start: weights and VecNormalize statistics of a run of your own (which: "
        "best_rmse|best|final; same algorithm, architecture and frame stack); log_std is reset "
        "to log_std_init",
    )
    ap.add_argument(
        "--trust-pickle",
        action="store_true",
        help="let --init-from read SB3 pickle files (model.zip, vecnormalize.pkl), which can run "
        "code: only for runs of your own",
    )
    ap.add_argument("--verbose", type=int, default=0)
    return ap


def split_init_from(spec: str) -> tuple[Path, str]:
    run_dir, _, which = spec.partition(":")
    return Path(run_dir), which or "best_rmse"


def check_args(args: argparse.Namespace) -> None:
    """Validate the arguments without touching any file (ValueError naming the argument)."""
    import gymnasium as gym

    import wedge_env  # noqa: F401
    from wedge_env.atomic import folder_entries

    from .algos import get_algo
    from .checkpoint import CHECKPOINTS, LEGACY_PICKLES, SB3_MODEL, WEIGHTS, read_record
    from .envs import MAX_TRAIN_SEED
    from .train import decision_steps

    get_algo(args.algo)
    if args.env not in gym.registry or not args.env.startswith("WedgeClutch"):
        ids = sorted(k for k in gym.registry if k.startswith("WedgeClutch"))
        raise ValueError(f"--env: unknown env id {args.env!r}; registered: {', '.join(ids)}")
    if not 0 <= args.seed < MAX_TRAIN_SEED:
        raise ValueError(f"--seed must be in [0, {MAX_TRAIN_SEED}), got {args.seed}")
    if args.timesteps is not None and args.timesteps < 1:
        raise ValueError(f"--timesteps must be >= 1, got {args.timesteps}")
    if args.eval_freq is None:
        d = decision_steps(args.env, {})
        args.eval_freq = DEFAULT_EVAL_FREQ if d == 1 else DEFAULT_EVAL_FREQ_DECISIONS
    if args.eval_freq < 1:
        raise ValueError(f"--eval-freq must be >= 1, got {args.eval_freq}")
    from .seeds import MAX_EPISODES

    for name in ("eval_episodes", "track_episodes"):
        if not 1 <= getattr(args, name) <= MAX_EPISODES:
            value = getattr(args, name)
            flag = f"--{name.replace('_', '-')}"
            raise ValueError(f"{flag} must be in [1, {MAX_EPISODES}], got {value}")
    if not 0 <= args.curve_episodes <= MAX_EPISODES:
        raise ValueError(
            f"--curve-episodes must be in [0, {MAX_EPISODES}], got {args.curve_episodes}"
        )
    if args.hyperparams_file is not None and not Path(args.hyperparams_file).is_file():
        raise ValueError(f"--hyperparams-file: no such file {args.hyperparams_file!r}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory")
    if folder_entries(out):  # a running training's claim marker alone does not count
        if not args.overwrite:
            raise ValueError(f"--out {out}: not empty; pass --overwrite to replace the run there")
        if not (out / "run.json").is_file():
            raise ValueError(f"--out {out}: not empty and not a training run; refusing to delete")
    for option, path in (("--out", out), ("--export", args.export)):
        if path is None:
            continue
        parent = next(p for p in (Path(path), *Path(path).parents) if p.exists())
        if not parent.is_dir() or not _writable(parent):
            raise ValueError(f"{option} {path}: cannot write into {parent}")
    if args.init_from:
        run_dir, which = split_init_from(args.init_from)
        if which not in CHECKPOINTS:
            raise ValueError(f"--init-from: checkpoint must be one of {tuple(CHECKPOINTS)}")
        if not (run_dir / "run.json").is_file():
            raise ValueError(f"--init-from {args.init_from}: not a training run (no run.json)")
        try:
            read_record(run_dir)  # before anything is built: its env id, sizes, fields
        except (ValueError, FileNotFoundError) as exc:
            raise ValueError(f"--init-from {args.init_from}: {exc}") from None
        sub = run_dir / CHECKPOINTS[which]
        safe = (sub / WEIGHTS).is_file()
        pickled = (sub / SB3_MODEL).is_file() or (run_dir / LEGACY_PICKLES[which][0]).is_file()
        if not safe and not (pickled and args.trust_pickle):
            hint = " (its pickle files need --trust-pickle)" if pickled else ""
            raise ValueError(f"--init-from {args.init_from}: no checkpoint {which!r}{hint}")
        if args.overwrite and run_dir.resolve() == out.resolve():
            raise ValueError("--init-from and --out are the same directory")


def _writable(directory: Path) -> bool:
    import os

    return os.access(directory, os.W_OK | os.X_OK)


def make_argv(**options: Any) -> list[str]:
    """The command line of keyword options (``timesteps=1000`` -> ``--timesteps 1000``;
    ``hyperparams`` a mapping or ``key=value`` strings; flags ``True``/``False``)."""
    actions = {a.dest: a for a in build_parser()._actions if a.dest != "help"}
    argv: list[str] = []
    for key, value in options.items():
        if key not in actions:
            raise TypeError(f"train() got an unknown option {key!r}")
        flag = actions[key].option_strings[0]
        if actions[key].nargs == 0:
            argv += [flag] if value else []
        elif key == "hyperparams":
            items = value.items() if isinstance(value, dict) else None
            text = [f"{k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in items or ()]
            argv += [flag, *(text if items is not None else map(str, value))]
        elif value is not None:
            argv += [flag, str(value)]
    return argv


def run(argv: Sequence[str], prog: str = "agents.train") -> TrainingRun:
    """Parse ``argv`` (the command line without the program name) and train."""
    from .train import train

    argv = list(argv)
    args = build_parser(prog).parse_args(argv)
    args.argv = argv
    return train(args)


def main(argv: Sequence[str] | None = None, prog: str = "agents.train") -> int:
    """Command-line entry: 0 after a training, 2 with one line on stderr for a bad argument."""
    argv = sys.argv[1:] if argv is None else argv
    try:
        result = run(argv, prog)
    except (ValueError, FileNotFoundError) as exc:
        print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    rec = result.record
    print(
        f"trained {rec['env_id']} ({rec['algo']}) seed {rec['seed']}: {rec['timesteps']} steps "
        f"in {rec['wall_s']:.0f} s ({rec['steps_per_s']:.0f} steps/s) -> {result.out}"
    )
    return 0
