"""The v1 task design in the single env: ids, decision steps, features, reward, kwargs."""

from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env

import wedge_env
from wedge_env import task
from wedge_env.registration import DESIGN_V1, SCENARIOS, SCENARIOS_V1
from wedge_env.rollout import InfoView, run_episode
from wedge_env.vector_env import WedgeClutchVectorEnv

V1 = list(SCENARIOS_V1)
SENSORS = {"sensor_noise": 20.0, "encoder_counts": 4096}


def _held(env, action, seed, **reset):
    """Step a 1 ms env at ``action`` to the end; (obs, reward, info) after each step."""
    obs, info = env.reset(seed=seed, **reset)
    out = [(obs, 0.0, info)]
    while True:
        obs, r, te, tr, info = env.step(np.array([action(len(out) - 1)], np.float32))
        out.append((obs, r, info))
        if te or tr:
            return out, te


# ----------------------------------------------------------------------------- registration
def test_v1_ids_are_the_v0_physics_with_the_design():
    assert V1 == [
        "WedgeClutch-v1",
        "WedgeClutchNearCritical-v1",
        "WedgeClutchUnstable-v1",
        "WedgeClutchRandom-v1",
    ]
    for v0, kw0 in SCENARIOS.items():
        v1 = v0.replace("-v0", "-v1")
        spec = gym.spec(v1)
        assert spec.kwargs == {**kw0, **DESIGN_V1}
        assert spec.max_episode_steps == 150 and gym.spec(v0).max_episode_steps == 1500
        assert EnvSpec.from_json(spec.to_json()) == spec
        env = gym.make(v1)
        cfg = env.unwrapped.config
        assert cfg.decision_steps == 10 and cfg.n_steps == 1500 and cfg.n_decisions == 150
        assert env.observation_space.shape == (13,) and cfg.observation == "features"
        w = cfg.weights
        assert (w.abs, w.track, w.current, w.rate, w.clip) == (1.0, 1.0, 0.0, 0.01, 2.0)
        assert (w.fill_force, w.pre, w.fill, w.shaping_gamma) == (100.0, 0.2, 2.0, 0.98)
        assert w.termination_penalty is None and cfg.contact_start_prob == 0.0
        assert (cfg.sensor_noise, cfg.encoder_counts, cfg.on_zeno) == (20.0, 4096, "truncate")
        vec = gym.make_vec(v1, num_envs=2, vectorization_mode="vector_entry_point")
        assert isinstance(vec, WedgeClutchVectorEnv) and vec.config == cfg
        assert vec.max_episode_steps == 150 and vec.max_plant_steps == 1500
    assert task.FEATURE_OBS == task.OBSERVATIONS["features"] and len(task.FEATURE_OBS) == 13


def test_v0_ids_do_not_warn_that_v1_exists():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wedge_env.register_envs()  # (re-)installs the filter of that one message
        gym.make("WedgeClutch-v0")


@pytest.mark.parametrize("env_id", V1)
def test_checkers_pass_on_v1(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env, env_sb3 = gym.make(env_id), gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env_sb3)


# ----------------------------------------------------------------------------- bit for bit
def test_one_plant_step_and_no_new_terms_is_v0_bit_for_bit():
    """A v1 id with the design's new terms off and one plant step equals its v0 twin."""
    off = {"decision_steps": 1, "observation": "sensors", "w_abs": 0.0, "fill_force": 0.0}
    off |= {"w_fill": 0.0, "w_track": 1.0, "w_current": 1e-3, "w_rate": 1e-2, "reward_clip": 4.0}
    v1 = gym.make("WedgeClutchUnstable-v1", max_episode_steps=1500, **off)
    v0 = gym.make("WedgeClutchUnstable-v0", on_zeno="truncate", **SENSORS)
    rng = np.random.default_rng(5)
    for seed in (3, 4):
        o1, i1 = v1.reset(seed=seed)
        o0, i0 = v0.reset(seed=seed)
        assert np.array_equal(o1, o0) and sorted(i1) == sorted(i0)
        for _ in range(1500):
            a = np.array([rng.uniform(-0.2, 0.9)], np.float32)
            s1, s0 = v1.step(a), v0.step(a)
            assert np.array_equal(s1[0], s0[0]) and s1[1:4] == s0[1:4]
            assert sorted(s1[4]) == sorted(s0[4]) and "plant_t" not in s1[4]
            assert s1[4]["F_n"] == s0[4]["F_n"] and np.array_equal(s1[4]["state"], s0[4]["state"])
            if s1[2] or s1[3]:
                break


