"""``--algo``: the registry, PPO unchanged, and a tiny training of every other algorithm."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")
pytest.importorskip("sb3_contrib")

import torch  # noqa: E402

from agents import algos  # noqa: E402
from agents.hyperparams import DEFAULT_FILE, load_hyperparams, ppo_kwargs  # noqa: E402


def _entries():
    import yaml

    return [k for k, v in yaml.safe_load(DEFAULT_FILE.read_text()).items() if isinstance(v, dict)]


def test_unknown_algo_names_the_option():
    with pytest.raises(ValueError, match="--algo must be one of ppo, sac, tqc, recurrentppo"):
        algos.get_algo("dqn")


def test_ppo_kwargs_are_exactly_the_yml_ones():
    """--algo ppo passes the same constructor arguments as before the registry existed."""
    ppo = algos.get_algo("ppo")
    for key in _entries():
        hp = load_hyperparams(key)
        got, want = algos.algo_kwargs(ppo, hp), ppo_kwargs(hp)
        assert got.keys() == want.keys(), key
        for k in want:
            if not callable(want[k]):
                assert got[k] == want[k], (key, k)
        assert algos.policy_name(ppo, hp) == hp["policy"]
    items = ["n_envs=2", "n_steps=64", "gamma=0.9"]
    assert algos.split_overrides(ppo, items) == (items, {})


def test_off_policy_takes_only_task_settings_from_the_ppo_yml():
    sac = algos.get_algo("sac")
    hp = load_hyperparams("WedgeClutch-v0")
    kw = algos.algo_kwargs(sac, hp)
    assert set(kw) <= {"gamma", "policy_kwargs"} and kw["gamma"] == hp["gamma"]
    assert set(kw.get("policy_kwargs", {})) <= {"net_arch", "activation_fn"}
    own, extra = algos.split_overrides(sac, ["n_envs=1", "buffer_size=500", "gamma=0.9"])
    assert own == ["n_envs=1", "gamma=0.9"] and extra == {"buffer_size": 500}
    assert algos.policy_name(algos.get_algo("recurrentppo"), hp) == "MlpLstmPolicy"


def test_recurrent_batch_policy_carries_each_episodes_state():
    """The tracking rollout of a recurrent policy equals per-episode predict with its own state,
    also when only some episodes of the batch are still running."""
    import gymnasium as gym
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    import wedge_env  # noqa: F401
    from agents.callbacks import batch_policy

    venv = DummyVecEnv([lambda: gym.make("WedgeClutch-v0")])
    model = RecurrentPPO("MlpLstmPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu")
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(3, 2, 9)).astype(np.float32)  # (step, episode, dim)
    policy = batch_policy(model, 2)
    got = [policy(obs[0], np.array([0, 1])), policy(obs[1], np.array([0, 1]))]
    got.append(policy(obs[2, 1:], np.array([1])))  # episode 0 ended
    for ep in range(2):
        state, start = None, np.ones(1, bool)
        for t in range(3 if ep == 1 else 2):
            a, state = model.predict(obs[t, ep : ep + 1], state, start, deterministic=True)
            start = np.zeros(1, bool)
            row = got[t][ep] if t < 2 else got[2][0]
            assert np.allclose(row, a[0], atol=1e-6), (ep, t)
    venv.close()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("algo", "hyperparams"),
    [
        ("sac", ["n_envs=1", "learning_starts=100", "buffer_size=1000", "batch_size=64"]),
        ("tqc", ["n_envs=1", "learning_starts=100", "buffer_size=1000", "batch_size=64"]),
        ("recurrentppo", ["n_envs=2", "n_steps=64", "batch_size=64", "n_epochs=1"]),
    ],
)
def test_tiny_training_of_each_algorithm(algo, hyperparams, tmp_path):
    from agents.checkpoint import load_run
    from agents.export import export_run
    from agents.train import run

    out = tmp_path / algo
    argv = ["--env", "WedgeClutch-v0", "--algo", algo, "--timesteps", "300", "--seed", "1"]
    argv += ["--out", str(out), "--eval-freq", "200", "--eval-episodes", "1"]
    argv += ["--track-episodes", "2", "--no-progress", "--backend", "native"]
    result = run([*argv, "--hyperparams", *hyperparams, "residual=false"])
    rec = json.loads((out / "run.json").read_text())
    assert rec["status"] == "complete" and rec["algo"] == algo and rec["timesteps"] >= 300
    assert len(rec["tracking_history"]) == 1  # the evaluation callbacks ran once
    assert (out / "best_rmse" / "policy.pt").is_file() and (out / "best" / "policy.pt").is_file()
    model, vn, _ = load_run(out, "final")
    assert type(model).__name__ == type(result.model).__name__
    for k, w in result.model.policy.state_dict().items():
        assert torch.equal(w, model.policy.state_dict()[k]), k
    # every algorithm exports to the numpy format (tanh mean for SAC/TQC, numpy LSTM for
    # RecurrentPPO), loadable without torch or pickle
    from agents import load_policy

    meta = export_run(out, tmp_path / "exported", which="final", evaluate=False)
    assert meta["algo"] == algo
    ctrl = load_policy(tmp_path / "exported")
    obs = np.zeros(ctrl.spec.obs_dim, dtype=np.float32)
    ctrl.reset(0)
    a = ctrl.act(obs, {"t": 0.0})
    assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)


def test_train_keyword_options_are_the_command_line(tmp_path):
    """``train(**options)`` (the API other modules call) records the equivalent command line and
    reports bad options as ValueError / TypeError, not SystemExit."""
    from agents.train import build_parser, make_argv, train

    argv = make_argv(
        env="WedgeClutch-v0",
        out="runs/x",
        algo="sac",
        timesteps=1000,
        no_progress=True,
        overwrite=False,
        hyperparams={
            "n_envs": 2,
            "policy_kwargs": {"net_arch": [8, 8]},
            "learning_rate": "lin_1e-3",
        },
    )
    assert argv == [
        "--env", "WedgeClutch-v0", "--out", "runs/x", "--algo", "sac", "--timesteps", "1000",
        "--no-progress", "--hyperparams", "n_envs=2", 'policy_kwargs={"net_arch": [8, 8]}',
        "learning_rate=lin_1e-3",
    ]  # fmt: skip
    args = build_parser().parse_args(argv)
    assert args.algo == "sac" and args.timesteps == 1000 and args.no_progress
    with pytest.raises(TypeError, match="frobnicate"):
        train(env="WedgeClutch-v0", out=str(tmp_path), frobnicate=1)
    with pytest.raises(ValueError, match="--algo"):
        train(env="WedgeClutch-v0", out=str(tmp_path / "r"), algo="dqn")
    with pytest.raises(ValueError, match="--timesteps"):
        train(env="WedgeClutch-v0", out=str(tmp_path / "r"), timesteps=-1)
    assert not (tmp_path / "r").exists()


def test_training_repeats_bit_for_bit_with_the_same_seed(tmp_path):
    """Two runs of the same training (same seed, same commit) end with the same weights and the
    same validation curve: a result row names a reproducible run."""
    import json

    import torch
    from stable_baselines3 import PPO

    from agents.train import train

    weights, curves = [], []
    for k in range(2):
        out = tmp_path / f"run{k}"
        train(
            env="WedgeClutch-v1",
            algo="ppo",
            out=str(out),
            timesteps=2048,
            eval_freq=1024,
            track_episodes=2,
            curve_episodes=2,
            no_progress=True,
            seed=3,
            hyperparams={"n_envs": 8, "n_steps": 64, "batch_size": 128},
        )
        model = PPO.load(out / "final" / "model.zip", device="cpu")
        weights.append(torch.cat([p.detach().flatten() for p in model.policy.parameters()]))
        hist = json.loads((out / "run.json").read_text())["tracking_history"]
        curves.append(
            [(h["timesteps"], h["rmse_pct_mean"], h["heldout_rmse_pct_max"]) for h in hist]
        )
    assert torch.equal(weights[0], weights[1])
    assert curves[0] == curves[1] and len(curves[0]) == 2
