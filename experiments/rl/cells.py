"""Per-cell RL results: one (algorithm, env id) over its training seeds, scored on the test block.

``python -m experiments.rl.rl_results cell RUN_DIR [RUN_DIR ...] [--ship] [--episodes 100]``
takes the complete, collected (``rl_results collect``: their ``select`` numbers) runs of one
algorithm on one env id, one per training seed, and

1. refuses them unless their seed blocks are clean (:func:`check_seed_blocks`: every recorded
   range in its own block of :mod:`agents.seeds`, no two runs sharing a training or validation
   seed, one run per seed, every run scored on the same ``select`` seeds);
2. picks the cell's shipped policy, its best seed on validation (:func:`ship_choice`: the
   lowest ``select``-block mean, a termination counting 1000 %), and with ``--ship`` exports it
   to ``agents/policies/<variant>/<env-id>`` if nothing is shipped there or it beats the
   shipped policy on the same ``select`` seeds (:func:`cell_ship_decision`). Both happen before
   the test block is opened: no test number reaches them;
3. opens the test block (the first ``--episodes`` seeds from 6,000,000, the env's defaults:
   20 N force noise) and scores every seed's ``best_rmse`` checkpoint there;
4. writes ``docs/results/rl/<env-id>/<algo>-cell.json`` (:func:`summarize_cell`) and
   ``<algo>-cell.csv`` (one row per seed). The json holds numbers, seeds, block names and the
   names of the runs' result files only; :func:`read_cell` checks it when reading.

The statistics (rliable's, Agarwal et al. 2021, for one task): each seed's mean and worst
``rmse_pct`` over the test episodes; the interquartile mean (IQM) of the seeds' means,
``scipy.stats.trim_mean(x, 0.25)`` (with fewer than 4 seeds nothing is trimmed: the mean); its
95 % confidence interval by the stratified bootstrap with one stratum (the cell): resample the
seeds with replacement, the IQM of each resample, the 2.5 and 97.5 percentiles
(``scipy.stats.bootstrap``, ``method="percentile"``, :data:`N_RESAMPLES` resamples, generator
seed :data:`BOOTSTRAP_SEED`; none with one seed); the share of seeds meeting the target
(:data:`experiments.rl.rl_results.TARGETS`) and the wall time of each run.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wedge_env.files import read_json
from wedge_env.registration import checked_env_id

#: bootstrap resamples of the IQM's confidence interval (rliable's default)
N_RESAMPLES = 50_000
#: seed of the bootstrap's random generator (numpy.random.default_rng)
BOOTSTRAP_SEED = 22
#: level of the confidence interval
CONFIDENCE = 0.95
#: training seeds per cell that issue 22 asks for
SEEDS_WANTED = {"ppo": 5, "sac": 3, "tqc": 3, "recurrentppo": 3}
#: the ids of the cells, in table order
CELL_ENVS = (
    "WedgeClutch-v1",
    "WedgeClutchNearCritical-v1",
    "WedgeClutchUnstable-v1",
    "WedgeClutchRandom-v1",
    "WedgeClutchFade-v1",  # issue 24: friction that changes inside the engagement
    "WedgeClutchFadeRandom-v1",
)
#: a cell file's name: ``<algo>-cell.json``
CELL_SUFFIX = "-cell"
#: the name of a run's result file (``rl_results collect``): ``ppo-s3-1401k`` or ``...-run2``
RUN_STEM = re.compile(r"^[a-z0-9]+-s\d{1,3}-\d{1,7}k(-run\d{1,3})?$")
#: a run's recorded seed ranges and the block each must lie in (agents.seeds)
ROLE_BLOCKS = {
    "train_seeds": "train",
    "eval_callback_seeds": "eval_cb",
    "tracking_seeds": "tracking",
    "curve_seeds": "curve",  # shared by every run by design (never a choice)
}


# --------------------------------------------------------------------------- statistics
def _iqm_axis(x: np.ndarray, axis: int = -1) -> np.ndarray:
    from scipy.stats import trim_mean

    return trim_mean(x, 0.25, axis=axis)


def iqm(values: Sequence[float]) -> float:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"IQM needs finite values, got {list(values)!r}")
    return float(_iqm_axis(x))


def iqm_ci(
    values: Sequence[float],
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    confidence: float = CONFIDENCE,
) -> tuple[float, float] | None:
    """The percentile-bootstrap confidence interval of the IQM of ``values`` (seeds resampled
    with replacement); None for fewer than 2 values."""
    from scipy.stats import bootstrap

    x = np.asarray(values, dtype=float)
    iqm(x)  # the checks
    if x.size < 2:
        return None
    if np.all(x == x[0]):  # every resample is the same
        return float(x[0]), float(x[0])
    res = bootstrap(
        (x,),
        _iqm_axis,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


# --------------------------------------------------------------------------- seed blocks
def _range(rec: dict[str, Any], key: str, name: str) -> tuple[int, int] | None:
    r = rec.get(key)
    if r is None:
        return None
    ok = isinstance(r, list) and len(r) == 2
    if not ok or not all(isinstance(v, int) and not isinstance(v, bool) for v in r) or r[0] > r[1]:
        raise ValueError(f"{name}: {key} must be [first, last] integers, got {r!r}")
    return r[0], r[1]


def check_seed_blocks(records: Sequence[dict[str, Any]], names: Sequence[str]) -> None:
    """ValueError naming the run and the seeds unless every recorded seed range of every run lies
    in its block (:data:`ROLE_BLOCKS`), the runs' training seeds differ, and no two runs share a
    training, EvalCallback or tracking seed (runs before the seed protocol of issue 22 did)."""
    from agents.seeds import SEEDS

    spans: list[tuple[int, int, str, str]] = []
    by_seed: dict[int, str] = {}
    for rec, name in zip(records, names, strict=True):
        s = rec.get("seed")
        if s in by_seed:
            raise ValueError(f"{name}: training seed {s} again (also {by_seed[s]}): one run a seed")
        by_seed[s] = name
        for key, block in ROLE_BLOCKS.items():
            r = _range(rec, key, name)
            if r is None:
                if key == "curve_seeds":
                    continue
                raise ValueError(f"{name}: run.json has no {key} (not an agents.seeds run)")
            b = SEEDS.blocks[block]
            if r[0] not in b or r[1] not in b:
                raise ValueError(
                    f"{name}: {key} {r[0]}-{r[1]} lie outside the {block} block "
                    f"{b.start}-{b.stop - 1} (agents.seeds)"
                )
            if key != "curve_seeds":
                spans.append((*r, name, key))
    spans.sort()
    for a, b in zip(spans, spans[1:], strict=False):
        if b[0] <= a[1]:
            raise ValueError(
                f"seed blocks overlap: {a[2]} {a[3]} {a[0]}-{a[1]} and {b[2]} {b[3]} "
                f"{b[0]}-{b[1]} (runs of one cell must be independent)"
            )


# --------------------------------------------------------------------------- shipping
def _validation_score(select: dict[str, Any]) -> float:
    return float(select["rmse_pct_mean"]) + 1000.0 * int(select["terminations"])


def ship_choice(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The row of the seed a cell ships: the lowest ``select``-block mean (a termination counts
    1000 %), ties to the lower seed. Reads each row's ``seed`` and ``select`` only."""
    if not rows:
        raise ValueError("a cell needs at least one run")
    return min(rows, key=lambda r: (_validation_score(r["select"]), r["seed"]))


