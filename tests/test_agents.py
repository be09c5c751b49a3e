"""PPO agents: short training, bit-identical save/load, numpy export, loader errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

import gymnasium as gym  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize  # noqa: E402

import wedge_env  # noqa: E402, F401
from agents import load_policy  # noqa: E402
from agents.envs import VecResidual  # noqa: E402
from agents.export import export_run, load_run  # noqa: E402
from agents.hyperparams import load_hyperparams, parse_overrides, parse_python_literal  # noqa: E402
from agents.policy import JSON_NAME, NPZ_NAME  # noqa: E402
from agents.prior import PriorSpec, residual_action  # noqa: E402
from agents.train import build_parser, hyperparams_key, run  # noqa: E402

BACKEND = ["--backend", "native"]
TINY = ["n_envs=2", "n_steps=256", "batch_size=256", "n_epochs=2", "residual=false"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A 2048-step training on 2 envs with an evaluation at 1024 steps."""
    out = tmp_path_factory.mktemp("run")
    argv = ["--env", "WedgeClutch-v0", "--timesteps", "2048", "--seed", "3", "--out", str(out)]
    argv += ["--eval-freq", "1024", "--eval-episodes", "2", "--track-episodes", "2"]
    argv += ["--no-progress", *BACKEND, "--hyperparams", *TINY]
    return run(argv)


@pytest.fixture(scope="module")
def stacked_run(tmp_path_factory):
    """A tiny residual training with a 3-frame observation history (as for the Random env)."""
    out = tmp_path_factory.mktemp("run_stack")
    argv = ["--env", "WedgeClutchRandom-v0", "--timesteps", "512", "--seed", "4"]
    argv += ["--out", str(out), "--eval-freq", "512", "--eval-episodes", "1"]
    argv += [
        "--track-episodes",
        "1",
        "--no-progress",
        *BACKEND,
        "--hyperparams",
        *TINY,
        "frame_stack=3",
        "residual=true",
    ]
    return run(argv)


def test_hyperparams_yaml_and_overrides():
    hp = load_hyperparams("WedgeClutchUnstable-v0", parse_overrides(["n_envs=4", "gamma=0.98"]))
    assert hp["n_envs"] == 4 and hp["gamma"] == 0.98
    assert hp["policy_kwargs"]["activation_fn"] == "tanh"
    assert hp["normalize"]["norm_obs"] is True
    assert parse_overrides(["learning_rate=1e-4"])["learning_rate"] == pytest.approx(1e-4)
    assert parse_python_literal("dict(a=[1, -2], b=nn.ReLU)") == {"a": [1, -2], "b": "relu"}
    with pytest.raises(ValueError, match="unsupported"):
        parse_python_literal("__import__('os').system('true')")
    with pytest.raises(ValueError, match="unknown hyperparameter"):
        parse_overrides(["no_such_key=1"])
    with pytest.raises(ValueError, match="key=value"):
        parse_overrides(["gamma"])


def test_plain_variant_hyperparams():
    """``--variant plain`` reads ``<env>-plain``: plain PPO (no prior) with gSDE exploration."""
    args = build_parser().parse_args(
        ["--env", "WedgeClutch-v0", "--out", "x", "--variant", "plain"]
    )
    assert hyperparams_key(args.env, args.variant) == "WedgeClutch-v0-plain"
    assert hyperparams_key("WedgeClutch-v0") == "WedgeClutch-v0"
    for env_id in ("WedgeClutch-v0", "WedgeClutchUnstable-v0"):
        hp = load_hyperparams(hyperparams_key(env_id, "plain"))
        assert hp["residual"] is False and hp["use_sde"] is True and hp["frame_stack"] == 1
        assert hp["env_kwargs"]["reward_clip"] == 2.0
        assert load_hyperparams(env_id) == hp  # the bare id is the plain entry (default)
        assert load_hyperparams(hyperparams_key(env_id, "residual"))["residual"] is True
    with pytest.raises(ValueError, match="no hyperparameters"):
        load_hyperparams(hyperparams_key("WedgeClutch-v0", "no-such-variant"))


