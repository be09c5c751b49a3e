"""PNG plots of the benchmark (matplotlib, Agg backend): tracking overlays, a metric-by-angle
chart and the success map over (alpha, mu_c) with the critical line ``mu_c = tan(alpha)``."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wedge_env.params import WedgeClutchParams  # noqa: E402

#: a fixed colour per controller so every figure reads the same
COLOURS = {
    "feedforward": "#8c8c8c",
    "pi": "#d62728",
    "gs-pi": "#ff7f0e",
    "mpc": "#1f77b4",
    "ppo": "#9467bd",
    "sac": "#8c564b",
    "tqc": "#c49c94",
    "recurrentppo": "#393b79",
    "ppo-1ms": "#c5b0d5",
    "ppo-residual": "#2ca02c",
    "prior": "#bcbd22",
    "mpc-oracle": "#17becf",
    "pi-oracle": "#e377c2",
}
DPI = 110


def _colour(name: str) -> str:
    """A controller's colour; a 1 ms row (``pi-1ms``) takes its 10 ms sibling's."""
    return COLOURS.get(name, COLOURS.get(name.removesuffix("-1ms"), "#000000"))


def _linestyle(name: str) -> str:
    """Dotted for the 1 ms rows, solid for the rest (the reference is dashed)."""
    return ":" if name.endswith("-1ms") else "-"


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def _tracking_axes(ax_f, ax_i, traces: Mapping, scen: str, controllers: Sequence[str]) -> bool:
    ref_done = False
    drawn = False
    for c in controllers:
        rec = traces.get((scen, c))
        if rec is None:
            continue
        if not ref_done:
            ax_f.plot(rec.t, rec.reference / 1e3, "k--", lw=1.2, label="reference", zorder=5)
            ref_done = True
        label = c + (f" ({rec.termination})" if rec.termination else "")
        style = {"color": _colour(c), "ls": _linestyle(c)}
        ax_f.plot(rec.t, rec.force / 1e3, lw=1.0, label=label, **style)
        if ax_i is not None:
            ax_i.plot(rec.t, rec.current, lw=0.8, **style)
        drawn = True
    return drawn


def tracking_plots(
    traces: Mapping[tuple[str, str], Any],
    scenarios: Sequence[Any],
    controllers: Sequence[str],
    out: Path,
) -> list[Path]:
    """``tracking_<scenario>.png`` per scenario (force and current of every controller on the
    first seed) and ``tracking_overview.png`` (force panels of all scenarios)."""
    files = []
    for sc in scenarios:
        fig, (ax_f, ax_i) = plt.subplots(
            2, 1, figsize=(8, 5.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.3]}
        )
        if not _tracking_axes(ax_f, ax_i, traces, sc.name, controllers):
            plt.close(fig)
            continue
        ref_max = max(float(np.max(r.reference)) for (s, _), r in traces.items() if s == sc.name)
        ax_f.set_ylim(-0.2, 1.6 * ref_max / 1e3)
        ax_f.set_ylabel("clamp force F_n [kN]")
        ax_f.set_title(textwrap.fill(f"{sc.name}: {sc.description}", 110), fontsize=9)
        ax_f.legend(fontsize=7, loc="upper left", ncol=2)
        ax_f.grid(alpha=0.3)
        ax_i.set_ylabel("current [A]")
        ax_i.set_xlabel("time [s]")
        ax_i.grid(alpha=0.3)
        fig.tight_layout()
        path = out / f"tracking_{_safe(sc.name)}.png"
        fig.savefig(path, dpi=DPI)
        plt.close(fig)
        files.append(path)
    names = [sc.name for sc in scenarios if any((sc.name, c) in traces for c in controllers)]
    if names:
        files.append(tracking_overview(traces, names, controllers, out / "tracking_overview.png"))
    return files


def tracking_overview(
    traces: Mapping,
    scenarios: Sequence[str],
    controllers: Sequence[str],
    path: Path,
    dpi: int = DPI,
) -> Path:
    """Force tracking panels of several scenarios in one figure (shared legend)."""
    n = len(scenarios)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows + 0.6), squeeze=False)
    for ax, scen in zip(axes.flat, scenarios, strict=False):
        _tracking_axes(ax, None, traces, scen, controllers)
        refs = [r.reference for (s, _), r in traces.items() if s == scen]
        ax.set_ylim(-0.2, 1.6 * max(float(np.max(r)) for r in refs) / 1e3)
        ax.set_title(scen, fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    for ax in axes.flat[n:]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("F_n [kN]", fontsize=8)
    for ax in axes[-1, :]:
        ax.set_xlabel("time [s]", fontsize=8)
    handles, labels = [], []
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            key = lab.split(" (")[0]
            if key not in labels:
                handles.append(h)
                labels.append(key)
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08 if rows == 1 else 0.06, 1, 1))
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def metric_by_angle(
    agg: Sequence[dict], scenarios: Sequence[Any], controllers: Sequence[str], out: Path
) -> Path:
    """RMSE % (mean, min-max bars, log scale) and termination rate vs the wedge angle, nominal
    friction; the critical angle as a vertical line."""
    angle_of = {s.name: s.alpha_deg for s in scenarios if s.nominal_friction}
    fig, (ax_r, ax_t) = plt.subplots(
        2, 1, figsize=(7, 5.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.4]}
    )
    crit = WedgeClutchParams().critical_angle_deg
    n_ctrl = max(len(controllers), 1)
    for k, c in enumerate(controllers):
        pts = sorted(
            (angle_of[a["scenario"]], a)
            for a in agg
            if a["controller"] == c and a["scenario"] in angle_of
        )
        if not pts:
            continue
        x = np.array([p[0] for p in pts]) + 0.03 * (k - (n_ctrl - 1) / 2)
        m = np.array([p[1]["rmse_pct_mean"] for p in pts])
        lo = m - np.array([p[1]["rmse_pct_min"] for p in pts])
        hi = np.array([p[1]["rmse_pct_max"] for p in pts]) - m
        ax_r.errorbar(
            x,
            m,
            yerr=[lo, hi],
            color=_colour(c),
            ls=_linestyle(c),
            marker="o",
            ms=4,
            lw=1,
            capsize=2,
        )
        ax_r.plot([], [], color=_colour(c), ls=_linestyle(c), marker="o", label=c)
        term = np.array([p[1]["self_lock_rate"] + p[1]["overload_rate"] for p in pts])
        ax_t.plot(x, 100 * term, color=_colour(c), ls=_linestyle(c), marker="s", ms=4, lw=1)
    for ax in (ax_r, ax_t):
        ax.axvline(crit, color="k", ls=":", lw=1)
        ax.grid(alpha=0.3, which="both")
    ax_r.axhline(5.0, color="k", ls="--", lw=0.8)
    ax_r.text(ax_r.get_xlim()[0], 5.0, " success: 5 %", va="bottom", fontsize=7)
    ax_r.text(
        crit, 1.0, " critical angle", transform=ax_r.get_xaxis_transform(), fontsize=7, va="top"
    )
    ax_r.set_yscale("log")
    ax_r.set_ylabel("tracking RMSE [% of F_final]")
    ax_r.set_title("Tracking error vs wedge angle (mu_c = 0.12; mean, bars min-max)", fontsize=9)
    if ax_r.get_legend_handles_labels()[0]:
        ax_r.legend(fontsize=7, ncol=2)
    ax_t.set_ylabel("terminated [%]")
    ax_t.set_ylim(-5, 105)
    ax_t.set_xlabel("wedge angle alpha [deg]")
    fig.tight_layout()
    path = out / "metric_by_angle.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _edges(v: np.ndarray) -> np.ndarray:
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def success_map(cells: Sequence[dict], cfg: Any, out: Path) -> Path:
    """Per controller, the success rate over the (alpha, mu_c) grid (green = success) with the
    critical line ``mu_c = tan(alpha)``; cells show the RMSE % or SL/OL for terminations."""
    names = [n for n in cfg.map_names if any(c["controller"] == n for c in cells)]
    alphas = np.array(sorted(cfg.map_alpha_deg), dtype=float)
    mus = np.array(sorted(cfg.map_mu_c), dtype=float)
    cols = min(len(names), 3)
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(
        rows,
        cols,
        figsize=(3.9 * cols + 1.0, 3.2 * rows + 0.5),
        squeeze=False,
        layout="constrained",
    )
    ea = _edges(alphas)
    em = _edges(mus) if mus.size > 1 else np.array([mus[0] - 0.01, mus[0] + 0.01])
    a_line = np.linspace(ea[0], ea[-1], 200)
    im = None
    for ax, name in zip(axes.flat, names, strict=False):
        grid = np.full((mus.size, alphas.size), np.nan)
        for c in cells:
            if c["controller"] != name:
                continue
            i = int(np.argmin(np.abs(mus - c["mu_c"])))
            j = int(np.argmin(np.abs(alphas - c["alpha_deg"])))
            grid[i, j] = c["success_rate"]
            if c["self_lock_rate"] > 0:
                txt = "SL"
            elif c["overload_rate"] > 0:
                txt = "OL"
            else:
                txt = f"{c['rmse_pct_mean']:.1f}" if c["rmse_pct_mean"] < 100 else ">100"
            ax.text(alphas[j], mus[i], txt, ha="center", va="center", fontsize=7)
        im = ax.pcolormesh(ea, em, grid, cmap="RdYlGn", vmin=0, vmax=1, shading="flat")
        ax.plot(a_line, np.tan(np.radians(a_line)), "k-", lw=1.5)
        ax.set_xlim(ea[0], ea[-1])
        ax.set_ylim(em[0], em[-1])
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("alpha [deg]", fontsize=8)
        ax.set_ylabel("mu_c", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.flat[len(names) :]:
        ax.axis("off")
    fig.suptitle(
        "Success (no termination, RMSE <= 5 %) over (alpha, mu_c); cell text: mean RMSE % or "
        "SL/OL (terminations).\nBlack line: critical line mu_c = tan(alpha); the slip model is "
        "unstable above it.",
        fontsize=8,
    )
    if im is not None:
        fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.8, label="success rate")
    path = out / "success_map.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
