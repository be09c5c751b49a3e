"""Speed of the MPC: per-step solve time of the QP path vs IPOPT on the same episodes.

``python -m experiments.speed.bench_mpc [--seeds 2] [--plants 20] [--solvers daqp qrqp osqp ipopt
ipopt-nlp adaptive adaptive-ipopt] [--out results/bench_mpc.md]``

Every oracle solver runs the same episodes (WedgeClutch-v0 at 10 deg and
WedgeClutchUnstable-v0 at 6.5 deg, oracle state, the same seeds); the adaptive rows run on
``--plants`` fresh WedgeClutchRandom-v0 plants (seeds 0..plants-1) from 20 N noisy sensors,
one controller per row built once (its build time reported) and reset per episode. Rows run
interleaved episode by episode so that the load of other processes on the machine hits all
solvers alike. ``daqp``, ``qrqp``, ``osqp`` and ``ipopt``
solve the SAME condensed QP (``ipopt`` through ``casadi.nlpsol`` with constant
Hessian/Jacobian flags), so their closed loops are identical up to solver tolerances and the
times compare like with like; ``ipopt-nlp`` is the nonlinear variant (smoothed-contact NLP,
multiple shooting) shown for its cost. Reported per
solver: the solver call's wall time (``last_stats["wall_s"]``) and the whole ``act`` call
(estimator, QP assembly, solve) per control step, median / p99 / max, split by phase (fill on
the open-mode model, tracking on the slip model), the RMSE (a sanity check that the loops agree)
and the fallbacks. The whole ``act`` is also timed in CPU time (``last_stats["act_cpu_s"]``:
estimators, QP set-up, solve, feasibility check, the adaptive MPC's EKF and model switch):
median, p99, max and the deadline misses (calls over 1 ms and over 10 ms of CPU). The targets
of issue 4: QP median <= 1 ms, p99 <= 3 ms, >= 5x faster than IPOPT; of issue 21 (adaptive
MPC, whole act, CPU): median <= 100 us, p99 <= 300 us, max <= 1 ms.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from .speed_csv import add_speed_csv_argument, update_speed_csv

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

CASES = (("WedgeClutch-v0", 10.0), ("WedgeClutchUnstable-v0", 6.5))
#: rows of the adaptive MPC (mpc.adaptive, sensors + nominal, force noise ADAPTIVE_NOISE [N]):
#: its QP with daqp, and the same QP through IPOPT
ADAPTIVE = {"adaptive": "daqp", "adaptive-ipopt": "ipopt"}
ADAPTIVE_NOISE = 20.0
#: the adaptive rows' plants: fresh draws of this id (one per seed)
RANDOM_ID = "WedgeClutchRandom-v0"
#: deadlines [s] whose misses (whole act CPU time above) are counted
DEADLINES = (1e-3, 1e-2)


def build_adaptive(solver: str) -> tuple[object, float]:
    """The adaptive MPC of row ``solver`` for :data:`RANDOM_ID` and its build time [s]."""
    from mpc import MPCConfig
    from mpc.adaptive import AdaptiveMPC

    t0 = time.perf_counter()
    ctrl = AdaptiveMPC.for_env(RANDOM_ID, config=MPCConfig(solver=ADAPTIVE[solver]))
    return ctrl, time.perf_counter() - t0


def run_case(env_id: str, solver: str, seed: int, built: tuple | None = None) -> dict:
    """One episode with ``solver`` (``built``: a controller and its build time [s], reset and
    reused); returns the per-step times [s] and metrics."""
    import gymnasium as gym

    import wedge_env  # noqa: F401
    from mpc import MPCConfig, MPCController
    from wedge_env.rollout import run_episode

    t0 = time.perf_counter()
    if solver.startswith("adaptive"):  # the adaptive MPC from 20 N noisy sensors
        env = gym.make(env_id, sensor_noise=ADAPTIVE_NOISE)
        ctrl, build_s = built if built is not None else build_adaptive(solver)
    else:
        env = gym.make(env_id)
        ctrl = MPCController(MPCConfig(solver=solver, params=env.unwrapped.params))
        build_s = time.perf_counter() - t0  # builds the solvers
    rec = run_episode(env, ctrl, seed)
    env.close()
    stats = rec.stats
    return {
        "solve": np.array([s["wall_s"] for s in stats]),
        "cpu": np.array([s["cpu_s"] for s in stats]),
        "act": np.array([s["act_s"] for s in stats]),
        "act_cpu": np.array([s["act_cpu_s"] for s in stats]),
        "phase": np.array([s["phase"] for s in stats]),
        "iters": np.array([s["iterations"] for s in stats]),
        "fallbacks": int(sum(s["fallback"] for s in stats)),
        "rmse_pct": rec.metrics.rmse_pct,
        "termination": rec.termination,
        "build_s": build_s,
    }


def run_decisions(env, ctrl, seed: int, d: int):
    """One episode of the 1 ms sensors env ``env`` with ``ctrl`` deciding every ``d`` plant
    steps (the action held in between), handed what an env of ``decision_steps=d`` gives a
    sensors controller: the sensors observation after the decision's last plant step and
    its info (restricted to the controller's contract) plus ``"plant_sensors"`` ((d, 3): the
    measured ``[F_n, theta_m, omega_m]`` after each plant step, NaN rows after the last) and
    ``"plant_current"`` (d,). Scored at 1 ms like :func:`wedge_env.rollout.run_episode`;
    returns its :class:`~wedge_env.rollout.EpisodeRecord`-like fields ``(stats, metrics,
    termination)``."""
    from mpc.measure import from_observation
    from wedge_env.metrics import PlantTrace
    from wedge_env.rollout import allowed_fields, contract_of, controller_seed

    fields = allowed_fields(*contract_of(ctrl))
    obs, info = env.reset(seed=seed)
    ctrl.reset(controller_seed(seed))
    trace, comp, stats, termination = PlantTrace(), [], [], ""
    extra: dict = {}
    done = False
    while not done:
        view = {k: info[k] for k in fields if k in info}
        view.update(extra)
        t0 = time.perf_counter()
        action = ctrl.act(obs, view)
        comp.append(time.perf_counter() - t0)
        stats.append(dict(ctrl.last_stats))
        rows, currents = np.full((d, 3), np.nan), np.full(d, np.nan)
        for k in range(d):
            obs, _, terminated, truncated, info = env.step(action)
            trace.add(info)
            rows[k] = from_observation(obs, info)
            currents[k] = info["current"]
            if terminated or truncated:
                termination = info.get("termination", "") if terminated else ""
                done = True
                break
        extra = {"plant_sensors": rows, "plant_current": currents}
    base = env.unwrapped
    metrics = trace.metrics(base.reference, base.episode_seconds, termination, np.asarray(comp))
    return stats, metrics, termination


def _us(x: np.ndarray, q: float | str) -> float:
    if x.size == 0:
        return float("nan")
    if q == "max":
        return float(np.max(x) * 1e6)
    return float(np.percentile(x, q) * 1e6)


def summarise(solver: str, rs: list[dict]) -> dict:
    """One table row: the per-step times [us] and outcomes of ``solver``'s episodes ``rs``."""
    solve = np.concatenate([r["solve"] for r in rs])
    cpu = np.concatenate([r["cpu"] for r in rs])
    act = np.concatenate([r["act"] for r in rs])
    act_cpu = np.concatenate([r["act_cpu"] for r in rs])
    phase = np.concatenate([r["phase"] for r in rs])
    iters = np.concatenate([r["iters"] for r in rs])
    return {
        "solver": solver,
        "steps": solve.size,
        "med": _us(solve, 50),
        "p99": _us(solve, 99),
        "max": _us(solve, "max"),
        "cpu_med": _us(cpu, 50),
        "cpu_p99": _us(cpu, 99),
        "act_med": _us(act, 50),
        "act_p99": _us(act, 99),
        "act_max": _us(act, "max"),
        "act_cpu_med": _us(act_cpu, 50),
        "act_cpu_p99": _us(act_cpu, 99),
        "act_cpu_max": _us(act_cpu, "max"),
        "misses": tuple(int(np.sum(act_cpu > d)) for d in DEADLINES),
        "episodes": len(rs),
        "fill_med": _us(solve[phase == "fill"], 50),
        "fill_p99": _us(solve[phase == "fill"], 99),
        "track_med": _us(solve[phase == "track"], 50),
        "track_p99": _us(solve[phase == "track"], 99),
        "iters": float(np.mean(iters)) if np.all(iters >= 0) else float("nan"),
        "rmse": [r["rmse_pct"] for r in rs],
        "fallbacks": sum(r["fallbacks"] for r in rs),
        "terminations": sum(bool(r["termination"]) for r in rs),
        "build_ms": 1e3 * float(np.median([r["build_s"] for r in rs])),
    }