def test_training_saves_and_loads_bit_identically(tiny_run):
    out = tiny_run.out
    rec = json.loads((out / "run.json").read_text())
    assert rec["timesteps"] >= 2048 and rec["seed"] == 3
    assert rec["status"] == "complete" and rec["algo"] == "ppo"
    assert (out / "eval_log.csv").is_file() and (out / "evaluations.npz").is_file()
    # every checkpoint (EvalCallback's best, best by rmse, final) holds weights and statistics
    for which in ("best", "best_rmse", "final"):
        for f in ("policy.pt", "vecnormalize.json", "model.zip", "vecnormalize.pkl"):
            assert (out / which / f).is_file(), (which, f)
        info = json.loads((out / which / "checkpoint.json").read_text())
        assert info["algo"] == "ppo" and 0 < info["timesteps"] <= rec["timesteps"]
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no temporaries

    model, vn, _ = load_run(out, "final")
    sd0, sd1 = tiny_run.model.policy.state_dict(), model.policy.state_dict()
    assert sd0.keys() == sd1.keys()
    for k in sd0:
        assert torch.equal(sd0[k], sd1[k]), k
    vn0 = tiny_run.vecnormalize
    for name in ("obs_rms", "ret_rms"):
        a, b = getattr(vn0, name), getattr(vn, name)
        assert np.array_equal(a.mean, b.mean) and np.array_equal(a.var, b.var)
        assert a.count == b.count
    assert vn.clip_obs == vn0.clip_obs and vn.epsilon == vn0.epsilon
    obs = np.random.default_rng(0).normal(size=(32, 9)).astype(np.float32)
    p0 = tiny_run.model.predict(vn0.normalize_obs(obs), deterministic=True)[0]
    p1 = model.predict(vn.normalize_obs(obs), deterministic=True)[0]
    assert np.array_equal(p0, p1)
    # the statistics were really learnt (not the initial ones)
    assert not np.allclose(vn.obs_rms.mean, 0.0)


def test_numpy_export_matches_sb3_predict(tiny_run, tmp_path):
    export_run(tiny_run.out, tmp_path, which="final", evaluate=False)
    ctrl = load_policy(tmp_path)
    model, vn, _ = load_run(tiny_run.out, "final")
    raw = np.random.default_rng(1).normal(size=(200, 9)).astype(np.float32) * 3
    want = model.predict(vn.normalize_obs(raw), deterministic=True)[0]
    got = np.clip(ctrl.forward(ctrl.normalize(raw)), -1, 1)
    assert np.max(np.abs(got - want)) < 1e-6
    # on a closed-loop episode, step by step through the controller interface
    env = gym.make("WedgeClutch-v0")
    obs, info = env.reset(seed=5)
    ctrl.reset(5)
    for _ in range(300):
        a = ctrl.act(obs, info)
        b = model.predict(vn.normalize_obs(obs[None]), deterministic=True)[0][0]
        if ctrl.spec.prior is not None:  # residual policy: the prior's action is added
            b = residual_action(ctrl.spec.prior, obs, b)
        assert a.shape == (1,) and a.dtype == np.float32
        assert abs(float(a[0]) - float(b[0])) < 1e-6
        obs, _, term, trunc, info = env.step(a)
    meta = json.loads((tmp_path / JSON_NAME).read_text())
    assert meta["env_id"] == "WedgeClutch-v0" and meta["seed"] == 3
    assert meta["frame_stack"] == 1 and meta["training_command"].startswith("python -m agents")


def test_numpy_export_frame_stack_matches_vecframestack(stacked_run, tmp_path):
    export_run(stacked_run.out, tmp_path, which="final", evaluate=False)
    ctrl = load_policy(tmp_path)
    assert ctrl.spec.frame_stack == 3 and ctrl.spec.weights[0].shape[1] == 27
    assert ctrl.spec.meta["action_mode"] == "residual_prior"
    prior = ctrl.spec.prior
    assert prior == PriorSpec.for_env(
        "WedgeClutchRandom-v0", None, load_hyperparams("WedgeClutchRandom-v0")["prior"]
    )
    model, vn, _ = load_run(stacked_run.out, "final")
    venv = VecResidual(DummyVecEnv([lambda: gym.make("WedgeClutchRandom-v0")]), prior)
    norm = VecNormalize(venv, training=False, norm_reward=False)
    norm.obs_rms = vn.obs_rms
    norm.clip_obs, norm.epsilon = vn.clip_obs, vn.epsilon
    stack = VecFrameStack(norm, n_stack=3)
    stack.seed(11)
    sobs = stack.reset()
    env = gym.make("WedgeClutchRandom-v0")
    obs, info = env.reset(seed=11)
    ctrl.reset(11)
    for _ in range(200):
        b = model.predict(sobs, deterministic=True)[0]
        a = ctrl.act(obs, info)
        applied = residual_action(prior, obs, b[0])
        assert abs(float(a[0]) - float(applied[0])) < 1e-6
        sobs, *_ = stack.step(b)
        obs, _, _, _, info = env.step(applied)
        assert abs(info["current"] - 5.0 * float(applied[0])) < 1e-5


