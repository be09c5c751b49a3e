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


def summary_table(
    agg: Sequence[dict],
    controllers: Sequence[str],
    scenarios: Sequence[str],
    periods: dict[str, float] | None = None,
):
    """Markdown pivot: RMSE % mean per controller (rows) and scenario (columns); a cell marks
    ``SL k/n`` / ``OL k/n`` terminations and ``*`` = success in every episode. ``periods``
    (controller -> decision period [ms]): a ``period ms`` column after the controller."""
    index = {(a["controller"], a["scenario"]): a for a in agg}
    scen = [s for s in scenarios if any((c, s) in index for c in controllers)]
    per = periods is not None
    lines = [
        "| controller | " + ("period ms | " if per else "") + " | ".join(scen) + " |",
        "|---|" + ("---:|" if per else "") + "---:|" * len(scen),
    ]
    for c in controllers:
        if not any((c, s) in index for s in scen):
            continue
        cells = [_fmt(float(periods[c]), 0)] if per else []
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


#: the decision period of the main table [ms]: every controller compared at it
MAIN_PERIOD_MS = 10.0


def table_groups(
    controllers: Sequence[str], periods: dict[str, float]
) -> list[tuple[str, list[str]]]:
    """The benchmark's tables, ``(title, controllers)``: the main one (sensors + nominal model
    at :data:`MAIN_PERIOD_MS`), one per other decision period (the 1 ms rows) and the upper
    bound (the oracles, whatever their period)."""
    from ..controllers import CONTROLLERS

    fair = [c for c in controllers if not CONTROLLERS[c].oracle]
    oracle = [c for c in controllers if CONTROLLERS[c].oracle]
    main = [c for c in fair if periods[c] == MAIN_PERIOD_MS]
    groups = [
        (
            f"Sensors + nominal model, every controller deciding every {MAIN_PERIOD_MS:g} ms "
            "(the comparison):",
            main,
        )
    ]
    for p in sorted({periods[c] for c in fair} - {MAIN_PERIOD_MS}):
        rows = [c for c in fair if periods[c] == p]
        groups.append((f"Sensors + nominal model at {p:g} ms decisions:", rows))
    groups.append(
        ("Upper bound (true state and true parameters, not a peer of the rows above):", oracle)
    )
    return groups


def benchmark_tables(
    agg: Sequence[dict],
    per_controller: Sequence[dict] | None,
    controllers: Sequence[str],
    scenarios: Sequence[str],
    periods: dict[str, float] | None = None,
    skipped: dict[str, str] | None = None,
) -> str:
    """The main table (sensors + nominal model at 10 ms), the tables of the other decision
    periods (1 ms), the upper-bound table (controllers that read the true state or
    parameters), each row with its period, one line per controller of a table that did not run
    (``skipped``: controller -> why) and, unless ``per_controller`` is None, the per-controller
    table, as markdown. ``periods``: controller -> decision period [ms] (default: the
    registry's)."""
    from ..controllers import CONTROLLERS

    controllers = [c for c in controllers if c in CONTROLLERS]
    if periods is None:
        periods = {c: CONTROLLERS[c].period_ms for c in controllers}
    ran = {a["controller"] for a in agg}
    parts = []
    for title, rows in table_groups(controllers, periods):
        if not any(c in ran for c in rows):
            continue
        text = title + "\n\n" + summary_table(agg, rows, scenarios, periods)
        why = [f"- `{c}`: {_one_line(skipped[c])}" for c in rows if c in (skipped or {})]
        if why:
            text += "\n\nNot run (`n/a`, or no row):\n\n" + "\n".join(why)
        parts.append(text)
    if per_controller is not None:
        parts.append("Per controller, over all scenarios:\n\n" + controller_table(per_controller))
    return "\n\n".join(parts)