def _table_row(r: dict, ref: dict | None) -> str:
    if ref is not None and r is not ref:
        speed = (
            f"{ref['med'] / r['med']:.1f} / {ref['p99'] / r['p99']:.1f}; "
            f"{ref['cpu_p99'] / r['cpu_p99']:.1f}"
        )
    else:
        speed = "-"
    iters = "n/a" if np.isnan(r["iters"]) else f"{r['iters']:.1f}"
    return (
        f"| {r['solver']} | {r['steps']} | {r['med']:.0f} | {r['p99']:.0f} | {r['max']:.0f} "
        f"| {r['cpu_med']:.0f} / {r['cpu_p99']:.0f} | {r['act_med']:.0f} "
        f"| {r['act_p99']:.0f} | {r['fill_med']:.0f} / "
        f"{r['fill_p99']:.0f} | {r['track_med']:.0f} / {r['track_p99']:.0f} | {iters} | "
        f"{speed} | {' '.join(f'{x:.2f}' for x in r['rmse'])} | {r['fallbacks']} | "
        f"{r['terminations']} | {r['build_ms']:.0f} |"
    )


def _act_row(r: dict) -> str:
    m1, m10 = r["misses"]
    return (
        f"| {r['solver']} | {r['episodes']} | {r['steps']} | {r['act_cpu_med']:.0f} | "
        f"{r['act_cpu_p99']:.0f} | {r['act_cpu_max']:.0f} | {r['cpu_med']:.0f} / "
        f"{r['cpu_p99']:.0f} | {r['act_med']:.0f} / {r['act_p99']:.0f} / {r['act_max']:.0f} | "
        f"{m1} | {m10} |"
    )


