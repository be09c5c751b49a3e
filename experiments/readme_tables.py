"""The docs' generated tables, from the result files committed under ``docs/results/``.

``python -m experiments.readme_tables`` rewrites every block between
``<!-- BEGIN generated:NAME -->`` and ``<!-- END generated:NAME -->`` of the pages in
:data:`PAGES` (README.md and the ``docs/`` pages holding tables); ``--check`` only compares and
exits 1 naming the stale pages and blocks. Blocks and their sources:

* ``benchmark``: ``docs/results/benchmark/`` (``benchmark.csv``, ``controllers.csv``,
  ``benchmark_meta.json``: a ``wedge-env benchmark --quick --out docs/results/benchmark`` run):
  the main (10 ms), 1 ms and upper-bound tables; ``benchmark-controllers``: its per-controller
  table (compute per decision, deadline misses);
* ``speed``: ``docs/results/speed.csv`` (one row per measurement of the ``bench_*`` scripts);
* ``rl-cells``: ``docs/results/rl/<env-id>/<algo>-cell.json`` (one row per algorithm and -v1
  id, over its training seeds on the test block: IQM with its 95 % bootstrap interval, share
  meeting the target, the shipped seed; written by ``rl_results cell``,
  :mod:`experiments.rl.cells`);
  ``rl-seeds``: the same files, one row per seed;
* ``rl``: ``docs/results/rl/<env-id>/<algo>-s<seed>-<k>k.json`` (every from-scratch training
  run: validation numbers, steps, wall time, written by :mod:`experiments.rl.rl_results`);
  ``rl-shipped``: the rows of the runs shipped as policies; ``rl-random-levers``: the
  WedgeClutchRandom-v1 PPO runs on the select block with their family points (issue 22's
  levers, :func:`experiments.rl.rl_results.levers_table`);
* ``rl-speed``: ``docs/results/rl/throughput.csv`` (training throughput per algorithm on the
  native vector env, written by :mod:`experiments.speed.bench_agents`);
* ``executors``: ``docs/results/executors.csv`` (wall time of one benchmark configuration per
  executor, written by :mod:`experiments.speed.executor_speed`).

So the prose cites these tables and never repeats their numbers.
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from wedge_env.files import read_json

from .benchmark.report import benchmark_tables, summary_table  # noqa: F401  (summary_table: docs)

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
README = ROOT / "README.md"
#: the pages with generated blocks
PAGES = (
    README,
    *(ROOT / "docs" / f"{name}.md" for name in ("benchmark", "rl", "speed", "running", "task")),
)
BLOCK = re.compile(
    r"(<!-- BEGIN generated:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- END generated:(?P=name) -->)",
    re.S,
)


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


_SUMMARY = ("rmse_pct", "self_lock", "overload", "success")


def _aggregates(rows: Sequence[dict[str, str]]) -> list[dict]:
    """What the summary tables read, per (controller, scenario), from ``benchmark.csv``."""
    groups: dict[tuple[str, str], list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault((r["controller"], r["scenario"]), []).append(r)
    out = []
    for (ctrl, scen), rs in groups.items():
        col = {
            k: np.array([float(r[k]) for r in rs])
            for k in ("rmse_pct", "self_lock", "overload", "success")
        }
        out.append(
            {
                "controller": ctrl,
                "scenario": scen,
                "n": len(rs),
                "rmse_pct_mean": float(col["rmse_pct"].mean()),
                "self_lock_rate": float(col["self_lock"].mean()),
                "overload_rate": float(col["overload"].mean()),
                "success_rate": float(col["success"].mean()),
            }
        )
    return out


def benchmark_block(folder: Path = RESULTS / "benchmark") -> str:
    """The main, upper-bound and per-controller tables of the committed benchmark run, with
    one line saying which run it is."""
    meta = read_json(folder / "benchmark_meta.json", "benchmark metadata file")
    if not meta.get("complete"):
        raise ValueError(f"{folder}: the run is not complete (benchmark_meta.json)")
    rows = _read_csv(folder / "benchmark.csv")
    per_ctrl = _read_csv(folder / "controllers.csv")
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    sensors = ", ".join(f"`{k}={v}`" for k, v in meta["sensors"].items()) or "exact sensors"
    seeds = meta["seeds"]
    git = meta["git"]["commit"] or "unknown"
    head = (
        f"*`wedge-env benchmark --{meta['config']['name']}` started {meta['started_utc']} at "
        f"commit {git[:10]}{' (dirty)' if meta['git']['dirty'] else ''}, executor "
        f"`{meta['executor']}`: {meta['episodes']} episodes + {meta['map_episodes']} "
        f"success-map episodes in {meta['wall_s']['total']:.0f} s{_resumed(meta)}; seeds "
        f"{seeds[0]}-{seeds[-1]}"
        f"; sensors {sensors}{_load(meta)}. Files: `docs/results/benchmark/`.*"
    )
    periods = {r["controller"]: float(r["period_ms"]) for r in per_ctrl if "period_ms" in r}
    tables = benchmark_tables(
        _aggregates(rows),
        None,
        [c for c in meta["controllers"] if c in periods or c in meta.get("not_run", {})],
        scenarios,
        {**_registry_periods(meta["controllers"]), **periods},
        meta.get("not_run", {}),
    )
    return head + "\n\n" + tables


def benchmark_controllers_block(folder: Path = RESULTS / "benchmark") -> str:
    """The per-controller table of the committed benchmark run (``controllers.csv``): the
    decision period, compute per decision (median, p99, max) and the deadline misses."""
    from .benchmark.report import controller_table

    return controller_table(_read_csv(folder / "controllers.csv"))


def _registry_periods(names) -> dict[str, float]:
    """The registry's decision period [ms] of the controllers ``names`` it knows."""
    from .controllers import CONTROLLERS

    return {n: CONTROLLERS[n].period_ms for n in names if n in CONTROLLERS}