def test_loader_errors(tiny_run, tmp_path):
    with pytest.raises(FileNotFoundError, match="no policy"):
        load_policy(tmp_path / "nowhere")
    good = tmp_path / "good"
    export_run(tiny_run.out, good, which="final", evaluate=False)
    load_policy(good / JSON_NAME)  # a policy.json path works too

    bad = tmp_path / "missing_npz"
    bad.mkdir()
    (bad / JSON_NAME).write_text((good / JSON_NAME).read_text())
    with pytest.raises(FileNotFoundError, match=NPZ_NAME):
        load_policy(bad)

    bad_json = tmp_path / "bad_json"
    bad_json.mkdir()
    (bad_json / JSON_NAME).write_text("{not json")
    (bad_json / NPZ_NAME).write_bytes((good / NPZ_NAME).read_bytes())
    with pytest.raises(ValueError, match="policy.json"):
        load_policy(bad_json)

    bad_npz = tmp_path / "bad_npz"
    bad_npz.mkdir()
    (bad_npz / JSON_NAME).write_text((good / JSON_NAME).read_text())
    (bad_npz / NPZ_NAME).write_bytes(b"PK\x03\x04 garbage")
    with pytest.raises(ValueError, match="policy.npz"):
        load_policy(bad_npz)

    # object arrays (which would need pickle) are refused
    pickled = tmp_path / "pickled"
    pickled.mkdir()
    (pickled / JSON_NAME).write_text((good / JSON_NAME).read_text())
    with np.load(good / NPZ_NAME) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["W0"] = np.array([{"evil": 1}], dtype=object)
    np.savez(pickled / NPZ_NAME, **arrays)
    with pytest.raises(ValueError, match="policy.npz"):
        load_policy(pickled)

    # wrong shapes
    shapes = tmp_path / "shapes"
    shapes.mkdir()
    (shapes / JSON_NAME).write_text((good / JSON_NAME).read_text())
    with np.load(good / NPZ_NAME) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["W1"] = arrays["W1"][:, :-1]
    np.savez(shapes / NPZ_NAME, **arrays)
    with pytest.raises(ValueError, match="shape"):
        load_policy(shapes)


def test_model_round_trip_predict_equal_after_reload(tiny_run, tmp_path):
    """Saving the reloaded model again gives the same parameters (no drift through the zip)."""
    model, _, _ = load_run(tiny_run.out, "final")
    model.save(tmp_path / "again.zip")
    again = PPO.load(tmp_path / "again.zip", device="cpu")
    for (k, a), b in zip(
        model.policy.state_dict().items(), again.policy.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b), k


@pytest.mark.parametrize("algo", ["ppo", "recurrentppo"])
def test_a_loaded_model_is_built_without_the_mini_batch_warning(algo):
    """Issue 23: the model a checkpoint is loaded into (one env) does not warn about a
    batch_size its training's n_steps * n_envs divided (train and sweep ended with it)."""
    import warnings

    from agents.checkpoint import build_model
    from agents.envs import make_base_vec

    if algo == "recurrentppo":
        pytest.importorskip("sb3_contrib")
    record = {"algo": algo, "hyperparams": {"n_steps": 64, "batch_size": 512, "n_envs": 8}}
    venv = make_base_vec("WedgeClutch-v1", 1, 0, {}, "dummy")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning fails the build
        model = build_model(record, venv)
    assert model.n_steps == 64 and model.batch_size == 64
    venv.close()