def test_a_decision_is_held_plant_steps_and_its_reward_is_the_design():
    """Each env step of v1 = 10 steps of the 1 ms twin at the held action (same state, same
    forces, bit for bit); the reward recomputed from the 1 ms info by the formula."""
    v1 = gym.make("WedgeClutch-v1").unwrapped
    v0 = gym.make("WedgeClutch-v0", **SENSORS).unwrapped
    o1, i1 = v1.reset(seed=11)
    o0, _ = v0.reset(seed=11)
    ref = v0.reference
    phi_prev = 2.0 * min(max(float(o0[1]) * 20.0, 0.0) / 15.0, 1.0)
    u_prev = 0.0
    rng = np.random.default_rng(0)
    fill_terms = 0
    for step in range(150):
        a = np.float32(rng.uniform(0.05, 0.35) if step >= 18 else 0.9)
        obs1, r1, te1, tr1, i1 = v1.step(np.array([a]))
        costs, fs = [], []
        for _ in range(10):
            obs0, _, te0, tr0, i0 = v0.step(np.array([a]))
            e = (i0["F_n"] - i0["reference"]) / max(ref.F_final, 500.0)
            if i0["t"] < ref.t_fill - 1e-12:
                costs.append(0.2 * min(abs(i0["F_n"] - 100.0) / 100.0, 1.0))
                fill_terms += 1
            else:
                costs.append(abs(e) + e * e)
            fs.append(i0["F_n"])
            if te0 or tr0:
                break
        assert (te1, tr1) == (te0, tr0) and i1["t"] == i0["t"]
        assert np.array_equal(i1["state"], i0["state"]) and i1["mode"] == i0["mode"]
        np.testing.assert_array_equal(i1["plant_F_n"], fs)
        np.testing.assert_array_equal(i1["plant_current"], np.full(len(fs), float(a) * 5.0))
        assert np.array_equal(obs1[4:6], obs0[1:3]) and obs1[6] == obs0[3]  # angle, speed, u
        phi = 2.0 * min(max(float(obs0[1]) * 20.0, 0.0) / 15.0, 1.0)
        du = float(a) - u_prev
        expect = -min(np.mean(costs) + 0.01 * du * du, 2.0) + 0.98 * phi - phi_prev
        assert r1 == pytest.approx(expect, rel=1e-12, abs=1e-12)
        phi_prev, u_prev = phi, float(a)
        if te1 or tr1:
            break
    assert tr1 and step == 149 and fill_terms > 100


def test_termination_mid_decision_ends_the_step_there():
    env = gym.make("WedgeClutch-v1")
    env.reset(seed=0)
    n = 0
    while True:
        obs, r, te, tr, info = env.step(np.ones(1, np.float32))
        n += 1
        if te or tr:
            break
    k = round(info["t"] * 1e3)
    assert te and not tr and info["termination"] == "overload" and info["F_n"] > 25e3
    made = np.isfinite(info["plant_t"])  # padded with NaN to decision_steps after the end
    assert k % 10 != 0 and made.sum() == k - 10 * (n - 1) == k % 10 and made[: k % 10].all()
    for key in ("plant_t", "plant_F_n", "plant_current"):
        assert info[key].shape == (10,) and np.isnan(info[key][~made]).all()
    expect = (10 * (n - 1) + np.arange(1, k % 10 + 1)) / 1e3
    np.testing.assert_array_equal(info["plant_t"][made], expect)
    assert obs[12] == np.float32(info["t"] / 1.5)
    # before t_fill: the saturated fill cost w_pre; the penalty clip x decisions left (plant
    # steps left / 10); the shaping Phi(terminal) = 0 less the saturated Phi = 2 before
    assert info["t"] < env.unwrapped.reference.t_fill
    assert r == pytest.approx(-0.2 - 2.0 * (1500 - k) / 10 - 2.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, np.float32))


def test_truncation_when_the_plant_steps_are_used_up():
    env = gym.make("WedgeClutch-v1", decision_steps=7, max_episode_steps=None).unwrapped
    assert env.config.n_decisions == 215  # ceil(1500 / 7)
    env.reset(seed=1)
    for n in range(1, 300):  # noqa: B007
        _, _, te, tr, info = env.step(np.array([0.2], np.float32))
        if te or tr:
            break
    assert tr and not te and n == 215 and info["t"] == 1.5
    made = np.isfinite(info["plant_t"])  # the last decision is short (2 steps), NaN-padded
    assert info["plant_t"].shape == (7,) and made.sum() == 1500 - 7 * 214 and made[:2].all()


# ----------------------------------------------------------------------------- features
def _pi(f):
    """A PI on the features (e over 1 kN, its integral, the time): fill, then track."""
    if f[12] * 1.5 < 0.15:
        return 0.9
    return float(np.clip(0.05 + 0.2 * f[1] + 0.5 * f[3] + 0.02 * f[7] * 5, -1.0, 1.0))