def report(rows: list[dict], seeds: int, load: tuple[float, float], wall: float) -> str:
    """The markdown report of the rows of :func:`summarise` (speed-ups against ipopt)."""
    ref = next((r for r in rows if r["solver"] == "ipopt"), None)
    lines = [
        "# MPC solve time per control step: QP path vs IPOPT",
        "",
        f"Episodes: {', '.join(f'{e} ({a:g} deg)' for e, a in CASES)}, seeds 0..{seeds - 1},"
        f" oracle state, 1500 steps each (adaptive rows: fresh {RANDOM_ID} plants); daqp, "
        "qrqp, osqp and ipopt solve the same condensed QP (ipopt via nlpsol), ipopt-nlp is the "
        "smoothed-contact NLP; adaptive is the adaptive "
        "MPC of mpc.adaptive from the sensors (force noise 20 N, EKF of angle and friction) "
        "and adaptive-ipopt its same QP through IPOPT. Times in microseconds "
        "per control step; speed-ups are relative to ipopt on the same QP.",
        "",
        "| solver | steps | solve med | solve p99 | solve max | solve CPU med / p99 | act med | "
        "act p99 | fill med / p99 | track med / p99 | mean iters | x faster than IPOPT (wall med"
        " / p99; CPU p99) | RMSE % per episode | fallbacks | terminations | build ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    adaptive_ref = next((q for q in rows if q["solver"] == "adaptive-ipopt"), None)
    # the adaptive rows compare with their own QP through IPOPT
    lines += [_table_row(r, adaptive_ref if r["solver"] in ADAPTIVE else ref) for r in rows]
    lines += [
        "",
        "## The whole controller call (`act`), CPU time of this process",
        "",
        "Per control step (1 ms): estimators, QP set-up, solve, feasibility check and, in the "
        f"adaptive rows, the EKF and the model switch; the adaptive rows on fresh {RANDOM_ID} "
        "plants. Deadline misses: calls whose CPU time exceeds the period (1 ms: this design's "
        "decision period; 10 ms: the -v1 design's).",
        "",
        "| solver | episodes | steps | act CPU med | act CPU p99 | act CPU max | solve CPU med"
        " / p99 | act wall med / p99 / max | misses > 1 ms | misses > 10 ms |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [_act_row(r) for r in rows]
    lines += [
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; load average {load[0]:.2f} at the start and "
        f"{load[1]:.2f} at the end (other processes share the cores, so absolute times "
        f"are upper bounds; the solvers ran interleaved, so the ratios are fair). "
        f"Wall time of the benchmark: {wall:.0f} s.",
        "",
        "Targets (issue 4): QP median <= 1000 us, p99 <= 3000 us, >= 5x faster than IPOPT. "
        "`solve` is the wall time of the CasADi solver call (plus a cold retry if a warm start "
        "failed), `solve CPU` the CPU time of this process over the same call (what the solver "
        "itself costs: when other processes keep both cores busy, the OS pre-empts this one "
        "for whole time slices of a few ms, which shows in the wall-time p99 of every solver "
        "alike); `act` is the whole controller call (wall). daqp does not report iterations "
        "through CasADi.",
    ]
    adaptive = next((q for q in rows if q["solver"] == "adaptive"), None)
    if adaptive is not None:
        lines += ["", adaptive_verdict(adaptive)]
    return "\n".join(lines) + "\n"


#: targets of the adaptive MPC (issue 21): whole act CPU median, p99 and max [us]
ADAPTIVE_TARGETS = {"act_cpu_med": 100.0, "act_cpu_p99": 300.0, "act_cpu_max": 1000.0}
_LABELS = {
    "act_cpu_med": "act CPU median",
    "act_cpu_p99": "act CPU p99",
    "act_cpu_max": "act CPU max",
}


def target_checks(r: dict) -> list[tuple[str, float, float, bool]]:
    """``(key, value, target, met)`` of the adaptive row ``r`` per :data:`ADAPTIVE_TARGETS`
    [us]."""
    return [(k, r[k], t, r[k] <= t) for k, t in ADAPTIVE_TARGETS.items()]


def adaptive_verdict(r: dict) -> str:
    """One sentence: the adaptive row against :data:`ADAPTIVE_TARGETS`."""
    parts = [
        f"{_LABELS[k]} {v:.0f} us (target <= {t:.0f}: {'met' if ok else 'missed'})"
        for k, v, t, ok in target_checks(r)
    ]
    m1, m10 = r["misses"]
    parts.append(f"deadline misses {m1} at 1 ms and {m10} at 10 ms (target 0)")
    return "Targets of the adaptive MPC (issue 21): " + "; ".join(parts) + "."


#: ``what`` of the rows of docs/results/speed.csv this benchmark writes, per solver
SPEED_ROWS = {
    "daqp": "MPC QP (daqp, oracle state), solve per step (`docs/results/bench_mpc.md`)",
    "adaptive": (
        "adaptive MPC (`mpc.adaptive`, EKF of angle and friction, slip+/slip-/stick models, "
        "20 N noise, fresh Random plants), whole `act` per step, CPU "
        "(`docs/results/bench_mpc.md`)"
    ),
}


def speed_rows(rows: list[dict], load: tuple[float, float], command: str) -> list[dict]:
    """Rows of docs/results/speed.csv (:mod:`.speed_csv`, keys ``bench_mpc:<solver>``) for the
    daqp and adaptive rows of this run, each against its QP through IPOPT."""
    by = {r["solver"]: r for r in rows}
    when = time.strftime("%Y-%m-%d %H:%M")
    out = []
    for solver, ref_name, ref_label in (
        ("daqp", "ipopt", "IPOPT on the same QP"),
        ("adaptive", "adaptive-ipopt", "its QP through IPOPT"),
    ):
        r, ref = by.get(solver), by.get(ref_name)
        if r is None or ref is None:
            continue
        ratio = f"{ref['med'] / r['med']:.1f}x faster"
        ours = (
            f"{r['med']:.0f} us median wall; CPU {r['cpu_med']:.0f} / "
            f"{r['cpu_p99']:.0f} us median / p99"
        )
        if solver == "adaptive":
            met = [f"{t:.0f} us: {'met' if ok else 'missed'}" for _, _, t, ok in target_checks(r)]
            ratio = f"solve {ratio} (act targets {' / '.join(met)})"
            ours = (
                f"act CPU {r['act_cpu_med']:.0f} / {r['act_cpu_p99']:.0f} / "
                f"{r['act_cpu_max']:.0f} us median / p99 / max, misses {r['misses'][0]} at 1 ms "
                f"and {r['misses'][1]} at 10 ms ({r['steps']} steps); solve CPU "
                f"{r['cpu_med']:.0f} / {r['cpu_p99']:.0f} us median / p99"
            )
        out.append(
            {
                "what": SPEED_ROWS[solver],
                "ours": ours,
                "reference": f"{ref_label}, {ref['med']:,.0f} us median",
                "ratio": ratio,
                "measured": f"{when}, `{command}` (load {load[0]:.1f}-{load[1]:.1f})",
                "key": f"bench_mpc:{solver}",
            }
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2, help="episodes per case (oracle rows)")
    ap.add_argument(
        "--plants", type=int, default=20, help=f"fresh {RANDOM_ID} plants (adaptive rows)"
    )
    ap.add_argument(
        "--solvers",
        nargs="+",
        default=["daqp", "qrqp", "osqp", "ipopt", "ipopt-nlp", *ADAPTIVE],
        help=f"QP/NLP solvers (oracle state) and the adaptive MPC rows {list(ADAPTIVE)}",
    )
    ap.add_argument("--out", default="results/bench_mpc.md", help="report file (markdown)")
    add_speed_csv_argument(ap, "rows: the daqp and adaptive ones")
    args = ap.parse_args(argv)

    load0 = os.getloadavg()
    t_start = time.perf_counter()
    for name, n in (("--seeds", args.seeds), ("--plants", args.plants)):
        if not 0 <= n <= 10_000:
            ap.error(f"{name} must lie in 0..10000, got {n}")
    runs: dict[str, list[dict]] = {s: [] for s in args.solvers}
    oracle = [s for s in args.solvers if s not in ADAPTIVE]
    adaptive = [s for s in args.solvers if s in ADAPTIVE]
    for env_id, _alpha in CASES:
        for seed in range(args.seeds):
            for solver in oracle:  # interleaved: the same background load for all
                runs[solver].append(run_case(env_id, solver, seed))
                print(f"  {env_id} seed {seed} {solver}: done", file=sys.stderr)
    built = {s: build_adaptive(s) for s in adaptive}
    for seed in range(args.plants):
        for solver in adaptive:
            runs[solver].append(run_case(RANDOM_ID, solver, seed, built[solver]))
            print(f"  {RANDOM_ID} plant {seed} {solver}: done", file=sys.stderr)
    runs = {s: rs for s, rs in runs.items() if rs}
    load1 = os.getloadavg()
    rows = [summarise(solver, rs) for solver, rs in runs.items()]
    text = report(rows, args.seeds, (load0[0], load1[0]), time.perf_counter() - t_start)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}", file=sys.stderr)
    if args.speed_csv:
        argv_text = " ".join(sys.argv[1:] if argv is None else argv)
        command = f"python -m experiments.speed.bench_mpc {argv_text}".strip()
        update_speed_csv(Path(args.speed_csv), speed_rows(rows, (load0[0], load1[0]), command))
        print(f"updated {args.speed_csv}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
