"""The rows of ``docs/results/speed.csv`` (the speed table of docs/speed.md, made by
:mod:`experiments.readme_tables`): every row is written by one speed script, named in its
``key`` (``<script>:<row>``, e.g. ``bench_env:vector-4096``); ``--speed-csv PATH`` of that
script rewrites its own rows and keeps every other row and the order."""

from __future__ import annotations

import argparse
import csv
import os
import shlex
import time
from collections.abc import Sequence
from pathlib import Path

#: the columns (the table shows all but ``key``)
FIELDS = ("what", "ours", "reference", "ratio", "measured", "key")


def command(script: str, argv: Sequence[str]) -> str:
    """The command line that reproduces a run of ``script`` with ``argv``."""
    return " ".join(["python -m experiments.speed." + script, shlex.join(argv)]).strip()


def load() -> float:
    """The 1 min load average (0.0 where the platform has none)."""
    try:
        return os.getloadavg()[0]
    except OSError:  # pragma: no cover
        return 0.0


def csv_row(
    script: str,
    name: str,
    what: str,
    ours: str,
    reference: str,
    ratio: str,
    argv: Sequence[str],
    note: str = "",
) -> dict[str, str]:
    """One row of ``script``: ``measured`` is today's date, the command and ``note``."""
    when = time.strftime("%Y-%m-%d")
    tail = f" ({note})" if note else ""
    return {
        "what": what,
        "ours": ours,
        "reference": reference,
        "ratio": ratio,
        "measured": f"{when}, `{command(script, argv)}`{tail}",
        "key": f"{script}:{name}",
    }


def update_speed_csv(path: Path, new: Sequence[dict[str, str]]) -> None:
    """Replace the rows of ``path`` with the ``key`` of a row of ``new`` (append the others),
    keeping every other row and the column order."""
    path = Path(path)
    old = list(csv.DictReader(path.open(newline=""))) if path.exists() else []
    by = {r["key"]: r for r in new}
    rows = [by.pop(r.get("key", ""), r) for r in old] + list(by.values())
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS, quoting=csv.QUOTE_MINIMAL)
        w.writeheader()
        w.writerows({k: r.get(k, "") for k in FIELDS} for r in rows)


def add_speed_csv_argument(ap: argparse.ArgumentParser, rows: str = "row") -> None:
    """The ``--speed-csv PATH`` option of every speed script; ``rows``: which of its rows the
    script rewrites (for the help text)."""
    ap.add_argument(
        "--speed-csv",
        type=Path,
        default=None,
        help=f"also rewrite this script's {rows} of this speed table (docs/results/speed.csv)",
    )
