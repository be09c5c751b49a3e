"""Benchmark reports: aggregates over seeds, markdown tables, the success-map cells, CSV."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .runner import Result
from .scenarios import grid_params, grid_scenario


def _fmt(x: float, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if math.isinf(x):
        return "never"
    if abs(x) >= 1000:
        return f"{x:.0f}"
    return f"{x:.{digits}f}"


def aggregate(results: Sequence[Result]) -> list[dict[str, Any]]:
    """Mean and spread over seeds per (controller, scenario), in sweep order."""
    groups: dict[tuple[str, str], list[Result]] = {}
    for r in results:
        groups.setdefault((r.controller, r.scenario), []).append(r)
    out = []
    for (ctrl, scen), rs in groups.items():
        col = {k: np.array([r.row[k] for r in rs], dtype=float) for k in _NUMERIC}
        settle = col["settle_s"]
        settled = settle[np.isfinite(settle)]
        us = np.concatenate([r.compute_s for r in rs]) * 1e6
        out.append(
            {
                "controller": ctrl,
                "scenario": scen,
                "n": len(rs),
                "success_rate": float(col["success"].mean()),
                "rmse_pct_mean": float(col["rmse_pct"].mean()),
                "rmse_pct_std": float(col["rmse_pct"].std()),
                "rmse_pct_min": float(col["rmse_pct"].min()),
                "rmse_pct_max": float(col["rmse_pct"].max()),
                "rmse_n_mean": float(col["rmse_n"].mean()),
                "rmse_n_std": float(col["rmse_n"].std()),
                "overshoot_pct_mean": float(col["overshoot_pct"].mean()),
                "overshoot_pct_max": float(col["overshoot_pct"].max()),
                "settle_s_mean": float(settled.mean()) if settled.size else float("inf"),
                "settled": int(settled.size),
                "self_lock_rate": float(col["self_lock"].mean()),
                "overload_rate": float(col["overload"].mean()),
                "effort_mean": float(col["effort"].mean()),
                "effort_std": float(col["effort"].std()),
                "compute_us_median": float(np.median(us)),
                "compute_us_p99": float(np.percentile(us, 99)),
            }
        )
    return out


_NUMERIC = (
    "rmse_n",
    "rmse_pct",
    "overshoot_pct",
    "settle_s",
    "effort",
    "self_lock",
    "overload",
    "success",
)


def summary_table(agg: Sequence[dict], controllers: Sequence[str], scenarios: Sequence[str]):
    """Markdown pivot: RMSE % mean per controller (rows) and scenario (columns); a cell marks
    ``SL k/n`` / ``OL k/n`` terminations and ``*`` = success in every episode."""
    index = {(a["controller"], a["scenario"]): a for a in agg}
    scen = [s for s in scenarios if any((c, s) in index for c in controllers)]
    lines = [
        "| controller | " + " | ".join(scen) + " |",
        "|---|" + "---:|" * len(scen),
    ]
    for c in controllers:
        if not any((c, s) in index for s in scen):
            continue
        cells = []
        for s in scen:
            a = index.get((c, s))
            if a is None:
                cells.append("n/a")
                continue
            txt = _fmt(a["rmse_pct_mean"], 1)
            n = a["n"]
            if a["self_lock_rate"] > 0:
                txt += f" SL {round(a['self_lock_rate'] * n)}/{n}"
            if a["overload_rate"] > 0:
                txt += f" OL {round(a['overload_rate'] * n)}/{n}"
            if a["success_rate"] == 1.0:
                txt += " *"
            cells.append(txt)
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def benchmark_tables(
    agg: Sequence[dict],
    per_controller: Sequence[dict],
    controllers: Sequence[str],
    scenarios: Sequence[str],
) -> str:
    """The main table (sensors + nominal model), the upper-bound table (controllers that read
    the true state or parameters) and the per-controller table, as markdown."""
    from ..controllers import CONTROLLERS

    fair = [c for c in controllers if not CONTROLLERS[c].oracle]
    oracle = [c for c in controllers if CONTROLLERS[c].oracle]
    parts = []
    if fair and any(a["controller"] in fair for a in agg):
        parts.append(
            "Sensors + nominal model (the comparison):\n\n" + summary_table(agg, fair, scenarios)
        )
    if oracle and any(a["controller"] in oracle for a in agg):
        parts.append(
            "Upper bound (true state and true parameters, not a peer of the rows above):\n\n"
            + summary_table(agg, oracle, scenarios)
        )
    parts.append("Per controller, over all scenarios:\n\n" + controller_table(per_controller))
    return "\n\n".join(parts)


def controller_rows(results: Sequence[Result], controllers: Sequence[str]) -> list[dict]:
    """Per controller over the whole sweep: episodes, successes, terminations, median RMSE,
    compute time per action pooled over every call (median, p99) [us]: wall time of ``act``,
    and the solver's CPU time where the controller reports it (MPC; wall time minus what the OS
    gave to other processes, so less sensitive to a loaded machine; ``""`` if not reported)."""
    from ..controllers import CONTROLLERS

    out = []
    for c in controllers:
        rs = [r for r in results if r.controller == c]
        if not rs:
            continue
        us = np.concatenate([r.compute_s for r in rs]) * 1e6
        cpus = [r.solver_cpu_s for r in rs if r.solver_cpu_s is not None]
        cu = np.concatenate(cpus) * 1e6 if cpus and len(cpus) == len(rs) else None
        out.append(
            {
                "controller": c,
                "observes": CONTROLLERS[c].observes if c in CONTROLLERS else "",
                "knows": CONTROLLERS[c].knows if c in CONTROLLERS else "",
                "episodes": len(rs),
                "success": int(sum(r.row["success"] for r in rs)),
                "self_lock": int(sum(r.row["self_lock"] for r in rs)),
                "overload": int(sum(r.row["overload"] for r in rs)),
                "rmse_pct_median": float(np.median([r.row["rmse_pct"] for r in rs])),
                "act_us_median": float(np.median(us)),
                "act_us_p99": float(np.percentile(us, 99)),
                "solver_cpu_us_median": "" if cu is None else float(np.median(cu)),
                "solver_cpu_us_p99": "" if cu is None else float(np.percentile(cu, 99)),
            }
        )
    return out


def controller_table(rows: Sequence[dict]) -> str:
    """Markdown of :func:`controller_rows` (values as read back from CSV work too)."""
    lines = [
        "| controller | episodes | success | self-lock | overload | RMSE % median "
        "| act wall us median / p99 | solver CPU us median / p99 |",
        "|---|---:|---:|---:|---:|---:|---|---|",
    ]
    for r in rows:
        cpu = "-"
        if r["solver_cpu_us_median"] != "":
            med, p99 = float(r["solver_cpu_us_median"]), float(r["solver_cpu_us_p99"])
            cpu = f"{_fmt(med, 1)} / {_fmt(p99, 1)}"
        n = int(r["episodes"])
        lines.append(
            f"| {r['controller']} | {n} | {int(r['success'])}/{n} | {int(r['self_lock'])} "
            f"| {int(r['overload'])} | {_fmt(float(r['rmse_pct_median']))} "
            f"| {_fmt(float(r['act_us_median']), 1)} / {_fmt(float(r['act_us_p99']), 1)} "
            f"| {cpu} |"
        )
    return "\n".join(lines)


def detail_table(agg: Sequence[dict]) -> str:
    """Markdown table of every aggregate."""
    head = (
        "| controller | scenario | n | success | RMSE % mean ± std [min, max] | RMSE N mean "
        "| overshoot % mean (max) | settle s (settled) | self-lock | overload | effort A²s "
        "| compute us median / p99 |"
    )
    lines = [head, "|---|---|---:|---:|---|---:|---|---|---:|---:|---:|---|"]
    for a in agg:
        n = a["n"]
        lines.append(
            f"| {a['controller']} | {a['scenario']} | {n} | {a['success_rate']:.0%} "
            f"| {_fmt(a['rmse_pct_mean'])} ± {_fmt(a['rmse_pct_std'])} "
            f"[{_fmt(a['rmse_pct_min'])}, {_fmt(a['rmse_pct_max'])}] "
            f"| {_fmt(a['rmse_n_mean'], 0)} "
            f"| {_fmt(a['overshoot_pct_mean'])} ({_fmt(a['overshoot_pct_max'])}) "
            f"| {_fmt(a['settle_s_mean'], 3)} ({a['settled']}/{n}) "
            f"| {a['self_lock_rate']:.0%} | {a['overload_rate']:.0%} "
            f"| {_fmt(a['effort_mean'])} "
            f"| {_fmt(a['compute_us_median'], 1)} / {_fmt(a['compute_us_p99'], 1)} |"
        )
    return "\n".join(lines)


def success_cells(results: Sequence[Result], cfg: Any) -> list[dict[str, Any]]:
    cells = []
    for name in cfg.map_names:
        for a, mu in cfg.map_grid:
            scen = grid_scenario(a, mu).name
            rs = [r for r in results if r.controller == name and r.scenario == scen]
            if not rs:
                continue
            cells.append(
                {
                    "controller": name,
                    "alpha_deg": a,
                    "mu_c": mu,
                    "n": len(rs),
                    "success_rate": float(np.mean([r.row["success"] for r in rs])),
                    "self_lock_rate": float(np.mean([r.row["self_lock"] for r in rs])),
                    "overload_rate": float(np.mean([r.row["overload"] for r in rs])),
                    "rmse_pct_mean": float(np.mean([r.row["rmse_pct"] for r in rs])),
                    "slip_stable": grid_params(a, mu).slip_stable,
                }
            )
    return cells


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Rows as CSV (floats as repr: ``inf`` stays ``inf``), written atomically."""
    from wedge_env.atomic import write_atomic

    def write(tmp: Path) -> None:
        with tmp.open("w", newline="") as f:
            if not rows:
                return
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            for r in rows:
                w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})

    write_atomic(Path(path), write)


