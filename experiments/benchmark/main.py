"""Benchmark: every controller of the registry on identical seeded episodes of every scenario.

The pieces: :mod:`.scenarios` (plants, nominal models, sensor settings),
:mod:`experiments.controllers` (the registry and each controller's information contract),
:mod:`.presets` (what to run), :mod:`.runner` (tasks of seeded episodes), :mod:`.executors`
(serial / process / ray), :mod:`.run_folder` (atomic outputs, resume), :mod:`.report`
(aggregates, tables, CSV), :mod:`.plots` and :mod:`.provenance`, all in
:mod:`experiments.benchmark`; this module runs them and is the command line.

``env.reset(seed)`` draws the reference, and in the randomised scenario the plant, identically
for all controllers. Metrics are those of docs/task.md (:mod:`wedge_env.metrics`). Outputs in
``--out`` (default ``results/``):

* ``benchmark.csv``: one row per (controller, scenario, seed), with the controller's
  ``observes`` and ``knows``. All metrics are finite except ``settle_s``, written ``inf`` when
  the force never stays in the 5 % band; a terminated episode scores its RMSE with the force
  held at its last value to the end of the episode (docs/task.md).
* ``benchmark.md``: the main table (sensors + nominal model, every controller deciding every
  10 ms), the 1 ms table, the upper-bound table (true state and parameters), each row with its
  decision period, the per-controller table (compute per decision: median, p99, max of the
  whole ``act`` against the period, ``deadline_misses``) and the aggregates over seeds;
  ``controllers.csv``: the per-controller table.

Each controller runs on an env of its decision period (:attr:`ControllerSpec.decision_steps`:
one ``act`` per decision, the action held for its plant steps); the metrics are at the 1 ms
plant steps for every period.
* ``success_map.csv`` and PNGs: ``tracking_<scenario>.png`` (all controllers, first seed),
  ``tracking_overview.png``, ``tracking_highlights.png``, ``metric_by_angle.png``,
  ``success_map.png`` (per controller over (alpha, mu_c), critical line ``mu_c = tan(alpha)``).
* ``benchmark_meta.json``: written first (``"complete": false``) and at the end; configuration,
  seeds, sensors, package versions, git commit, skipped controllers and why, wall times.
* ``episodes/``: every finished task, for ``--resume``.
* ``.wedge-env.lock`` while the run holds the folder (:func:`wedge_env.atomic.claim_folder`):
  a second run on the same ``--out`` exits with code 2 naming the folder.

Controllers whose package or policy is missing (MPC needs casadi, PPO needs ``agents`` and a
shipped policy) are skipped with a printed note, never silently.

Usage: ``wedge-env benchmark --quick`` (README: run time), ``--tiny`` (for CI), ``--full``;
``--executor``, ``--ray-address``, ``--resume``, ``--overwrite``; ``--help``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from wedge_env.atomic import FolderError, claim_folder
from wedge_env.atomic import write_text as write_text_atomic

from ..controllers import (  # noqa: F401  (re-exported: the benchmark's public names)
    CONTROLLERS,
    DEFAULT_CONTROLLERS,
    ERROR,
    ControllerSpec,
    Unavailable,
    make_controller,
    spec_of,
)
from .executors import EXECUTORS, ExecutorUnavailable, check_ray_address, execute, import_ray
from .presets import PRESETS, BenchmarkConfig, check_episodes
from .provenance import git_commit, package_versions
from .report import (
    _markdown,
    _skipped,
    aggregate,
    benchmark_tables,
    controller_rows,
    skip_line,
    skipped_by_controller,
    write_csv,
)
from .report import success_cells as _success_map
from .run_folder import FolderInUse, RunFolder
from .runner import Result, TaskResult, make_tasks, run_sweep  # noqa: F401
from .scenarios import (  # noqa: F401
    HIGHLIGHTS,
    SCENARIOS,
    Scenario,
    grid_scenario,
    override,
    supported_sensors,
    with_sensors,
)


@dataclass
class BenchmarkOutput:
    """What :func:`run_benchmark` produced."""

    out_dir: Path
    results: list[Result]
    aggregates: list[dict[str, Any]]
    success_map: list[dict[str, Any]]
    notes: dict[str, str]
    summary: str
    files: list[Path]
    meta: dict[str, Any]


def run_benchmark(
    cfg: BenchmarkConfig,
    out_dir: str | Path = "results",
    executor: str = "serial",
    workers: int | None = None,
    ray_address: str | None = None,
    overwrite: bool = False,
    resume: bool = False,
) -> BenchmarkOutput:
    """Run the sweep and the success map with ``executor`` (:mod:`.executors`) and write every
    output into ``out_dir`` (:mod:`.run_folder`: metadata first, results as they arrive,
    ``complete`` at the end). A non-empty ``out_dir`` needs ``overwrite`` or ``resume`` (which
    skips the tasks finished there). The run claims ``out_dir`` for its
    duration (:func:`wedge_env.atomic.claim_folder`: :class:`~wedge_env.atomic.FolderBusy` if
    another run holds it)."""
    if resume and not (Path(out_dir) / "benchmark_meta.json").is_file():
        raise FolderInUse(f"--resume: {out_dir} holds no run to resume (no benchmark_meta.json)")
    with claim_folder(out_dir):
        return _run_benchmark(cfg, out_dir, executor, workers, ray_address, overwrite, resume)


def _run_benchmark(cfg, out_dir, executor, workers, ray_address, overwrite, resume):
    t_start = time.perf_counter()
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    folder = RunFolder(out_dir)
    config = json.loads(json.dumps(asdict(cfg), default=str))
    for key in ("plots", "progress"):  # presentation only: a resumed run may change them
        config.pop(key)
    folder.prepare(config, overwrite, resume)
    out = folder.path
    sensors, sensor_notes = supported_sensors(cfg.sensors)
    scenarios = [with_sensors(SCENARIOS[s], sensors) for s in cfg.scenarios]
    cells = [with_sensors(grid_scenario(a, mu), sensors) for a, mu in cfg.map_grid]
    seeds = cfg.seeds
    map_seeds = seeds[: cfg.map_seeds]
    tasks = make_tasks("main", scenarios, cfg.controllers, seeds, keep_first=True)
    if cfg.map_names:
        tasks += make_tasks("map", cells, cfg.map_names, map_seeds)
    meta: dict[str, Any] = {
        "complete": False,
        "config": config,
        "seeds": seeds,
        "map_seeds": map_seeds,
        "sensors": sensors,
        "sensor_notes": sensor_notes,
        "scenarios": {s.name: asdict(s) for s in scenarios},
        "controllers": {
            n: {
                k: getattr(CONTROLLERS[n], k)
                for k in ("observes", "knows", "period_ms", "description")
            }
            for n in cfg.controllers
        },
        "executor": executor,
        "workers": workers,
        "load_avg_1min_start": os.getloadavg()[0],
        "started_utc": started,
        "versions": package_versions(),
        "git": git_commit(),
        "platform": platform.platform(),
        "command": " ".join(sys.argv),
    }
    old = folder.read_meta() if resume else None
    if old is not None:
        meta["started_utc"] = old.get("started_utc", started)
        meta["resumed_utc"] = [*old.get("resumed_utc", []), started]
    folder.write_meta(meta)

    done: dict[int, TaskResult] = {}
    todo = []
    for k, task in enumerate(tasks):
        stored = folder.load(task) if resume else None
        if stored is None:
            todo.append(k)
        else:
            done[k] = stored
    index = {t.key: k for k, t in enumerate(tasks)}
    csv_path = out / "benchmark.csv"

    def main_rows() -> list[dict[str, Any]]:
        return [r.row for k in sorted(done) if tasks[k].kind == "main" for r in done[k].results]

    bar = _progress(sum(len(t.seeds) for t in tasks), cfg.progress)
    if bar is not None:
        bar.update(sum(len(tasks[k].seeds) for k in done))

    def on_result(res: TaskResult) -> None:
        k = index[res.task.key]
        done[k] = res
        folder.save(res)
        if res.task.kind == "main":
            write_csv(csv_path, main_rows())
        if bar is not None:
            bar.set_postfix_str(f"{res.task.controller} {res.task.scenario.name}", refresh=False)
            bar.update(len(res.task.seeds))

    try:
        execute([tasks[k] for k in todo], on_result, executor, workers, ray_address)
    finally:
        if bar is not None:
            bar.close()
    t_runs = time.perf_counter() - t_start

    notes: dict[str, str] = {}
    results: list[Result] = []
    map_results: list[Result] = []
    for k in sorted(done):
        res = done[k]
        (results if res.task.kind == "main" else map_results).extend(res.results)
        if res.note is not None:
            notes[f"{res.task.controller}@{res.task.scenario.name}"] = res.note
    agg = aggregate(results)
    smap = _success_map(map_results, cfg)
    skipped = _skipped({k: v for k, v in notes.items() if not v.startswith(ERROR)})
    errors = _skipped({k: v for k, v in notes.items() if v.startswith(ERROR)})
    per_controller = controller_rows(results, cfg.controllers)
    not_run = skipped_by_controller({k: v for k, v in notes.items() if not v.startswith(ERROR)})
    summary = benchmark_tables(agg, per_controller, cfg.controllers, cfg.scenarios, skipped=not_run)

    files = [csv_path, out / "success_map.csv", out / "controllers.csv", out / "benchmark.md"]
    write_csv(files[0], [r.row for r in results])
    write_csv(files[1], smap)
    write_csv(files[2], per_controller)
    meta.update(
        skipped=skipped,
        not_run=not_run,
        errors=errors,
        episodes=len(results),
        map_episodes=len(map_results),
        resumed_tasks=len(tasks) - len(todo),
        wall_s={"runs": t_runs},
    )
    write_text_atomic(files[3], _markdown(cfg, agg, summary, skipped, meta))
    if cfg.plots:
        files += _plots(cfg, results, agg, smap, scenarios, out)
    meta["wall_s"]["total"] = time.perf_counter() - t_start
    meta["load_avg_1min_end"] = os.getloadavg()[0]
    meta["complete"] = True
    files.append(folder.write_meta(meta))
    return BenchmarkOutput(out, results, agg, smap, notes, summary, files, meta)


def _progress(total: int, enabled: bool):
    """A tqdm bar over episodes (rate and ETA) on stderr, or None."""
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="benchmark", unit="ep", file=sys.stderr, dynamic_ncols=True)


def _plots(cfg, results, agg, smap, scenarios, out: Path) -> list[Path]:
    from . import plots

    files = []
    traces = {(r.scenario, r.controller): r.record for r in results if r.record is not None}
    files += plots.tracking_plots(traces, scenarios, cfg.controllers, out)
    shown = [s for s in HIGHLIGHTS if any(k[0] == s for k in traces)]
    if shown:
        path = out / "tracking_highlights.png"
        files.append(plots.tracking_overview(traces, shown, cfg.controllers, path, dpi=80))
    files.append(plots.metric_by_angle(agg, scenarios, cfg.controllers, out))
    if smap:
        files.append(plots.success_map(smap, cfg, out))
    return files


# --------------------------------------------------------------------------- command line
class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``PROG: error: ...``, exit code 2), no usage dump."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(prog: str = "wedge-env benchmark") -> argparse.ArgumentParser:
    ap = _Parser(
        prog=prog,
        description="Benchmark the controllers on identical seeded episodes (MPC, PPO, PI, ...).",
    )
    g = ap.add_mutually_exclusive_group()
    for name, help_ in (
        ("tiny", "seconds: 2 scenarios, 1 seed, a 2-cell map (for CI)"),
        ("quick", "default, a few minutes on 2 cores: 5 seeds, a 6x5 map with 2 seeds per cell"),
        ("full", "20 seeds, an 11x8 map with 3 seeds per cell (long)"),
    ):
        g.add_argument(f"--{name}", dest="preset", action="store_const", const=name, help=help_)
    ap.add_argument("--out", default="results", help="output folder (default: results)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--overwrite", action="store_true", help="replace the run in a non-empty --out")
    g.add_argument("--resume", action="store_true", help="finish the run in --out (same options)")
    ap.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="process",
        help="serial (here), process (default: the local cores) or ray (wedge-env[ray])",
    )
    ap.add_argument("--workers", type=int, help="processes (process) or local Ray CPUs (ray)")
    ap.add_argument(
        "--ray-address",
        metavar="ADDR",
        help="Ray cluster to run on: auto (the running one) or HOST:PORT; implies --executor ray",
    )
    ap.add_argument(
        "--exact-sensors",
        action="store_true",
        help="no sensor noise or encoder (experiments.benchmark.scenarios.SENSORS off): the "
        "noise-free observation",
    )
    ap.add_argument("--seeds", type=int, help="number of seeds per scenario")
    ap.add_argument("--seed0", type=int, help="first seed (>= 0)")
    ap.add_argument("--controllers", help=f"comma-separated subset of {','.join(CONTROLLERS)}")
    ap.add_argument("--scenarios", help=f"comma-separated subset of {','.join(SCENARIOS)}")
    ap.add_argument("--map-alpha", help="comma-separated wedge angles [deg] of the success map")
    ap.add_argument("--map-mu", help="comma-separated mu_c values of the success map")
    ap.add_argument("--map-seeds", type=int, help="seeds per map cell (0: no map)")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNGs")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--list", action="store_true", help="list controllers and scenarios, exit")
    return ap


def _csv_list(text: str, what: str, cast=str) -> tuple:
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise ValueError(f"{what} is empty")
    try:
        return tuple(cast(s) for s in items)
    except ValueError as exc:
        raise ValueError(f"{what}: cannot parse {text!r}") from exc


def _check_names(names: tuple[str, ...], known, what: str) -> None:
    for n in names:
        if n not in known:
            raise ValueError(f"{what}: unknown name {n!r}; choose from {','.join(known)}")


def config_from_args(args: argparse.Namespace) -> BenchmarkConfig:
    """The preset chosen by ``--tiny/--quick/--full`` (default quick) with the overrides
    (ValueError naming the argument)."""
    cfg = PRESETS[args.preset or "quick"]
    changes: dict[str, Any] = {}
    if args.seeds is not None:
        if args.seeds < 1:
            raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
        check_episodes(args.seeds, "--seeds")
        changes["n_seeds"] = args.seeds
        changes["map_seeds"] = min(cfg.map_seeds, args.seeds)
    if args.seed0 is not None:
        if args.seed0 < 0:
            raise ValueError(f"--seed0 must be >= 0, got {args.seed0}")
        changes["seed0"] = args.seed0
    if args.controllers is not None:  # an empty list is an error, not the default
        changes["controllers"] = _csv_list(args.controllers, "--controllers")
        _check_names(changes["controllers"], CONTROLLERS, "--controllers")
        if cfg.map_controllers is not None:
            keep = tuple(c for c in cfg.map_controllers if c in changes["controllers"])
            changes["map_controllers"] = keep or None
    if args.scenarios is not None:
        changes["scenarios"] = _csv_list(args.scenarios, "--scenarios")
        _check_names(changes["scenarios"], SCENARIOS, "--scenarios")
    if args.map_alpha is not None:
        changes["map_alpha_deg"] = _csv_list(args.map_alpha, "--map-alpha", float)
        if not all(0.0 < a < 90.0 for a in changes["map_alpha_deg"]):
            raise ValueError(f"--map-alpha: angles must lie in (0, 90) deg, got {args.map_alpha!r}")
    if args.map_mu is not None:
        changes["map_mu_c"] = _csv_list(args.map_mu, "--map-mu", float)
        if not all(0.0 <= mu < 10.0 for mu in changes["map_mu_c"]):
            raise ValueError(f"--map-mu: values must lie in [0, 10), got {args.map_mu!r}")
    if args.map_seeds is not None:
        n = changes.get("n_seeds", cfg.n_seeds)
        if not 0 <= args.map_seeds <= n:
            raise ValueError(f"--map-seeds must lie in 0..{n} (--seeds), got {args.map_seeds}")
        changes["map_seeds"] = args.map_seeds
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.exact_sensors:
        changes["sensors"] = {}
    if args.no_plots:
        changes["plots"] = False
    if args.no_progress:
        changes["progress"] = False
    return replace(cfg, **changes)


def _fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None, prog: str = "wedge-env benchmark") -> int:
    ap = build_parser(prog)
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:  # --help, or a one-line argparse error (exit code 2)
        return exc.code if isinstance(exc.code, int) else 0
    if args.list:
        print("controllers:")
        for c in CONTROLLERS.values():
            print(f"  {c.name:12s} {c.observes:7s} {c.knows:7s} {c.description}")
        print("scenarios:")
        for s in SCENARIOS.values():
            print(f"  {s.name:22s} {s.description}")
        return 0
    executor = "ray" if args.ray_address else args.executor
    try:
        cfg = config_from_args(args)
        if executor == "ray":
            import_ray()
            check_ray_address(args.ray_address)
    except (ValueError, ExecutorUnavailable) as exc:
        return _fail(prog, str(exc))
    t0 = time.perf_counter()
    try:
        res = run_benchmark(
            cfg, args.out, executor, args.workers, args.ray_address, args.overwrite, args.resume
        )
    except (FolderInUse, FolderError, ExecutorUnavailable) as exc:
        return _fail(prog, str(exc))
    wall = time.perf_counter() - t0
    line = skip_line(
        {k: v for k, v in res.notes.items() if not v.startswith(ERROR)},
        str(res.out_dir / "benchmark.md"),
    )
    if line is not None:  # one line, however many cells lack a policy or package
        print(line)
    for key, reason in res.meta["sensor_notes"].items():
        print(f"NOTE: sensor setting {key} {reason}")
    for key, reason in res.meta["errors"].items():
        print(f"ERROR: {key}: {reason}", file=sys.stderr)
    print()
    print(res.summary)
    print()
    print(
        f"{res.meta['episodes']} episodes + {res.meta['map_episodes']} map episodes in "
        f"{wall:.1f} s ({executor}); outputs in {res.out_dir}/ (benchmark.md has the full table)"
    )
    return 1 if res.meta["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