def cell_ship_decision(
    chosen: dict[str, Any], incumbent: dict[str, Any] | None
) -> tuple[bool, str]:
    """(export?, why) for the chosen seed's ``select`` scores against the policy shipped there
    (scored on the same ``select`` seeds; None: nothing shipped)."""
    if incumbent is None:
        return True, "nothing shipped there"
    if incumbent["seeds"] != chosen["seeds"]:
        raise ValueError("the incumbent was scored on other select seeds")
    c, i = _validation_score(chosen), _validation_score(incumbent)
    if c < i:
        return True, f"select {_fmt(chosen)} < shipped {_fmt(incumbent)}"
    return False, f"select {_fmt(chosen)} >= shipped {_fmt(incumbent)}: kept"


def _fmt(scores: dict[str, Any]) -> str:
    t = int(scores["terminations"])
    return f"mean {scores['rmse_pct_mean']:.3f}" + (f" ({t} terminations)" if t else "")


# --------------------------------------------------------------------------- the cell
def _brief(scores: dict[str, Any]) -> dict[str, Any]:
    keys = ("block", "seeds", "rmse_pct_mean", "rmse_pct_max", "terminations")
    return {k: scores[k] for k in keys}


def summarize_cell(
    env_id: str,
    algo: str,
    rows: Sequence[dict[str, Any]],
    shipped_seed: int,
    n_resamples: int = N_RESAMPLES,
    bootstrap_seed: int = BOOTSTRAP_SEED,
) -> dict[str, Any]:
    """The cell document from per-seed rows (``seed``, ``run``, ``select``, ``test`` scores,
    ``wall_s``, ``env_steps``, ``plant_steps``)."""
    from .rl_results import meets, target_of

    rows = sorted(rows, key=lambda r: r["seed"])
    tm, tx = target_of(env_id)
    runs = []
    for r in rows:
        test = {**_brief(r["test"]), "target_met": meets(r["test"], env_id)}
        test["rmse_pct_per_episode"] = list(r["test"]["rmse_pct_per_episode"])
        runs.append(
            {
                "seed": r["seed"],
                "run": r["run"],
                "select": _brief(r["select"]),
                "test": test,
                "wall_s": round(float(r["wall_s"]), 1),
                "env_steps": int(r["env_steps"]),
                "plant_steps": int(r["plant_steps"]),
            }
        )
    means = [r["test"]["rmse_pct_mean"] for r in runs]
    ci = iqm_ci(means, n_resamples, bootstrap_seed)
    ship = next(r for r in runs if r["seed"] == shipped_seed)
    walls = [r["wall_s"] for r in runs]
    met = sum(r["test"]["target_met"] for r in runs)
    return {
        "kind": "rl-cell",
        "env_id": env_id,
        "algo": algo,
        "seeds": [r["seed"] for r in runs],
        "n_seeds": len(runs),
        "n_seeds_wanted": SEEDS_WANTED[algo],
        "test_block": runs[0]["test"]["block"],
        "test_episodes": len(ship["test"]["rmse_pct_per_episode"]),
        "target": {"rmse_pct_mean": tm, "rmse_pct_max": tx, "terminations": 0, "iqm": tm},
        "iqm_rmse_pct_mean": round(iqm(means), 3),
        "iqm_ci95": None if ci is None else [round(ci[0], 3), round(ci[1], 3)],
        "bootstrap": {
            "method": "percentile; seeds resampled with replacement within the cell "
            "(rliable's stratified bootstrap, one stratum); statistic trim_mean(x, 0.25)",
            "n_resamples": n_resamples,
            "seed": bootstrap_seed,
            "confidence": CONFIDENCE,
        },
        "n_meeting_target": met,
        "share_meeting_target": round(met / len(runs), 3),
        "wall_s_per_run": {
            "median": round(float(np.median(walls)), 1),
            "min": min(walls),
            "max": max(walls),
        },
        "shipped": {
            "seed": shipped_seed,
            "run": ship["run"],
            "rule": "lowest select-block (validation) mean of the cell's seeds",
            "select": ship["select"],
            "test": {k: v for k, v in ship["test"].items() if k != "rmse_pct_per_episode"},
            "exported": None,
            "ship_decision": None,
        },
        "runs": runs,
    }