def _skipped(notes: dict[str, str]) -> dict[str, str]:
    """Notes per controller: one reason with its scenarios (map cells counted), or one note per
    scenario if the reasons differ."""
    by_ctrl: dict[str, dict[str, str]] = {}
    for key, reason in notes.items():
        ctrl, scen = key.split("@", 1)
        by_ctrl.setdefault(ctrl, {})[scen] = reason
    out = {}
    for ctrl, d in by_ctrl.items():
        reasons = set(d.values())
        if len(reasons) == 1:
            named = [s for s in d if not s.startswith("map:")]
            n_map = len(d) - len(named)
            where = named + ([f"{n_map} success-map cells"] if n_map else [])
            out[ctrl] = f"{reasons.pop()} [{', '.join(where)}]"
        else:
            for scen, reason in d.items():
                out[f"{ctrl}@{scen}"] = reason
    return out


def skip_line(notes: dict[str, str], where: str = "benchmark.md") -> str | None:
    """One line for every skipped ``controller@scenario`` cell of ``notes`` (map cells counted):
    how many, per controller, and the reason if they share one (else: see ``where``); None if
    nothing was skipped."""
    if not notes:
        return None
    per: dict[str, int] = {}
    for key in notes:
        ctrl = key.split("@", 1)[0]
        per[ctrl] = per.get(ctrl, 0) + 1
    reasons = set(notes.values())
    why = reasons.pop() if len(reasons) == 1 else f"the reasons per cell are in {where}"
    counts = ", ".join(f"{c} {n}" for c, n in per.items())
    n = len(notes)
    return f"NOTE: skipped {n} controller-scenario cell{'s' * (n != 1)} ({counts}): {why}"


