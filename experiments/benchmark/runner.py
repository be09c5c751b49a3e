"""Running the benchmark's episodes: tasks of a few seeded episodes of one controller on one
scenario, each a self-contained unit an executor can run anywhere (the controller is built
inside the task from its registry name, so only names, seeds and scenario data travel)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np

from wedge_env.params import WedgeClutchParams
from wedge_env.rollout import EpisodeRecord, run_episode

from ..controllers import ERROR, Unavailable, build_controller, spec_of
from .scenarios import Scenario


@dataclass
class Trace:
    """The first seed's signals, kept for the tracking plots."""

    t: np.ndarray  #: [s]
    force: np.ndarray  #: F_n [N]
    reference: np.ndarray  #: F_ref [N]
    current: np.ndarray  #: [A]
    termination: str


@dataclass
class Result:
    """One episode (a CSV row), its compute times, and its trace if kept for the plots."""

    controller: str
    scenario: str
    seed: int
    row: dict[str, Any]
    compute_s: np.ndarray
    record: Trace | None = None
    solver_cpu_s: np.ndarray | None = None  #: CPU time per solve, if the controller reports it


@dataclass(frozen=True)
class Task:
    """Episodes ``seeds`` of controller ``controller`` on ``scenario``; ``kind`` is ``"main"``
    (the tables) or ``"map"`` (a success-map cell); ``keep_first`` keeps the first trace."""

    kind: str
    controller: str
    scenario: Scenario
    seeds: tuple[int, ...]
    keep_first: bool = False

    @property
    def key(self) -> str:
        """Identifies the task within a run (its file name in the run folder)."""
        return (
            f"{self.kind}|{self.controller}|{self.scenario.name}|{','.join(map(str, self.seeds))}"
        )


@dataclass
class TaskResult:
    """What a task produced; ``note``: why it was skipped, or the error that stopped it."""

    task: Task
    results: list[Result] = field(default_factory=list)
    note: str | None = None


def run_task(task: Task, on_step: Callable[..., None] | None = None) -> TaskResult:
    """Build the controller and run the task's episodes (a controller that raises ends the task
    with an ``error`` note; the episodes before it are kept). ``on_step(seed, info, stats)``:
    a recording hook, ``run_episode``'s ``on_step`` with the episode's seed first."""
    env = task.scenario.make_env(spec_of(task.controller).decision_steps)
    try:
        try:
            ctrl = build_controller(task.controller, env, task.scenario)
        except Unavailable as exc:
            return TaskResult(task, [], str(exc))
        out = TaskResult(task)
        model = task.scenario.nominal_params() if ctrl.knows == "nominal" else None
        for i, seed in enumerate(task.seeds):
            t0 = time.perf_counter()
            try:
                hook = None if on_step is None else partial(on_step, seed)
                rec = run_episode(env, ctrl, seed, hook)
            except Exception as exc:  # a broken controller must not stop the sweep
                out.note = f"{ERROR} at seed {seed}: {type(exc).__name__}: {exc}"
                break
            wall = time.perf_counter() - t0
            row = _row(ctrl, task.controller, task.scenario, model, seed, rec, env, wall)
            keep = None
            if task.keep_first and i == 0:
                keep = Trace(rec.t, rec.force, rec.reference, rec.current, rec.termination)
            cpu = _solver_cpu(rec)
            out.results.append(
                Result(task.controller, task.scenario.name, seed, row, rec.compute_s, keep, cpu)
            )
        return out
    finally:
        env.close()


def make_tasks(
    kind: str,
    scenarios: list[Scenario],
    controllers: tuple[str, ...],
    seeds: list[int],
    keep_first: bool = False,
) -> list[Task]:
    """One task per (scenario, controller), in report order, over all ``seeds``."""
    return [
        Task(kind, name, sc, tuple(seeds), keep_first) for sc in scenarios for name in controllers
    ]