CSV_COLUMNS = (
    "seed",
    "run",
    "select_rmse_pct_mean",
    "select_rmse_pct_max",
    "select_terminations",
    "test_rmse_pct_mean",
    "test_rmse_pct_max",
    "test_terminations",
    "target_met",
    "wall_s",
    "plant_steps",
    "shipped",
)


def cell_csv(cell: dict[str, Any]) -> str:
    """One row per seed of a cell document."""
    f = io.StringIO()
    w = csv.writer(f, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in cell["runs"]:
        s, t = r["select"], r["test"]
        w.writerow(
            [r["seed"], r["run"], s["rmse_pct_mean"], s["rmse_pct_max"], s["terminations"]]
            + [t["rmse_pct_mean"], t["rmse_pct_max"], t["terminations"], t["target_met"]]
            + [r["wall_s"], r["plant_steps"], r["seed"] == cell["shipped"]["seed"]]
        )
    return f.getvalue()


def cell_path(results: Path, env_id: str, algo: str) -> Path:
    return results / env_id / f"{algo}{CELL_SUFFIX}.json"


def write_cell(cell: dict[str, Any], results: Path) -> Path:
    """``<results>/<env>/<algo>-cell.json`` and ``.csv`` (atomically)."""
    from wedge_env.atomic import write_text

    path = cell_path(results, cell["env_id"], cell["algo"])
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, json.dumps(cell, indent=1) + "\n")
    write_text(path.with_suffix(".csv"), cell_csv(cell))
    return path


