"""RL results from training runs: validation scores, learning curves, shipped policies, and
the test-block report.

Seeds follow :mod:`agents.seeds`: a run's ``best_rmse`` checkpoint is chosen on its own tracking
seeds (validation), its learning curve is scored on the curve block, the shipping rule reads the
shared validation block (``select``) only, and the test block is read by ``report`` only.

``python -m experiments.rl.rl_results collect RUN_DIR [RUN_DIR ...] [--ship]`` scores each complete
:mod:`agents.train` run's ``best_rmse`` checkpoint on the first ``--episodes`` (100) seeds of the
``select`` block, and writes ``docs/results/rl/<env-id>/<algo>-s<seed>-<k>k.json`` (command,
seed, steps, wall time, throughput, the chosen checkpoint's tracking numbers ``validation``, the
``select`` numbers, target met on ``select``) and the same stem ``.csv`` (the run's
``eval_log.csv``: validation and curve-block rmse over env-steps and wall time; the columns keep
their old names ``heldout_*``). Every run is listed, the ones that miss too. With ``--ship`` a
run is exported to ``agents/policies/<variant>/<env-id>`` (variant ``plain`` for PPO, else the
algorithm's name) if it meets its target on ``select`` and beats the policy shipped there on the
same ``select`` seeds (:func:`ship_decision`): never by a test or curve number.

``python -m experiments.rl.rl_results report RUN_DIR [RUN_DIR ...] [--episodes 100]`` is the final
report: it scores each run's ``best_rmse`` checkpoint on the test block and adds ``test`` to its
result file (the only command that opens the test block); ``report --shipped`` prints the shipped
from-scratch -v1 policies' numbers there. Result files written before issue 22
hold ``heldout`` numbers on 3,000,000+, which is now the curve block: they keep them, labelled
``curve block (old held-out)`` (it was seen by the shipping rule then).

``python -m experiments.rl.rl_results cell RUN_DIR [RUN_DIR ...] [--ship]``: the per-cell result of
one algorithm's seeds on one env id on the test block (IQM over seeds with its bootstrap
confidence interval, share meeting the target, the shipped seed chosen on validation), written
to ``docs/results/rl/<env-id>/<algo>-cell.json`` + ``.csv`` (:mod:`experiments.rl.cells`).

``python -m experiments.rl.rl_results plot`` draws ``docs/results/rl/<env-id>.png`` per env with a
cell file: per algorithm, the median over the cell's seeds of the curve-block mean with the
interquartile band, against plant steps and against wall time.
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

import numpy as np

from wedge_env.files import read_json

ROOT = Path(__file__).resolve().parents[2]
RL_RESULTS = ROOT / "docs" / "results" / "rl"
#: the targets (issue 22), the one place they are defined: rmse_pct (mean, worst) of a policy
#: over the test block's episodes (100 seeds, 20 N noise), 0 terminations always; the IQM over a
#: cell's seeds has the mean's target. Per env family; every other id (the known geometries
#: WedgeClutch, NearCritical, Unstable) has DEFAULT_TARGET. (Result files written before issue
#: 22 hold issue 10's targets, 2 / 5 % and 5 / 10 % for Random, in their ``target`` field.)
TARGETS = {
    "WedgeClutchRandom": (3.0, 8.0),
    # issue 24: "best from-scratch RL: mean <= 3 %" on the fade plant; worst as for Random
    "WedgeClutchFade": (3.0, 8.0),
    "WedgeClutchFadeRandom": (3.0, 8.0),
}
DEFAULT_TARGET = (1.5, 4.0)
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
    """The first evaluation whose curve-block mean is <= ``level`` (plant steps, wall s), or
    None."""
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


#: episodes of the shared validation block that score a run for the shipping rule
N_SELECT = 100
#: episodes of the test block in the final report (issue 22: at least 100)
N_TEST = 100


def _scores(ev: dict[str, Any]) -> dict[str, Any]:
    """An evaluation summary as stored in a result file (block named)."""
    return {
        "block": ev["block"],
        "seeds": ev["seeds"],
        "rmse_pct_mean": round(ev["rmse_pct_mean"], 3),
        "rmse_pct_max": round(ev["rmse_pct_max"], 3),
        "terminations": int(ev["self_lock"]) + int(ev["overload"]),
        "rmse_pct_per_episode": ev["rmse_pct_per_episode"],
    }


def meets(scores: dict[str, Any], env_id: str) -> bool:
    """Whether ``scores`` (mean, max, terminations) meet ``env_id``'s target."""
    tm, tx = target_of(env_id)
    return bool(
        scores["rmse_pct_mean"] <= tm
        and scores["rmse_pct_max"] <= tx
        and scores["terminations"] == 0
    )