def test_features_from_an_independent_computation():
    """FEATURE_OBS recomputed in the test from the 1 ms sensor observations (to the end of an
    episode, a termination inside a decision included)."""
    v1 = gym.make("WedgeClutchRandom-v1").unwrapped
    v0 = gym.make("WedgeClutchRandom-v0", **SENSORS).unwrapped
    ends = set()
    for seed in (7, 8, 9):
        f1, _ = v1.reset(seed=seed)
        o0, _ = v0.reset(seed=seed)
        e_prev, integral = 0.0, 0.0
        readings = [float(o0[0]) * 5000.0]
        ended = False
        for step in range(150):
            f_avg = sum(readings) / len(readings)
            e = (float(o0[4]) * 5000.0 - f_avg) / 1000.0
            if step:
                integral = float(np.clip(integral + e * len(readings) * 1e-3, -0.5, 0.5))
            expect = np.zeros(13, np.float32)
            expect[:4] = (f_avg / 5000.0, e, e - e_prev, integral)
            expect[4:8] = o0[1:5]
            expect[8:12] = (o0[5:9] - o0[4]) * np.float32(5.0)
            expect[12] = v0._s.k * 1e-3 / 1.5
            np.testing.assert_array_equal(f1, expect, err_msg=f"decision {step}")
            if ended:
                break
            e_prev = e
            a = np.array([_pi(f1) if seed != 9 else 1.0], np.float32)
            f1, _, te1, tr1, _ = v1.step(a)
            readings = []
            for _ in range(10):
                o0, _, te, tr, info = v0.step(a)
                readings.append(float(o0[0]) * 5000.0)
                if te or tr:
                    break
            ended = te or tr
            assert (te, tr) == (te1, tr1)
        ends.add((info["termination"], len(readings)))
    assert ("", 10) in ends and any(t and n < 10 for t, n in ends), ends


def test_feature_memory_on_arrays_equals_floats():
    cfg = task.make_config(observation="features", decision_steps=3)
    rng = np.random.default_rng(2)
    mems = [task.FeatureMemory.zeros() for _ in range(4)]
    vec = task.FeatureMemory.zeros(4)
    for k in range(12):
        sens = rng.uniform(-0.5, 1.5, (4, 9)).astype(np.float32)
        if k % 3 == 0:
            out = np.empty((4, 13), np.float32)
            task.features(cfg, out, vec, sens, np.full(4, k * 1e-3))
            for i, m in enumerate(mems):
                row = np.empty(13, np.float32)
                task.features(cfg, row, m, sens[i], k * 1e-3)
                np.testing.assert_array_equal(row, out[i])
                assert m.e_prev == vec.e_prev[i] and m.integral == vec.integral[i]
        force = sens[:, 0] * 5000.0 + rng.normal(0, 30, 4)
        reading = task.force_reading(force)
        task.feature_add(vec, reading)
        for i, m in enumerate(mems):
            r = task.force_reading(float(force[i]))
            assert isinstance(r, float) and r == reading[i]
            task.feature_add(m, r)


def test_force_reading_is_the_sensor_entry():
    out = np.empty(9, np.float32)
    for f in (0.0, 123.456789, -17.3, 24999.99, 7e5):
        task.observe_sensors(out, f, 0.0, 0.0, 0.0, np.zeros(5, np.float32))
        assert task.force_reading(f) == float(out[0]) * 5000.0


# ----------------------------------------------------------------------------- reward terms
def test_reward_terms_one_plant_step():
    w = task.RewardWeights(abs=1.0, track=1.0, current=0.0, rate=0.0, clip=10.0)
    assert task.plant_cost(1500.0, 1000.0, 1e-3, 0.3, w) == pytest.approx(0.5 + 0.25)
    wp = task.RewardWeights(fill_force=100.0, pre=0.2)
    assert task.plant_cost(130.0, 0.0, 1e-3, 0.5, wp, pre=True) == pytest.approx(0.2 * 0.3)
    assert task.plant_cost(900.0, 0.0, 1e-3, 0.5, wp, pre=True) == pytest.approx(0.2)
    arr = task.plant_cost(np.array([130.0, 900.0]), 0.0, 1e-3, 0.5, wp, np.array([True, False]))
    np.testing.assert_allclose(arr, [0.06, 0.81 + 1e-3 * 0.25])
    wf = task.RewardWeights(fill=2.0, shaping_gamma=0.9)
    assert task.fill_potential(wf, 7.5) == 1.0 and task.fill_potential(wf, -3.0) == 0.0
    assert task.fill_potential(wf, 40.0) == 2.0
    assert task.fill_shaping(wf, 1.0, 2.0, False) == pytest.approx(0.8)
    assert task.fill_shaping(wf, 1.0, 2.0, True) == -1.0
    cfg = task.make_config(decision_steps=10, reward_clip=2.0, w_rate=0.5)
    r = task.decision_reward(cfg, 3.0, 10, 0.5, 0.1, True, 95)
    assert r == pytest.approx(-(0.3 + 0.5 * 0.16) - 2.0 * 9.5)


