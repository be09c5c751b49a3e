"""RL results from training runs: held-out scores, learning curves, shipped policies.

``python -m experiments.rl_results collect RUN_DIR [RUN_DIR ...] [--ship]`` scores each complete
:mod:`agents.train` run's ``best_rmse`` checkpoint (chosen on the validation seeds) on the 20
held-out seeds (``agents.envs.SEED_BLOCKS["test"]``), and writes ``docs/results/rl/<env-id>/
<algo>-s<seed>.json`` (command, seed, steps, wall time, throughput, validation and held-out
numbers, target met) and ``<algo>-s<seed>.csv`` (the run's ``eval_log.csv``: validation and
held-out rmse over env-steps and wall time). Every run is listed, the ones that miss too. With
``--ship`` a run that meets its target is exported to ``agents/policies/<variant>/<env-id>``
(variant ``plain`` for PPO, else the algorithm's name); of several runs of one algorithm and id,
ship the one with the best validation score (``validation`` in the json), never choose by the
held-out numbers.

``python -m experiments.rl_results plot`` draws ``docs/results/rl/<env-id>.png`` per env: the
held-out mean of every algorithm against plant steps and against wall time.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RL_RESULTS = ROOT / "docs" / "results" / "rl"
#: issue 10's targets on the 20 held-out seeds, rmse_pct (mean, max); 0 terminations always
TARGETS = {"WedgeClutchRandom": (5.0, 10.0)}
DEFAULT_TARGET = (2.0, 5.0)
#: the policy variant directory of an algorithm (agents.policy.VARIANTS)
VARIANT = {"ppo": "plain", "sac": "sac", "tqc": "tqc", "recurrentppo": "recurrentppo"}
#: the level of "first reached" in the learning curve [rmse_pct]
FIRST_LEVEL = 5.0


def target_of(env_id: str) -> tuple[float, float]:
    """(mean, max) rmse_pct target of an env id's family."""
    return TARGETS.get(env_id.split("-")[0], DEFAULT_TARGET)


def _float(row: dict[str, Any], key: str) -> float | None:
    try:
        return float(row[key])
    except (KeyError, TypeError, ValueError):
        return None


def first_reached(history: Sequence[dict[str, Any]], level: float = FIRST_LEVEL) -> dict | None:
    """The first evaluation whose held-out mean is <= ``level`` (plant steps, wall s), or None."""
    for row in history:
        v = _float(row, "heldout_rmse_pct_mean")
        if v is not None and v <= level:
            return {
                "plant_steps": int(row["plant_steps"]),
                "wall_s": round(float(row["wall_s"]), 1),
            }
    return None