def summarize_run(run_dir: Path, policy_dir: Path, n_select: int = N_SELECT) -> dict[str, Any]:
    """Export ``run_dir``'s best_rmse checkpoint into ``policy_dir`` and score it on the shared
    validation block (``select``): never on the test block."""
    from agents.checkpoint import read_record
    from agents.export import export_run

    rec = read_record(run_dir)
    meta = export_run(run_dir, policy_dir, which="best_rmse", evaluate=True, n_episodes=n_select)
    select = _scores(meta["evaluation"])
    hist = rec.get("tracking_history") or []
    chosen = chosen_row(hist) or {}
    tm, tx = target_of(rec["env_id"])
    d = int(rec.get("decision_steps", 1))
    track = rec.get("tracking_seeds")
    return {
        "env_id": rec["env_id"],
        "algo": rec["algo"],
        "command": rec["command"].replace("python -m agents.train", "wedge-env train", 1),
        "seed": rec["seed"],
        "variant": variant_of(rec),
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
            "block": f"tracking block {track[0]}-{track[1]}" if track else "tracking block",
            "rmse_pct_mean": round(float(chosen.get("rmse_pct_mean", "nan")), 3),
            "rmse_pct_max": round(float(chosen.get("rmse_pct_max", "nan")), 3),
        },
        "first_heldout_mean_le_5pct": first_reached(hist),
        "select": select,
        "target": {"rmse_pct_mean": tm, "rmse_pct_max": tx, "terminations": 0},
        "target_block": "select",
        "target_met": meets(select, rec["env_id"]),
    }


def incumbent_select(dest: Path, seeds: Sequence[int]) -> dict[str, Any] | None:
    """The policy shipped at ``dest`` scored on the same ``select`` seeds (None if none)."""
    if not (dest / "policy.json").is_file():
        return None
    from agents.evaluate import evaluate_controller
    from agents.policy import load_policy
    from agents.seeds import SEEDS

    ctrl = load_policy(dest)
    summary, metrics = evaluate_controller(ctrl, ctrl.env_id, seeds, ctrl.spec.env_kwargs)
    summary["seeds"] = [seeds[0], seeds[-1]]
    summary["block"] = SEEDS.label(list(seeds))
    summary["rmse_pct_per_episode"] = [round(m.rmse_pct, 3) for m in metrics]
    return _scores(summary)


def _select_score(scores: dict[str, Any]) -> float:
    return float(scores["rmse_pct_mean"]) + 1000.0 * int(scores["terminations"])


def ship_decision(summary: dict[str, Any], incumbent: dict[str, Any] | None) -> tuple[bool, str]:
    """(ship?, why): a run ships if it meets its target on ``select`` and scores better there
    than the incumbent on the same seeds. Reads only validation numbers (``select``)."""
    cand = summary["select"]
    if not summary["target_met"]:
        return False, "misses its target on the select block"
    if incumbent is None:
        return True, "meets its target on the select block; nothing shipped there"
    if incumbent["seeds"] != cand["seeds"]:
        raise ValueError("the incumbent was scored on other select seeds")
    if _select_score(cand) < _select_score(incumbent):
        return True, (
            f"select mean {cand['rmse_pct_mean']:.3f} < shipped {incumbent['rmse_pct_mean']:.3f}"
        )
    return False, (
        f"select mean {cand['rmse_pct_mean']:.3f} >= shipped {incumbent['rmse_pct_mean']:.3f}"
    )


