"""Benchmark: MPC vs PPO vs classical baselines on identical seeded episodes over the stability map.

Every controller of :data:`CONTROLLERS` runs the same seeded episodes of every scenario of
:data:`SCENARIOS` (``env.reset(seed)`` draws the reference, and in the randomised scenario the
plant, identically for all controllers). Metrics are those of TASK.md
(:mod:`wedge_env.metrics`). Outputs in ``--out`` (default ``results/``):

* ``benchmark.csv``: one row per (controller, scenario, seed). All metrics are finite except
  ``settle_s``, written ``inf`` when the force never stays in the 5 % band (``float("inf")``
  and pandas read it); a terminated episode scores its RMSE with the force held at its last
  value to the end of the episode (TASK.md), so a crash has a large but finite RMSE.
* ``benchmark.md``: a summary (RMSE % per controller and scenario) and the aggregates (mean,
  std, min, max over seeds; compute time pooled over all calls: median and p99).
* ``success_map.csv`` and PNGs: ``tracking_<scenario>.png`` (all controllers, first seed),
  ``tracking_overview.png``, ``tracking_highlights.png`` (four scenarios, the README figure),
  ``metric_by_angle.png``, ``success_map.png`` (per controller, over
  a grid of (alpha, mu_c) with the critical line ``mu_c = tan(alpha)``).
* ``benchmark_meta.json``: configuration, seeds, package versions, git commit, skipped
  controllers and why, wall times.

Controllers whose package or policy is missing (MPC needs casadi, PPO needs ``agents`` and a
shipped policy) are skipped with a printed note, never silently.

Usage: ``wedge-env benchmark --quick`` (about 3 minutes on 2 cores), ``--tiny`` (seconds, for
CI), ``--full``; ``python -m experiments.benchmark --help``.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import json
import math
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from importlib import metadata
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import wedge_env  # noqa: F401  (registers the env ids)
from wedge_env.params import WedgeClutchParams
from wedge_env.rollout import Controller, EpisodeRecord, run_episode

REPO_ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class Scenario:
    """One benchmark scenario: a registered env id with kwargs, and the controllers' model.

    ``model``: ``None`` = model-based controllers use the episode's true parameters
    (``info["params"]``); a dict = they use the episode's parameters with these fields replaced
    (model mismatch; ``mu_s`` is raised to ``mu_c`` if needed). ``ppo_policy``: the policy
    used by ``ppo`` (a shipped env id or a policy directory); ``None`` = automatic
    (:func:`ppo_policy_for`).
    """

    name: str
    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    model: dict[str, float] | None = None
    ppo_policy: str | None = None
    description: str = ""

    @property
    def randomized(self) -> bool:
        """Whether the plant is drawn per episode."""
        reg = wedge_env.SCENARIOS.get(self.env_id, {})
        return bool(self.env_kwargs.get("randomize", reg.get("randomize")))

    @property
    def alpha_deg(self) -> float | None:
        """Plant wedge angle [deg] if fixed."""
        if self.randomized:
            return None
        return float(
            self.env_kwargs.get("alpha_deg", wedge_env.SCENARIOS[self.env_id]["alpha_deg"])
        )

    @property
    def nominal_friction(self) -> bool:
        return self.model is None and "mu_c" not in self.env_kwargs and self.alpha_deg is not None

    def model_of(self, plant: WedgeClutchParams) -> WedgeClutchParams:
        """The controllers' model for a plant with parameters ``plant``."""
        return plant if self.model is None else override(plant, self.model)

    def make_env(self) -> gym.Env:
        return gym.make(self.env_id, **self.env_kwargs)


def override(p: WedgeClutchParams, changes: dict[str, float]) -> WedgeClutchParams:
    """``p`` with ``changes``; ``mu_s`` raised to a new ``mu_c`` unless given."""
    changes = dict(changes)
    if "mu_c" in changes and "mu_s" not in changes:
        changes["mu_s"] = max(p.mu_s, changes["mu_c"])
    return p.replace(**changes)