def _number(doc: dict[str, Any], key: str, source: str) -> float:
    v = doc.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{source}: field {key!r} must be a finite number, got {v!r}")
    return float(v)


def _scores_ok(doc: Any, source: str) -> None:
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: must be an object")
    for key in ("rmse_pct_mean", "rmse_pct_max", "terminations"):
        _number(doc, key, source)


def read_cell(path: Path) -> dict[str, Any]:
    """A cell document, checked: a wedge_env id, a known algorithm, numbers where numbers
    belong, run names of the result-file form (ValueError naming the file and field)."""
    from .rl_results import VARIANT

    src = f"RL cell result {path}"
    doc = read_json(path, "RL cell result")
    checked_env_id(doc.get("env_id"), src)
    if doc.get("kind") != "rl-cell" or doc.get("algo") not in VARIANT:
        raise ValueError(f"{src}: not a cell file of a known algorithm ({tuple(VARIANT)})")
    if path.name != f"{doc['algo']}{CELL_SUFFIX}.json" or path.parent.name != doc["env_id"]:
        raise ValueError(f"{src}: its env id / algorithm do not match its path")
    for key in ("iqm_rmse_pct_mean", "share_meeting_target", "n_seeds", "n_seeds_wanted"):
        _number(doc, key, src)
    ci = doc.get("iqm_ci95")
    if ci is not None and not (isinstance(ci, list) and len(ci) == 2):
        raise ValueError(f"{src}: field 'iqm_ci95' must be [low, high] or null")
    for v in ci or []:
        _number({"iqm_ci95": v}, "iqm_ci95", src)
    runs = doc.get("runs")
    if not isinstance(runs, list) or not runs or len(runs) != doc["n_seeds"]:
        raise ValueError(f"{src}: field 'runs' must list the n_seeds runs")
    for i, r in enumerate(runs):
        where = f"{src}: runs[{i}]"
        if not isinstance(r, dict) or not isinstance(r.get("run"), str):
            raise ValueError(f"{where}: must be an object naming its run")
        if not RUN_STEM.match(r["run"]):
            raise ValueError(f"{where}: run {r['run']!r} is not a result file name")
        _scores_ok(r.get("select"), f"{where}.select")
        _scores_ok(r.get("test"), f"{where}.test")
        _number(r, "wall_s", where)
        _number(r, "plant_steps", where)
    ship = doc.get("shipped")
    if not isinstance(ship, dict) or ship.get("seed") not in [r.get("seed") for r in runs]:
        raise ValueError(f"{src}: field 'shipped' must name one of its seeds")
    _scores_ok(ship.get("test"), f"{src}: shipped.test")
    if ship.get("exported") not in (True, False, None) or not isinstance(
        ship.get("ship_decision") or "", str
    ):
        raise ValueError(f"{src}: shipped.exported must be true/false/null, ship_decision a text")
    _number(doc.get("wall_s_per_run") or {}, "median", f"{src}: wall_s_per_run")
    return doc


