"""The native vector env: make_vec, equality with single envs, autoreset modes, batching."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import wedge_env
from wedge_env import Discretisation, WedgeClutchParams
from wedge_env.stepping.kernels import HEAD, mode_kernels, stacked_kernels
from wedge_env.vector_env import INFO_KEYS, WedgeClutchVectorEnv

IDS = list(wedge_env.SCENARIOS)


def test_make_vec_gives_the_native_env():
    env = gym.make_vec("WedgeClutchUnstable-v0", num_envs=3)
    assert isinstance(env, WedgeClutchVectorEnv)
    assert env.max_episode_steps == 1500 and env.config.params.alpha_deg == 6.5
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = env.reset(seed=0)
    assert obs.shape == (3, 9) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert set(INFO_KEYS) <= set(info) and info["reference_preview"].shape == (3, 50)
    env = gym.make_vec("WedgeClutch-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert isinstance(env, WedgeClutchVectorEnv)


def _actions(rng, n):
    # mostly engaging: contact, force build-up, overloads and autoresets all happen
    return (0.35 + 0.3 * rng.uniform(-1, 1, (n, 1))).astype(np.float32)


@pytest.mark.parametrize(
    ("env_id", "mode"),
    [
        ("WedgeClutch-v0", AutoresetMode.NEXT_STEP),
        ("WedgeClutchUnstable-v0", AutoresetMode.SAME_STEP),
        ("WedgeClutchRandom-v0", AutoresetMode.NEXT_STEP),
        ("WedgeClutchRandom-v0", AutoresetMode.SAME_STEP),
    ],
)
def test_vector_equals_single_envs(env_id, mode, monkeypatch):
    """The native env equals SyncVectorEnv of single envs with seeds seed + i (to rounding)."""
    import wedge_env.stepping.batched

    # every flagged env through the batched event locator (not only steps with many)
    monkeypatch.setattr(wedge_env.stepping.batched, "SCALAR_UP_TO", 0)
    n = 4
    native = gym.make_vec(env_id, num_envs=n, autoreset_mode=mode, sensor_noise=10.0)
    sync = gym.make_vec(
        env_id,
        num_envs=n,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": mode},
        sensor_noise=10.0,
    )
    o1, i1 = native.reset(seed=21)
    o2, i2 = sync.reset(seed=21)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(3)
    ended = 0
    for t in range(1600):
        a = _actions(rng, n)
        r1, r2 = native.step(a), sync.step(a)
        np.testing.assert_allclose(r1[0], r2[0], rtol=0, atol=1e-6, err_msg=f"obs at {t}")
        np.testing.assert_allclose(r1[1], r2[1], rtol=1e-9, atol=1e-9, err_msg=f"reward at {t}")
        np.testing.assert_array_equal(r1[2], r2[2])
        np.testing.assert_array_equal(r1[3], r2[3])
        for key in ("F_n", "state", "reference", "reference_preview", "current", "t"):
            np.testing.assert_allclose(r1[4][key], r2[4][key], rtol=1e-9, atol=1e-6, err_msg=key)
        for key in ("mode", "termination"):
            np.testing.assert_array_equal(r1[4][key], r2[4][key])
        assert all(p == q for p, q in zip(r1[4]["params"], r2[4]["params"], strict=True))
        if mode == AutoresetMode.SAME_STEP and "final_obs" in r2[4]:
            np.testing.assert_array_equal(r1[4]["_final_obs"], r2[4]["_final_obs"])
            for a_, b_ in zip(r1[4]["final_obs"], r2[4]["final_obs"], strict=True):
                assert (a_ is None) == (b_ is None)
                if a_ is not None:
                    np.testing.assert_allclose(a_, b_, atol=1e-6)
        ended += int(np.sum(r1[2] | r1[3]))
    assert ended >= n  # every env finished at least one episode and was reset


def test_next_step_autoreset_semantics():
    env = gym.make_vec("WedgeClutch-v0", num_envs=2, max_episode_steps=5)
    obs, _ = env.reset(seed=0)
    a = np.full((2, 1), 0.5, np.float32)
    for _ in range(4):
        _, _, term, trunc, _ = env.step(a)
        assert not trunc.any()
    _, _, term, trunc, info = env.step(a)
    assert trunc.all() and not term.any() and (info["t"] == 0.005).all()
    obs2, rew, term, trunc, info = env.step(a)  # the reset step: action ignored
    assert (rew == 0).all() and not (term | trunc).any()
    assert (info["t"] == 0).all() and (info["current"] == 0).all()
    assert (info["mode"] == "home").all()


def test_disabled_autoreset_needs_reset_mask():
    env = gym.make_vec(
        "WedgeClutch-v0", num_envs=3, autoreset_mode="Disabled", episode_seconds=0.003
    )
    env.reset(seed=1)
    a = np.zeros((3, 1), np.float32)
    for _ in range(3):
        _, _, _, trunc, _ = env.step(a)
    assert trunc.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        env.step(a)
    mask = np.array([True, False, True])
    obs, info = env.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(info["_t"], mask)
    with pytest.raises(RuntimeError, match="reset_mask"):
        env.step(a)  # env 1 still ended
    env.reset(options={"reset_mask": np.array([False, True, False])})
    env.step(a)


def test_batched_discretisation_equals_single():
    """stacked_kernels (one expm on the stack) matches the integrator's own kernels."""
    params = [WedgeClutchParams(alpha_deg=a, mu_c=m) for a, m in [(6.2, 0.13), (9.5, 0.10)]]
    stack = stacked_kernels(params, 1e-3, 8)
    z = np.array([17.9, 3.0, 0.11, 0.02, 1e-4, 2e-3, 1.5, 1.0])
    for i, p in enumerate(params):
        single = mode_kernels(Discretisation(p), 1e-3)
        for m, K in enumerate(single):
            rows = K.shape[0]
            np.testing.assert_allclose(stack[m, i, :rows] @ z, K @ z, rtol=1e-11, atol=1e-9)
            assert np.all(stack[m, i, rows:] @ z == -1.0)  # padding never flags