def _angle(alpha: float) -> Scenario:
    env_id = "WedgeClutchUnstable-v0" if alpha == 6.5 else "WedgeClutch-v0"
    kwargs = {} if alpha in (10.0, 6.5) else {"alpha_deg": alpha}
    crit = math.degrees(math.atan(WedgeClutchParams().mu_c))
    side = "stable" if alpha > crit else "unstable"
    return Scenario(
        f"alpha={alpha:g}",
        env_id,
        kwargs,
        None,
        None,
        f"alpha {alpha:g} deg, mu_c 0.12 (slip model {side}; critical angle {crit:.2f} deg)",
    )


#: every scenario, in report order
SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in [
        _angle(10.0),
        _angle(7.3),
        _angle(6.84),
        _angle(6.5),
        _angle(6.0),
        Scenario(
            "mu0.14/model0.12@7",
            "WedgeClutchNearCritical-v0",
            {"mu_c": 0.14},
            {"mu_c": 0.12},
            None,
            "plant mu_c 0.14 at 7 deg (unstable), controllers' model mu_c 0.12 (stable)",
        ),
        Scenario(
            "mu0.10/model0.12@6.5",
            "WedgeClutchUnstable-v0",
            {"mu_c": 0.10},
            {"mu_c": 0.12},
            None,
            "plant mu_c 0.10 at 6.5 deg (stable), controllers' model mu_c 0.12 (unstable)",
        ),
        Scenario(
            "random",
            "WedgeClutchRandom-v0",
            {},
            {"alpha_deg": 8.0, "mu_c": 0.12},
            None,
            "alpha U[6,10] deg, mu_c U[0.10,0.14] per episode, unknown to the controllers "
            "(model-based ones use the centre: 8 deg, 0.12)",
        ),
        Scenario(
            "random/alpha-known",
            "WedgeClutchRandom-v0",
            {},
            {"mu_c": 0.12},
            None,
            "the same episodes; model-based controllers know the geometry (alpha) but not the "
            "friction (model mu_c 0.12); PPO sees the same as in random",
        ),
    ]
}


#: scenarios of ``tracking_highlights.png`` (the README figure)
HIGHLIGHTS = ("alpha=10", "alpha=6.84", "alpha=6.5", "mu0.14/model0.12@7")


def grid_scenario(alpha_deg: float, mu_c: float) -> Scenario:
    """A success-map cell: the plant at ``(alpha_deg, mu_c)``, known to model-based controllers;
    ``ppo`` uses the randomised-scenario policy (the one trained over the angle range)."""
    p = WedgeClutchParams()
    kwargs = {"alpha_deg": float(alpha_deg), "mu_c": float(mu_c), "mu_s": max(p.mu_s, mu_c)}
    return Scenario(f"map:{alpha_deg:g},{mu_c:g}", "WedgeClutch-v0", kwargs, None, RANDOM_POLICY)


# --------------------------------------------------------------------------- controllers
#: prefix of the notes of controllers that raised during an episode
ERROR = "error"


class Unavailable(RuntimeError):
    """A controller cannot run here (missing package or policy); the message says why."""


def _env_limits(env: gym.Env) -> dict[str, float]:
    base = env.unwrapped
    return {
        "max_current": float(base.max_current),
        "control_dt": float(base.control_dt),
        "force_limit": float(base.force_limit),
    }


class EpisodeModel:
    """Wraps a model-based controller built with ``params=None`` for a randomised plant: its
    ``info["params"]`` become the episode's parameters with the scenario's model overrides."""

    def __init__(self, inner: Controller, model: dict[str, float]) -> None:
        self.inner = inner
        self.model = dict(model)
        self._plant: WedgeClutchParams | None = None
        self._params: WedgeClutchParams | None = None

    @property
    def last_stats(self) -> dict[str, Any] | None:
        return getattr(self.inner, "last_stats", None)

    def reset(self, seed: int | None = None) -> None:
        self.inner.reset(seed)

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        plant = info["params"]
        if plant is not self._plant:
            self._plant, self._params = plant, override(plant, self.model)
        return self.inner.act(observation, {**info, "params": self._params})