def run_sweep(
    scenarios: list[Scenario],
    controllers: tuple[str, ...],
    seeds: list[int],
    keep_first: bool = False,
    notes: dict[str, str] | None = None,
) -> list[Result]:
    """Run every (scenario, controller, seed) here, in order; skipped controllers and errors go
    to ``notes`` (key ``controller@scenario``)."""
    notes = {} if notes is None else notes
    results: list[Result] = []
    for task in make_tasks("main", list(scenarios), tuple(controllers), list(seeds), keep_first):
        res = run_task(task)
        results += res.results
        if res.note is not None:
            notes[f"{task.controller}@{task.scenario.name}"] = res.note
    return results


def _row(
    ctrl: Any,
    name: str,
    sc: Scenario,
    model: WedgeClutchParams | None,
    seed: int,
    rec: EpisodeRecord,
    env: gym.Env,
    wall: float,
) -> dict[str, Any]:
    m = rec.metrics
    p = env.unwrapped.params
    stats = rec.stats
    n_fallback = sum(1 for s in stats if s.get("fallback"))
    cpu = _solver_cpu(rec)
    cpu_med = "" if cpu is None else float(np.median(cpu)) * 1e6
    cpu_p99 = "" if cpu is None else float(np.percentile(cpu, 99)) * 1e6
    period = decision_period_s(env)
    comp = np.asarray(rec.compute_s, dtype=float)
    plant_steps = len(rec.plant_t) if rec.plant_t is not None else len(rec.t)
    return {
        "controller": name,
        "observes": ctrl.observes,
        "knows": ctrl.knows,
        "scenario": sc.name,
        "seed": seed,
        "env_id": sc.env_id,
        "alpha_deg": p.alpha_deg,
        "mu_c": p.mu_c,
        "model_alpha_deg": "" if model is None else model.alpha_deg,
        "model_mu_c": "" if model is None else model.mu_c,
        "slip_stable": bool(p.slip_stable),
        "F_final": float(env.unwrapped.reference.F_final),
        "rmse_n": m.rmse_n,
        "rmse_pct": m.rmse_pct,
        "overshoot_pct": m.overshoot_pct,
        "settle_s": m.settle_s,
        "effort": m.effort,
        "termination": m.termination or "none",
        "self_lock": int(m.termination == "self_lock"),
        "overload": int(m.termination == "overload"),
        "success": int(m.success),
        "period_ms": period * 1e3,
        "compute_us_median": m.compute_us_median,
        "compute_us_p99": m.compute_us_p99,
        "compute_us_max": float(comp.max()) * 1e6 if comp.size else 0.0,
        "deadline_misses": deadline_misses(comp, period),
        "solver_cpu_us_median": cpu_med,
        "solver_cpu_us_p99": cpu_p99,
        "fallbacks": n_fallback,
        "policy": str(getattr(ctrl, "env_id", "")),
        "steps": plant_steps,
        "decisions": len(rec.t),
        "wall_s": wall,
    }


def decision_period_s(env: gym.Env) -> float:
    """The decision period [s] of ``env``: ``decision_steps`` plant steps of ``control_dt``."""
    base = env.unwrapped
    d = int(getattr(getattr(base, "config", None), "decision_steps", 1))
    return d * float(base.control_dt)


def deadline_misses(compute_s: np.ndarray, period_s: float) -> int:
    """Decisions whose compute (the whole ``act``, [s]) took longer than the period [s]."""
    return int(np.count_nonzero(np.asarray(compute_s, dtype=float) > period_s))


def _solver_cpu(rec: EpisodeRecord) -> np.ndarray | None:
    """CPU time [s] per solve from ``last_stats["cpu_s"]`` (MPC), None if not reported."""
    cpu = [s["cpu_s"] for s in rec.stats if "cpu_s" in s]
    return np.asarray(cpu, dtype=float) if len(cpu) == len(rec.t) and cpu else None
