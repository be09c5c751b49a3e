"""Import-time benchmark: ``import wedge_env`` against ``import gymnasium`` (and its parts).

Run: ``python -m experiments.speed.bench_import [--runs 7] [--out DIR] [--speed-csv CSV]``.
Each import is timed in a fresh interpreter (``python -c``, the interpreter's own start-up not
counted), ``--runs`` times, interleaved so that a change in the machine's load hits every row
alike; the table gives the median and the minimum of the wall time and the median CPU time
(less sensitive to other jobs on a shared machine), and the ratio to ``gymnasium``. Target:
``import wedge_env`` within 2x ``import gymnasium``. Below the table: which heavy modules
``import wedge_env`` loads, and its largest imports by ``python -X importtime``.
Writes ``results/bench_import.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
from pathlib import Path

from .speed_csv import add_speed_csv_argument, csv_row, update_speed_csv

#: the rows: what is imported
MODULES = ("numpy", "gymnasium", "scipy.linalg", "wedge_env")
#: modules ``import wedge_env`` should not load (optional extras or heavy)
HEAVY = ("torch", "casadi", "stable_baselines3", "ray", "matplotlib", "scipy.linalg", "yaml")

_TIMER = (
    "import time, json; w = time.perf_counter(); c = time.process_time(); import {mod}; "
    "print(json.dumps([time.perf_counter() - w, time.process_time() - c]))"
)


def _env() -> dict[str, str]:
    """The current environment with this checkout first on the path."""
    root = str(Path(__file__).resolve().parents[2])
    path = os.environ.get("PYTHONPATH", "")
    return dict(os.environ, PYTHONPATH=root + (os.pathsep + path if path else ""))


def time_import(module: str) -> tuple[float, float]:
    """(wall s, CPU s) of ``import module`` in a fresh interpreter."""
    out = subprocess.run(
        [sys.executable, "-c", _TIMER.format(mod=module)],
        capture_output=True,
        text=True,
        check=True,
        env=_env(),
    )
    wall, cpu = json.loads(out.stdout.strip().splitlines()[-1])
    return wall, cpu


def loaded_heavy(module: str = "wedge_env") -> list[str]:
    """The modules of :data:`HEAVY` in ``sys.modules`` after ``import module``."""
    code = (
        f"import sys, json; import {module}; "
        f"print(json.dumps([m for m in {list(HEAVY)!r} if m in sys.modules]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=_env()
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def top_imports(module: str = "wedge_env", n: int = 8) -> list[tuple[float, str]]:
    """The ``n`` largest cumulative import times [s] by ``-X importtime``: packages (names
    without a dot, at any depth), ``scipy.linalg`` and the modules of ``module``."""
    out = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", f"import {module}"],
        capture_output=True,
        text=True,
        check=True,
        env=_env(),
    )
    rows = []
    for line in out.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| *(\S+)", line)
        if m is None or m[2] in ("site", "encodings"):
            continue
        if "." not in m[2] or m[2] == "scipy.linalg" or m[2].startswith(module + "."):
            rows.append((int(m[1]) * 1e-6, m[2]))
    return sorted(rows, reverse=True)[:n]


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=7, help="fresh interpreters per module")
    ap.add_argument("--out", type=Path, default=Path("results"))
    add_speed_csv_argument(ap)
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error("--runs must be >= 1")
    times: dict[str, list[tuple[float, float]]] = {m: [] for m in MODULES}
    for _ in range(args.runs):
        for mod in MODULES:
            times[mod].append(time_import(mod))
    med = {m: statistics.median(w for w, _ in t) for m, t in times.items()}
    lines = [
        f"# Import time ({args.runs} fresh interpreters per row, interleaved)",
        "",
        f"Python {platform.python_version()}, {os.cpu_count()} cores. Target: `wedge_env` "
        "within 2x `gymnasium` (median wall).",
        "",
        "| import | wall median [s] | wall min [s] | CPU median [s] | / gymnasium (wall median) |",
        "|---|---:|---:|---:|---:|",
    ]
    for mod, t in times.items():
        walls = [w for w, _ in t]
        cpu = statistics.median(c for _, c in t)
        lines.append(
            f"| `{mod}` | {med[mod]:.3f} | {min(walls):.3f} | {cpu:.3f} | "
            f"{med[mod] / med['gymnasium']:.2f} |"
        )
    heavy = loaded_heavy()
    lines += [
        "",
        f"Heavy modules loaded by `import wedge_env`: {', '.join(heavy) if heavy else 'none'} "
        f"(checked: {', '.join(HEAVY)}).",
        "",
        "Largest imports under `import wedge_env` (`python -X importtime`, cumulative, one run):",
        "",
    ]
    lines += [f"- `{name}`: {sec:.3f} s" for sec, name in top_imports()]
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_import.md").write_text(text)
    if args.speed_csv is not None:
        argv_used = sys.argv[1:] if argv is None else list(argv)
        update_speed_csv(args.speed_csv, [speed_row(med, args.runs, argv_used)])
        print(f"updated {args.speed_csv}", file=sys.stderr)
    return text


def speed_row(med: dict[str, float], runs: int, argv: list[str]) -> dict[str, str]:
    """This script's row of docs/results/speed.csv: the median wall time of ``import
    wedge_env`` [s] against ``import gymnasium``."""
    return csv_row(
        "bench_import",
        "import",
        f"`import wedge_env`, median of {runs} fresh interpreters (`docs/results/bench_import.md`)",
        f"{med['wedge_env']:.2f} s",
        f"`import gymnasium` {med['gymnasium']:.2f} s",
        f"{med['wedge_env'] / med['gymnasium']:.2f}x (target <= 2x)",
        argv,
    )


if __name__ == "__main__":
    main()
