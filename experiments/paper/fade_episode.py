"""One episode of the benchmark's ``fade`` scenario for every controller of the main (10 ms)
table (issue 24 item 5): the friction ``mu_c(t)`` with the adaptive MPC's EKF estimate of it,
the critical angle ``alpha*(t) = arctan(mu_c(t))`` against the wedge angle with the crossing
marked, and the clamp force of each controller against the reference; and the EKF's friction
error over the benchmark's fade seeds.

``python -m experiments.paper.fade_episode [--out DIR] [--seed N] [--controllers a,b,...]
[--ekf-seeds N] [--plot-only]`` writes into ``DIR`` (default ``docs/results``):

* ``fade_episode.csv``: one row per decision (10 ms) and the reset: ``t_s``, ``reference_N``,
  ``mu_c``, ``alpha_star_deg``, ``alpha_deg``, ``slip_stable`` (of the episode of
  :data:`FRICTION_OF`, or of the first controller if it did not run: the friction depends on
  the slip speed, hence a little on the controller), ``mu_hat`` (the EKF's estimate at that
  decision, from the readings up to it), then ``F_n_<controller>`` [N] and
  ``mu_c_<controller>`` (the friction of its own episode) per controller (empty after an
  episode that terminated);
* ``fade_episode.json``: the episode's seed, scenario, env id, the controllers run and the
  ones skipped (why), each one's RMSE [%] and termination, the crossing time [s];
* ``fade_episode.png``, drawn from these two files only (``--plot-only`` redraws it);
* ``fade_episode_ekf.json`` (``--ekf-seeds`` N > 0, default 10): the EKF's friction error
  after first contact on the first N benchmark seeds and the MPC's tracking there
  (:func:`measure_ekf`); :func:`ekf_block` renders it for the generated block ``fade-ekf`` of
  docs/task.md (``--docs`` rewrites that block).

The episodes are the benchmark's own: :func:`experiments.benchmark.runner.run_task` with the
scenario and sensors of ``wedge-env benchmark`` and its seeds
(:class:`~experiments.benchmark.presets.BenchmarkConfig`), recorded through ``run_episode``'s
``on_step`` hook; the EKF's estimate is the adaptive MPC's public ``last_stats["mu_hat"]``.
"""

from __future__ import annotations

import argparse
import csv
import inspect
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wedge_env import stability
from wedge_env.atomic import write_text
from wedge_env.files import read_json

from ..benchmark.presets import BenchmarkConfig
from ..benchmark.report import MAIN_PERIOD_MS
from ..benchmark.runner import Task, run_task
from ..benchmark.scenarios import SCENARIOS, SENSORS, Scenario, supported_sensors, with_sensors
from ..controllers import CONTROLLERS

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"
#: the benchmark scenario of the plot
SCENARIO = "fade"
#: the controller whose EKF estimate is drawn and measured (the adaptive MPC)
ESTIMATOR = "mpc"
#: the controller whose episode gives the CSV's ``mu_c`` (the estimator's: its estimate is
#: compared with the friction of its own episode)
FRICTION_OF = ESTIMATOR
#: the generated block of docs/task.md (:func:`ekf_block`)
DOC = ROOT / "docs" / "task.md"
#: the fixed columns of the CSV, before one ``F_n_<controller>`` and one ``mu_c_<controller>``
#: per controller
COLUMNS = ("t_s", "reference_N", "mu_c", "alpha_star_deg", "alpha_deg", "slip_stable", "mu_hat")


def main_table() -> tuple[str, ...]:
    """The registry's controllers of the benchmark's main table (sensors + nominal model, every
    :data:`~experiments.benchmark.report.MAIN_PERIOD_MS`), in report order."""
    return tuple(
        n for n, s in CONTROLLERS.items() if not s.oracle and s.period_ms == MAIN_PERIOD_MS
    )


def benchmark_scenario(name: str = SCENARIO) -> Scenario:
    """The scenario ``name`` with the benchmark's sensors, as ``wedge-env benchmark`` runs it."""
    sensors, _ = supported_sensors(SENSORS)
    return with_sensors(SCENARIOS[name], sensors)