def _one_line(text: str, width: int = 160) -> str:
    """``text`` on one line, at most ``width`` characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= width else text[: width - 3] + "..."


def skipped_by_controller(notes: dict[str, str]) -> dict[str, str]:
    """One reason per controller from the ``controller@scenario`` notes of skipped cells: the
    most common one, with the count of the cells it stands for (map cells left out)."""
    by: dict[str, list[str]] = {}
    for key, reason in notes.items():
        ctrl, scen = key.split("@", 1)
        if not scen.startswith("map:"):
            by.setdefault(ctrl, []).append(reason)
    out = {}
    for ctrl, reasons in by.items():
        top = max(set(reasons), key=reasons.count)
        n = len(reasons)
        out[ctrl] = f"{top} ({n} scenario{'s' * (n != 1)})"
    return out


def controller_rows(results: Sequence[Result], controllers: Sequence[str]) -> list[dict]:
    """Per controller over the whole sweep: its decision period, episodes, successes,
    terminations, median RMSE, compute per decision pooled over every call (median, p99, max)
    [us]: wall time of the whole ``act``, the decisions that took longer than the period
    (``deadline_misses``), and the solver's CPU time where the controller reports it (MPC;
    wall time minus what the OS gave to other processes, so less sensitive to a loaded machine;
    ``""`` if not reported)."""
    from ..controllers import CONTROLLERS

    out = []
    for c in controllers:
        rs = [r for r in results if r.controller == c]
        if not rs:
            continue
        us = np.concatenate([r.compute_s for r in rs]) * 1e6
        cpus = [r.solver_cpu_s for r in rs if r.solver_cpu_s is not None]
        cu = np.concatenate(cpus) * 1e6 if cpus and len(cpus) == len(rs) else None
        spec = CONTROLLERS.get(c)
        out.append(
            {
                "controller": c,
                "observes": spec.observes if spec else "",
                "knows": spec.knows if spec else "",
                "period_ms": float(rs[0].row["period_ms"]),
                "episodes": len(rs),
                "success": int(sum(r.row["success"] for r in rs)),
                "self_lock": int(sum(r.row["self_lock"] for r in rs)),
                "overload": int(sum(r.row["overload"] for r in rs)),
                "rmse_pct_median": float(np.median([r.row["rmse_pct"] for r in rs])),
                "decisions": int(us.size),
                "compute_us_median": float(np.median(us)),
                "compute_us_p99": float(np.percentile(us, 99)),
                "compute_us_max": float(us.max()),
                "deadline_misses": int(sum(int(r.row["deadline_misses"]) for r in rs)),
                "solver_cpu_us_median": "" if cu is None else float(np.median(cu)),
                "solver_cpu_us_p99": "" if cu is None else float(np.percentile(cu, 99)),
            }
        )
    return out


def controller_table(rows: Sequence[dict]) -> str:
    """Markdown of :func:`controller_rows` (values as read back from CSV work too)."""
    lines = [
        "| controller | period ms | episodes | success | self-lock | overload | RMSE % median "
        "| compute per decision us median / p99 / max | deadline_misses "
        "| solver CPU us median / p99 |",
        "|---|---:|---:|---:|---:|---:|---:|---|---:|---|",
    ]
    for r in rows:
        cpu = "-"
        if r["solver_cpu_us_median"] != "":
            med, p99 = float(r["solver_cpu_us_median"]), float(r["solver_cpu_us_p99"])
            cpu = f"{_fmt(med, 1)} / {_fmt(p99, 1)}"
        n = int(r["episodes"])
        comp = " / ".join(
            _fmt(float(r[k]), 1) for k in ("compute_us_median", "compute_us_p99", "compute_us_max")
        )
        lines.append(
            f"| {r['controller']} | {_fmt(float(r['period_ms']), 0)} | {n} "
            f"| {int(r['success'])}/{n} | {int(r['self_lock'])} "
            f"| {int(r['overload'])} | {_fmt(float(r['rmse_pct_median']))} "
            f"| {comp} | {int(r['deadline_misses'])} of {int(r['decisions'])} | {cpu} |"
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


def _period(d: dict[str, Any]) -> str:
    """``"10 ms"``: the decision period of a controller's metadata (``"?"`` if absent)."""
    p = d.get("period_ms")
    return "period ?" if p is None else f"{float(p):g} ms"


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
        f"- `{n}` ({d['observes']} + {d['knows']}, {_period(d)}): {d['description']}"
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
