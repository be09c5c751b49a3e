"""experiments.rl_results: a run's held-out summary, the shipping rule, the curves and the README
block that reads them."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("stable_baselines3")

from experiments import readme_tables, rl_results  # noqa: E402


@pytest.fixture(scope="module")
def tiny_v1_run(tmp_path_factory):
    from agents.train import train

    out = tmp_path_factory.mktemp("rl") / "run"
    return train(
        env="WedgeClutch-v1",
        algo="ppo",
        out=str(out),
        timesteps=1024,
        eval_freq=512,
        track_episodes=2,
        curve_episodes=3,
        no_progress=True,
        hyperparams={"n_envs": 4, "n_steps": 64, "batch_size": 64},
    )


def test_collect_writes_the_heldout_summary_and_curve(tiny_v1_run, tmp_path):
    s = rl_results.collect(tiny_v1_run.out, ship=True, results=tmp_path)
    assert s["env_id"] == "WedgeClutch-v1" and s["algo"] == "ppo"
    assert s["command"].startswith("wedge-env train --env WedgeClutch-v1")
    assert s["plant_steps"] == 10 * s["env_steps"] >= 10_240
    h = s["heldout"]
    assert h["seeds"] == [3_000_000, 3_000_019] and len(h["rmse_pct_per_episode"]) == 20
    assert h["rmse_pct_mean"] > 20.0  # untrained: it stays at home (about 70 %)
    assert s["target"] == {"rmse_pct_mean": 2.0, "rmse_pct_max": 5.0, "terminations": 0}
    assert s["target_met"] is False and s["shipped"] is None  # a miss is never shipped
    assert s["first_heldout_mean_le_5pct"] is None
    on_disk = json.loads((tmp_path / "WedgeClutch-v1" / "ppo-s0-1k.json").read_text())
    assert on_disk == s
    curve = rl_results.read_curve(tmp_path / "WedgeClutch-v1" / "ppo-s0-1k.csv")
    assert len(curve["plant_steps"]) >= 2 and curve["plant_steps"][0] > 0
    assert [p.name for p in rl_results.plot(tmp_path)] == ["WedgeClutch-v1.png"]
    block = readme_tables.rl_block(tmp_path)
    # the yml entry's training weight is named after the algorithm
    assert "| WedgeClutch-v1 | ppo (w_pre 1) | 0 |" in block
    assert "| no |" in block and "not reached" in block


def test_a_repeated_run_gets_its_own_result_file(tiny_v1_run, tmp_path):
    """Collecting the same run twice rewrites its file; another run of the same command (same
    algo, seed and steps, another wall time) is written beside it, never over it."""
    first = rl_results.collect(tiny_v1_run.out, results=tmp_path)
    rl_results.collect(tiny_v1_run.out, results=tmp_path)
    env_dir = tmp_path / "WedgeClutch-v1"
    assert sorted(p.name for p in env_dir.glob("*.json")) == ["ppo-s0-1k.json"]
    other = json.loads((env_dir / "ppo-s0-1k.json").read_text())
    other["wall_s"] = first["wall_s"] + 1.0  # as if the same command had run again
    (env_dir / "ppo-s0-1k.json").write_text(json.dumps(other))
    rl_results.collect(tiny_v1_run.out, results=tmp_path)
    assert sorted(p.name for p in env_dir.glob("*.json")) == [
        "ppo-s0-1k-run2.json",
        "ppo-s0-1k.json",
    ]
    assert json.loads((env_dir / "ppo-s0-1k.json").read_text())["wall_s"] == other["wall_s"]
    assert (env_dir / "ppo-s0-1k-run2.csv").exists()


def test_shipping_a_run_unclaims_the_run_it_replaces(tiny_v1_run, tmp_path, monkeypatch):
    """Two runs that met the target, shipped one after the other: the policy folder holds the
    second, and only its result file says it is shipped."""
    import agents.policy

    real = rl_results.summarize_run

    def met(run_dir, policy_dir):
        s = real(run_dir, policy_dir)
        s["target_met"] = True  # (the tiny run misses; the shipping rule is under test)
        return s

    monkeypatch.setattr(rl_results, "summarize_run", met)
    monkeypatch.setattr(agents.policy, "POLICY_ROOT", tmp_path / "policies")
    first = rl_results.collect(tiny_v1_run.out, ship=True, results=tmp_path)
    assert first["shipped"] == "plain/WedgeClutch-v1"
    assert (tmp_path / "policies" / "plain" / "WedgeClutch-v1" / "policy.json").exists()
    env_dir = tmp_path / "WedgeClutch-v1"
    old = json.loads((env_dir / "ppo-s0-1k.json").read_text())
    old["wall_s"] += 1.0  # the first file now stands for an earlier run of the same command
    (env_dir / "ppo-s0-1k.json").write_text(json.dumps(old))
    second = rl_results.collect(tiny_v1_run.out, ship=True, results=tmp_path)
    assert second["shipped"] == "plain/WedgeClutch-v1"
    assert json.loads((env_dir / "ppo-s0-1k.json").read_text())["shipped"] is None
    assert (
        json.loads((env_dir / "ppo-s0-1k-run2.json").read_text())["shipped"]
        == "plain/WedgeClutch-v1"
    )


def test_settings_of_a_run_name_what_differs():
    base = {"train_env_kwargs": {"contact_start_prob": 0.3}, "frame_stack": 1}
    assert rl_results.settings_of(base) == []
    run = {"train_env_kwargs": {"contact_start_prob": 0.3, "w_pre": 1.0}, "frame_stack": 4}
    assert rl_results.settings_of(run) == ["w_pre 1", "frame_stack 4"]
    assert rl_results.settings_of({}) == []  # an older result file


def test_targets_and_first_reached():
    assert rl_results.target_of("WedgeClutchRandom-v1") == (5.0, 10.0)
    assert rl_results.target_of("WedgeClutchUnstable-v1") == (2.0, 5.0)
    hist = [
        {"plant_steps": 10, "wall_s": 1.0, "heldout_rmse_pct_mean": 9.0},
        {"plant_steps": 20, "wall_s": 2.0, "heldout_rmse_pct_mean": 4.0},
        {"plant_steps": 30, "wall_s": 3.0, "heldout_rmse_pct_mean": 3.0},
    ]
    assert rl_results.first_reached(hist) == {"plant_steps": 20, "wall_s": 2.0}
    assert rl_results.first_reached(hist, 1.0) is None