def collect(
    run_dir: str | Path, ship: bool = False, results: Path = RL_RESULTS, n_select: int = N_SELECT
) -> dict:
    """Write ``<results>/<env>/<stem>.json`` + ``.csv`` for a run; with ``ship`` export it if
    :func:`ship_decision` says so (validation numbers only)."""
    from agents.policy import POLICY_ROOT

    run_dir = Path(run_dir)
    with tempfile.TemporaryDirectory() as tmp:
        summary = summarize_run(run_dir, Path(tmp) / "policy", n_select)
        out = results / summary["env_id"]
        out.mkdir(parents=True, exist_ok=True)
        summary["shipped"] = None
        dest = POLICY_ROOT / VARIANT[summary["algo"]] / summary["env_id"]
        if ship:
            seeds = range(summary["select"]["seeds"][0], summary["select"]["seeds"][1] + 1)
            inc = incumbent_select(dest, list(seeds)) if summary["target_met"] else None
            go, why = ship_decision(summary, inc)
            summary["ship_decision"] = why
            if go:
                if dest.exists():
                    shutil.rmtree(dest)
                shutil.copytree(Path(tmp) / "policy", dest)
                summary["shipped"] = f"{VARIANT[summary['algo']]}/{summary['env_id']}"
    stem = _free_stem(out, _stem(summary), summary)
    if summary["shipped"]:  # the policy folder now holds this run: no other run claims it
        for other in out.glob("*.json"):
            if other.stem != stem and not other.stem.endswith("-cell"):
                rec = read_json(other, "RL result")
                if rec.get("shipped") == summary["shipped"]:
                    rec["shipped"] = None
                    other.write_text(json.dumps(rec, indent=1) + "\n")
    old = out / f"{stem}.json"
    if old.exists() and "test" in (prev := read_json(old, "RL result")):
        summary["test"] = prev["test"]  # collected again: the report stays
    (out / f"{stem}.json").write_text(json.dumps(summary, indent=1) + "\n")
    shutil.copyfile(run_dir / "eval_log.csv", out / f"{stem}.csv")
    return summary


def settings_of(summary: dict) -> list[str]:
    """What a run's training differed in from its id's defaults and the common curriculum: its
    training env kwargs (reward weights, ...) and a frame stack, e.g. ``["w_pre 1.0"]``."""
    from wedge_env.task import TRAINING_ONLY_KWARGS

    def text(v: Any) -> str:
        if isinstance(v, int | float):
            return f"{v:g}"
        if isinstance(v, dict):  # randomize: field -> (lo, hi)
            return ", ".join(f"{n} {text(r[0])}-{text(r[1])}" for n, r in v.items())
        return str(v)

    out = [
        f"{k} {text(v)}"
        for k, v in sorted((summary.get("train_env_kwargs") or {}).items())
        if k not in TRAINING_ONLY_KWARGS  # the curriculum every -v1 entry shares
    ]
    if int(summary.get("frame_stack") or 1) > 1:
        out.append(f"frame_stack {summary['frame_stack']}")
    v = variant_of(summary)
    return [f"variant {v}", *out] if v else out


def _free_stem(out: Path, stem: str, summary: dict) -> str:
    """``stem``, or ``stem-run<k>`` if another run (another ``wall_s``) with the same algorithm,
    seed and steps already wrote ``stem``: every run is a result of its own, never an
    overwrite."""
    k = 1
    name = stem
    while (out / f"{name}.json").exists():
        old = read_json(out / f"{name}.json", "RL result")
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