def benchmark_seeds(n: int) -> list[int]:
    """The first ``n`` seeds of the benchmark's episodes."""
    return BenchmarkConfig(n_seeds=n, scenarios=(SCENARIO,), controllers=(ESTIMATOR,)).seeds


@dataclass
class Samples:
    """One episode at the reset and after each decision: time [s], clamp force and reference
    [N], the friction in effect, the slip speed [rad/s], the mode, and the controller's
    ``mu_hat`` at each decision (NaN where it reports none, and at the last sample)."""

    controller: str
    seed: int
    t: list[float] = field(default_factory=list)
    F_n: list[float] = field(default_factory=list)
    reference: list[float] = field(default_factory=list)
    mu_c: list[float] = field(default_factory=list)
    slip_speed: list[float] = field(default_factory=list)
    mode: list[str] = field(default_factory=list)
    mu_hat: list[float] = field(default_factory=list)
    alpha_deg: float = math.nan
    row: dict[str, Any] = field(default_factory=dict)

    def arrays(self) -> dict[str, np.ndarray]:
        n = len(self.t)
        hat = np.full(n, np.nan)
        hat[: len(self.mu_hat)] = self.mu_hat[:n]
        return {
            "t": np.asarray(self.t),
            "F_n": np.asarray(self.F_n),
            "reference": np.asarray(self.reference),
            "mu_c": np.asarray(self.mu_c),
            "mu_hat": hat,
        }

    @property
    def first_contact(self) -> int | None:
        """Index of the first sample in contact (slip or stick), None if never."""
        return next((k for k, m in enumerate(self.mode) if m not in ("home", "open")), None)


class _Recorder:
    """``run_task``'s ``on_step`` hook: one :class:`Samples` per (controller, seed)."""

    def __init__(self, controller: str, bar: Any = None) -> None:
        self.controller, self.bar = controller, bar
        self.episodes: dict[int, Samples] = {}

    def __call__(self, seed: int, info: dict[str, Any], stats: dict[str, Any] | None) -> None:
        if seed not in self.episodes:
            self.episodes[seed] = Samples(self.controller, seed)
            self.episodes[seed].alpha_deg = float(info["params"].alpha_deg)
        s = self.episodes[seed]
        if "mu_c" not in info:
            raise ValueError(f"the plant has constant friction (no info['mu_c']), seed {seed}")
        s.t.append(float(info["t"]))
        s.F_n.append(float(info["F_n"]))
        s.reference.append(float(info["reference"]))
        s.mu_c.append(float(info["mu_c"]))
        s.slip_speed.append(float(info["slip_speed"]))
        s.mode.append(str(info["mode"]))
        if len(s.t) > 1:  # the estimate of the decision made on the previous sample
            s.mu_hat.append(float(stats.get("mu_hat", math.nan)) if stats else math.nan)
            if self.bar is not None:
                self.bar.update(1)


def run_episodes(
    controllers: Sequence[str],
    seeds: Sequence[int],
    scenario: Scenario | None = None,
    progress: bool = True,
) -> tuple[dict[str, list[Samples]], dict[str, str]]:
    """The benchmark's episodes ``seeds`` of each controller on ``scenario`` (default: the fade
    scenario with the benchmark's sensors), recorded; ``(samples per controller, notes of the
    controllers skipped or stopped)``."""
    sc = benchmark_scenario() if scenario is None else scenario
    env = sc.make_env(10)
    n_steps = int(env.spec.max_episode_steps)
    env.close()
    bar = None
    if progress:
        from tqdm import tqdm

        total = n_steps * len(seeds) * len(controllers)
        bar = tqdm(total=total, desc=sc.name, unit="step", file=sys.stderr, dynamic_ncols=True)
    out: dict[str, list[Samples]] = {}
    notes: dict[str, str] = {}
    try:
        for k, name in enumerate(controllers):
            if bar is not None:
                bar.set_postfix_str(name)
            rec = _Recorder(name, bar)
            res = run_task(Task("main", name, sc, tuple(seeds)), on_step=rec)
            if res.note is not None:
                notes[name] = res.note
            runs = []
            for r in res.results:
                s = rec.episodes[r.seed]
                s.row = r.row
                runs.append(s)
            if runs:
                out[name] = runs
            if bar is not None:  # (a skipped controller or a terminated episode: the rest)
                bar.n = n_steps * len(seeds) * (k + 1)
                bar.refresh()
    finally:
        if bar is not None:
            bar.close()
    return out, notes