def _model_based(
    build: Callable[[WedgeClutchParams | None], Controller],
) -> Callable[[gym.Env, Scenario], Controller]:
    """A factory from ``build(params)``: params None = the episode's (from info), a fixed model
    when the plant is fixed, or an :class:`EpisodeModel` wrapper when it is randomised."""

    def factory(env: gym.Env, sc: Scenario) -> Controller:
        if sc.model is None:
            return build(None)
        if not sc.randomized:
            return build(sc.model_of(env.unwrapped.params))
        return EpisodeModel(build(None), sc.model)

    return factory


def _feedforward(env: gym.Env, sc: Scenario) -> Controller:
    from wedge_env.baselines import FeedforwardController

    lim = _env_limits(env)
    return _model_based(lambda p: FeedforwardController(p, lim["max_current"]))(env, sc)


def _pi(env: gym.Env, sc: Scenario) -> Controller:
    from wedge_env.baselines import PIController

    lim = _env_limits(env)
    build = lambda p: PIController(p, lim["max_current"], dt=lim["control_dt"])  # noqa: E731
    return _model_based(build)(env, sc)


def _gs_pi(env: gym.Env, sc: Scenario) -> Controller:
    from .controllers import GainScheduledPI

    lim = _env_limits(env)
    build = lambda p: GainScheduledPI(p, lim["max_current"], dt=lim["control_dt"])  # noqa: E731
    return _model_based(build)(env, sc)


def _import_mpc():
    try:
        import mpc
    except ImportError as exc:  # casadi missing, or the package itself
        raise Unavailable(f"mpc package not importable ({exc})") from exc
    if not hasattr(mpc, "MPCController"):
        raise Unavailable("mpc.MPCController not found")
    return mpc


def _mpc(information: str) -> Callable[[gym.Env, Scenario], Controller]:
    def factory(env: gym.Env, sc: Scenario) -> Controller:
        mpc = _import_mpc()
        lim = _env_limits(env)

        def build(p: WedgeClutchParams | None) -> Controller:
            return mpc.MPCController.make(information=information, params=p, **lim)

        return _model_based(build)(env, sc)

    return factory


#: the shipped policy trained over the whole (alpha, mu_c) range of the randomised scenario
RANDOM_POLICY = "WedgeClutchRandom-v0"


def ppo_policy_for(sc: Scenario, shipped: Sequence[str]) -> str:
    """The policy ``ppo`` runs on ``sc``: ``sc.ppo_policy`` if set; else the shipped policy of
    the scenario's env id when the plant has that id's geometry (``WedgeClutch-v0`` at 10 deg,
    ``WedgeClutchUnstable-v0`` at 6.5 deg, the randomised one on randomised plants); else the
    randomised-scenario policy, the one trained over the whole angle range."""
    if sc.ppo_policy is not None:
        return sc.ppo_policy
    if sc.randomized:
        return RANDOM_POLICY
    if sc.env_id in shipped and "alpha_deg" not in sc.env_kwargs:
        return sc.env_id
    return RANDOM_POLICY


#: the plain PPO policies (no prior): agents/policies/plain/<env-id>/
PLAIN_PREFIX = "plain/"


def plain_policy_for(sc: Scenario, shipped: Sequence[str]) -> str:
    """The plain policy ``ppo-plain`` runs on ``sc``: the one of the scenario's env id when the
    plant has that id's geometry and such a policy is shipped, else the 10 deg one."""
    from agents.policy import resolve_policy_dir

    if not sc.randomized and "alpha_deg" not in sc.env_kwargs:
        try:
            resolve_policy_dir(PLAIN_PREFIX + sc.env_id)
            return PLAIN_PREFIX + sc.env_id
        except (FileNotFoundError, ValueError):
            pass
    return PLAIN_PREFIX + "WedgeClutch-v0"


def _ppo(
    policy_of: Callable[[Scenario, Sequence[str]], str], prior_only: bool = False
) -> Callable[[gym.Env, Scenario], Controller]:
    def factory(env: gym.Env, sc: Scenario) -> Controller:
        try:
            import agents
        except ImportError as exc:
            raise Unavailable(f"agents package not importable ({exc})") from exc
        load = getattr(agents, "load_policy", None)
        if load is None:
            raise Unavailable("agents.load_policy not found (PPO not built yet)")
        shipped = getattr(agents, "shipped_policies", list)()
        env_id = policy_of(sc, shipped)
        try:
            ctrl = load(env_id)
        except (FileNotFoundError, KeyError, ValueError, OSError) as exc:
            raise Unavailable(f"no usable shipped PPO policy for {env_id} ({exc})") from exc
        spec = getattr(ctrl, "spec", None)
        need = getattr(spec, "obs_dim", None)
        have = env.observation_space.shape[0]
        if need is not None and need != have:
            raise Unavailable(
                f"PPO policy {env_id} expects {need} observations, the env gives {have}"
            )
        if prior_only:
            from .controllers import PriorOnly

            try:
                return PriorOnly(ctrl)
            except ValueError as exc:
                raise Unavailable(str(exc)) from exc
        return ctrl

    return factory