@pytest.mark.parametrize(("alpha", "start"), [(10.0, "home"), (6.5, "contact")])
def test_fast_path_screens_agree_with_advance(alpha, start):
    """Where the kernel does not flag, or flags but may_switch dismisses the step, advance
    finds no switch and returns the kernel's end state; every switch was flagged and kept."""
    from wedge_env.modes import initial_state
    from wedge_env.stepping import advance
    from wedge_env.stepping.kernels import guard_screens, may_switch

    p = WedgeClutchParams(alpha_deg=alpha)
    disc = Discretisation(p)
    kernels = mode_kernels(disc, 1e-3)
    screens = guard_screens(disc, 1e-3)
    rng = np.random.default_rng(1)
    counts = {"clean": 0, "dismissed": 0, "switch": 0}
    for episode in range(4):
        x, mode = initial_state(p, start)
        for _ in range(400):
            current = float(rng.uniform(-5, 5)) if episode % 2 else float(rng.uniform(-1, 4))
            z = np.r_[x, current, 1.0]
            y = kernels[mode] @ z
            flagged = y[HEAD:].max() > 0
            kept = flagged and may_switch(screens[mode], z[:, None])[0]
            events = []
            x_ref, mode_ref = advance(disc, x, mode, current, 1e-3, 0.0, events)
            if events:
                assert kept, events
                counts["switch"] += 1
            else:
                assert mode_ref == mode
                np.testing.assert_allclose(y[:6], x_ref, rtol=1e-12, atol=1e-12)
                counts["dismissed" if flagged else "clean"] += 1
            x, mode = x_ref, mode_ref
    assert counts["clean"] > 100 and counts["switch"] > 5 and counts["dismissed"] > 0, counts