def cells(results: Path) -> list[dict[str, Any]]:
    """Every cell file of ``results``, in table order (algorithm, then env id)."""
    from .rl_results import VARIANT

    docs = [read_cell(p) for p in sorted(results.glob(f"*/*{CELL_SUFFIX}.json"))]
    order = {e: i for i, e in enumerate(CELL_ENVS)}
    algos = list(VARIANT)
    return sorted(docs, key=lambda d: (algos.index(d["algo"]), order.get(d["env_id"], 99)))


# --------------------------------------------------------------------------- the command
def _collected(run_dir: Path, rec: dict[str, Any], results: Path) -> tuple[str, dict[str, Any]]:
    """(stem, result) of ``rl_results collect`` for the run (FileNotFoundError if none)."""
    from .rl_results import collected_path

    path = collected_path(run_dir, rec, results)
    stem = path.stem
    summary = read_json(path, "RL result")
    if "select" not in summary:
        raise ValueError(f"{path}: no select-block numbers (collected before issue 22)")
    _scores_ok(summary["select"], f"{path}: select")
    return stem, summary


def score_on(run_dir: Path, seeds: Sequence[int]) -> dict[str, Any]:
    """A run's ``best_rmse`` checkpoint (exported to a temporary folder) on ``seeds``."""
    from agents.export import evaluate_export, export_run

    from .rl_results import _scores

    with tempfile.TemporaryDirectory() as tmp:
        export_run(run_dir, Path(tmp) / "policy", which="best_rmse", evaluate=False)
        return _scores(evaluate_export(Path(tmp) / "policy", seeds=seeds))


def same_weights(a: Path, b: Path) -> bool:
    """Whether two exported policy folders hold the same arrays (``policy.npz``, no pickle)."""
    from agents.policy import NPZ_NAME

    if not (a / NPZ_NAME).is_file() or not (b / NPZ_NAME).is_file():
        return False
    with (
        np.load(a / NPZ_NAME, allow_pickle=False) as x,
        np.load(b / NPZ_NAME, allow_pickle=False) as y,
    ):
        return set(x.files) == set(y.files) and all(np.array_equal(x[k], y[k]) for k in x.files)


def ship_cell(
    run_dir: Path, chosen_select: dict[str, Any], policy_root: Path | None = None
) -> tuple[bool, str, str]:
    """Export the chosen seed's run to ``<policy_root>/<variant>/<env-id>`` if
    :func:`cell_ship_decision` says so: (exported, why, "variant/env-id"); ``why`` starts with
    ``already shipped`` if the policy there has the chosen run's weights."""
    from agents.checkpoint import read_record
    from agents.export import export_run
    from agents.policy import POLICY_ROOT

    from .rl_results import VARIANT, incumbent_select

    rec = read_record(run_dir)
    name = f"{VARIANT[rec['algo']]}/{rec['env_id']}"
    dest = (policy_root or POLICY_ROOT) / name
    seeds = list(range(chosen_select["seeds"][0], chosen_select["seeds"][1] + 1))
    go, why = cell_ship_decision(chosen_select, incumbent_select(dest, seeds))
    with tempfile.TemporaryDirectory() as tmp:
        if not go:
            export_run(run_dir, Path(tmp) / "policy", which="best_rmse", evaluate=False)
            if same_weights(Path(tmp) / "policy", dest):
                why = "already shipped: the policy there has this run's weights"
            return False, why, name
        export_run(run_dir, Path(tmp) / "policy", which="best_rmse", n_episodes=len(seeds))
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(Path(tmp) / "policy", dest)
    return True, why, name