# --------------------------------------------------------------------------- one episode
def episode_table(
    runs: dict[str, Samples],
) -> tuple[list[str], np.ndarray, dict[str, Any]]:
    """``(columns, rows, meta)`` of ``fade_episode.csv`` / ``.json`` from one episode per
    controller (module docstring)."""
    if not runs:
        raise ValueError("no episode to tabulate (every controller was skipped)")
    names = list(runs)
    lead = FRICTION_OF if FRICTION_OF in runs else names[0]
    longest = max(runs.values(), key=lambda s: len(s.t))
    t = np.asarray(longest.t)
    n = len(t)
    base = runs[lead].arrays()
    m = len(base["t"])

    def padded(x: np.ndarray) -> np.ndarray:
        out = np.full(n, np.nan)
        out[: len(x)] = x
        return out

    mu = padded(base["mu_c"])
    alpha = runs[lead].alpha_deg
    star = np.degrees(np.arctan(mu))
    stable = np.where(np.isfinite(mu), (np.tan(np.radians(alpha)) > mu).astype(float), np.nan)
    hat = padded(base["mu_hat"]) if ESTIMATOR in runs else np.full(n, np.nan)
    cols = [t, longest.arrays()["reference"], mu, star, np.full(n, alpha), stable, hat]
    cols += [padded(s.arrays()["F_n"]) for s in runs.values()]
    cols += [padded(s.arrays()["mu_c"]) for s in runs.values()]
    cross = stability.first_crossing(t[:m], star[:m], alpha)
    first = runs[lead].first_contact
    meta = {
        "scenario": runs[lead].row.get("scenario", SCENARIO),
        "env_id": runs[lead].row.get("env_id", ""),
        "seed": runs[lead].seed,
        "controllers": names,
        "friction_of": lead,
        "estimate_of": ESTIMATOR if ESTIMATOR in runs else None,
        "alpha_deg": alpha,
        "crossing_s": None if cross is None else cross,
        "first_contact_s": None if first is None else runs[lead].t[first],
        "rmse_pct": {k: float(s.row["rmse_pct"]) for k, s in runs.items()},
        "termination": {k: str(s.row["termination"]) for k, s in runs.items()},
    }
    heads = [*COLUMNS, *(f"F_n_{k}" for k in names), *(f"mu_c_{k}" for k in names)]
    return heads, np.column_stack(cols), meta


def write_episode(out: Path, runs: dict[str, Samples], skipped: dict[str, str]) -> list[Path]:
    """Write ``fade_episode.csv`` and ``fade_episode.json`` into ``out``."""
    cols, rows, meta = episode_table(runs)
    meta["skipped"] = skipped
    lines = [",".join(cols)]
    for r in rows:
        lines.append(",".join("" if not np.isfinite(v) else f"{v:.10g}" for v in r))
    csv_path, json_path = out / "fade_episode.csv", out / "fade_episode.json"
    write_text(csv_path, "\n".join(lines) + "\n")
    write_text(json_path, json.dumps(meta, indent=1) + "\n")
    return [csv_path, json_path]