def cell_curves(env_dir: Path, cell: dict[str, Any]) -> dict[str, np.ndarray] | None:
    """The learning curve of a cell: at each evaluation its seeds share (the first ``k`` of
    every seed's ``eval_log.csv``, at the same plant steps), the median and the quartiles over
    seeds of the curve-block mean, and the median wall time; None if no seed has a curve."""

    curves = [read_curve(env_dir / f"{r['run']}.csv") for r in cell["runs"]]
    curves = [c for c in curves if c["plant_steps"]]
    if not curves:
        return None
    k = min(len(c["plant_steps"]) for c in curves)
    steps = np.array([c["plant_steps"][:k] for c in curves])
    if not np.all(steps == steps[0]):
        raise ValueError(
            f"{env_dir}: the {cell['algo']} cell's seeds were evaluated at other steps"
        )
    y = np.array([c["heldout_rmse_pct_mean"][:k] for c in curves])
    q25, med, q75 = np.percentile(y, [25, 50, 75], axis=0)
    wall = np.median(np.array([c["wall_s"][:k] for c in curves]), axis=0)
    return {"plant_steps": steps[0], "wall_s": wall, "median": med, "q25": q25, "q75": q75}


def plot(results: Path = RL_RESULTS) -> list[Path]:
    """One PNG per env folder of ``results`` with a cell file: per algorithm, the median over
    the cell's seeds of the curve-block mean (3,000,000+, 20 episodes) with the interquartile
    band, against plant steps and wall time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .cells import cells

    by_env: dict[str, list[dict[str, Any]]] = {}
    for c in cells(results):
        by_env.setdefault(c["env_id"], []).append(c)
    written = []
    for env_id, docs in by_env.items():
        env_dir = results / env_id
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
        for j, doc in enumerate(docs):
            cv = cell_curves(env_dir, doc)
            if cv is None:
                continue
            n = f"{doc['n_seeds']} of {doc['n_seeds_wanted']} seeds"
            for ax, key in ((axes[0], "plant_steps"), (axes[1], "wall_s")):
                ax.fill_between(cv[key], cv["q25"], cv["q75"], color=f"C{j}", alpha=0.25, lw=0)
                ax.semilogy(cv[key], cv["median"], f"C{j}-", label=f"{doc['algo']} ({n})")
        tm, tx = target_of(env_id)
        for ax, label in (
            (axes[0], "env-steps (1 ms plant steps)"),
            (axes[1], "wall time [s] (median over seeds; 2 shared cores)"),
        ):
            ax.axhline(tm, color="k", ls="-.", lw=0.7)
            ax.axhline(tx, color="k", ls="--", lw=0.7)
            ax.set_xlabel(label)
            ax.grid(True, which="both", alpha=0.3)
        axes[0].set_ylabel("rmse_pct mean, 20 curve-block seeds")
        axes[0].legend(fontsize=8)
        fig.suptitle(
            f"{env_id}: from scratch, median over training seeds, band: interquartile range "
            "(targets: dash-dot mean, dashed worst)",
            fontsize=9,
        )
        fig.tight_layout()
        path = results / f"{env_id}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written


def summaries(results: Path = RL_RESULTS) -> list[dict[str, Any]]:
    """Every run's result file ``<env>/<algo>-s<seed>-<k>k.json`` of ``results`` (not the cell
    files)."""
    files = sorted(p for p in results.glob("*/*.json") if not p.stem.endswith("-cell"))
    return [read_json(p, "RL result") for p in files]


def variant_of(rec: dict[str, Any]) -> str | None:
    """A run's hyperparameter variant (``--variant``), None for the algorithm's own entry."""
    v = rec.get("variant")
    return None if v in (None, "", "plain") else str(v)


def _stem(summary: dict[str, Any]) -> str:
    """``<algo>-s<seed>-<k>k``, or ``<algo>-<variant>-s<seed>-<k>k`` for a variant's run."""
    v = variant_of(summary)
    algo = summary["algo"] + (f"-{v}" if v else "")
    return f"{algo}-s{summary['seed']}-{round(summary['env_steps'] / 1e3)}k"


