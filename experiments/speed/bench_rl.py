"""Training throughput of every algorithm on the native vector env, side by side in one run,
and what the fast PPO recipe learns in the same compute as the yml entry.

``python -m experiments.speed.bench_rl [--env WedgeClutch-v1] [--algos ppo ppo-fast ...]
[--seconds 30] [--out docs/results/rl/throughput.csv] [--speed-csv docs/results/speed.csv]``
measures throughput; ``--learning CPU_SECONDS`` instead trains each PPO recipe of ``--algos``
from scratch for that much CPU time (``--seeds``, ``--jobs`` recipes at once) and scores the
policy every ``--snapshot`` CPU seconds on the validation ``select`` block (agents.seeds; never
the test block), written to ``--learning-out`` (docs/results/rl/throughput_learning.csv;
its ``load_avg`` is the load when the run's snapshots were scored).

Each row trains through the pieces of ``wedge-env train`` (:func:`agents.train.load_config`,
``make_envs``, ``make_model``: the native ``WedgeClutchVectorEnv`` through the SB3 adapter,
``VecNormalize``, torch 1 thread) with no evaluation in between, until ``--seconds`` of CPU time
of this process have gone by (checked at the start of a rollout, so whole rollouts and their
updates are timed). The table gives env steps (decisions) per wall second and per CPU second,
and plant steps (1 ms) per wall second. The rows run one after the other; on the shared machine
the wall rates depend on the load (printed), the CPU rates much less (one thread each).

Rows: ``ppo`` is the shipped yml entry (the "before"); ``ppo-fast`` the yml entry with
:data:`FAST` on top (the "after", also ``wedge-env train --variant fast``): the same PPO from
scratch, networks, learning rate, gamma, GAE, clipping, normalisation and rollout length per
env. ``--profile`` splits the CPU time of ``learn`` (:data:`PHASES`, written to
``--profile-out``): for the yml entry the PPO update takes about 55 %, the env 25 %, the policy's
forward pass 11 %, the adapter under 1 %. Learning on this task is bound by the number of
gradient steps per second (each costs about 3 ms of fixed Python/torch work plus about 3 us per
sample), so the fast recipe keeps them: 4x the envs cut the env's and the forward pass's cost
per decision 2-3x, minibatches of 256 and 2 epochs give 64 steps per 8192 decisions (the yml
entry: 40 per 2048). Kept for comparison, not run by default: ``ppo-fast-large-batch``
(:data:`FAST_LARGE_BATCH`) had the same decisions per second but 20 steps of 2048 per rollout
and learnt far less per CPU second; ``ppo-batched`` (:data:`BATCHED`, the previous round) had
2.8x the decisions per second and 36 % validation RMSE where the yml entry reached 7 %.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from .speed_csv import add_speed_csv_argument, csv_row, update_speed_csv

ROOT = Path(__file__).resolve().parents[2]
ALGOS = ("ppo", "sac", "tqc", "recurrentppo")
#: the fast PPO recipe (``--hyperparams`` on top of the yml entry; project.yml's variant
#: ``fast``): 128 envs x 64 steps = 8192 decisions per rollout, 32 minibatches of 256, 2 epochs
#: (64 gradient steps per rollout; the yml entry: 2048 decisions, 4 x 512, 10 epochs, 40 steps)
FAST = {"n_envs": 128, "batch_size": 256, "n_epochs": 2}
#: the first fast attempt (issue 22): 3x the decisions per second, but 20 gradient steps of 2048
#: per rollout learnt far less per CPU second (12.9 % against 1.7 % after 75 CPU s)
FAST_LARGE_BATCH = {"n_envs": 128, "batch_size": 2048, "n_epochs": 5}
#: the previous round's throughput settings (kept for comparison, not in the default rows)
BATCHED = {"n_envs": 512, "n_steps": 16, "batch_size": 2048}
#: bench rows: name -> (algorithm, hyperparameter overrides)
ROWS = {
    "ppo": ("ppo", {}),
    "ppo-fast": ("ppo", FAST),
    "ppo-fast-large-batch": ("ppo", FAST_LARGE_BATCH),
    "ppo-batched": ("ppo", BATCHED),
    **{a: (a, {}) for a in ALGOS[1:]},
}
#: the rows run without ``--algos``
DEFAULT_ROWS = ("ppo", "ppo-fast", "sac", "tqc", "recurrentppo")
FIELDS = (
    "algo",
    "settings",
    "env_id",
    "n_envs",
    "env_steps",
    "wall_s",
    "cpu_s",
    "env_steps_per_s",
    "env_steps_per_cpu_s",
    "plant_steps_per_s",
    "load_avg",
)
LEARNING_FIELDS = (
    "recipe",
    "settings",
    "env_id",
    "seed",
    "timesteps",
    "cpu_s",
    "wall_s",
    "val_rmse_pct_mean",
    "val_rmse_pct_max",
    "val_terminations",
    "val_seeds",
    "load_avg",
)
#: the validation mean [%] whose first crossing the learning row reports
TARGET_PCT = 2.0
DEFAULT_OUT = ROOT / "docs" / "results" / "rl" / "throughput.csv"
DEFAULT_LEARNING_OUT = ROOT / "docs" / "results" / "rl" / "throughput_learning.csv"
DEFAULT_PROFILE_OUT = ROOT / "docs" / "results" / "rl" / "throughput_profile.csv"


def settings_of(row: str) -> str:
    """The overrides of bench row ``row`` as ``key=value`` words (``yml`` for none)."""
    return " ".join(f"{k}={v}" for k, v in ROWS[row][1].items()) or "yml"


def build(env_id: str, row: str, seed: int = 0):
    """(model, training env, RunConfig) of bench row ``row`` as ``wedge-env train`` builds them
    (torch with 1 thread)."""
    import torch

    from agents.train import build_parser, check_args, load_config, make_argv, make_envs, make_model

    algo, overrides = ROWS[row]
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        options: dict[str, Any] = dict(
            env=env_id, algo=algo, seed=seed, out=f"{tmp}/r", curve_episodes=0, eval_episodes=1
        )
        if overrides:
            options["hyperparams"] = overrides
        args = build_parser(raise_errors=True).parse_args(make_argv(**options))
        check_args(args)
    cfg = load_config(args)
    venv, eval_env = make_envs(cfg, args)
    eval_env.close()
    return make_model(cfg, args, venv), venv, cfg


def budget_callback(seconds: float, snapshot_every: float | None = None):
    """An SB3 callback that stops ``learn`` at the first rollout start after ``seconds`` of CPU
    time and, every ``snapshot_every`` CPU seconds, keeps a copy of the policy's weights and the
    observation statistics (their copying is not counted); ``.marks``: (timesteps, cpu_s,
    wall_s) at the stop, ``.snapshots``: (timesteps, cpu_s, wall_s, state_dict, obs_rms)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.envs import find_vec_normalize

    class Budget(BaseCallback):
        def __init__(self) -> None:
            super().__init__(0)
            self.stop = False
            self.marks: tuple[int, float, float] | None = None
            self.snapshots: list[tuple[int, float, float, dict, Any]] = []
            self._skip_cpu = self._skip_wall = 0.0

        def _on_training_start(self) -> None:
            self._cpu0, self._wall0 = time.process_time(), time.perf_counter()

        def clocks(self) -> tuple[float, float]:
            cpu = time.process_time() - self._cpu0 - self._skip_cpu
            return cpu, time.perf_counter() - self._wall0 - self._skip_wall

        def _on_rollout_start(self) -> None:
            cpu, wall = self.clocks()
            if snapshot_every and cpu >= snapshot_every * (len(self.snapshots) + 1):
                self.snap(int(self.num_timesteps), cpu, wall)
            if cpu >= seconds and not self.stop:
                self.stop = True
                self.marks = (int(self.num_timesteps), cpu, wall)

        def snap(self, steps: int, cpu: float, wall: float) -> None:
            c0, w0 = time.process_time(), time.perf_counter()
            weights = {k: v.detach().clone() for k, v in self.model.policy.state_dict().items()}
            rms = find_vec_normalize(self.model.get_env()).obs_rms.copy()
            self.snapshots.append((steps, cpu, wall, weights, rms))
            self._skip_cpu += time.process_time() - c0
            self._skip_wall += time.perf_counter() - w0

        def _on_step(self) -> bool:
            return not self.stop

    return Budget()