def _provenance(git: dict[str, Any]) -> str:
    """``git <commit> (dirty)`` from a wedge-env checkout, else the installed version."""
    if git.get("commit"):
        return f"git {git['commit']}{' (dirty)' if git.get('dirty') else ''}"
    return f"wedge-env {git.get('version') or 'unknown version'} (installed, no git checkout)"


def _markdown(cfg, agg, summary, skipped, meta) -> str:
    seeds = meta["seeds"]
    lines = [
        f"# Benchmark ({cfg.name})",
        "",
        f"Seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} per scenario), identical for every "
        f"controller. Started {meta['started_utc']}, {_provenance(meta['git'])}.",
        "",
        "## Summary: tracking RMSE after the fill, % of the final reference force (mean over "
        "seeds)",
        "",
        "`SL k/n` / `OL k/n`: self-lock / overload terminations; `*`: every episode a success "
        "(no termination, RMSE <= 5 %).",
        "",
        summary,
        "",
        "## Scenarios",
        "",
    ]
    lines += [f"- `{s['name']}`: {s['description']}" for s in meta["scenarios"].values()]
    lines += ["", "## Controllers", ""]
    lines += [
        f"- `{n}` ({d['observes']} + {d['knows']}): {d['description']}"
        for n, d in meta["controllers"].items()
    ]
    sensors = ", ".join(f"{k} = {v}" for k, v in meta["sensors"].items()) or "none"
    lines += ["", f"Sensor settings of every episode: {sensors}."]
    lines += [f"- `{k}` {v}" for k, v in meta["sensor_notes"].items()]
    if skipped:
        lines += ["", "## Skipped", ""]
        lines += [f"- `{k}`: {v}" for k, v in skipped.items()]
    if meta["errors"]:
        lines += ["", "## Errors (episodes not run after the error)", ""]
        lines += [f"- `{k}`: {v}" for k, v in meta["errors"].items()]
    lines += ["", "## Aggregates over seeds", "", detail_table(agg), ""]
    return "\n".join(lines)