def collected_path(run_dir: Path, rec: dict[str, Any], results: Path = RL_RESULTS) -> Path:
    """The result file ``collect`` wrote for the run of record ``rec`` (FileNotFoundError if
    none): the one lookup of a run's result, for ``report`` and the cells."""
    out = results / rec["env_id"]
    probe = {"algo": rec["algo"], "seed": rec["seed"], "env_steps": int(rec["timesteps"])}
    probe["variant"] = rec.get("variant")
    probe["wall_s"] = round(float(rec["wall_s"]), 1)
    path = out / f"{_free_stem(out, _stem(probe), probe)}.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: not collected yet (no {path}); run collect first")
    return path


def report(run_dir: str | Path, results: Path = RL_RESULTS, n_test: int = N_TEST) -> dict:
    """The final report of a collected run: its best_rmse checkpoint on the test block, added as
    ``test`` to its result file (the only reader of the test block)."""
    from agents.checkpoint import read_record
    from agents.export import evaluate_export, export_run
    from agents.seeds import SEEDS

    run_dir = Path(run_dir)
    rec = read_record(run_dir)
    path = collected_path(run_dir, rec, results)
    summary = read_json(path, "RL result")
    with tempfile.TemporaryDirectory() as tmp:
        export_run(run_dir, Path(tmp) / "policy", which="best_rmse", evaluate=False)
        with SEEDS.open_test("rl_results report"):
            seeds = SEEDS.test(n_test)
            ev = evaluate_export(Path(tmp) / "policy", seeds=seeds)
    summary["test"] = _scores(ev)
    summary["test"]["target_met"] = meets(summary["test"], rec["env_id"])
    path.write_text(json.dumps(summary, indent=1) + "\n")
    return summary


#: the family points of an id (issue 22: a Random-v1 policy's mean at alpha 5.5 and 11 deg,
#: <= 5 %): the angle fixed, the id's other draws (mu_c 0.10-0.14) as in the id
POINTS: dict[str, tuple[dict[str, float], ...]] = {
    "WedgeClutchRandom-v1": ({"alpha_deg": 5.5}, {"alpha_deg": 11.0}),
}
#: the mean rmse_pct a Random policy must reach at each family point
POINT_TARGET = 5.0
#: select-block episodes per family point
N_POINT = 50


def point_label(point: dict[str, float]) -> str:
    """``{"alpha_deg": 5.5}`` -> ``"alpha_deg 5.5"`` (the key in a result file)."""
    return ", ".join(f"{k} {v:g}" for k, v in point.items())


def point_kwargs(env_id: str, env_kwargs: dict[str, Any], point: dict[str, float]) -> dict:
    """The env kwargs of ``env_id`` at a family ``point``: the point's fields fixed (not drawn),
    the id's other ``randomize`` draws kept."""
    import gymnasium as gym

    import wedge_env  # noqa: F401  (registers the ids)

    drawn = dict(gym.spec(env_id).kwargs.get("randomize") or {})
    rest = {k: v for k, v in drawn.items() if k not in point}
    return {**env_kwargs, **point, "randomize": rest or None}