def measure(env_id: str, row: str, seconds: float) -> dict[str, object]:
    """Throughput of bench row ``row`` (:data:`ROWS`) over about ``seconds`` of CPU time."""
    from agents.train import decision_steps

    model, venv, cfg = build(env_id, row)
    cb = budget_callback(seconds)
    try:
        model.learn(10**12, callback=cb)
    finally:
        venv.close()
    steps, cpu, wall = cb.marks
    d = decision_steps(env_id, cfg.env_kwargs)
    return {
        "algo": row,
        "settings": settings_of(row),
        "env_id": env_id,
        "n_envs": cfg.n_envs,
        "env_steps": steps,
        "wall_s": round(wall, 1),
        "cpu_s": round(cpu, 1),
        "env_steps_per_s": round(steps / wall),
        "env_steps_per_cpu_s": round(steps / cpu),
        "plant_steps_per_s": round(steps * d / wall),
        "load_avg": round(_load(), 1),
    }


#: the phases of ``--profile`` (CPU time of one PPO ``learn``)
PHASES = (
    "env step (wedge_env vector env)",
    "SB3 adapter (agents.sb3_vec)",
    "VecMonitor",
    "VecNormalize",
    "policy forward (collect_rollouts)",
    "rest of collect_rollouts (buffer, GAE, tensors)",
    "gradient updates (PPO.train)",
)
PROFILE_FIELDS = ("algo", "settings", "phase", "cpu_s", "share_pct", "us_per_decision")