def test_contact_start_prob():
    home = gym.make("WedgeClutch-v1").unwrapped
    always = gym.make("WedgeClutch-v1", contact_start_prob=1.0).unwrapped
    half = gym.make("WedgeClutch-v1", contact_start_prob=0.5).unwrapped
    x_contact = home.reset(seed=0, options={"start": "contact"})[1]["state"]
    n_contact = 0
    for seed in range(40):
        _, ih = home.reset(seed=seed)
        _, ia = always.reset(seed=seed)
        _, i5 = half.reset(seed=seed)
        assert ih["mode"] == "home" and np.array_equal(ia["state"], x_contact)
        # the same episode draws (the contact draw comes last)
        assert home.reference == always.reference == half.reference
        assert np.array_equal(home.episode.noise, half.episode.noise)
        n_contact += bool(np.array_equal(i5["state"], x_contact))
        assert always.reset(seed=seed, options={"start": "home"})[1]["mode"] == "home"
    assert 12 <= n_contact <= 28


def test_bad_design_kwargs_name_themselves():
    cases = {
        "decision_steps": [0, -1, 1.5, True, "10", 1501],
        "observation": ["featurs"],
        "contact_start_prob": [1.5, -0.1, float("nan"), "0.3"],
        "fill_force": [-1.0, float("inf")],
        "w_pre": [-0.2],
        "w_fill": [-2.0],
        "w_abs": [float("nan")],
        "shaping_gamma": [1.01, -0.5],
    }
    for name, values in cases.items():
        for value in values:
            with pytest.raises(ValueError, match=name):
                gym.make("WedgeClutch-v1", **{name: value})
    with pytest.raises(ValueError, match="features"):
        task.observation(task.make_config(observation="features"), np.zeros(13), 0, 0, 0, 0)
    assert (
        gym.make("WedgeClutch-v1", decision_steps=np.int64(5)).unwrapped.config.decision_steps == 5
    )


# ----------------------------------------------------------------------------- rollout, info
def _profile(t):
    return np.array([0.6 if t < 0.25 else 0.12], np.float32)


class _Hold:
    """Open loop ``_profile`` of the decision time, decided every ``every`` env steps."""

    observes, knows = "sensors", "nominal"

    def __init__(self, every):
        self.every = every

    def reset(self, seed=None):
        self.k = 0

    def act(self, obs, info):
        if self.k % self.every == 0:
            self.a = _profile(info["t"])
            if self.every == 1 and self.k:  # the 10 ms env: plant times and currents only
                assert len(info["plant_t"]) == len(info["plant_current"]) == 10
                with pytest.raises(KeyError, match="plant_F_n"):
                    info["plant_F_n"]
        self.k += 1
        return self.a


def test_run_episode_metrics_at_1ms_and_contract():
    rec1 = run_episode(gym.make("WedgeClutch-v1"), _Hold(1), seed=4)
    rec0 = run_episode(gym.make("WedgeClutch-v0", **SENSORS), _Hold(10), seed=4)
    assert len(rec1.t) == 150 and len(rec1.plant_t) == 1500 and rec0.plant_t is None
    np.testing.assert_array_equal(rec1.plant_t, rec0.t)
    np.testing.assert_array_equal(rec1.plant_force, rec0.force)
    np.testing.assert_array_equal(rec1.plant_current, rec0.current)
    np.testing.assert_array_equal(rec1.force, rec0.force[9::10])
    m1, m0 = rec1.metrics.as_dict(), rec0.metrics.as_dict()
    for key in ("rmse_n", "rmse_pct", "overshoot_pct", "settle_s", "effort", "termination"):
        assert m1[key] == m0[key], key
    assert math.isfinite(m1["rmse_pct"]) and m1["rmse_pct"] > 1.0
    assert InfoView({"plant_F_n": 1}, "state", "nominal")["plant_F_n"] == 1


def test_pickle_mid_episode_continues_identically():
    env = gym.make("WedgeClutch-v1")
    obs, _ = env.reset(seed=2)
    for _ in range(40):
        obs, *_ = env.step(np.array([_pi(obs)], np.float32))
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(60):
        a = np.array([_pi(obs)], np.float32)
        s1, s2 = env.step(a), twin.step(a)
        assert np.array_equal(s1[0], s2[0]) and s1[1:4] == s2[1:4] and not s1[2]
        obs = s1[0]