@dataclass(frozen=True)
class ControllerSpec:
    """A benchmark entry: ``factory(env, scenario) -> Controller`` (may raise Unavailable)."""

    name: str
    factory: Callable[[gym.Env, Scenario], Controller]
    description: str


#: every controller, in report order
CONTROLLERS: dict[str, ControllerSpec] = {
    c.name: c
    for c in [
        ControllerSpec(
            "feedforward",
            _feedforward,
            "open loop: braked fill to contact, then the static-balance current of F_ref",
        ),
        ControllerSpec(
            "pi",
            _pi,
            "force PI + static feedforward + motor-speed damping, anti-windup; fixed gains "
            "tuned once at 10 deg",
        ),
        ControllerSpec(
            "gs-pi",
            _gs_pi,
            "the PI with kp, ki scheduled on the model's tan(alpha) and tan(alpha) - mu_c",
        ),
        ControllerSpec("mpc-oracle", _mpc("oracle"), "mode-aware linear MPC, true state (info)"),
        ControllerSpec(
            "mpc-sensors", _mpc("sensors"), "the same MPC on sensors with a Kalman filter"
        ),
        ControllerSpec(
            "ppo",
            _ppo(ppo_policy_for),
            "shipped PPO policy of the scenario's id where the geometry matches (10 and 6.5 deg), "
            "else the randomised-scenario one (column policy of the CSV)",
        ),
        ControllerSpec(
            "ppo-prior",
            _ppo(ppo_policy_for, prior_only=True),
            "the physics prior of the ppo policy alone (its learned residual set to zero)",
        ),
        ControllerSpec(
            "ppo-plain",
            _ppo(plain_policy_for),
            "shipped plain PPO policy (no prior, no feedforward) of the scenario's id where one "
            "is shipped, else the plain WedgeClutch-v0 one (trained at 10 deg)",
        ),
        ControllerSpec(
            "ppo-random",
            _ppo(lambda sc, shipped: RANDOM_POLICY),
            "shipped PPO policy of WedgeClutchRandom-v0 (trained over 6-10 deg, mu_c 0.10-0.14)",
        ),
    ]
}


#: the default selection: every controller
DEFAULT_CONTROLLERS = tuple(CONTROLLERS)


# --------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class BenchmarkConfig:
    """What to run. Seeds are ``seed0, seed0 + 1, ...``; the map uses the first ``map_seeds``."""

    name: str = "quick"
    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    scenarios: tuple[str, ...] = tuple(SCENARIOS)
    n_seeds: int = 3
    seed0: int = 4_000_000  #: above agents.envs.MAX_TRAIN_SEED and its evaluation blocks
    map_alpha_deg: tuple[float, ...] = (3.0, 4.5, 6.0, 7.0, 8.0, 10.0)
    map_mu_c: tuple[float, ...] = (0.08, 0.10, 0.12, 0.14, 0.16)
    map_seeds: int = 1
    map_controllers: tuple[str, ...] | None = None  #: None = all of ``controllers``
    plots: bool = True
    progress: bool = True

    def __post_init__(self) -> None:
        for name in self.controllers:
            if name not in CONTROLLERS:
                raise ValueError(f"unknown controller {name!r}; choose from {list(CONTROLLERS)}")
        for name in self.map_controllers or ():
            if name not in CONTROLLERS:
                raise ValueError(
                    f"unknown map controller {name!r}; choose from {list(CONTROLLERS)}"
                )
        for name in self.scenarios:
            if name not in SCENARIOS:
                raise ValueError(f"unknown scenario {name!r}; choose from {list(SCENARIOS)}")
        if self.n_seeds < 1:
            raise ValueError(f"n_seeds must be >= 1, got {self.n_seeds}")
        if not 0 <= self.map_seeds <= self.n_seeds:
            raise ValueError(f"map_seeds must lie in 0..n_seeds, got {self.map_seeds}")
        for a in self.map_alpha_deg:
            if not 0.0 < a < 90.0:
                raise ValueError(f"map_alpha_deg entries must lie in (0, 90), got {a}")
        for mu in self.map_mu_c:
            if not 0.0 <= mu:
                raise ValueError(f"map_mu_c entries must be >= 0, got {mu}")

    @property
    def seeds(self) -> list[int]:
        return [self.seed0 + k for k in range(self.n_seeds)]

    @property
    def map_grid(self) -> list[tuple[float, float]]:
        return [(a, mu) for mu in self.map_mu_c for a in self.map_alpha_deg]

    @property
    def map_names(self) -> tuple[str, ...]:
        names = self.controllers if self.map_controllers is None else self.map_controllers
        return tuple(n for n in names if n in self.controllers) if self.map_seeds else ()