def profile_split(env_id: str, row: str, seconds: float) -> list[dict[str, object]]:
    """Where the CPU time of a PPO ``learn`` of bench row ``row`` goes (:data:`PHASES`): each
    layer's ``step`` / ``step_wait``, the policy's forward pass and ``train`` timed from the
    instance (no other code changed), over about ``seconds`` of CPU time."""
    model, venv, _ = build(env_id, row)
    spent = dict.fromkeys(
        ("env", "adapter", "monitor", "normalize", "forward", "collect", "train"), 0.0
    )

    def timed(obj: Any, name: str, key: str) -> None:
        inner = getattr(obj, name)

        def wrapper(*a: Any, **k: Any) -> Any:
            t0 = time.process_time()
            try:
                return inner(*a, **k)
            finally:
                spent[key] += time.process_time() - t0

        setattr(obj, name, wrapper)

    monitor = venv.venv  # VecNormalize -> VecMonitor -> SB3VecEnv -> the vector env
    adapter = monitor.venv
    timed(adapter.venv, "step", "env")
    timed(adapter, "step_wait", "adapter")
    timed(monitor, "step_wait", "monitor")
    timed(venv, "step_wait", "normalize")
    timed(model.policy, "forward", "forward")
    timed(model, "collect_rollouts", "collect")
    timed(model, "train", "train")
    cb = budget_callback(seconds)
    try:
        model.learn(10**12, callback=cb)
    finally:
        venv.close()
    steps = cb.marks[0]
    own = [
        spent["env"],
        spent["adapter"] - spent["env"],
        spent["monitor"] - spent["adapter"],
        spent["normalize"] - spent["monitor"],
        spent["forward"],
        spent["collect"] - spent["normalize"] - spent["forward"],
        spent["train"],
    ]
    total = sum(own)
    return [
        {
            "algo": row,
            "settings": settings_of(row),
            "phase": phase,
            "cpu_s": round(t, 2),
            "share_pct": round(100 * t / total, 1),
            "us_per_decision": round(1e6 * t / steps, 1),
        }
        for phase, t in zip(PHASES, own, strict=True)
    ]


def learning(
    env_id: str, row: str, seconds: float, snapshot: float, seed: int, episodes: int
) -> list[dict[str, object]]:
    """Train bench row ``row`` (a PPO recipe) from scratch for ``seconds`` of CPU time; score
    its policy every ``snapshot`` CPU seconds (and at the end) on ``episodes`` seeds of the
    validation ``select`` block, deterministic actions, the id's evaluation kwargs."""
    from agents.callbacks import batch_policy
    from agents.envs import find_vec_normalize
    from agents.evaluate import rollout_policy, summarize
    from agents.seeds import SEEDS

    model, venv, cfg = build(env_id, row, seed)
    cb = budget_callback(seconds, snapshot)
    try:
        model.learn(10**12, callback=cb)
        if not cb.snapshots or cb.snapshots[-1][0] != cb.marks[0]:
            cb.snap(*cb.marks)  # the end of the budget
    finally:
        venv.close()
    seeds = SEEDS.select(episodes)
    vn = find_vec_normalize(venv)
    rows = []
    for steps, cpu, wall, weights, rms in cb.snapshots:
        model.policy.load_state_dict(weights)
        vn.obs_rms = rms
        s = summarize(
            rollout_policy(
                env_id, seeds, batch_policy(model, len(seeds)), vn.normalize_obs, 1,
                cfg.eval_kwargs, None, native=True,
            )
        )  # fmt: skip
        rows.append(
            {
                "recipe": row,
                "settings": settings_of(row),
                "env_id": env_id,
                "seed": seed,
                "timesteps": steps,
                "cpu_s": round(cpu, 1),
                "wall_s": round(wall, 1),
                "val_rmse_pct_mean": round(s["rmse_pct_mean"], 2),
                "val_rmse_pct_max": round(s["rmse_pct_max"], 2),
                "val_terminations": s["self_lock"] + s["overload"],
                "val_seeds": SEEDS.label(seeds),
                "load_avg": round(_load(), 1),
            }
        )
    return rows