def _resumed(meta: dict) -> str:
    """`` (the last of N sessions, resumed at ...)`` for a resumed run, else ``""``."""
    resumed = meta.get("resumed_utc") or []
    if not resumed:
        return ""
    return f" (the last of {len(resumed) + 1} sessions, resumed {resumed[-1]})"


def _load(meta: dict) -> str:
    if "load_avg_1min_start" not in meta:
        return ""
    a, b = meta["load_avg_1min_start"], meta.get("load_avg_1min_end", float("nan"))
    return f"; load average {a:.1f} at the start, {b:.1f} at the end"


def csv_table(path: Path, columns: Sequence[str] | None = None) -> str:
    """A CSV file as a markdown table (all columns, or ``columns``)."""
    rows = _read_csv(path)
    cols = list(columns or rows[0].keys())
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(r[c] for c in cols) + " |" for r in rows]
    return "\n".join(lines)


def speed_block() -> str:
    return csv_table(RESULTS / "speed.csv", ("what", "ours", "reference", "ratio", "measured"))


def executors_block() -> str:
    return csv_table(RESULTS / "executors.csv")


def rl_block(folder: Path = RESULTS / "rl", shipped_only: bool = False) -> str:
    """One row per from-scratch training run, read from ``docs/results/rl/<env>/<algo>.json``
    (:mod:`experiments.rl.rl_results`); a run trained with other env kwargs than the common
    curriculum, or a frame stack, names them after its algorithm. ``shipped_only``: only the
    runs shipped as policies."""
    from .rl.rl_results import settings_of, summaries

    lines = [
        "| env id | algorithm | seed | rmse_pct mean / max (20 held-out seeds) | terminations "
        "| target mean / max | met | validation mean / max | env-steps (1 ms) | wall time "
        "| first held-out mean <= 5 % | shipped as |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in summaries(folder):
        if shipped_only and not m.get("shipped"):
            continue
        # before issue 22: "heldout" (3,000,000+, now the curve block); since: "test" once
        # ``rl_results report`` ran, else the select (validation) numbers
        h = m.get("test") or m.get("heldout") or m["select"]
        t, first = m["target"], m.get("first_heldout_mean_le_5pct")
        v = m["validation"]
        extra = settings_of(m)
        algo = m["algo"] + (f" ({', '.join(extra)})" if extra else "")
        lines.append(
            f"| {m['env_id']} | {algo} | {m['seed']} "
            f"| {h['rmse_pct_mean']:.2f} / {h['rmse_pct_max']:.2f}"
            + (f" ({h['block']}) " if "heldout" not in m else " ")
            + f"| {h['terminations']} | {t['rmse_pct_mean']:g} / {t['rmse_pct_max']:g} "
            f"| {'yes' if h.get('target_met', m['target_met']) else 'no'} "
            f"| {v['rmse_pct_mean']:.2f} / {v['rmse_pct_max']:.2f} "
            f"| {m['plant_steps'] / 1e6:.1f} M "
            f"| {m['wall_s'] / 60:.1f} min | "
            + (
                f"{first['plant_steps'] / 1e6:.2f} M steps, {first['wall_s'] / 60:.1f} min"
                if first
                else "not reached"
            )
            + f" | {m.get('shipped') or '-'} |"
        )
    return "\n".join(lines)


def rl_levers_block(folder: Path = RESULTS / "rl") -> str:
    """The WedgeClutchRandom-v1 PPO runs on the select block with their family points."""
    from .rl.rl_results import levers_table

    return levers_table(folder)


def _ci(ci: list[float] | None) -> str:
    return "(one seed: no CI)" if ci is None else f"[{ci[0]:.2f}, {ci[1]:.2f}]"


def rl_cells_block(folder: Path = RESULTS / "rl", short: bool = False) -> str:
    """One row per (algorithm, -v1 id) cell from ``<env-id>/<algo>-cell.json``
    (:mod:`experiments.rl.cells`); a cell without its file says so (``short``: in one line
    under the table, for the README), one with fewer seeds than issue 22 asks says how many."""
    from .rl.cells import CELL_ENVS, SEEDS_WANTED, cells
    from .rl.rl_results import VARIANT, target_of

    have = {(c["algo"], c["env_id"]): c for c in cells(folder)}
    missing = []
    lines = [
        "| algorithm | env id | training seeds | IQM of the seeds' test mean rmse_pct [95 % CI] "
        "| seeds meeting the target | shipped seed (best on validation): test mean / worst "
        "| wall time per run (median, range) | target mean / worst |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for algo in VARIANT:
        for env_id in CELL_ENVS:
            tm, tx = target_of(env_id)
            c = have.pop((algo, env_id), None)
            if c is None and short:
                missing.append((algo, env_id))
                continue
            if c is None:
                lines.append(
                    f"| {algo} | {env_id} | 0 of {SEEDS_WANTED[algo]} seeds (no cell file) "
                    f"| - | - | - | - | {tm:g} / {tx:g} % |"
                )
                continue
            n, want = c["n_seeds"], c["n_seeds_wanted"]
            s, w = c["shipped"], c["wall_s_per_run"]
            t = s["test"]
            kept = "; not exported: the policy shipped there is as good on validation"
            if str(s.get("ship_decision") or "").startswith("already shipped"):
                kept = ""  # the policy shipped there has this seed's weights
            where = {True: "", False: kept, None: "; not exported (cell without --ship)"}
            lines.append(
                f"| {algo} | {env_id} | {n if n >= want else f'{n} of {want} seeds'} "
                f"| {c['iqm_rmse_pct_mean']:.2f} {_ci(c['iqm_ci95'])} "
                f"| {c['n_meeting_target']} of {n} "
                f"| seed {s['seed']}: {t['rmse_pct_mean']:.2f} / {t['rmse_pct_max']:.2f}"
                + (f" ({t['terminations']} terminations)" if t["terminations"] else "")
                + where[s.get("exported")]
                + f" | {w['median'] / 60:.1f} min ({w['min'] / 60:.1f}-{w['max'] / 60:.1f}) "
                f"| {tm:g} / {tx:g} % |"
            )
    for algo, env_id in have:  # a cell of another id
        raise ValueError(f"{folder}: cell {algo} on {env_id} is not a -v1 cell of the table")
    if missing:
        per = {a: [e for b, e in missing if b == a] for a in dict.fromkeys(a for a, _ in missing)}
        text = "; ".join(
            f"{a} on {'every -v1 id' if len(es) == len(CELL_ENVS) else ', '.join(es)}"
            for a, es in per.items()
        )
        lines += ["", f"No runs yet (no cell file): {text}."]
    return "\n".join(lines)


def rl_seeds_block(folder: Path = RESULTS / "rl") -> str:
    """One row per training seed of every cell file: validation (select) and test numbers."""
    from .rl.cells import cells

    lines = [
        "| algorithm | env id | seed | validation (select) mean / worst | test mean / worst "
        "| test terminations | target met | wall time | env-steps (1 ms) | shipped |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cells(folder):
        for r in c["runs"]:
            v, t = r["select"], r["test"]
            shipped = "yes" if r["seed"] == c["shipped"]["seed"] else "-"
            lines.append(
                f"| {c['algo']} | {c['env_id']} | {r['seed']} "
                f"| {v['rmse_pct_mean']:.2f} / {v['rmse_pct_max']:.2f} "
                f"| {t['rmse_pct_mean']:.2f} / {t['rmse_pct_max']:.2f} | {t['terminations']} "
                f"| {'yes' if t['target_met'] else 'no'} | {r['wall_s'] / 60:.1f} min "
                f"| {r['plant_steps'] / 1e6:.1f} M | {shipped} |"
            )
    return "\n".join(lines)


def rl_speed_block() -> str:
    return csv_table(RESULTS / "rl" / "throughput.csv")


#: generated block name -> its text
def _fade_ekf_block() -> str:
    """docs/task.md's fade-ekf block (the adaptive MPC's EKF on the fade plant)."""
    from .paper.fade_episode import ekf_block

    return ekf_block()


BLOCKS: dict[str, Callable[[], str]] = {
    "benchmark": benchmark_block,
    "benchmark-controllers": benchmark_controllers_block,
    "speed": speed_block,
    "executors": executors_block,
    "rl": rl_block,
    "rl-cells": rl_cells_block,
    "rl-cells-short": lambda: rl_cells_block(short=True),
    "rl-seeds": rl_seeds_block,
    "rl-random-levers": rl_levers_block,
    "rl-shipped": lambda: rl_block(shipped_only=True),
    "rl-speed": rl_speed_block,
    "fade-ekf": _fade_ekf_block,
}


def render(text: str) -> tuple[str, list[str]]:
    """``text`` with every generated block rewritten, and the names of the blocks changed."""
    changed: list[str] = []

    def sub(m: re.Match) -> str:
        name = m.group("name")
        if name not in BLOCKS:
            raise ValueError(f"block generated:{name} has no generator; known: {list(BLOCKS)}")
        body = BLOCKS[name]().rstrip("\n") + "\n"
        if body != m.group("body"):
            changed.append(name)
        return m.group(1) + body + m.group(4)

    return BLOCK.sub(sub, text), changed


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m experiments.readme_tables", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--check", action="store_true", help="only check; exit 1 if a block is stale")
    ap.add_argument(
        "--page",
        type=Path,
        action="append",
        help="a page to rewrite (repeatable; default: README.md and the docs/ pages with tables)",
    )
    args = ap.parse_args(argv)
    stale = []
    for page in args.page or PAGES:
        new, changed = render(page.read_text())
        if args.check:
            stale += [f"{page.name}: {', '.join(changed)}"] if changed else []
            continue
        if changed:
            from wedge_env.atomic import write_text as write_text_atomic

            write_text_atomic(page, new)
        print(f"{page}: rewrote {', '.join(changed) or 'nothing (up to date)'}")
    if args.check:
        if stale:
            print(
                f"generated blocks out of date: {'; '.join(stale)} (run python -m "
                "experiments.readme_tables)",
                file=sys.stderr,
            )
            return 1
        print(f"generated blocks up to date in {len(args.page or PAGES)} pages")
    return 0


if __name__ == "__main__":
    sys.exit(main())
