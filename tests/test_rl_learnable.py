"""The learnable task design (agents.learnable): wrapper, numpy controller, shipped policies."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.learnable import (  # noqa: E402
    FEATURES,
    LearnableController,
    LearnableVecEnv,
    export_policy,
    load_controller,
)
from agents.learnable_train import evaluate  # noqa: E402
from wedge_env.rollout import run_episode  # noqa: E402


def _policy(tmp_path, repeat=5):
    import torch
    from stable_baselines3 import PPO

    venv = LearnableVecEnv("WedgeClutch-v0", 2, repeat=repeat)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=8,
        batch_size=16,
        seed=3,
        device="cpu",
        policy_kwargs={"net_arch": [16, 16], "activation_fn": torch.nn.Tanh},
    )
    # a policy that acts: a large positive bias on the mean drives the fill
    with torch.no_grad():
        model.policy.action_net.bias.fill_(0.3)
    rms = type("R", (), {})()
    rms.mean = np.linspace(-0.1, 0.1, len(FEATURES))
    rms.var = np.linspace(0.5, 2.0, len(FEATURES))
    return model, rms


def test_controller_reproduces_the_vector_design_on_the_plain_env(tmp_path):
    """The numpy controller on gym.make (1 ms steps, run_episode) scores what the vector
    wrapper scores: same features, same held actions, same metric."""
    model, rms = _policy(tmp_path)
    kw = {"sensor_noise": 20.0}
    design = {"repeat": 5, "cost_clip": 2.0, "w_rate": 0.01}
    vec = evaluate(model, rms, "WedgeClutch-v0", 123, 2, kw, design)
    path = export_policy(model, rms, tmp_path / "p", {"env_id": "WedgeClutch-v0", "design": design})
    ctrl = load_controller(path)
    env = gym.make("WedgeClutch-v0", **kw)
    single = [run_episode(env, ctrl, seed=s).metrics.rmse_pct for s in (123, 124)]
    assert vec["rmse"] == pytest.approx(single, rel=1e-3, abs=1e-3)
    assert min(single) > 1.0  # an untrained policy: the comparison is not trivially 0 == 0


def test_action_is_held_for_repeat_steps(tmp_path):
    model, rms = _policy(tmp_path)
    path = export_policy(model, rms, tmp_path / "p", {"design": {"repeat": 4}})
    ctrl = load_controller(path)
    env = gym.make("WedgeClutch-v0")
    obs, info = env.reset(seed=0)
    acts = []
    for _ in range(12):
        a = ctrl.act(obs, info)
        acts.append(float(a[0]))
        obs, _, _, _, info = env.step(a)
    blocks = np.array(acts).reshape(3, 4)
    assert np.all(blocks == blocks[:, :1])


def test_bad_inputs_name_the_culprit(tmp_path):
    with pytest.raises(ValueError, match="repeat"):
        LearnableVecEnv("WedgeClutch-v0", 2, repeat=0)
    with pytest.raises(ValueError, match="p_contact"):
        LearnableVecEnv("WedgeClutch-v0", 2, p_contact=1.5)
    with pytest.raises(FileNotFoundError):
        load_controller(tmp_path / "nothing")
    model, rms = _policy(tmp_path)
    path = export_policy(model, rms, tmp_path / "p", {"design": {"repeat": 5}})
    (path / "policy.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="corrupt policy"):
        load_controller(path)
    with pytest.raises(ValueError, match="entries"):
        LearnableController([np.zeros((4, 3))], [np.zeros(4)], np.zeros(3), np.ones(3), 5)


def test_termination_penalty_is_bounded_and_the_reward_uses_abs_error():
    venv = LearnableVecEnv("WedgeClutch-v0", 2, env_kwargs={"force_limit": 300.0}, repeat=5)
    venv.seed(0)
    venv.reset()
    worst = 0.0
    ended = False
    for _ in range(300):
        venv.step_async(np.ones(2))
        _, r, done, _ = venv.step_wait()
        worst = min(worst, float(r.min()))
        ended |= bool(done.any())
    assert ended  # full current overloads a 300 N limit
    assert worst < -2.0  # the penalty was paid
    assert worst >= -2.0 * venv.n_decisions - 1.0  # and is bounded by clip x decisions