def _load() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:  # pragma: no cover
        return 0.0


def _write(path: str | Path, fields: tuple[str, ...], rows: list[dict[str, object]]) -> None:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out}")


def speed_rows(
    rows: list[dict[str, object]],
    learned: list[dict[str, object]],
    argv: list[str],
) -> list[dict[str, str]]:
    """The speed-table rows of a run: ``bench_rl:ppo-fast`` (decisions per second of the fast
    recipe against the yml entry) and, with learning rows, ``bench_rl:ppo-fast-learning``."""
    by = {r["algo"]: r for r in rows}
    out = []
    if "ppo" in by and "ppo-fast" in by:
        f, y = by["ppo-fast"], by["ppo"]
        loads = sorted({float(r["load_avg"]) for r in (f, y)})
        out.append(
            csv_row(
                "bench_rl",
                "ppo-fast",
                f"PPO `learn` on `{f['env_id']}`, decisions/s: fast recipe (`{f['settings']}` "
                "on the yml entry) (`docs/results/rl/throughput.csv`)",
                f"{f['env_steps_per_s']:,} /s wall, {f['env_steps_per_cpu_s']:,} per CPU s",
                f"yml entry {y['env_steps_per_s']:,} /s wall, {y['env_steps_per_cpu_s']:,} per "
                "CPU s",
                f"{f['env_steps_per_s'] / y['env_steps_per_s']:.1f}x wall, "
                f"{f['env_steps_per_cpu_s'] / y['env_steps_per_cpu_s']:.1f}x CPU",
                argv,
                note="load " + "-".join(f"{x:g}" for x in loads),
            )
        )
    curves = learning_curves(learned)
    if "ppo" in curves and "ppo-fast" in curves:
        f, y = curves["ppo-fast"][-1], curves["ppo"][-1]
        ours, ref = (
            f"{name} {r['val_rmse_pct_mean']:g} / {r['val_rmse_pct_max']:g} % after "
            f"{r['cpu_s']:g} CPU s ({r['timesteps']:,} decisions); <= {TARGET_PCT:g} % "
            + (f"after {t:g} CPU s" if (t := time_to(curves[key], TARGET_PCT)) else "not reached")
            for name, key, r in (("fast recipe", "ppo-fast", f), ("yml entry", "ppo", y))
        )
        tf, ty = time_to(curves["ppo-fast"], TARGET_PCT), time_to(curves["ppo"], TARGET_PCT)
        out.append(
            csv_row(
                "bench_rl",
                "ppo-fast-learning",
                f"PPO from scratch on `{f['env_id']}`, validation RMSE mean / max "
                f"({f['val_seeds']}) against CPU time (`docs/results/rl/throughput_learning.csv`)",
                ours,
                ref,
                f"{f['val_rmse_pct_mean'] / y['val_rmse_pct_mean']:.2f}x the final RMSE"
                + (f", {ty / tf:.2f}x as fast to {TARGET_PCT:g} %" if tf and ty else ""),
                argv,
                note=f"seed {f['seed']}, one seed per recipe",
            )
        )
    return out


def learning_curves(rows: list[dict[str, object]]) -> dict[str, list[dict[str, Any]]]:
    """Per recipe, the snapshots of its first seed in CPU-time order, numbers as numbers."""
    curves: dict[str, list[dict[str, Any]]] = {}
    first: dict[str, str] = {}
    for r in rows:
        name = str(r["recipe"])
        if first.setdefault(name, str(r["seed"])) != str(r["seed"]):
            continue
        curves.setdefault(name, []).append(
            {
                **r,
                "timesteps": int(r["timesteps"]),
                "cpu_s": float(r["cpu_s"]),
                "val_rmse_pct_mean": float(r["val_rmse_pct_mean"]),
                "val_rmse_pct_max": float(r["val_rmse_pct_max"]),
            }
        )
    return {k: sorted(v, key=lambda r: r["cpu_s"]) for k, v in curves.items()}


def time_to(curve: list[dict[str, Any]], pct: float) -> float | None:
    """CPU seconds of the first snapshot of ``curve`` with a validation mean <= ``pct``."""
    return next((r["cpu_s"] for r in curve if r["val_rmse_pct_mean"] <= pct), None)