PRESETS: dict[str, BenchmarkConfig] = {
    "tiny": BenchmarkConfig(
        name="tiny",
        scenarios=("alpha=10", "alpha=6.5"),
        n_seeds=1,
        map_alpha_deg=(3.0, 10.0),
        map_mu_c=(0.12,),
        map_controllers=("pi", "mpc-oracle", "ppo-random"),
        progress=False,
    ),
    "quick": BenchmarkConfig(
        name="quick",
        n_seeds=5,
        map_alpha_deg=(3.0, 4.5, 6.0, 7.0, 8.0, 10.0),
        map_mu_c=(0.08, 0.10, 0.12, 0.14, 0.16),
        map_seeds=2,
        map_controllers=("feedforward", "pi", "gs-pi", "mpc-oracle", "ppo-random"),
    ),
    "full": BenchmarkConfig(
        name="full",
        n_seeds=20,
        map_alpha_deg=(3.0, 4.0, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 8.0, 9.0, 10.0),
        map_mu_c=(0.06, 0.08, 0.10, 0.11, 0.12, 0.13, 0.14, 0.16),
        map_seeds=3,
    ),
}


# --------------------------------------------------------------------------- running
@dataclass
class Result:
    """One episode of the sweep (a CSV row), and its trace if kept for the plots."""

    controller: str
    scenario: str
    seed: int
    row: dict[str, Any]
    compute_s: np.ndarray
    record: EpisodeRecord | None = None
    solver_cpu_s: np.ndarray | None = None  #: CPU time per solve, if the controller reports it


def _row(
    ctrl: str, sc: Scenario, seed: int, rec: EpisodeRecord, env: gym.Env, wall: float, policy: str
) -> dict[str, Any]:
    m = rec.metrics
    p = env.unwrapped.params
    model = None if sc.model is None else sc.model_of(p)
    stats = rec.stats
    n_fallback = sum(1 for s in stats if s.get("fallback"))
    cpu = _solver_cpu(rec)
    cpu_med = "" if cpu is None else float(np.median(cpu)) * 1e6
    cpu_p99 = "" if cpu is None else float(np.percentile(cpu, 99)) * 1e6
    return {
        "controller": ctrl,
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
        "compute_us_median": m.compute_us_median,
        "compute_us_p99": m.compute_us_p99,
        "solver_cpu_us_median": cpu_med,
        "solver_cpu_us_p99": cpu_p99,
        "fallbacks": n_fallback,
        "policy": policy,
        "steps": len(rec.t),
        "wall_s": wall,
    }


def _solver_cpu(rec: EpisodeRecord) -> np.ndarray | None:
    """CPU time [s] per solve from ``last_stats["cpu_s"]`` (MPC), None if not reported."""
    cpu = [s["cpu_s"] for s in rec.stats if "cpu_s" in s]
    return np.asarray(cpu, dtype=float) if len(cpu) == len(rec.t) and cpu else None


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="benchmark", unit="ep", file=sys.stderr, dynamic_ncols=True)


