"""Issue 22's Random-v1 levers in agents/: the privileged critic (the critic sees the episode's
true parameters, the actor and the exported policy never do) and a training family wider than
the id's (``train_randomize``: the training envs only)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

import wedge_env  # noqa: E402, F401
from agents import load_policy  # noqa: E402
from agents.algos import get_algo  # noqa: E402
from agents.envs import make_base_vec, wrap  # noqa: E402
from agents.export import export_run, load_run  # noqa: E402
from agents.policy import JSON_NAME  # noqa: E402
from agents.privileged import (  # noqa: E402
    ActorFeatures,
    PrivilegedCriticPolicy,
    VecPrivileged,
    check_fields,
    episode_params,
    pad,
    policy_and_kwargs,
)
from agents.train import build_parser, load_config, make_envs, run  # noqa: E402

ENV = "WedgeClutchRandom-v1"
FIELDS = {"alpha_deg": (6.0, 10.0), "mu_c": (0.10, 0.14)}
OBS_DIM = 13  # the -v1 features


def scaled(params) -> np.ndarray:
    """The privileged entries of episodes with ``params``: each field scaled over its range."""
    return np.array(
        [
            [2 * (getattr(p, n) - lo) / (hi - lo) - 1 for n, (lo, hi) in FIELDS.items()]
            for p in params
        ]
    )


@pytest.fixture(scope="module")
def privileged_run(tmp_path_factory):
    """A 256-decision training of the privileged-critic variant on 2 envs."""
    out = tmp_path_factory.mktemp("priv") / "run"
    argv = ["--env", ENV, "--variant", "privileged-critic", "--timesteps", "256", "--seed", "2"]
    argv += ["--out", str(out), "--eval-freq", "128", "--eval-episodes", "1"]
    argv += ["--track-episodes", "1", "--curve-episodes", "0", "--no-progress"]
    argv += ["--backend", "native", "--hyperparams", "n_envs=2", "n_steps=64", "batch_size=64"]
    return run(argv)


@pytest.mark.parametrize("backend", ["native", "sync", "dummy"])
def test_vec_privileged_appends_the_true_values_and_the_ended_episodes_at_a_reset(backend):
    base = make_base_vec(ENV, 2, 123, {}, backend)
    inner = wrap(base, {"norm_obs": True}, 1, 0.98, training=False)
    venv = VecPrivileged(inner, FIELDS)
    assert venv.observation_space.shape == (OBS_DIM + 2,)
    obs = venv.reset()
    before = scaled(episode_params(venv))
    assert obs.shape == (2, OBS_DIM + 2)
    assert np.allclose(obs[:, -2:], before, atol=1e-6)
    assert np.all(np.abs(before) <= 1.0)  # the id's family lies in the ranges
    for _ in range(400):
        obs, _, dones, infos = venv.step(np.zeros((2, 1), dtype=np.float32))
        if dones.any():
            break
    assert dones.any(), "no episode ended"
    after = scaled(episode_params(venv))
    i = int(np.flatnonzero(dones)[0])
    assert np.allclose(obs[:, -2:], after, atol=1e-6)  # the new episode's values
    assert np.allclose(infos[i]["terminal_observation"][-2:], before[i], atol=1e-6)
    assert infos[i]["terminal_observation"].shape == (OBS_DIM + 2,)
    assert not np.allclose(after[i], before[i])  # a new plant was drawn
    venv.close()


def test_the_actor_ignores_the_privileged_entries_and_the_critic_reads_them():
    base = make_base_vec(ENV, 2, 0, {}, "native")
    venv = VecPrivileged(wrap(base, {}, 1, 0.98, training=False), FIELDS)
    policy, kw = policy_and_kwargs(get_algo("ppo"), {"privileged_critic": FIELDS}, {})
    model = PPO(policy, venv, n_steps=64, batch_size=64, seed=0, device="cpu", **kw)
    assert isinstance(model.policy.pi_features_extractor, ActorFeatures)
    assert model.policy.mlp_extractor.policy_net[0].in_features == OBS_DIM
    assert model.policy.mlp_extractor.value_net[0].in_features == OBS_DIM + 2
    rng = np.random.default_rng(0)
    x = rng.normal(size=(64, OBS_DIM + 2)).astype(np.float32)
    y = x.copy()
    y[:, -2:] = rng.uniform(-1, 1, size=(64, 2))
    a_x, _ = model.predict(x, deterministic=True)
    a_y, _ = model.predict(y, deterministic=True)
    assert np.array_equal(a_x, a_y)
    with torch.no_grad():
        v_x = model.policy.predict_values(torch.as_tensor(x)).numpy()
        v_y = model.policy.predict_values(torch.as_tensor(y)).numpy()
    assert np.max(np.abs(v_x - v_y)) > 1e-4
    venv.close()


def test_a_privileged_run_exports_an_actor_that_takes_no_parameter(privileged_run, tmp_path):
    rec = json.loads((privileged_run.out / "run.json").read_text())
    assert rec["hyperparams"]["privileged_critic"] == {k: list(v) for k, v in FIELDS.items()}
    assert isinstance(privileged_run.model.policy, PrivilegedCriticPolicy)
    model, vn, _ = load_run(privileged_run.out, "final")  # the safe files, rebuilt
    assert isinstance(model.policy, PrivilegedCriticPolicy)
    saved = privileged_run.model.policy.state_dict()
    for key, value in model.policy.state_dict().items():
        assert torch.equal(value, saved[key]), key
    export_run(privileged_run.out, tmp_path, which="final", evaluate=False)
    meta = json.loads((tmp_path / JSON_NAME).read_text())
    assert meta["input_dim"] == OBS_DIM and meta["frame_stack"] == 1
    ctrl = load_policy(tmp_path)
    raw = np.random.default_rng(3).normal(size=(100, OBS_DIM)).astype(np.float32) * 3
    norm = vn.normalize_obs(raw).astype(np.float32)
    want = model.predict(pad(model, norm), deterministic=True)[0]
    got = np.clip(ctrl.forward(ctrl.normalize(raw)), -1, 1)
    assert np.max(np.abs(got - want)) < 1e-5
    # the numpy policy runs on the id's env, which has no parameter in its observation
    env = gym.make(ENV)
    obs, info = env.reset(seed=5_000_000)
    ctrl.reset(5_000_000)
    for _ in range(20):
        obs, *_, info = env.step(ctrl.act(obs, info))
    assert obs.shape == (OBS_DIM,)


def test_pad_leaves_an_ordinary_policy_alone(privileged_run):
    x = np.ones((3, OBS_DIM), dtype=np.float32)
    padded = pad(privileged_run.model, x)
    assert padded.shape == (3, OBS_DIM + 2) and np.all(padded[:, -2:] == 0)

    class Plain:
        policy = object()

    assert pad(Plain(), x) is x


@pytest.mark.parametrize(
    "spec, match",
    [
        ({"alpha": (6, 10)}, "unknown WedgeClutchParams field 'alpha'"),
        ({"alpha_deg": (10, 6)}, r"privileged_critic\['alpha_deg'\] must be finite with lo < hi"),
        ({"alpha_deg": 6.0}, r"privileged_critic\['alpha_deg'\] must be a pair"),
        ({"alpha_deg": (6, float("inf"))}, "must be finite"),
        ({}, "must map 1 to 8 parameter fields"),
        ([6, 10], "must map 1 to 8 parameter fields"),
    ],
)
def test_a_bad_privileged_critic_setting_is_named(spec, match):
    with pytest.raises(ValueError, match=match):
        check_fields(spec)


def test_the_privileged_critic_is_ppo_only():
    with pytest.raises(ValueError, match="privileged_critic needs --algo ppo"):
        policy_and_kwargs(get_algo("sac"), {"privileged_critic": FIELDS}, {})
    assert policy_and_kwargs(get_algo("ppo"), {}, {"gamma": 0.9}) == ("MlpPolicy", {"gamma": 0.9})


def _config(*extra: str):
    argv = ["--env", ENV, "--out", "unused", "--seed", "1", *extra]
    args = build_parser(raise_errors=True).parse_args(argv)
    return load_config(args), args


def test_the_wide_family_trains_wider_and_evaluates_on_the_id_family():
    cfg, args = _config("--variant", "wide-family", "--hyperparams", "n_envs=16")
    wide = {"alpha_deg": [5.0, 11.5], "mu_c": [0.07, 0.15]}
    assert cfg.env_kwargs["randomize"] == wide
    assert "randomize" not in cfg.eval_kwargs  # the id's own family: 6-10 deg, 0.10-0.14
    train_env, eval_env = make_envs(cfg, args)
    try:
        train_env.reset()
        eval_env.reset()
        trained = np.array([p.alpha_deg for p in episode_params(train_env)])
        evaluated = np.array([p.alpha_deg for p in episode_params(eval_env)])
        mu = np.array([p.mu_c for p in episode_params(train_env)])
    finally:
        train_env.close()
        eval_env.close()
    assert np.all((trained >= 5.0) & (trained <= 11.5)) and np.all((mu >= 0.07) & (mu <= 0.15))
    assert np.any((trained < 6.0) | (trained > 10.0))  # 16 envs: some outside the id's range
    assert np.all((evaluated >= 6.0) & (evaluated <= 10.0))


@pytest.mark.parametrize(
    "value, match",
    [
        ("{alpha_deg: [0.01, 5]}", "train_randomize of WedgeClutchRandom-v1: .*alpha_deg"),
        ("{alpha: [5, 11]}", "train_randomize of WedgeClutchRandom-v1: .*unknown"),
        ("{mu_c: [0.1, 0.17]}", "train_randomize of WedgeClutchRandom-v1: .*mu_s"),
        ("[5, 11]", "train_randomize of WedgeClutchRandom-v1 must be a mapping"),
    ],
)
def test_a_bad_train_randomize_is_named(value, match):
    with pytest.raises(ValueError, match=match):
        _config("--hyperparams", f"train_randomize={value}")


# ------------------------------------------------------------------ results of the levers
def test_a_variant_run_is_collected_under_its_own_name_and_scored_at_the_family_points(
    privileged_run, tmp_path
):
    from experiments.rl import rl_results

    s = rl_results.collect(privileged_run.out, results=tmp_path, n_select=2)
    assert s["variant"] == "privileged-critic"
    path = tmp_path / ENV / "ppo-privileged-critic-s2-0k.json"
    assert path.is_file()  # not ppo-s2-0k.json: the plain entry's runs keep their names
    assert rl_results.settings_of(s) == ["variant privileged-critic"]
    s = rl_results.score_points(privileged_run.out, results=tmp_path, n=2)
    assert list(s["select_points"]) == ["alpha_deg 5.5", "alpha_deg 11"]
    for h in s["select_points"].values():
        assert h["seeds"] == [5_000_000, 5_000_001] and h["block"].startswith("select block")
        assert h["terminations"] + h["rmse_pct_mean"] > 0 and isinstance(h["target_met"], bool)
    assert json.loads(path.read_text())["select_points"] == s["select_points"]
    table = rl_results.levers_table(tmp_path)
    sel, pts = s["select"], s["select_points"]
    row = next(r for r in table.splitlines() if r.startswith("| privileged-critic |"))
    assert f"| {sel['rmse_pct_mean']:.2f} / {sel['rmse_pct_max']:.2f}" in row
    assert f"| {pts['alpha_deg 11']['rmse_pct_mean']:.2f} / " in row
    with pytest.raises(FileNotFoundError, match="not collected yet"):
        rl_results.score_points(privileged_run.out, results=tmp_path / "other", n=2)


@pytest.mark.parametrize("alpha", [5.5, 11.0])
def test_a_family_point_fixes_the_angle_and_keeps_the_friction_draw(alpha):
    from experiments.rl import rl_results

    kw = rl_results.point_kwargs(ENV, {"contact_start_prob": 0.0}, {"alpha_deg": alpha})
    assert kw["randomize"] == {"mu_c": [0.10, 0.14]} and kw["alpha_deg"] == alpha
    env = gym.make(ENV, **kw)
    mus = set()
    for seed in range(5):
        env.reset(seed=seed)
        assert env.unwrapped.params.alpha_deg == alpha
        mus.add(env.unwrapped.params.mu_c)
    assert len(mus) == 5 and all(0.10 <= m <= 0.14 for m in mus)


def test_settings_of_a_wide_family_run_name_its_training_ranges():
    from experiments.rl import rl_results

    run = {
        "variant": "wide-family",
        "train_env_kwargs": {"contact_start_prob": 0.3, "randomize": {"alpha_deg": [5.0, 11.5]}},
    }
    assert rl_results.settings_of(run) == ["variant wide-family", "randomize alpha_deg 5-11.5"]
    assert rl_results.variant_of({"variant": "plain"}) is None
