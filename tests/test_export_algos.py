"""The numpy export of every algorithm's actor equals its SB3 / sb3-contrib deterministic action."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("sb3_contrib")

import torch  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

import wedge_env  # noqa: E402,F401
from agents.algos import get_algo  # noqa: E402
from agents.export import export_policy  # noqa: E402
from agents.policy import load_policy  # noqa: E402

SMALL = {
    "ppo": {"n_steps": 16, "batch_size": 16},
    "recurrentppo": {"n_steps": 16, "batch_size": 16},
    "sac": {"learning_starts": 10},
    "tqc": {"learning_starts": 10},
}


def _model(name: str):
    torch.manual_seed(0)
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("WedgeClutch-v0")]), norm_reward=False)
    algo = get_algo(name)
    kw = dict(SMALL[name], policy_kwargs={"net_arch": [32, 16]})
    if name == "recurrentppo":
        kw["policy_kwargs"]["lstm_hidden_size"] = 8
    model = algo.load()(algo.policy, venv, seed=0, device="cpu", **kw)
    # non-trivial weights and statistics (a fresh actor's head is ~0 for PPO)
    with torch.no_grad():
        for p in model.policy.parameters():
            p.add_(0.05 * torch.randn_like(p))
        head = model.policy.actor.mu if hasattr(model.policy, "actor") else model.policy.action_net
        head.weight.normal_(0.0, 0.3)
    venv.obs_rms.mean = np.linspace(-0.5, 0.5, 9)
    venv.obs_rms.var = np.linspace(0.5, 2.0, 9)
    return model, venv


@pytest.mark.parametrize("name", ["ppo", "sac", "tqc", "recurrentppo"])
def test_numpy_actor_equals_sb3_predict_over_an_episode(name, tmp_path):
    model, vn = _model(name)
    export_policy(model, vn, tmp_path, 1, {"env_id": "WedgeClutch-v0"})
    ctrl = load_policy(tmp_path)
    assert ctrl.spec.output == ("tanh" if name in ("sac", "tqc") else "identity")
    assert (ctrl.spec.lstm is not None) == (name == "recurrentppo")
    env = gym.make("WedgeClutch-v0")
    obs, info = env.reset(seed=1)
    ctrl.reset(1)
    state, start = None, np.ones(1, dtype=bool)
    actions = []
    for _ in range(200):
        a = ctrl.act(obs, info)
        z = vn.normalize_obs(obs[None].astype(np.float32))
        if name == "recurrentppo":
            b, state = model.predict(z, state=state, episode_start=start, deterministic=True)
            start = np.zeros(1, dtype=bool)
        else:
            b, _ = model.predict(z, deterministic=True)
        assert abs(float(a[0]) - float(b[0, 0])) < 1e-5, (name, float(a[0]), float(b[0, 0]))
        actions.append(float(a[0]))
        # a driving signal, so that the observations (and the LSTM state) keep changing
        obs, _, term, trunc, info = env.step(np.array([0.8 * np.sin(0.05 * len(actions))]))
        if term or trunc:
            break
    assert np.std(actions) > 1e-3  # the check saw a varying action, not a constant
    # reset clears the recurrent state: the first action repeats
    obs, info = env.reset(seed=1)
    ctrl.reset(1)
    assert float(ctrl.act(obs, info)[0]) == pytest.approx(actions[0], abs=1e-12)


def test_corrupt_lstm_arrays_are_refused(tmp_path):
    model, vn = _model("recurrentppo")
    export_policy(model, vn, tmp_path, 1, {"env_id": "WedgeClutch-v0"})
    with np.load(tmp_path / "policy.npz") as data:
        arrays = dict(data)
    arrays["lstm_weight_hh"] = arrays["lstm_weight_hh"][:, :-1]
    np.savez(tmp_path / "policy.npz", **arrays)
    with pytest.raises(ValueError, match="LSTM"):
        load_policy(tmp_path)