def chosen_row(history: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The evaluation that chose ``best_rmse`` (lowest validation mean without terminations)."""
    best, score = None, float("inf")
    for row in history:
        s = float(row["rmse_pct_mean"]) + 1000.0 * (int(row["self_lock"]) + int(row["overload"]))
        if s < score:
            best, score = row, s
    return best


def _repo_path(path: str | None) -> str | None:
    """A shipped hyperparameter file as its path in the repository (``agents/hyperparams/x``)."""
    if path is None:
        return None
    p = Path(path)
    return f"agents/hyperparams/{p.name}" if p.parent.name == "hyperparams" else str(p)


def summarize_run(run_dir: Path, policy_dir: Path) -> dict[str, Any]:
    """Export ``run_dir``'s best_rmse checkpoint into ``policy_dir`` and score it (held out)."""
    from agents.checkpoint import read_record
    from agents.export import export_run

    rec = read_record(run_dir)
    meta = export_run(run_dir, policy_dir, which="best_rmse", evaluate=True)
    ev = meta["evaluation"]
    hist = rec.get("tracking_history") or []
    chosen = chosen_row(hist) or {}
    tm, tx = target_of(rec["env_id"])
    terminations = int(ev["self_lock"]) + int(ev["overload"])
    d = int(rec.get("decision_steps", 1))
    return {
        "env_id": rec["env_id"],
        "algo": rec["algo"],
        "command": rec["command"].replace("python -m agents.train", "wedge-env train", 1),
        "seed": rec["seed"],
        "hyperparams_file": _repo_path(rec.get("hyperparams_file")),
        "decision_steps": d,
        "train_env_kwargs": dict(rec.get("train_env_kwargs") or {}),
        "frame_stack": int(rec.get("frame_stack") or 1),
        "env_steps": int(rec["timesteps"]),
        "plant_steps": int(rec["timesteps"]) * d,
        "wall_s": round(float(rec["wall_s"]), 1),
        "train_plant_steps_per_s": round(int(rec["timesteps"]) * d / float(rec["wall_s"]), 1),
        "chosen_at": {
            "plant_steps": int(chosen.get("plant_steps") or 0),
            "wall_s": round(float(chosen.get("wall_s") or 0.0), 1),
        },
        "validation": {
            "rmse_pct_mean": round(float(chosen.get("rmse_pct_mean", "nan")), 3),
            "rmse_pct_max": round(float(chosen.get("rmse_pct_max", "nan")), 3),
        },
        "first_heldout_mean_le_5pct": first_reached(hist),
        "heldout": {
            "seeds": ev["seeds"],
            "rmse_pct_mean": round(ev["rmse_pct_mean"], 3),
            "rmse_pct_max": round(ev["rmse_pct_max"], 3),
            "terminations": terminations,
            "rmse_pct_per_episode": ev["rmse_pct_per_episode"],
        },
        "target": {"rmse_pct_mean": tm, "rmse_pct_max": tx, "terminations": 0},
        "target_met": bool(
            ev["rmse_pct_mean"] <= tm and ev["rmse_pct_max"] <= tx and terminations == 0
        ),
    }


def collect(run_dir: str | Path, ship: bool = False, results: Path = RL_RESULTS) -> dict:
    """Write ``<results>/<env>/<algo>.json`` + ``.csv`` for a run; export if ``ship`` and met."""
    from agents.policy import POLICY_ROOT

    run_dir = Path(run_dir)
    with tempfile.TemporaryDirectory() as tmp:
        summary = summarize_run(run_dir, Path(tmp) / "policy")
        out = results / summary["env_id"]
        out.mkdir(parents=True, exist_ok=True)
        summary["shipped"] = None
        if ship and summary["target_met"]:
            dest = POLICY_ROOT / VARIANT[summary["algo"]] / summary["env_id"]
            if dest.exists():
                shutil.rmtree(dest)
            shutil.copytree(Path(tmp) / "policy", dest)
            summary["shipped"] = f"{VARIANT[summary['algo']]}/{summary['env_id']}"
    stem = _free_stem(
        out, f"{summary['algo']}-s{summary['seed']}-{round(summary['env_steps'] / 1e3)}k", summary
    )
    if summary["shipped"]:  # the policy folder now holds this run: no other run claims it
        for other in out.glob("*.json"):
            if other.stem != stem:
                rec = json.loads(other.read_text())
                if rec.get("shipped") == summary["shipped"]:
                    rec["shipped"] = None
                    other.write_text(json.dumps(rec, indent=1) + "\n")
    (out / f"{stem}.json").write_text(json.dumps(summary, indent=1) + "\n")
    shutil.copyfile(run_dir / "eval_log.csv", out / f"{stem}.csv")
    return summary


def settings_of(summary: dict) -> list[str]:
    """What a run's training differed in from its id's defaults and the common curriculum: its
    training env kwargs (reward weights, ...) and a frame stack, e.g. ``["w_pre 1.0"]``."""
    from wedge_env.task import TRAINING_ONLY_KWARGS

    out = [
        f"{k} {v:g}" if isinstance(v, int | float) else f"{k} {v}"
        for k, v in sorted((summary.get("train_env_kwargs") or {}).items())
        if k not in TRAINING_ONLY_KWARGS  # the curriculum every -v1 entry shares
    ]
    if int(summary.get("frame_stack") or 1) > 1:
        out.append(f"frame_stack {summary['frame_stack']}")
    return out


def _free_stem(out: Path, stem: str, summary: dict) -> str:
    """``stem``, or ``stem-run<k>`` if another run (another ``wall_s``) with the same algorithm,
    seed and steps already wrote ``stem``: every run is a result of its own, never an
    overwrite."""
    k = 1
    name = stem
    while (out / f"{name}.json").exists():
        old = json.loads((out / f"{name}.json").read_text())
        if old.get("wall_s") == summary.get("wall_s"):  # the same run collected again
            return name
        k += 1
        name = f"{stem}-run{k}"
    return name


def read_curve(path: Path) -> dict[str, list[float]]:
    """The columns of a learning-curve CSV that have numbers, as float lists."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    keys = ("plant_steps", "wall_s", "heldout_rmse_pct_mean", "heldout_rmse_pct_max")
    rows = [r for r in rows if all(_float(r, k) is not None for k in keys)]
    return {k: [float(r[k]) for r in rows] for k in keys}


def plot(results: Path = RL_RESULTS) -> list[Path]:
    """One PNG per env folder of ``results``: every algorithm's held-out curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for env_dir in sorted(p for p in results.iterdir() if p.is_dir()):
        curves = {}
        for c in sorted(env_dir.glob("*.csv")):
            js = c.with_suffix(".json")
            tags = settings_of(json.loads(js.read_text())) if js.exists() else []
            curves[c.stem + (f" ({', '.join(tags)})" if tags else "")] = read_curve(c)
        curves = {k: v for k, v in curves.items() if v["plant_steps"]}
        if not curves:
            continue
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
        for ax, key, label in (
            (axes[0], "plant_steps", "env-steps (1 ms plant steps)"),
            (axes[1], "wall_s", "wall time [s] (2 shared cores)"),
        ):
            for j, (run, c) in enumerate(curves.items()):
                ax.semilogy(c[key], c["heldout_rmse_pct_mean"], f"C{j % 10}-", label=run)
                ax.semilogy(c[key], c["heldout_rmse_pct_max"], f"C{j % 10}:", lw=0.8)
            tm, tx = target_of(env_dir.name)
            ax.axhline(tm, color="k", ls="-.", lw=0.7)
            ax.axhline(tx, color="k", ls="--", lw=0.7)
            ax.set_xlabel(label)
            ax.grid(True, which="both", alpha=0.3)
        axes[0].set_ylabel("rmse_pct, 20 held-out seeds (dotted: max)")
        axes[0].legend(fontsize=8)
        fig.suptitle(f"{env_dir.name}: from scratch (targets dash-dot mean, dashed max)")
        fig.tight_layout()
        path = results / f"{env_dir.name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written


def summaries(results: Path = RL_RESULTS) -> list[dict[str, Any]]:
    """Every ``<env>/<algo>.json`` of ``results``."""
    return [json.loads(p.read_text()) for p in sorted(results.glob("*/*.json"))]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.rl_results", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect", help="score runs on the held-out seeds, write the results")
    c.add_argument("runs", nargs="+")
    c.add_argument("--ship", action="store_true", help="export the runs that meet the target")
    sub.add_parser("plot", help="learning-curve PNGs from docs/results/rl")
    args = ap.parse_args(argv)
    if args.cmd == "collect":
        for run in args.runs:
            try:
                s = collect(run, args.ship)
            except (ValueError, FileNotFoundError) as exc:
                print(f"{run}: {exc}", file=sys.stderr)
                return 2
            h = s["heldout"]
            print(
                f"{s['env_id']} {s['algo']}: {h['rmse_pct_mean']:.2f} / {h['rmse_pct_max']:.2f} % "
                f"({h['terminations']} terminations), target met: {s['target_met']}, "
                f"shipped: {s['shipped']}"
            )
    else:
        for p in plot():
            print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
