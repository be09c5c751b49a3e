"""Decision periods in the benchmark (issue 21): every registry controller on every registered
id, the adapter at one call per decision, the period and deadline columns, the tables."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401
from experiments.benchmark import report
from experiments.benchmark.runner import Result, Task, deadline_misses, run_task
from experiments.benchmark.scenarios import SCENARIOS, SENSORS, with_sensors
from experiments.controllers import CONTROLLERS, Unavailable, make_controller
from tests import _shipped
from wedge_env.decision import DecisionAdapter, SensorsFromFeatures, plant_env, sensors_env
from wedge_env.registration import registered_ids
from wedge_env.rollout import run_episode

#: the fast part of the matrix: every controller on a 1 ms sensors id and a 10 ms features id
FAST_IDS = ("WedgeClutch-v0", "WedgeClutchRandom-v1")
PAIRS = [
    pytest.param(name, env_id, marks=() if env_id in FAST_IDS else pytest.mark.slow)
    for name in CONTROLLERS
    for env_id in registered_ids()
]


def _policy_missing(name: str, env_id: str) -> bool:
    """Whether ``name`` has no policy file for ``env_id`` (the one allowed Unavailable)."""
    if name in _shipped.RL:
        return _shipped.policy_for(name, env_id.replace("-v1", "-v0")) is None
    return False


@pytest.mark.parametrize(("name", "env_id"), PAIRS)
def test_every_controller_runs_on_every_id(name, env_id):
    """make_controller(name, id) runs one short episode (50 env steps) on gym.make(id)."""
    try:
        ctrl = make_controller(name, env_id)
    except Unavailable as exc:
        mpc_10ms = name.startswith("mpc") and not _mpc_ok(env_id)
        assert _policy_missing(name, env_id) or mpc_10ms, f"{name}, {env_id}: {exc}"
        pytest.skip(str(exc))
    env = gym.wrappers.TimeLimit(gym.make(env_id), 50)
    rec = run_episode(env, ctrl, 0)
    assert len(rec.t) >= 1 and np.isfinite(rec.current).all()
    assert rec.compute_s.shape == rec.t.shape


def _mpc_ok(env_id: str) -> bool:
    """Whether an MPC can run on ``env_id``'s decision period here."""
    import importlib.util

    if importlib.util.find_spec("casadi") is None:
        return False
    d = gym.spec(env_id).kwargs.get("decision_steps", 1)
    return d == 1 or _shipped.mpc_has_decision_steps()


def test_every_controller_declares_a_period():
    periods = {n: c.period_ms for n, c in CONTROLLERS.items()}
    main = {"pi", "gs-pi", "feedforward", "mpc", "ppo", "sac", "tqc", "recurrentppo", "prior"}
    assert all(periods[n] == 10.0 for n in main | {"ppo-residual"})
    assert all(periods[n] == 1.0 for n in ("pi-1ms", "mpc-1ms", "ppo-1ms", "ppo-residual-1ms"))
    assert periods["mpc-oracle"] == periods["pi-oracle"] == 1.0
    with pytest.raises(ValueError, match="decision_steps"):
        CONTROLLERS["pi"].__class__("x", lambda b: None, "sensors", "nominal", "", 0)


@pytest.mark.parametrize(("env_id", "seed"), [("WedgeClutch-v1", 0), ("WedgeClutchRandom-v1", 3)])
def test_adapter_at_one_call_per_decision_is_the_1ms_adapter(env_id, seed):
    """The adapter on the 10 ms sensors env (one act per decision, the readings from
    info["plant_sensors"]) gives the features, actions and 1 ms metrics of the adapter on the
    1 ms env and of the policy on the -v1 env itself, bit for bit."""
    rng = np.random.default_rng(seed)
    w1, w2 = rng.normal(0, 0.5, (16, 13)), rng.normal(0, 0.5, (1, 16))

    def make():
        seen = []

        def policy(x):
            seen.append(x.copy())
            return np.tanh(w2 @ np.tanh(w1 @ x) + 0.3).astype(np.float32)

        return policy, seen

    p10, s10 = make()
    p1, s1 = make()
    pv1, sv1 = make()
    r10 = run_episode(sensors_env(env_id), DecisionAdapter.for_env(p10, env_id), seed)
    r1 = run_episode(plant_env(env_id), DecisionAdapter.for_env(p1, env_id), seed)

    class OnV1:
        def reset(self, seed=None):
            pass

        def act(self, obs, info):
            return pv1(obs)

    rv1 = run_episode(gym.make(env_id), OnV1(), seed)
    assert len(r10.t) == len(rv1.t) < len(r1.t)
    np.testing.assert_array_equal(np.array(s10), np.array(s1))
    np.testing.assert_array_equal(np.array(s10), np.array(sv1))
    assert r10.metrics.as_dict() | {"compute_us_median": 0, "compute_us_p99": 0} == (
        r1.metrics.as_dict() | {"compute_us_median": 0, "compute_us_p99": 0}
    )
    np.testing.assert_array_equal(r10.plant_force, r1.force)