def test_bad_inputs():
    env = gym.make_vec("WedgeClutch-v0", num_envs=3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((3, 1)))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="env\\(s\\) \\[1\\]"):
        env.step(np.array([[0.0], [np.nan], [0.0]]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 1)))
    for kwargs, match in [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2, "autoreset_mode": "sometimes"}, "autoreset_mode"),
        ({"num_envs": 2, "alpha_deg": -3.0}, "alpha_deg"),
        ({"num_envs": 2, "bogus": 1}, "bogus"),
    ]:
        with pytest.raises(ValueError, match=match):
            WedgeClutchVectorEnv(**kwargs)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2])
    # out-of-range actions are clipped like the single env's
    _, _, _, _, info = env.step(np.array([[3.0], [-9.0], [0.5]], np.float32))
    np.testing.assert_allclose(info["current"], [5.0, -5.0, 2.5])


def test_random_actions_all_ids_stay_finite():
    """1e5 random-action env-steps over all ids: observations finite and inside the space."""
    total = 0
    for env_id in IDS:
        env = gym.make_vec(env_id, num_envs=25, full_info=False)
        env.reset(seed=5)
        env.action_space.seed(5)
        for _ in range(1000):
            obs, rew, term, trunc, _ = env.step(env.action_space.sample())
            assert np.isfinite(obs).all() and np.isfinite(rew).all()
            assert np.abs(obs).max() <= 100.0
            total += env.num_envs
    assert total >= 100_000


def test_pickle_and_async_vector_env():
    env = gym.make_vec("WedgeClutchRandom-v0", num_envs=2)
    env.reset(seed=4)
    a = np.full((2, 1), 0.6, np.float32)
    for _ in range(200):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(300):
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
    asyn = gym.make_vec("WedgeClutch-v0", num_envs=2, vectorization_mode="async")
    try:
        obs, _ = asyn.reset(seed=0)
        obs2, *_ = asyn.step(np.zeros((2, 1), np.float32))
        assert obs2.shape == (2, 9) and np.isfinite(obs2).all()
    finally:
        asyn.close()


def test_zeno_error_raises_or_truncates(monkeypatch):
    """on_zeno="truncate" ends the episode (truncated, info["zeno"]) instead of raising."""
    import wedge_env.stepping.batched as batch
    from wedge_env.stepping import ZenoError

    def zeno(*args, **kwargs):
        raise ZenoError("forced")

    monkeypatch.setattr(batch, "advance", zeno)
    a = np.ones((2, 1), np.float32)
    single = gym.make("WedgeClutch-v0", on_zeno="truncate")
    single.reset(seed=0)
    steps = 0
    while steps < 5:  # leaving home (the release event) needs advance
        steps += 1
        _, _, term, trunc, info = single.step(a[0])
        if trunc:
            break
    assert trunc and not term and info["zeno"] and info["mode"] == "home"
    raising = gym.make("WedgeClutch-v0")
    raising.reset(seed=0)
    with pytest.raises(ZenoError):
        for _ in range(steps):
            raising.step(a[0])
    vec = gym.make_vec("WedgeClutch-v0", num_envs=2, on_zeno="truncate")
    monkeypatch.setattr(batch, "SCALAR_UP_TO", 10**9)  # every switch through advance
    vec.reset(seed=0)
    for _ in range(steps):
        _, _, term, trunc, info = vec.step(a)
    assert trunc.all() and not term.any() and info["zeno"].all()
    _, rew, _, trunc, info = vec.step(a)  # next-step autoreset
    assert not trunc.any() and (rew == 0).all() and "zeno" not in info
    with pytest.raises(ValueError, match="on_zeno"):
        gym.make("WedgeClutch-v0", on_zeno="ignore")


def test_actions_of_the_wrong_shape_or_kind_are_refused():
    env = gym.make_vec("WedgeClutch-v0", num_envs=4)
    env.reset(seed=0)
    for bad in (np.zeros((2, 2)), np.zeros((4, 2)), np.zeros((1, 4))):
        with pytest.raises(ValueError, match="shape"):
            env.step(bad)
    for bad in (np.zeros((4, 1), complex), np.full((4, 1), "0.5"), np.zeros((4, 1), bool)):
        with pytest.raises(ValueError, match="real"):
            env.step(bad)
    with pytest.raises(ValueError, match="options"):
        env.reset(options="abc")
    env.step(np.zeros(4))  # shape (N,) is fine
