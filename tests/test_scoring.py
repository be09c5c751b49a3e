"""The one scoring loop: run_episode and run_batch share PlantTrace and the metrics."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401
from wedge_env.metrics import PlantTrace
from wedge_env.rollout import run_batch, run_episode

NAN = float("nan")

#: (info of one env step, row of a vector env or None, expected (t, F_n, current) samples)
TRACE_CASES = [
    ({"t": 0.001, "F_n": 5.0, "current": 1.0}, None, ([0.001], [5.0], [1.0])),
    (
        {"plant_t": np.array([0.001, 0.002]), "plant_F_n": [1.0, 2.0], "plant_current": [3, 3]},
        None,
        ([0.001, 0.002], [1.0, 2.0], [3.0, 3.0]),
    ),
    (
        {"t": np.array([0.1, 0.2]), "F_n": np.array([7.0, 8.0]), "current": np.array([1, 2])},
        1,
        ([0.2], [8.0], [2.0]),
    ),
    (  # a vector env's row of an env that ended early: its NaN padding is dropped
        {
            "plant_t": np.array([[0.001, 0.002, 0.003], [0.001, NAN, NAN]]),
            "plant_F_n": np.array([[1.0, 2.0, 3.0], [4.0, NAN, NAN]]),
            "plant_current": np.array([[1.0, 1.0, 1.0], [2.0, NAN, NAN]]),
        },
        1,
        ([0.001], [4.0], [2.0]),
    ),
]


@pytest.mark.parametrize(("info", "row", "expected"), TRACE_CASES)
def test_plant_trace_collects_the_samples_of_a_step(info, row, expected):
    trace = PlantTrace()
    trace.add(info, row)
    trace.add(info, row)
    for got, want in zip(trace.samples(), expected, strict=True):
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, np.tile(want, 2))
    assert trace.plant == ("plant_t" in info)


class _Full:
    """Full current: the unstable clutch self-locks (a terminated episode)."""

    def reset(self, seed=None):
        pass

    def act(self, observation, info):
        return np.ones(1, np.float32)


def _shipped(name):
    from agents.policy import load_policy

    return lambda: load_policy(name)


#: (env id, controller factory): controllers that read the observation only
EPISODES = [
    ("WedgeClutch-v1", _shipped("plain/WedgeClutch-v1")),
    ("WedgeClutchUnstable-v0", _shipped("residual/WedgeClutchUnstable-v0")),
    ("WedgeClutchUnstable-v1", _Full),
]


@pytest.mark.parametrize(("env_id", "make"), EPISODES)
def test_run_batch_scores_as_run_episode(env_id, make):
    """Single envs in lock-step give run_episode's metrics bit for bit; the native vector env
    agrees to rounding."""
    seeds = [11, 12]
    want = [run_episode(gym.make(env_id), make(), seed=s).metrics for s in seeds]
    if env_id.endswith("-v1"):
        assert {m.termination for m in want} == ({"self_lock"} if make is _Full else {""})
    kwargs = {}
    ctrls = [make() for _ in seeds]

    def act(obs, idx):  # one controller per episode, as run_episode calls it
        return np.stack([ctrls[i].act(o, None) for o, i in zip(obs, idx, strict=True)])

    single = run_batch(env_id, seeds, act, kwargs, native=False)
    for got, ref in zip(single, want, strict=True):
        d, r = got.as_dict(), ref.as_dict()
        for k in ("compute_us_median", "compute_us_p99"):  # run_batch does not time act
            assert np.isnan(d.pop(k)) and np.isfinite(r.pop(k))
        assert d == r
    ctrls[:] = [make() for _ in seeds]
    native = run_batch(env_id, seeds, act, kwargs, native=True)
    for got, ref in zip(native, want, strict=True):
        assert got.termination == ref.termination
        assert got.rmse_pct == pytest.approx(ref.rmse_pct, rel=1e-9)
        assert got.effort == pytest.approx(ref.effort, rel=1e-9)


def test_dummy_training_envs_truncate_on_zeno_through_the_env_option():
    from agents.envs import make_base_vec

    venv = make_base_vec("WedgeClutch-v0", 2, 0, backend="dummy")
    assert [e.unwrapped.config.on_zeno for e in venv.venv.envs] == ["truncate"] * 2
    venv = make_base_vec("WedgeClutch-v0", 1, 0, {"on_zeno": "raise"}, backend="dummy")
    assert venv.venv.envs[0].unwrapped.config.on_zeno == "raise"