def _claim(results: Path, env_id: str, stem: str, name: str) -> None:
    """The run results of ``env_id``: only ``stem`` says it is shipped as ``name``."""
    for p in (results / env_id).glob("*.json"):
        if p.stem.endswith(CELL_SUFFIX):
            continue
        rec = read_json(p, "RL result")
        want = name if p.stem == stem else (None if rec.get("shipped") == name else "keep")
        if want != "keep" and rec.get("shipped") != want:
            rec["shipped"] = want
            p.write_text(json.dumps(rec, indent=1) + "\n")


def cell(
    run_dirs: Sequence[str | Path],
    results: Path | None = None,
    n_test: int | None = None,
    ship: bool = False,
    n_resamples: int = N_RESAMPLES,
    policy_root: Path | None = None,
) -> dict[str, Any]:
    """Score a cell's runs on the test block and write its cell file (module docstring)."""
    from agents.checkpoint import is_complete, read_record
    from agents.seeds import SEEDS

    from .rl_results import N_TEST, RL_RESULTS

    results = RL_RESULTS if results is None else results
    n_test = N_TEST if n_test is None else n_test
    dirs = [Path(d) for d in run_dirs]
    if not dirs:
        raise ValueError("cell: give the run folders of one algorithm on one env id")
    recs = [read_record(d) for d in dirs]
    for d, rec in zip(dirs, recs, strict=True):
        if not is_complete(rec):
            raise ValueError(f"{d}: run status {rec.get('status')!r}, not 'complete'")
    kinds = {(r["env_id"], r["algo"]) for r in recs}
    if len(kinds) != 1:
        raise ValueError(f"cell: the runs mix env ids / algorithms {sorted(kinds)}")
    ((env_id, algo),) = kinds
    check_seed_blocks(recs, [str(d) for d in dirs])
    rows = []
    for d, rec in zip(dirs, recs, strict=True):
        stem, summary = _collected(d, rec, results)
        rows.append(
            {
                "dir": d,
                "seed": rec["seed"],
                "run": stem,
                "select": summary["select"],
                "wall_s": summary["wall_s"],
                "env_steps": summary["env_steps"],
                "plant_steps": summary["plant_steps"],
            }
        )
    select_seeds = {tuple(r["select"]["seeds"]) for r in rows}
    if len(select_seeds) != 1 or any(s not in SEEDS.blocks["select"] for s in select_seeds.pop()):
        raise ValueError("cell: the runs were not collected on the same select-block seeds")
    # the shipping rule: validation only, decided before the test block is opened
    chosen = ship_choice([{"seed": r["seed"], "select": r["select"]} for r in rows])
    exported = why = None
    if ship:
        row = next(r for r in rows if r["seed"] == chosen["seed"])
        exported, why, name = ship_cell(row["dir"], row["select"], policy_root)
        if exported:
            _claim(results, env_id, row["run"], name)
    with SEEDS.open_test("rl_results cell"):
        seeds = SEEDS.test(n_test)
        for r in rows:
            r["test"] = score_on(r["dir"], seeds)
    doc = summarize_cell(env_id, algo, rows, chosen["seed"], n_resamples)
    doc["shipped"]["exported"] = exported
    doc["shipped"]["ship_decision"] = why
    write_cell(doc, results)
    return doc


def cell_line(doc: dict[str, Any]) -> str:
    """One line per cell, as the command prints it."""
    ci = doc["iqm_ci95"]
    s = doc["shipped"]
    return (
        f"{doc['algo']} on {doc['env_id']}: {doc['n_seeds']} of {doc['n_seeds_wanted']} seeds, "
        f"IQM {doc['iqm_rmse_pct_mean']:.2f} %"
        + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else " (no CI: one seed)")
        + f" on the {doc['test_block']}; {doc['n_meeting_target']} of {doc['n_seeds']} meet the "
        f"target; shipped seed {s['seed']} (validation): test {s['test']['rmse_pct_mean']:.2f} / "
        f"{s['test']['rmse_pct_max']:.2f} %"
        + (
            f", exported: {s['exported']} ({s['ship_decision']})"
            if s["exported"] is not None
            else ""
        )
    )