def score_points(
    run_dir: str | Path, results: Path = RL_RESULTS, n: int = N_POINT
) -> dict[str, Any]:
    """A collected run's ``best_rmse`` policy at its id's family points (:data:`POINTS`), each on
    the first ``n`` seeds of the select (validation) block; added as ``select_points`` to its
    result file. Never the test block."""
    from agents.checkpoint import read_record
    from agents.evaluate import evaluate_controller
    from agents.export import export_run
    from agents.policy import load_policy
    from agents.seeds import SEEDS

    run_dir = Path(run_dir)
    rec = read_record(run_dir)
    if rec["env_id"] not in POINTS:
        raise ValueError(f"{run_dir}: {rec['env_id']} has no family points (POINTS)")
    path = collected_path(run_dir, rec, results)
    summary = read_json(path, "RL result")
    seeds = SEEDS.select(n)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        export_run(run_dir, Path(tmp) / "policy", which="best_rmse", evaluate=False)
        ctrl = load_policy(Path(tmp) / "policy")
        for point in POINTS[rec["env_id"]]:
            kwargs = point_kwargs(rec["env_id"], ctrl.spec.env_kwargs, point)
            ev, metrics = evaluate_controller(ctrl, ctrl.env_id, seeds, kwargs)
            ev |= {"seeds": [seeds[0], seeds[-1]], "block": SEEDS.label(seeds)}
            ev["rmse_pct_per_episode"] = [round(m.rmse_pct, 3) for m in metrics]
            out[point_label(point)] = _scores(ev) | {
                "target_met": bool(ev["rmse_pct_mean"] <= POINT_TARGET)
            }
    summary["select_points"] = out
    path.write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def levers_table(results: Path = RL_RESULTS, env_id: str = "WedgeClutchRandom-v1") -> str:
    """One row per PPO run of ``env_id`` scored on the select block (the plain entry and every
    variant): its settings, steps, wall time, select mean / worst and the family points (issue
    22's levers: history, a wider training family, a privileged critic)."""
    rows = [
        m
        for m in summaries(results)
        if m["env_id"] == env_id and m["algo"] == "ppo" and "select" in m
    ]
    rows.sort(key=lambda m: (variant_of(m) or "", m["seed"], m["wall_s"]))
    labels = [point_label(p) for p in POINTS.get(env_id, ())]
    tm, tx = target_of(env_id)
    lines = [
        "| variant | settings | seed | env-steps | wall time | select mean / worst "
        f"(target {tm:g} / {tx:g} %) | "
        + " | ".join(f"{lab}: mean / worst (target mean {POINT_TARGET:g} %)" for lab in labels)
        + " |",
        "|---|---|---|---|---|---|" + "---|" * len(labels),
    ]
    for m in rows:
        sel, pts = m["select"], m.get("select_points") or {}
        cells = [
            f"{pts[lab]['rmse_pct_mean']:.2f} / {pts[lab]['rmse_pct_max']:.2f}"
            if lab in pts
            else "not scored"
            for lab in labels
        ]
        extra = [x for x in settings_of(m) if not x.startswith("variant ")]
        lines.append(
            f"| {variant_of(m) or 'plain'} | {', '.join(extra) or '-'} | {m['seed']} "
            f"| {m['env_steps'] / 1e6:.2f} M | {m['wall_s'] / 60:.1f} min "
            f"| {sel['rmse_pct_mean']:.2f} / {sel['rmse_pct_max']:.2f}"
            + (f" ({sel['terminations']} terminations)" if sel["terminations"] else "")
            + " | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines)


#: the from-scratch policy variants whose -v1 policies the shipped report scores
FROM_SCRATCH = ("plain", "sac", "tqc", "recurrentppo")


def report_shipped(n_test: int = N_TEST) -> list[dict[str, Any]]:
    """The final report of the shipped from-scratch -v1 policies: each on the first ``n_test``
    seeds of the test block (their own env kwargs, as exported); one row each."""
    from agents.evaluate import evaluate_controller
    from agents.policy import load_policy, shipped_policies
    from agents.seeds import SEEDS

    rows = []
    with SEEDS.open_test("rl_results report --shipped"):
        seeds = SEEDS.test(n_test)
        for variant in FROM_SCRATCH:
            for env_id in (e for e in shipped_policies(variant) if e.endswith("-v1")):
                ctrl = load_policy(f"{variant}/{env_id}")
                ev, metrics = evaluate_controller(ctrl, env_id, seeds, ctrl.spec.env_kwargs)
                ev |= {"seeds": [seeds[0], seeds[-1]], "block": SEEDS.label(seeds)}
                ev["rmse_pct_per_episode"] = [round(m.rmse_pct, 3) for m in metrics]
                row = {"policy": f"{variant}/{env_id}", **_scores(ev)}
                row["target_met"] = meets(row, env_id)
                rows.append(row)
    return rows


def _run_line(s: dict, h: dict, met) -> str:
    """One run's score on a block, as ``collect`` and ``report`` print it."""
    return (
        f"{s['env_id']} {s['algo']} seed {s['seed']}: {h['rmse_pct_mean']:.2f} / "
        f"{h['rmse_pct_max']:.2f} % ({h['terminations']} terminations) on the "
        f"{h['block']}, target met: {met}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.rl.rl_results", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect", help="score runs on the select (validation) block")
    c.add_argument("runs", nargs="+")
    c.add_argument("--ship", action="store_true", help="export the runs the shipping rule picks")
    c.add_argument("--episodes", type=int, default=N_SELECT, help="select-block episodes")
    r = sub.add_parser("report", help="the final report: collected runs on the test block")
    r.add_argument("runs", nargs="*")
    r.add_argument("--episodes", type=int, default=N_TEST, help="test-block episodes")
    r.add_argument(
        "--shipped", action="store_true", help="score the shipped -v1 policies (no runs needed)"
    )
    k = sub.add_parser("cell", help="a cell's seeds on the test block: IQM, CI, shipped seed")
    k.add_argument("runs", nargs="+", help="the run folders of one algorithm on one env id")
    k.add_argument("--ship", action="store_true", help="export the seed best on validation")
    k.add_argument("--episodes", type=int, default=N_TEST, help="test-block episodes")
    sub.add_parser("plot", help="learning-curve PNGs from docs/results/rl")
    q = sub.add_parser("points", help="collected runs at their id's family points (select)")
    q.add_argument("runs", nargs="+")
    q.add_argument("--episodes", type=int, default=N_POINT, help="select-block episodes each")
    args = ap.parse_args(argv)
    if args.cmd in ("collect", "report", "cell", "points") and not 1 <= args.episodes <= 1000:
        print(f"--episodes must be in [1, 1000], got {args.episodes}", file=sys.stderr)
        return 2
    if args.cmd == "collect":
        for run in args.runs:
            try:
                s = collect(run, args.ship, n_select=args.episodes)
            except (ValueError, FileNotFoundError) as exc:
                print(f"{run}: {exc}", file=sys.stderr)
                return 2
            print(f"{_run_line(s, s['select'], s['target_met'])}, shipped: {s['shipped']}")
    elif args.cmd == "report":
        if not args.runs and not args.shipped:
            print("report: give RUN_DIRs or --shipped", file=sys.stderr)
            return 2
        for row in report_shipped(args.episodes) if args.shipped else []:
            print(
                f"{row['policy']}: {row['rmse_pct_mean']:.2f} / {row['rmse_pct_max']:.2f} % "
                f"({row['terminations']} terminations) on the {row['block']}, "
                f"target met: {row['target_met']}"
            )
        for run in args.runs:
            try:
                s = report(run, n_test=args.episodes)
            except (ValueError, FileNotFoundError) as exc:
                print(f"{run}: {exc}", file=sys.stderr)
                return 2
            print(_run_line(s, s["test"], s["test"]["target_met"]))
    elif args.cmd == "cell":
        from .cells import cell, cell_line

        try:
            doc = cell(args.runs, n_test=args.episodes, ship=args.ship)
        except (ValueError, FileNotFoundError) as exc:
            print(f"cell: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
        print(cell_line(doc))
    elif args.cmd == "points":
        for run in args.runs:
            try:
                s = score_points(run, n=args.episodes)
            except (ValueError, FileNotFoundError) as exc:
                print(f"{run}: {exc}", file=sys.stderr)
                return 2
            for label, h in s["select_points"].items():
                print(f"{_run_line(s, h, h['target_met'])} ({label})")
    else:
        for p in plot():
            print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