def test_adapter_refuses_a_step_longer_than_its_period():
    ad = DecisionAdapter(lambda x: 0.1, decision_steps=5)
    env = gym.make("WedgeClutch-v0", decision_steps=10, max_episode_steps=150)
    with pytest.raises(ValueError, match="decides every 5 plant steps"):
        run_episode(env, ad, 0)


def test_sensor_observation_rebuilt_from_the_features():
    """SensorsFromFeatures hands the controller what the sensors env of the same physics gives,
    bit for bit (same seed, same actions)."""
    seen = []

    class Rec:
        def reset(self, seed=None):
            pass

        def act(self, obs, info):
            seen.append(np.array(obs))
            return np.array([0.6 if info["t"] < 0.3 else 0.2], np.float32)

    feat_env = gym.make("WedgeClutchRandom-v1")
    wrapped = SensorsFromFeatures(Rec(), feat_env.unwrapped.config)
    run_episode(feat_env, wrapped, 5)
    got, seen[:] = list(seen), []
    run_episode(sensors_env("WedgeClutchRandom-v1"), Rec(), 5)
    np.testing.assert_array_equal(np.array(got), np.array(seen))


class _Sleeper:
    """A controller that sleeps ``sleep_s`` in every ``every``-th act."""

    observes, knows = "sensors", "nominal"

    def __init__(self, sleep_s: float, every: int):
        self.sleep_s, self.every, self.k = sleep_s, every, 0

    def reset(self, seed=None):
        self.k = 0

    def act(self, obs, info):
        self.k += 1
        if self.k % self.every == 0:
            time.sleep(self.sleep_s)
        return np.array([0.3], np.float32)


def test_deadline_misses_count_the_slow_decisions():
    """Compute per decision against the period: a controller sleeping 15 ms every 40th of its
    150 decisions at 10 ms misses exactly those 3 (the others take microseconds)."""
    env = gym.make("WedgeClutch-v0", decision_steps=10, max_episode_steps=150)
    rec = run_episode(env, _Sleeper(0.015, 40), 0)
    assert len(rec.compute_s) == 150
    assert deadline_misses(rec.compute_s, 0.010) == 3
    assert deadline_misses(rec.compute_s, 0.1) == 0
    assert deadline_misses(np.array([0.5e-3, 1.5e-3, 2e-3]), 1e-3) == 2


def test_rows_name_their_period_and_misses():
    """A benchmark row carries its period, decisions, plant steps and compute per decision; the
    per-controller table its period and deadline misses."""
    sc = with_sensors(SCENARIOS["alpha=10"], SENSORS)
    res = {n: run_task(Task("main", n, sc, (4_000_000,))) for n in ("pi", "pi-1ms")}
    r10, r1 = res["pi"].results[0].row, res["pi-1ms"].results[0].row
    assert (r10["period_ms"], r10["decisions"], r10["steps"]) == (10.0, 150, 1500)
    assert (r1["period_ms"], r1["decisions"], r1["steps"]) == (1.0, 1500, 1500)
    for r in (r10, r1):
        assert r["compute_us_max"] >= r["compute_us_p99"] >= r["compute_us_median"] > 0
        assert 0 <= r["deadline_misses"] <= r["decisions"]
    results = [*res["pi"].results, *res["pi-1ms"].results]
    rows = report.controller_rows(results, ["pi", "pi-1ms"])
    assert [r["period_ms"] for r in rows] == [10.0, 1.0]
    assert [r["decisions"] for r in rows] == [150, 1500]
    table = report.controller_table(rows)
    assert "| period ms |" in table and "deadline_misses" in table
    assert "| pi | 10 |" in table and "| pi-1ms | 1 |" in table


def test_tables_split_by_period_and_oracle():
    """The main table holds the 10 ms sensors rows, then the 1 ms table, then the oracles; a
    controller that did not run says why in one line under its table."""
    agg = [
        {"controller": c, "scenario": "s", "n": 1, "rmse_pct_mean": 1.0, "self_lock_rate": 0.0}
        | {"overload_rate": 0.0, "success_rate": 1.0}
        for c in ("pi", "pi-1ms", "mpc-oracle")
    ]
    text = report.benchmark_tables(
        agg, None, ["pi", "tqc", "pi-1ms", "mpc-oracle"], ["s"], skipped={"tqc": "no policy\nx"}
    )
    main, one, oracle = text.split("\n\n")[0:2], text.index("1 ms"), text.index("Upper bound")
    assert "every 10 ms" in main[0] and "| pi | 10 |" in main[1]
    assert text.index("| pi | 10 |") < one < text.index("| pi-1ms | 1 |") < oracle
    assert text.index("| mpc-oracle | 1 |") > oracle
    assert "- `tqc`: no policy x" in text and "| tqc |" not in text


def test_result_dataclass_unchanged():
    assert {"controller", "scenario", "seed", "row", "compute_s"} <= set(
        Result.__dataclass_fields__
    )