def read_episode(out: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """``(columns, meta)`` of the committed ``fade_episode.csv`` / ``.json`` in ``out``."""
    with (out / "fade_episode.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], rows[1:]
    data = {
        h: np.array([float(r[i]) if r[i] != "" else np.nan for r in body])
        for i, h in enumerate(head)
    }
    return data, read_json(out / "fade_episode.json", "fade episode file")


def plot(out: Path, path: Path | None = None) -> Path:
    """``fade_episode.png`` from the CSV and JSON in ``out`` (nothing else is read)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d, meta = read_episode(out)
    t, alpha, cross = d["t_s"], float(meta["alpha_deg"]), meta["crossing_s"]
    names = [c[len("F_n_") :] for c in d if c.startswith("F_n_")]
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    lead = meta["friction_of"]
    for i, k in enumerate(n for n in names if n != lead):
        label = "mu_c(t) of the other controllers' episodes" if i == 0 else None
        a1.plot(t, d[f"mu_c_{k}"], color="0.6", lw=0.8, label=label)
    a1.plot(t, d["mu_c"], "k", label=f"mu_c(t), true (info, {lead}'s episode)")
    if np.isfinite(d["mu_hat"]).any():
        a1.plot(t, d["mu_hat"], color="tab:blue", label=f"EKF estimate ({meta['estimate_of']})")
    a1.axhline(math.tan(math.radians(alpha)), color="k", ls=":", lw=1, label="tan(alpha)")
    a1.set_ylabel("friction mu_c [-]")
    a1.legend(loc="upper left", fontsize=8)
    a2.plot(t, d["alpha_star_deg"], label="alpha*(t) = arctan(mu_c(t))")
    a2.axhline(alpha, color="k", ls="--", label="wedge angle alpha")
    unstable = d["slip_stable"] == 0
    a2.fill_between(t, alpha, d["alpha_star_deg"], where=unstable, color="tab:red", alpha=0.25)
    a2.set_ylabel("angle [deg]")
    for ax in (a1, a2, a3):
        if cross is not None:
            ax.axvline(cross, color="tab:red", lw=1)
    if cross is not None:
        a2.annotate(
            f"crossing t = {cross:.3f} s (slip model unstable after)",
            (cross, alpha),
            xytext=(-230, 20),
            textcoords="offset points",
            arrowprops={"arrowstyle": "->"},
        )
    a2.legend(loc="upper left", fontsize=8)
    a3.plot(t, d["reference_N"] / 1e3, "k--", lw=1.2, label="F_ref", zorder=5)
    for k in names:
        rmse = meta["rmse_pct"][k]
        term = meta["termination"][k]
        tail = "" if term == "none" else f", {term}"
        a3.plot(t, d[f"F_n_{k}"] / 1e3, lw=1, label=f"{k} ({rmse:.2f} %{tail})")
    a3.set_ylabel("clamp force F_n [kN]")
    a3.set_xlabel("time [s]")
    a3.legend(loc="upper left", fontsize=7, ncol=2)
    for ax in (a1, a2, a3):
        ax.grid(alpha=0.3)
    skipped = ", ".join(meta.get("skipped", {}))
    a1.set_title(
        f"{meta['scenario']} ({meta['env_id']}), seed {meta['seed']}, 10 ms controllers"
        + (f"\n(skipped, no policy or package: {skipped})" if skipped else ""),
        fontsize=9,
    )
    fig.tight_layout()
    path = out / "fade_episode.png" if path is None else path
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- the EKF's error
def ekf_random_walk() -> dict[str, float]:
    """The parameter random walk the benchmark's adaptive MPC runs its EKF with: std per 1 ms
    step of ``alpha_deg`` [deg] and ``mu_c`` (``mpc.ekf.ParameterEKF``'s ``q_param``, which
    ``mpc.adaptive.AdaptiveMPC`` leaves at its default unless ``ekf_options`` sets it)."""
    from mpc.adaptive import AdaptiveMPC
    from mpc.ekf import ParameterEKF

    q = inspect.signature(ParameterEKF).parameters["q_param"].default
    opts = AdaptiveMPC.__dataclass_fields__["ekf_options"].default_factory()
    q = opts.get("q_param", q)
    return {"alpha_deg_std_per_step": float(q[0]), "mu_c_std_per_step": float(q[1])}


def ekf_errors(s: Samples) -> dict[str, Any]:
    """The EKF's friction error ``mu_hat - mu_c`` of one episode after first contact (at the
    decisions: the estimate from the readings up to each one, the friction in effect then):
    RMS, max |.| and mean over the whole of it, RMS and max |.| before and after the crossing
    of ``alpha*`` through ``alpha`` (None where that part is empty), the error at the last
    estimate, and the episode's tracking."""
    a = s.arrays()
    k = s.first_contact
    if k is None:
        raise ValueError(f"{s.controller} seed {s.seed}: the episode never reached contact")
    t, e = a["t"][k:], (a["mu_hat"] - a["mu_c"])[k:]
    ok = np.isfinite(e)
    if not ok.any():
        raise ValueError(f"{s.controller} seed {s.seed}: no EKF estimate (mu_hat) reported")
    t, e = t[ok], e[ok]
    star = np.degrees(np.arctan(a["mu_c"]))
    cross = stability.first_crossing(a["t"], star, s.alpha_deg)
    after = t >= (math.inf if cross is None else cross)

    def part(x: np.ndarray) -> tuple[float | None, float | None]:
        if not x.size:
            return None, None
        return float(np.sqrt(np.mean(x**2))), float(np.max(np.abs(x)))

    rb, mb = part(e[~after])
    ra, ma = part(e[after])
    return {
        "seed": s.seed,
        "first_contact_s": s.t[k],
        "crossing_s": cross,
        "mu_c_start": a["mu_c"][k],
        "mu_c_end": a["mu_c"][-1],
        "rms": float(np.sqrt(np.mean(e**2))),
        "max_abs": float(np.max(np.abs(e))),
        "mean": float(np.mean(e)),
        "rms_before_crossing": rb,
        "max_abs_before_crossing": mb,
        "rms_after_crossing": ra,
        "max_abs_after_crossing": ma,
        "last_error": float(e[-1]),
        "rmse_pct": float(s.row["rmse_pct"]),
        "termination": str(s.row["termination"]),
    }


def measure_ekf(n_seeds: int = 10, progress: bool = True) -> dict[str, Any]:
    """The adaptive MPC on the first ``n_seeds`` benchmark seeds of the fade scenario: per seed
    :func:`ekf_errors`, and over the seeds the mean RMS, the largest max |error|, the MPC's
    mean and worst RMSE [%] and its terminations."""
    seeds = benchmark_seeds(n_seeds)
    runs, notes = run_episodes((ESTIMATOR,), seeds, progress=progress)
    if ESTIMATOR not in runs or len(runs[ESTIMATOR]) != len(seeds):
        raise RuntimeError(f"{ESTIMATOR} did not run every seed: {notes.get(ESTIMATOR)}")
    per = [ekf_errors(s) for s in runs[ESTIMATOR]]
    rmse = np.array([p["rmse_pct"] for p in per])
    sc = benchmark_scenario()
    return {
        "scenario": sc.name,
        "env_id": sc.env_id,
        "controller": ESTIMATOR,
        "seeds": seeds,
        "random_walk": ekf_random_walk(),
        "ekf_start_mu_c": float(sc.nominal_params().mu_c),
        "rms_mean": float(np.mean([p["rms"] for p in per])),
        "max_abs": float(np.max([p["max_abs"] for p in per])),
        "mean_error": float(np.mean([p["mean"] for p in per])),
        "max_abs_before_crossing": _max(p["max_abs_before_crossing"] for p in per),
        "max_abs_after_crossing": _max(p["max_abs_after_crossing"] for p in per),
        "last_error_mean": float(np.mean([p["last_error"] for p in per])),
        "rmse_pct_mean": float(rmse.mean()),
        "rmse_pct_worst": float(rmse.max()),
        "terminations": int(sum(p["termination"] != "none" for p in per)),
        "per_seed": per,
    }


def _max(xs) -> float | None:
    v = [x for x in xs if x is not None]
    return max(v) if v else None


def ekf_block(path: Path = RESULTS / "fade_episode_ekf.json") -> str:
    """The ``fade-ekf`` block of docs/task.md from ``fade_episode_ekf.json``."""
    m = read_json(path, "fade EKF file")
    rw = m["random_walk"]
    s = m["seeds"]
    mu0 = [p["mu_c_start"] for p in m["per_seed"]]
    mu1 = [p["mu_c_end"] for p in m["per_seed"]]
    return (
        f"From `docs/results/{Path(path).name}` "
        "(`python -m experiments.paper.fade_episode --docs`): "
        f"the `{m['controller']}` on `{m['scenario']}` ({m['env_id']}, benchmark sensors), "
        f"seeds {s[0]}-{s[-1]} ({len(s)}); the EKF's random walk per 1 ms step: "
        f"alpha_deg {rw['alpha_deg_std_per_step']:g} deg, mu_c {rw['mu_c_std_per_step']:g}; "
        f"the estimate starts at the nominal model's mu_c {m['ekf_start_mu_c']:g}, the friction "
        f"at first contact is {_span(mu0)}, at the end {_span(mu1)}.\n\n"
        "| EKF mu_c error after first contact: RMS (mean over seeds) | max abs | mean "
        "(bias) | max abs before the crossing | after it | at the last decision (mean) | "
        "MPC RMSE mean | worst | terminations |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
        f"| {m['rms_mean']:.4f} | {m['max_abs']:.4f} | {m['mean_error']:+.4f} | "
        f"{_num(m['max_abs_before_crossing'])} | {_num(m['max_abs_after_crossing'])} | "
        f"{m['last_error_mean']:+.4f} | "
        f"{m['rmse_pct_mean']:.2f} % | {m['rmse_pct_worst']:.2f} % | {m['terminations']} |\n"
    )


def _span(xs: Sequence[float]) -> str:
    lo, hi = f"{min(xs):.4f}", f"{max(xs):.4f}"
    return lo if lo == hi else f"{lo}-{hi}"


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.4f}"


