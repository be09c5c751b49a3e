"""Wall time of one benchmark configuration with each executor, and whether the CSVs agree.

``python -m experiments.speed.executor_speed [--preset tiny] [--executors serial,process,ray]
[--workers 2] [--out docs/results/executors.csv]`` runs the preset (no plots) once per
executor into a temporary folder, checks that every executor wrote the serial run's
``benchmark.csv`` apart from the timing columns, and writes one row per executor: wall time,
speedup over ``serial``, and the machine's 1-minute load average before the run (the cores are
shared: a loaded machine lowers the speedup).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from ..benchmark.main import PRESETS, run_benchmark
from ..benchmark.report import write_csv

TIMING = ("compute_us_median", "compute_us_p99", "solver_cpu_us_median", "solver_cpu_us_p99")
TIMING += ("wall_s",)


def csv_without_timing(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.speed.executor_speed")
    ap.add_argument("--preset", default="tiny", choices=sorted(PRESETS))
    ap.add_argument("--executors", default="serial,process,ray")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("docs/results/executors.csv"))
    args = ap.parse_args(argv)
    cfg = replace(PRESETS[args.preset], plots=False, progress=False)
    names = [e.strip() for e in args.executors.split(",") if e.strip()]
    if names[0] != "serial":
        ap.error("--executors: the first must be serial (the reference)")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        ref = None
        for name in names:
            load = os.getloadavg()[0]
            t0 = time.perf_counter()
            res = run_benchmark(
                cfg, Path(tmp) / name, name, None if name == "serial" else args.workers
            )
            wall = time.perf_counter() - t0
            got = csv_without_timing(Path(tmp) / name / "benchmark.csv")
            ref = got if ref is None else ref
            rows.append(
                {
                    "preset": args.preset,
                    "executor": name,
                    "workers": 1 if name == "serial" else args.workers,
                    "episodes": res.meta["episodes"] + res.meta["map_episodes"],
                    "wall s": f"{wall:.1f}",
                    "speedup vs serial": f"{float(rows[0]['wall s']) / wall:.2f}x"
                    if rows
                    else "1.00x",
                    "same CSV as serial": "yes" if got == ref else "NO",
                    "load avg before": f"{load:.1f}",
                    "measured": _dt.date.today().isoformat(),
                }
            )
            print(rows[-1], flush=True)
    write_csv(args.out, rows)
    print(f"written {args.out}")
    return 0 if all(r["same CSV as serial"] == "yes" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
