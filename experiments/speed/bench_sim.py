"""Simulation speed and accuracy: ``wedge_env.simulate`` (exact, dt = 1 ms) vs ``solve_ivp``.

Run: ``python -m experiments.speed.bench_sim [--out results] [--rtol 1e-8] [--ref-rtol 1e-11]
[--speed-csv docs/results/speed.csv]``.

For each case the exact integrator and the event-located Radau solver of
:mod:`experiments.paper.radau_reference` (rtol 1e-8) run once each; the speed is simulated seconds
per wall-clock second and the ratio is taken from that one run of each. Accuracy is the largest
``|F_n - F_ref| / max |F_ref|`` on the 1 ms grid against a Radau run at rtol 1e-11, and the
largest event-time difference. BLAS threads are pinned to one before numpy loads (both methods
then run on one core: small matrix products gain nothing from threads, and a loaded machine
makes threaded BLAS calls erratic). Prints a markdown table and writes ``results/bench_sim.md``.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from experiments.paper.radau_reference import (  # noqa: E402
    match_events,
    max_relative_error,
    reference_simulate,
)
from wedge_env import WedgeClutchParams, simulate  # noqa: E402
from wedge_env.stepping import Discretisation  # noqa: E402

from .speed_csv import add_speed_csv_argument, csv_row, update_speed_csv  # noqa: E402

P = WedgeClutchParams()
CASES = {
    "3 A step, 10 deg, 1 s": (P, [(0.0, 3.0)], 1.0, "home"),
    "stick-slip bench (slip_speed 0), 1 s": (
        P.replace(slip_speed=0.0),
        [(0.0, 3.0), (0.35, 1.5), (0.5, 3.5), (0.65, 0.8), (0.8, 2.5)],
        1.0,
        "home",
    ),
    "unstable 6.5 deg, knife-edge current, 1 s": (
        P.replace(alpha_deg=6.5),
        [(0.0, 1.0), (0.3, -0.660419)],
        1.0,
        "contact",
    ),
}


def run_case(name: str, rtol: float, ref_rtol: float) -> dict[str, float | int | str]:
    params, current, t_end, start = CASES[name]
    t0 = time.perf_counter()
    disc = Discretisation(params)  # one-time setup per parameter set (kernels come lazily)
    t_setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate(params, current, 0.01, start=start, disc=disc)  # warm-up: builds the kernels
    t_setup += time.perf_counter() - t0
    t0 = time.perf_counter()
    ours = simulate(params, current, t_end, start=start, disc=disc)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    radau = reference_simulate(params, current, t_end, start=start, rtol=rtol)
    t_radau = time.perf_counter() - t0
    ref = reference_simulate(params, current, t_end, start=start, rtol=ref_rtol)
    f_ref = ref.force_at(ours.t)
    same_ours, gap_ours = match_events(ours.events, ref.events)
    same_radau, gap_radau = match_events(radau.events, ref.events)
    return {
        "case": name,
        "events": len(ours.events),
        "sim_speed": t_end / t_ours,
        "setup_ms": 1e3 * t_setup,
        "radau_speed": t_end / t_radau,
        "ratio": t_radau / t_ours,
        "err_ours": max_relative_error(ours.normal_force, f_ref),
        "err_radau": max_relative_error(radau.force_at(ours.t), f_ref),
        "event_gap_ours": gap_ours if same_ours else float("inf"),
        "event_gap_radau": gap_radau if same_radau else float("inf"),
        "radau_nfev": radau.n_rhs,
    }


def table(rows: Sequence[dict], rtol: float, ref_rtol: float) -> str:
    head = (
        "| case | events | simulate [sim s / wall s] | simulate setup [ms] | Radau rtol "
        f"{rtol:g} [sim s / wall s] | speed ratio | max rel. F_n error simulate | "
        f"max rel. F_n error Radau {rtol:g} | max event-time error simulate [s] | "
        f"max event-time error Radau {rtol:g} [s] |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    )
    body = "".join(
        f"| {r['case']} | {r['events']} | {r['sim_speed']:.1f} | {r['setup_ms']:.1f} | "
        f"{r['radau_speed']:.3f} | "
        f"{r['ratio']:.0f}x | {r['err_ours']:.1e} | {r['err_radau']:.1e} | "
        f"{r['event_gap_ours']:.1e} | {r['event_gap_radau']:.1e} |\n"
        for r in rows
    )
    note = (
        f"\nErrors against `solve_ivp` Radau at rtol {ref_rtol:g} with located events "
        "(`experiments/paper/radau_reference.py`), on the 1 ms grid, relative to max |F_n|. "
        "Speeds from one run of each method in one process "
        f"({platform.processor() or platform.machine()}, BLAS threads "
        f"{os.environ.get('OPENBLAS_NUM_THREADS')}); the machine may be shared, so absolute "
        "rates vary between runs, the ratio less so. `simulate` is timed with its "
        "discretisation built beforehand (setup column: once per parameter set and step "
        "size). Target (3 A step and stick-slip cases): ratio >= 50x with error < 1e-6. The "
        "third case is smooth (the fast mode is never excited), where Radau takes long "
        "steps: the hardest case for a fixed 1 ms grid.\n"
    )
    return head + body + note


#: the cases with a row in docs/results/speed.csv: case -> (key, what, reference)
SPEED_ROWS = {
    "3 A step, 10 deg, 1 s": (
        "step",
        "`simulate`, 3 A step, 1 s at dt = 1 ms (F_n error {err:.1e})",
        "`solve_ivp` Radau rtol {rtol}",
    ),
    "stick-slip bench (slip_speed 0), 1 s": (
        "stick-slip",
        "`simulate`, stick-slip bench, {events} events (F_n error {err:.1e})",
        "Radau rtol {rtol}",
    ),
}


def speed_rows(rows: Sequence[dict], rtol: float, argv: list[str]) -> list[dict[str, str]]:
    """This script's rows of docs/results/speed.csv: the :data:`SPEED_ROWS` cases run."""
    out = []
    for r in rows:
        if r["case"] not in SPEED_ROWS:
            continue
        key, what, ref = SPEED_ROWS[r["case"]]
        what = what.format(err=r["err_ours"], events=r["events"])
        ratio = f"{r['ratio']:.0f}x faster"
        tol = f"{rtol:g}".replace("e-0", "e-")  # 1e-8, as the table writes it
        out.append(csv_row("bench_sim", key, what, "", ref.format(rtol=tol), ratio, argv))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    ap.add_argument("--rtol", type=float, default=1e-8, help="rtol of the timed Radau run")
    ap.add_argument("--ref-rtol", type=float, default=1e-11, help="rtol of the reference")
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    add_speed_csv_argument(ap, "rows: the 3 A step and stick-slip cases among --cases")
    args = ap.parse_args(argv)
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        tqdm = None
    names = tqdm(args.cases, desc="bench_sim") if tqdm else args.cases
    rows = [run_case(name, args.rtol, args.ref_rtol) for name in names]
    text = "# Simulation speed and accuracy\n\n" + table(rows, args.rtol, args.ref_rtol)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_sim.md").write_text(text)
    if args.speed_csv is not None:
        argv_used = sys.argv[1:] if argv is None else list(argv)
        update_speed_csv(args.speed_csv, speed_rows(rows, args.rtol, argv_used))
        print(f"updated {args.speed_csv}", file=sys.stderr)
    target = [r for r in rows if not r["case"].startswith("unstable")]
    worst = min((r["ratio"] for r in target), default=math.inf)
    err = max(r["err_ours"] for r in rows)
    ok = worst >= 50 and err < 1e-6
    print(
        f"target cases: slowest ratio {worst:.0f}x; all cases: worst F_n error {err:.1e}: "
        f"target {'met' if ok else 'MISSED'}"
    )
    return 0 if np.isfinite(err) else 1


if __name__ == "__main__":
    raise SystemExit(main())