def run_sweep(
    scenarios: Sequence[Scenario],
    controllers: Sequence[str],
    seeds: Sequence[int],
    keep_first: bool = False,
    notes: dict[str, str] | None = None,
    bar=None,
) -> list[Result]:
    """Run every (scenario, controller, seed); skipped controllers go to ``notes`` (key
    ``controller@scenario``); ``keep_first`` keeps the trace of the first seed."""
    notes = {} if notes is None else notes
    results: list[Result] = []
    for sc in scenarios:
        env = sc.make_env()
        for name in controllers:
            key = f"{name}@{sc.name}"
            try:
                ctrl = CONTROLLERS[name].factory(env, sc)
            except Unavailable as exc:
                notes[key] = str(exc)
                if bar is not None:
                    bar.update(len(seeds))
                continue
            for i, seed in enumerate(seeds):
                if bar is not None:
                    bar.set_postfix_str(f"{name} {sc.name}", refresh=False)
                t0 = time.perf_counter()
                try:
                    rec = run_episode(env, ctrl, seed)
                except Exception as exc:  # a broken controller must not stop the sweep
                    notes[key] = f"{ERROR} at seed {seed}: {type(exc).__name__}: {exc}"
                    if bar is not None:
                        bar.update(len(seeds) - i)
                    break
                wall = time.perf_counter() - t0
                row = _row(name, sc, seed, rec, env, wall, str(getattr(ctrl, "env_id", "")))
                keep = rec if (keep_first and i == 0) else None
                cpu = _solver_cpu(rec)
                results.append(Result(name, sc.name, seed, row, rec.compute_s, keep, cpu))
                if bar is not None:
                    bar.update(1)
        env.close()
    return results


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


def summary_table(agg: Sequence[dict], controllers: Sequence[str], scenarios: Sequence[str]):
    """Markdown pivot: RMSE % mean per controller (rows) and scenario (columns); a cell marks
    ``SL k/n`` / ``OL k/n`` terminations and ``*`` = success in every episode."""
    index = {(a["controller"], a["scenario"]): a for a in agg}
    scen = [s for s in scenarios if any((c, s) in index for c in controllers)]
    lines = [
        "| controller | " + " | ".join(scen) + " |",
        "|---|" + "---:|" * len(scen),
    ]
    for c in controllers:
        if not any((c, s) in index for s in scen):
            continue
        cells = []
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


def controller_table(results: Sequence[Result], controllers: Sequence[str]) -> str:
    """Markdown table per controller over the whole sweep: episodes, successes, terminations,
    median RMSE, compute time per action pooled over every call (median, p99): wall time of
    ``act``, and the solver's CPU time where the controller reports it (MPC; wall time minus
    what the OS gave to other processes, so less sensitive to a loaded machine)."""
    lines = [
        "| controller | episodes | success | self-lock | overload | RMSE % median "
        "| act wall us median / p99 | solver CPU us median / p99 |",
        "|---|---:|---:|---:|---:|---:|---|---|",
    ]
    for c in controllers:
        rs = [r for r in results if r.controller == c]
        if not rs:
            continue
        us = np.concatenate([r.compute_s for r in rs]) * 1e6
        n_ok = sum(r.row["success"] for r in rs)
        cpus = [r.solver_cpu_s for r in rs if r.solver_cpu_s is not None]
        cpu_txt = "-"
        if len(cpus) == len(rs):
            cu = np.concatenate(cpus) * 1e6
            cpu_txt = f"{_fmt(float(np.median(cu)), 1)} / {_fmt(float(np.percentile(cu, 99)), 1)}"
        lines.append(
            f"| {c} | {len(rs)} | {n_ok}/{len(rs)} | {sum(r.row['self_lock'] for r in rs)} "
            f"| {sum(r.row['overload'] for r in rs)} "
            f"| {_fmt(float(np.median([r.row['rmse_pct'] for r in rs])))} "
            f"| {_fmt(float(np.median(us)), 1)} / {_fmt(float(np.percentile(us, 99)), 1)} "
            f"| {cpu_txt} |"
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


def _success_map(results: Sequence[Result], cfg: BenchmarkConfig) -> list[dict[str, Any]]:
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
                    "slip_stable": bool(math.tan(math.radians(a)) > mu),
                }
            )
    return cells


