"""info["plant_sensors"]: the 1 ms sensor readings of every env step (issue 21), single and
vector, -v0 and -v1: shape, NaN padding, the readings the observation is built from."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401
from wedge_env.registration import registered_ids
from wedge_env.rollout import InfoView
from wedge_env.sensors import FORCE_SCALE, STATE_SCALE, force_reading

#: (env id, extra kwargs): exact and encoder sensors, 1 and several plant steps per env step
CASES = [
    ("WedgeClutch-v0", {}),
    ("WedgeClutch-v0", {"sensor_noise": 20.0, "encoder_counts": 4096}),
    ("WedgeClutchRandom-v0", {"sensor_noise": 20.0, "decision_steps": 10}),
    ("WedgeClutch-v1", {}),
    ("WedgeClutchUnstable-v1", {"encoder_counts": None}),
]


def _steps(env, n, seed=0, rng_seed=1):
    rng = np.random.default_rng(rng_seed)
    obs, info = env.reset(seed=seed)
    out = []
    for _ in range(n):
        obs, _, term, trunc, info = env.step(rng.uniform(0.0, 1.0, 1).astype(np.float32))
        out.append((obs, info))
        if term or trunc:
            break
    return out


@pytest.mark.parametrize("env_id", registered_ids())
def test_every_id_reports_its_readings(env_id):
    env = gym.make(env_id)
    d = env.unwrapped.config.decision_steps
    _, info0 = env.reset(seed=0)
    assert "plant_sensors" not in info0  # a reset makes no plant step
    for _, info in _steps(env, 5):
        rows = info["plant_sensors"]
        assert rows.shape == (d, 3) and rows.dtype == np.float64
        assert np.isfinite(rows).all()  # no early end here: every plant step made
    # public: every contract may read it
    assert "plant_sensors" in InfoView(info, "sensors", "nominal")


@pytest.mark.parametrize(("env_id", "extra"), CASES)
def test_readings_are_the_sensor_observation(env_id, extra):
    """The last row is what the sensor observation shows (float32 of the same values), and
    with the noise switched on the force differs from the noise-free plant force."""
    kw = {**extra, "observation": "sensors"}
    kw = {**kw, "max_episode_steps": 60} if "decision_steps" in extra or "v1" in env_id else kw
    env = gym.make(env_id, **kw)
    cfg = env.unwrapped.config
    noisy = cfg.sensor_noise > 0
    diffs = []
    for obs, info in _steps(env, 40):
        last = info["plant_sensors"][-1]
        assert np.float32(force_reading(float(last[0])) / FORCE_SCALE) == obs[0]
        assert np.float32(last[1] / STATE_SCALE[0]) == obs[1]
        assert np.float32(last[2] / STATE_SCALE[1]) == obs[2]
        if cfg.decision_steps > 1:
            diffs.append(info["plant_sensors"][:, 0] - info["plant_F_n"])
        else:
            diffs.append(info["plant_sensors"][:, 0] - info["F_n"])
        if cfg.encoder_counts is None:
            assert last[1] == info["state"][0] and last[2] == info["state"][1]
        else:  # the quantised angle
            pitch = 2 * np.pi / cfg.encoder_counts
            assert abs(last[1] / pitch - round(last[1] / pitch)) < 1e-6
    d = np.concatenate(diffs)
    assert (np.abs(d).max() > 1.0) == noisy


def test_nan_rows_after_an_early_end():
    """An env step that terminates inside its plant steps: NaN rows after the last one, at the
    same places as plant_t."""
    env = gym.make("WedgeClutchUnstable-v1", force_limit=3000.0)
    env.reset(seed=0)
    for _ in range(150):
        *_, term, trunc, info = env.step(np.ones(1, np.float32))
        if term or trunc:
            break
    assert term
    rows, made = info["plant_sensors"], np.isfinite(info["plant_t"])
    assert 0 < made.sum() < 10  # ended inside the decision
    np.testing.assert_array_equal(np.isfinite(rows).all(axis=1), made)
    assert np.isnan(rows[~made]).all()


@pytest.mark.parametrize(("env_id", "extra"), CASES)
def test_single_and_vector_agree(env_id, extra):
    """Sub-env i of the native vector env reports the readings of a single env of seed s + i
    (to the engine's rounding), NaN in the same places."""
    n, steps = 3, 30
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **extra)
    d = venv.unwrapped.config.decision_steps
    rng = np.random.default_rng(5)
    actions = rng.uniform(0.0, 1.0, (steps, n, 1)).astype(np.float32)
    venv.reset(seed=10)
    vec = []
    for k in range(steps):
        *_, info = venv.step(actions[k])
        assert info["plant_sensors"].shape == (n, d, 3) and info["_plant_sensors"].all()
        vec.append(info["plant_sensors"].copy())
    for i in range(n):
        env = gym.make(env_id, **extra)
        env.reset(seed=10 + i)
        for k in range(steps):
            *_, info = env.step(actions[k, i])
            np.testing.assert_allclose(info["plant_sensors"], vec[k][i], rtol=1e-9, atol=1e-9)


def test_vector_reset_rows_are_nan():
    """NEXT_STEP autoreset: the step that resets an env reports no readings (NaN)."""
    venv = gym.make_vec("WedgeClutch-v1", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    for _ in range(150):
        *_, term, trunc, info = venv.step(np.full((2, 1), 0.3, np.float32))
        if (term | trunc).any():
            break
    assert (term | trunc).any()
    *_, info = venv.step(np.full((2, 1), 0.3, np.float32))  # the reset step
    ended = term | trunc
    assert np.isnan(info["plant_sensors"][ended]).all()
    assert np.isfinite(info["plant_sensors"][~ended]).all()


def test_sync_vector_env_stacks_it():
    """gymnasium's own vector env stacks the fixed-shape field."""
    venv = gym.make_vec("WedgeClutch-v1", num_envs=2, vectorization_mode="sync")
    venv.reset(seed=0)
    *_, info = venv.step(np.full((2, 1), 0.3, np.float32))
    assert info["plant_sensors"].shape == (2, 10, 3)
