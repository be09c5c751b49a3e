"""The v1 design in the native vector env: equal to single envs, autoreset, 1 ms traces."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import wedge_env  # noqa: F401
from wedge_env.metrics import episode_metrics
from wedge_env.rollout import run_episode
from wedge_env.vector_env import PLANT_KEYS, WedgeClutchVectorEnv

ATOL_OBS = 2e-5  # float32 features of forces equal to ~1e-12 relative (the batched products)


def _pi(obs: np.ndarray) -> np.ndarray:
    """A PI on the features (rows (N, 13) -> actions (N, 1)): fill, then track."""
    a = np.clip(0.05 + 0.2 * obs[:, 1] + 0.5 * obs[:, 3] + 0.1 * obs[:, 7], -1.0, 1.0)
    a = np.where(obs[:, 12] * 1.5 < 0.15, 0.9, a)
    return a.astype(np.float32)[:, None]


def _policy(obs: np.ndarray) -> np.ndarray:
    """:func:`_pi`, env 0 always at full current (it terminates inside decisions)."""
    a = _pi(obs)
    a[0] = 1.0
    return a


def _padded(trace, d=10):
    out = np.full(d, np.nan)
    out[: len(trace)] = trace
    return out


def _check_info(vinfo, i, sinfo, plant=True):
    assert vinfo["t"][i] == pytest.approx(sinfo["t"], abs=1e-12)
    assert vinfo["mode"][i] == sinfo["mode"] and vinfo["termination"][i] == sinfo["termination"]
    np.testing.assert_allclose(vinfo["state"][i], sinfo["state"], rtol=1e-9, atol=1e-9)
    if plant:
        for key in PLANT_KEYS:
            want = _padded(sinfo[key]) if key in sinfo else np.full(10, np.nan)
            np.testing.assert_allclose(vinfo[key][i], want, rtol=1e-9, atol=1e-6, err_msg=key)


@pytest.mark.parametrize(
    ("env_id", "mode", "extra"),
    [
        ("WedgeClutchUnstable-v1", AutoresetMode.NEXT_STEP, {}),
        ("WedgeClutchUnstable-v1", AutoresetMode.SAME_STEP, {"contact_start_prob": 0.5}),
        ("WedgeClutchRandom-v1", AutoresetMode.NEXT_STEP, {"contact_start_prob": 0.3}),
        ("WedgeClutchRandom-v1", AutoresetMode.DISABLED, {}),
    ],
)
def test_vector_v1_equals_single_envs(env_id, mode, extra, monkeypatch):
    import wedge_env.stepping.batched

    monkeypatch.setattr(wedge_env.stepping.batched, "SCALAR_UP_TO", 0)  # every switch batched
    n = 4
    vec = gym.make_vec(env_id, num_envs=n, autoreset_mode=mode, **extra)
    assert isinstance(vec, WedgeClutchVectorEnv) and vec.autoreset_mode == mode
    singles = [gym.make(env_id, **extra) for _ in range(n)]
    obs, vinfo = vec.reset(seed=40)
    for i, env in enumerate(singles):
        o, si = env.reset(seed=40 + i)
        np.testing.assert_allclose(obs[i], o, atol=ATOL_OBS)
        _check_info(vinfo, i, si, plant=False)
    pending = np.zeros(n, dtype=bool)  # NEXT_STEP: reset at the next step
    mid, resets = 0, 0
    for step in range(300):
        a = _policy(obs)
        obs, rew, term, trunc, vinfo = vec.step(a)
        for i, env in enumerate(singles):
            if pending[i]:
                o, si = env.reset()
                r, te, tr = 0.0, False, False
                pending[i] = False
                resets += 1
            else:
                o, r, te, tr, si = env.step(a[i])
            assert (term[i], trunc[i]) == (te, tr), (step, i)
            assert rew[i] == pytest.approx(r, rel=1e-7, abs=1e-7), (step, i)
            if te or tr:
                mid += bool(np.isnan(si["plant_t"]).any())  # ended inside a decision
                if mode == AutoresetMode.NEXT_STEP:
                    pending[i] = True
                elif mode == AutoresetMode.SAME_STEP:
                    assert vinfo["_final_obs"][i]
                    np.testing.assert_allclose(vinfo["final_obs"][i], o, atol=ATOL_OBS)
                    _check_info(vinfo["final_info"], i, si)
                    o, si = env.reset()
                    resets += 1
            np.testing.assert_allclose(obs[i], o, atol=ATOL_OBS, err_msg=f"{step}, {i}")
            _check_info(vinfo, i, si, plant=mode != AutoresetMode.SAME_STEP or not (te or tr))
        if mode == AutoresetMode.DISABLED and (term | trunc).any():
            mask = term | trunc
            o2, _ = vec.reset(options={"reset_mask": mask})
            for i in np.flatnonzero(mask):
                o, _ = singles[i].reset()
                np.testing.assert_allclose(o2[i], o, atol=ATOL_OBS)
                resets += 1
            np.testing.assert_array_equal(o2[~mask], obs[~mask])  # the others keep theirs
            obs = o2
    assert resets >= 5 and mid >= 3, (resets, mid)


class _Row:
    """The policy of env ``i`` of :func:`_policy` as a controller of a single env."""

    observes, knows = "sensors", "nominal"

    def __init__(self, i):
        self.i = i

    def reset(self, seed=None):
        pass

    def act(self, obs, info):
        return np.ones(1, np.float32) if self.i == 0 else _pi(obs[None])[0]


def test_vector_traces_give_the_1ms_metrics_of_the_single_env():
    """A batch evaluation: each env's first episode from the vector env's plant traces."""
    n = 3
    vec = gym.make_vec("WedgeClutch-v1", num_envs=n)
    obs, _ = vec.reset(seed=100)
    refs = list(vec.references)
    traces = [[] for _ in range(n)]
    terms = [None] * n
    while any(t is None for t in terms):
        obs, _, term, trunc, info = vec.step(_policy(obs))
        for i in range(n):
            if terms[i] is None:
                keep = ~np.isnan(info["plant_t"][i])
                traces[i].append([info[k][i][keep] for k in PLANT_KEYS])
                if term[i] or trunc[i]:
                    terms[i] = info["termination"][i] if term[i] else ""
    assert terms == ["overload", "", ""]
    for i in range(n):
        t, f, c = (np.concatenate(x) for x in zip(*traces[i], strict=True))
        m = episode_metrics(t, f, c, refs[i], 1.5, terms[i])
        rec = run_episode(gym.make("WedgeClutch-v1"), _Row(i), seed=100 + i)
        np.testing.assert_allclose(rec.plant_t, t, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rec.plant_force, f, rtol=1e-9, atol=1e-6)
        assert rec.metrics.termination == m.termination
        assert rec.metrics.rmse_pct == pytest.approx(m.rmse_pct, rel=1e-9)
        assert np.isfinite(m.rmse_pct) and len(t) == (1500 if i else round(t[-1] * 1e3))


def test_full_info_false_and_v0_info_unchanged():
    vec = gym.make_vec("WedgeClutch-v1", num_envs=2, full_info=False)
    obs, info = vec.reset(seed=0)
    obs, _, _, _, info = vec.step(np.full((2, 1), 0.5, np.float32))
    assert set(info) == {"termination", "_termination"} and obs.shape == (2, 13)
    v0 = gym.make_vec("WedgeClutch-v0", num_envs=2)
    v0.reset(seed=0)
    info = v0.step(np.full((2, 1), 0.5, np.float32))[4]
    assert not set(PLANT_KEYS) & set(info)


def test_disabled_refuses_a_step_without_advancing():
    vec = gym.make_vec("WedgeClutchUnstable-v1", num_envs=2, autoreset_mode="Disabled")
    vec.reset(seed=3)
    full = np.ones((2, 1), np.float32)
    while True:
        *_, term, trunc, info = vec.step(full)
        if (term | trunc).all():
            break
    state = vec.states
    with pytest.raises(RuntimeError, match="reset_mask"):
        vec.step(full)
    np.testing.assert_array_equal(vec.states, state)