# --------------------------------------------------------------------------- provenance
_PACKAGES = (
    "wedge-env",
    "numpy",
    "scipy",
    "gymnasium",
    "casadi",
    "torch",
    "stable-baselines3",
    "matplotlib",
    "tqdm",
)


def package_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_commit() -> dict[str, Any]:
    """HEAD commit of the repository and whether the work tree differs from it."""

    def git(*args: str) -> str | None:
        try:
            res = subprocess.run(
                ["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=10
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return res.stdout.strip() if res.returncode == 0 else None

    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": git("rev-parse", "HEAD"), "dirty": None if status is None else bool(status)}


# --------------------------------------------------------------------------- outputs
def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Rows as CSV (floats as repr: ``inf`` stays ``inf``)."""
    if not rows:
        path.write_text("")
        return
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})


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


def run_benchmark(cfg: BenchmarkConfig, out_dir: str | Path = "results") -> BenchmarkOutput:
    """Run the sweep and the success map, write every output into ``out_dir``."""
    t_start = time.perf_counter()
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenarios = [SCENARIOS[s] for s in cfg.scenarios]
    cells = [grid_scenario(a, mu) for a, mu in cfg.map_grid] if cfg.map_names else []
    seeds = cfg.seeds
    map_seeds = seeds[: cfg.map_seeds]
    total = len(scenarios) * len(cfg.controllers) * len(seeds)
    total += len(cells) * len(cfg.map_names) * len(map_seeds)
    notes: dict[str, str] = {}
    bar = _progress(total, cfg.progress)
    try:
        results = run_sweep(scenarios, cfg.controllers, seeds, True, notes, bar)
        t_sweep = time.perf_counter() - t_start
        map_results = run_sweep(cells, cfg.map_names, map_seeds, False, notes, bar)
    finally:
        if bar is not None:
            bar.close()
    t_runs = time.perf_counter() - t_start
    agg = aggregate(results)
    smap = _success_map(map_results, cfg)
    skipped = _skipped({k: v for k, v in notes.items() if not v.startswith(ERROR)})
    errors = _skipped({k: v for k, v in notes.items() if v.startswith(ERROR)})
    summary = summary_table(agg, cfg.controllers, cfg.scenarios)
    summary += "\n\n" + controller_table(results, cfg.controllers)

    files = [out / "benchmark.csv", out / "success_map.csv", out / "benchmark.md"]
    write_csv(files[0], [r.row for r in results])
    write_csv(files[1], smap)
    meta = {
        "config": asdict(cfg),
        "seeds": seeds,
        "map_seeds": map_seeds,
        "scenarios": {s.name: asdict(s) for s in scenarios},
        "controllers": {n: CONTROLLERS[n].description for n in cfg.controllers},
        "skipped": skipped,
        "errors": errors,
        "episodes": len(results),
        "map_episodes": len(map_results),
        "started_utc": started,
        "wall_s": {"sweep": t_sweep, "map": t_runs - t_sweep},
        "versions": package_versions(),
        "git": git_commit(),
        "platform": platform.platform(),
        "command": " ".join(sys.argv),
    }
    files[2].write_text(_markdown(cfg, agg, summary, skipped, meta))
    if cfg.plots:
        from . import plots

        traces = {(r.scenario, r.controller): r.record for r in results if r.record is not None}
        files += plots.tracking_plots(traces, scenarios, cfg.controllers, out)
        shown = [s for s in HIGHLIGHTS if any(k[0] == s for k in traces)]
        if shown:
            path = out / "tracking_highlights.png"
            files.append(plots.tracking_overview(traces, shown, cfg.controllers, path, dpi=80))
        files.append(plots.metric_by_angle(agg, scenarios, cfg.controllers, out))
        if smap:
            files.append(plots.success_map(smap, cfg, out))
    meta["wall_s"]["total"] = time.perf_counter() - t_start
    meta_path = out / "benchmark_meta.json"
    meta_path.write_text(json.dumps(meta, indent=2, default=str))
    files.append(meta_path)
    return BenchmarkOutput(out, results, agg, smap, notes, summary, files, meta)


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


def _markdown(cfg, agg, summary, skipped, meta) -> str:
    seeds = meta["seeds"]
    lines = [
        f"# Benchmark ({cfg.name})",
        "",
        f"Seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} per scenario), identical for every "
        f"controller. Started {meta['started_utc']}, git {meta['git']['commit']}"
        f"{' (dirty)' if meta['git']['dirty'] else ''}.",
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
    lines += [f"- `{n}`: {d}" for n, d in meta["controllers"].items()]
    if skipped:
        lines += ["", "## Skipped", ""]
        lines += [f"- `{k}`: {v}" for k, v in skipped.items()]
    if meta["errors"]:
        lines += ["", "## Errors (episodes not run after the error)", ""]
        lines += [f"- `{k}`: {v}" for k, v in meta["errors"].items()]
    lines += ["", "## Aggregates over seeds", "", detail_table(agg), ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- command line
def build_parser(prog: str = "wedge-env benchmark") -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=prog,
        description="Benchmark the controllers on identical seeded episodes (MPC, PPO, PI, ...).",
    )
    g = ap.add_mutually_exclusive_group()
    for name, help_ in (
        ("tiny", "seconds: 2 scenarios, 1 seed, a 2-cell map (for CI)"),
        ("quick", "default, about 3 minutes on 2 cores: 5 seeds, a 6x5 map with 2 seeds per cell"),
        ("full", "20 seeds, an 11x8 map with 3 seeds per cell (long)"),
    ):
        g.add_argument(f"--{name}", dest="preset", action="store_const", const=name, help=help_)
    ap.add_argument("--out", default="results", help="output folder (default: results)")
    ap.add_argument("--seeds", type=int, help="number of seeds per scenario")
    ap.add_argument("--seed0", type=int, help="first seed")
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


def config_from_args(args: argparse.Namespace) -> BenchmarkConfig:
    """The preset chosen by ``--tiny/--quick/--full`` (default quick) with the overrides."""
    cfg = PRESETS[args.preset or "quick"]
    changes: dict[str, Any] = {}
    if args.seeds is not None:
        changes["n_seeds"] = args.seeds
        changes["map_seeds"] = min(cfg.map_seeds, args.seeds)
    if args.seed0 is not None:
        changes["seed0"] = args.seed0
    if args.controllers:
        changes["controllers"] = _csv_list(args.controllers, "--controllers")
        if cfg.map_controllers is not None:
            keep = tuple(c for c in cfg.map_controllers if c in changes["controllers"])
            changes["map_controllers"] = keep or None
    if args.scenarios:
        changes["scenarios"] = _csv_list(args.scenarios, "--scenarios")
    if args.map_alpha:
        changes["map_alpha_deg"] = _csv_list(args.map_alpha, "--map-alpha", float)
    if args.map_mu:
        changes["map_mu_c"] = _csv_list(args.map_mu, "--map-mu", float)
    if args.map_seeds is not None:
        changes["map_seeds"] = args.map_seeds
    if args.no_plots:
        changes["plots"] = False
    if args.no_progress:
        changes["progress"] = False
    return replace(cfg, **changes)


def main(argv: Sequence[str] | None = None, prog: str = "wedge-env benchmark") -> int:
    ap = build_parser(prog)
    args = ap.parse_args(argv)
    if args.list:
        print("controllers:")
        for c in CONTROLLERS.values():
            print(f"  {c.name:12s} {c.description}")
        print("scenarios:")
        for s in SCENARIOS.values():
            print(f"  {s.name:22s} {s.description}")
        return 0
    try:
        cfg = config_from_args(args)
    except ValueError as exc:
        ap.error(str(exc))
    t0 = time.perf_counter()
    res = run_benchmark(cfg, args.out)
    wall = time.perf_counter() - t0
    for key, reason in res.meta["skipped"].items():
        print(f"NOTE: skipped {key}: {reason}")
    for key, reason in res.meta["errors"].items():
        print(f"ERROR: {key}: {reason}", file=sys.stderr)
    print()
    print(res.summary)
    print()
    print(
        f"{res.meta['episodes']} episodes + {res.meta['map_episodes']} map episodes in "
        f"{wall:.1f} s; outputs in {res.out_dir}/ (benchmark.md has the full table)"
    )
    return 1 if res.meta["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