# --------------------------------------------------------------------------- command line
class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _controllers(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    table = main_table()
    for n in names:
        if n not in table:
            raise argparse.ArgumentTypeError(
                f"{n!r} is not a controller of the main (10 ms) table; choose from {list(table)}"
            )
    if not names:
        raise argparse.ArgumentTypeError("no controller given")
    return names


def main(argv: Sequence[str] | None = None) -> int:
    ap = _Parser(prog="fade_episode", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=RESULTS, help="output folder")
    ap.add_argument("--seed", type=int, default=None, help="episode seed (the benchmark's first)")
    ap.add_argument(
        "--controllers", type=_controllers, default=None, help="comma list (default: main table)"
    )
    ap.add_argument("--ekf-seeds", type=int, default=10, help="seeds of the EKF error (0: none)")
    ap.add_argument("--docs", action="store_true", help="rewrite the fade-ekf block of task.md")
    ap.add_argument("--plot-only", action="store_true", help="redraw the PNG from the CSV")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    if args.seed is not None and args.seed < 0:
        ap.error(f"--seed must be >= 0, got {args.seed}")
    if not 0 <= args.ekf_seeds <= 100:
        ap.error(f"--ekf-seeds must lie in 0..100, got {args.ekf_seeds}")
    if not args.out.is_dir():
        ap.error(f"--out {args.out} is not a folder")
    progress = not args.no_progress
    if not args.plot_only:
        seed = benchmark_seeds(1)[0] if args.seed is None else args.seed
        names = args.controllers or main_table()
        runs, notes = run_episodes(names, [seed], progress=progress)
        for name, note in notes.items():
            print(f"skipped {name}: {note}", file=sys.stderr)
        if not runs:
            print("fade_episode: every controller was skipped", file=sys.stderr)
            return 1
        for path in write_episode(args.out, {k: v[0] for k, v in runs.items()}, notes):
            print(f"wrote {path}")
    print(f"wrote {plot(args.out)}")
    ekf_json = args.out / "fade_episode_ekf.json"
    if args.ekf_seeds and not args.plot_only:
        m = measure_ekf(args.ekf_seeds, progress)
        write_text(ekf_json, json.dumps(m, indent=1) + "\n")
        print(f"wrote {ekf_json}")
    if args.docs:  # the one block generator (its fade-ekf block is ekf_block)
        from ..readme_tables import main as render_pages

        render_pages(["--page", str(DOC)])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