def merge_learning(path: str | Path, new: list[dict[str, object]]) -> list[dict[str, object]]:
    """The rows of the learning table ``path`` with those of the (recipe, env, seed) runs in
    ``new`` replaced by ``new`` (a run of one recipe keeps the others' earlier rows)."""
    path = Path(path)
    runs = {(str(r["recipe"]), str(r["env_id"]), str(r["seed"])) for r in new}
    old = list(csv.DictReader(path.open(newline=""))) if path.exists() else []
    kept = [r for r in old if (r["recipe"], r["env_id"], r["seed"]) not in runs]
    return [*kept, *new]


def _learning_job(job: tuple) -> list[dict[str, object]]:
    return learning(*job)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.speed.bench_rl", description=__doc__)
    ap.add_argument("--env", default="WedgeClutch-v1")
    ap.add_argument("--algos", nargs="+", default=list(DEFAULT_ROWS), choices=tuple(ROWS))
    ap.add_argument("--seconds", type=float, default=30.0, help="CPU seconds per row")
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    ap.add_argument(
        "--learning",
        type=float,
        default=None,
        metavar="CPU_SECONDS",
        help="instead of throughput: train each PPO recipe of --algos this long and score it",
    )
    ap.add_argument("--snapshot", type=float, default=10.0, help="CPU seconds between scores")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0], help="training seeds")
    ap.add_argument("--episodes", type=int, default=50, help="validation episodes per score")
    ap.add_argument("--jobs", type=int, default=1, help="learning runs at once (processes)")
    ap.add_argument("--learning-out", default=str(DEFAULT_LEARNING_OUT))
    ap.add_argument(
        "--profile",
        action="store_true",
        help="instead of throughput: the CPU split of each PPO row's learn (--profile-out)",
    )
    ap.add_argument("--profile-out", default=str(DEFAULT_PROFILE_OUT))
    add_speed_csv_argument(ap, "bench_rl rows")
    given = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(given)
    for name in ("seconds", "snapshot", "learning"):
        value = getattr(args, name)
        if value is not None and not value > 0:
            ap.error(f"--{name} must be > 0, got {value}")
    if not 1 <= args.episodes <= 1000:
        ap.error(f"--episodes must be in [1, 1000], got {args.episodes}")
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    rows: list[dict[str, object]] = []
    learned: list[dict[str, object]] = []
    if args.profile:
        split = []
        for row in (r for r in args.algos if ROWS[r][0] == "ppo"):
            split += profile_split(args.env, row, args.seconds)
            for r in split[-len(PHASES) :]:
                print(f"{row:10s} {r['phase']:48s} {r['share_pct']:5.1f} % "
                      f"{r['us_per_decision']:7.1f} us/decision")  # fmt: skip
        _write(args.profile_out, PROFILE_FIELDS, split)
    elif args.learning is None:
        for row in args.algos:
            t0 = time.perf_counter()
            rows.append(measure(args.env, row, args.seconds))
            print(rows[-1], f"({time.perf_counter() - t0:.0f} s)", flush=True)
        _write(args.out, FIELDS, rows)
        _print_ratios(rows)
    else:
        recipes = [r for r in args.algos if ROWS[r][0] == "ppo"]
        if not recipes:
            ap.error("--learning compares PPO recipes: name at least one in --algos")
        jobs = [
            (args.env, r, args.learning, args.snapshot, s, args.episodes)
            for s in args.seeds
            for r in recipes
        ]
        if args.jobs > 1:
            with ProcessPoolExecutor(args.jobs, mp_context=get_context("spawn")) as ex:
                results = list(ex.map(_learning_job, jobs))
        else:
            results = [_learning_job(j) for j in jobs]
        for part in results:
            for r in part:
                print(r, flush=True)
        learned = merge_learning(args.learning_out, [r for part in results for r in part])
        _write(args.learning_out, LEARNING_FIELDS, learned)
    if args.speed_csv is not None:
        new = speed_rows(rows, learned, given)
        if new:
            update_speed_csv(args.speed_csv, new)
            print(f"updated {args.speed_csv}", file=sys.stderr)
    return 0


def _print_ratios(rows: list[dict[str, object]]) -> None:
    by = {r["algo"]: r for r in rows}
    if "ppo" in by:
        y = by["ppo"]
        for name, r in by.items():
            if name != "ppo" and ROWS[name][0] == "ppo":
                print(
                    f"{name} / ppo: {r['env_steps_per_s'] / y['env_steps_per_s']:.2f}x decisions "
                    f"per wall s, {r['env_steps_per_cpu_s'] / y['env_steps_per_cpu_s']:.2f}x per "
                    "CPU s"
                )


if __name__ == "__main__":
    sys.exit(main())
