"""The SB3 VecEnv adapter over the native vector env (and over SyncVectorEnv)."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv  # noqa: E402

import wedge_env  # noqa: E402
from agents.sb3_vec import SB3VecEnv, make_sb3_vec  # noqa: E402


def _run(venv, steps, seed=3):
    venv.seed(seed)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    out = [np.c_[obs, np.zeros((len(obs), 2))]]
    infos_done, terms = [], []
    for _ in range(steps):
        a = (0.35 + 0.3 * rng.uniform(-1, 1, (venv.num_envs, 1))).astype(np.float32)
        obs, rew, done, infos = venv.step(a)
        out.append(np.c_[obs, rew, done])
        infos_done += [(i, info) for i, info in enumerate(infos) if done[i]]
        assert len(infos) == venv.num_envs
        terms.append([info["termination"] for info in infos])  # every env, every step
    return np.concatenate(out), infos_done, terms


@pytest.mark.parametrize("env_id", ["WedgeClutch-v0", "WedgeClutchUnstable-v0", "WedgeClutch-v1"])
def test_adapter_matches_dummy_vec_env(env_id):
    """SB3 semantics as DummyVecEnv of single envs: obs after reset, terminal_observation."""
    n = 3
    native = SB3VecEnv(gym.make_vec(env_id, num_envs=n))
    dummy = DummyVecEnv([lambda: gym.make(env_id) for _ in range(n)])
    a, done_a, term_a = _run(native, 1600)
    b, done_b, term_b = _run(dummy, 1600)
    np.testing.assert_allclose(a, b, atol=1e-5)
    assert term_a == term_b
    assert len(done_a) == len(done_b) >= n
    for (i, ia), (j, ib) in zip(done_a, done_b, strict=True):
        assert i == j
        np.testing.assert_allclose(
            ia["terminal_observation"], ib["terminal_observation"], atol=1e-5
        )
        assert ia["TimeLimit.truncated"] == ib["TimeLimit.truncated"]
        assert ia["termination"] == ib["termination"]


def test_adapter_over_sync_and_sb3_check():
    from stable_baselines3.common.env_checker import check_env

    sync = SB3VecEnv(gym.make_vec("WedgeClutch-v0", num_envs=2, vectorization_mode="sync"))
    native = make_sb3_vec("WedgeClutch-v0", 2, seed=3)
    a, _, _ = _run(sync, 300)
    b, _, _ = _run(native, 300)
    np.testing.assert_allclose(a, b, atol=1e-5)
    assert native.get_attr("max_current") == [5.0, 5.0]
    assert native.env_is_wrapped(gym.Wrapper) == [False, False]
    assert len(native.get_attr("params")) == 2
    for env_id in wedge_env.SCENARIOS:  # the single envs also pass SB3's checker
        check_env(gym.make(env_id), warn=True)


def test_ppo_trains_on_the_native_env():
    from stable_baselines3 import PPO

    venv = make_sb3_vec("WedgeClutchUnstable-v0", 8, seed=0, on_zeno="truncate")
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=1024)
    assert model.num_timesteps >= 1024
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (8, 1)


def test_subproc_vec_env_of_single_envs():
    """The single env pickles into SB3 subprocesses (cloudpickle of the env factory)."""
    venv = SubprocVecEnv([lambda: gym.make("wedge_env:WedgeClutch-v0") for _ in range(2)])
    try:
        venv.seed(0)
        obs = venv.reset()
        obs, rew, done, _ = venv.step(np.zeros((2, 1), np.float32))
        assert obs.shape == (2, 9) and np.isfinite(rew).all()
    finally:
        venv.close()


def test_import_wedge_env_does_not_import_sb3():
    code = "import sys, wedge_env; assert 'stable_baselines3' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_adapter_rejects_non_vector_env():
    with pytest.raises(ValueError, match="VectorEnv"):
        SB3VecEnv(gym.make("WedgeClutch-v0"))


def test_make_sb3_vec_adds_one_vec_monitor_that_reports_episodes():
    """SB3 fills ``model.ep_info_buffer`` from the ``episode`` info that VecMonitor adds."""
    from stable_baselines3.common.vec_env import VecMonitor

    bare = make_sb3_vec("WedgeClutch-v0", 2, seed=0, monitor=False, episode_seconds=0.02)
    assert isinstance(bare, SB3VecEnv)
    venv = make_sb3_vec("WedgeClutch-v0", 2, seed=0, episode_seconds=0.02)
    assert isinstance(venv, VecMonitor) and isinstance(venv.venv, SB3VecEnv)
    venv.reset()
    for _ in range(20):  # 20-step episodes
        _, _, done, infos = venv.step(np.full((2, 1), 0.5, np.float32))
    assert done.all()
    assert [info["episode"]["l"] for info in infos] == [20, 20]
    bare.reset()
    for _ in range(20):
        _, _, done, infos = bare.step(np.full((2, 1), 0.5, np.float32))
    assert done.all() and "episode" not in infos[0]


def test_training_stack_has_exactly_one_vec_monitor():
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.envs import make_base_vec

    for backend in ("native", "sync", "dummy"):
        venv, layers = make_base_vec("WedgeClutch-v0", 2, 0, backend=backend), []
        env = venv
        while env is not None:
            layers.append(type(env))
            env = getattr(env, "venv", None)
        assert layers.count(VecMonitor) == 1, (backend, layers)
        venv.close()


def test_the_core_package_has_no_sb3_adapter_and_never_imports_sb3():
    import pathlib

    core = pathlib.Path(wedge_env.__file__).parent
    assert not (core / "sb3_vec.py").exists()
    for path in core.glob("*.py"):
        assert "stable_baselines3" not in path.read_text(), path.name
