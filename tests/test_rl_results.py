"""experiments.rl.rl_results: a run's held-out summary, the shipping rule, the curves and the README
block that reads them."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("stable_baselines3")

from experiments import readme_tables
from experiments.rl import rl_results  # noqa: E402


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


def test_collect_writes_the_validation_summary_and_curve(tiny_v1_run, tmp_path):
    s = rl_results.collect(tiny_v1_run.out, ship=True, results=tmp_path, n_select=6)
    assert s["env_id"] == "WedgeClutch-v1" and s["algo"] == "ppo"
    assert s["command"].startswith("wedge-env train --env WedgeClutch-v1")
    assert s["plant_steps"] == 10 * s["env_steps"] >= 10_240
    h = s["select"]  # the shared validation block: never the test block
    assert h["seeds"] == [5_000_000, 5_000_005] and len(h["rmse_pct_per_episode"]) == 6
    assert h["block"] == "select block 5000000-5000005"
    assert "heldout" not in s and "test" not in s
    assert s["validation"]["block"] == "tracking block 2000000-2000001"
    assert h["rmse_pct_mean"] > 20.0  # untrained: it stays at home (about 70 %)
    assert s["target"] == {"rmse_pct_mean": 1.5, "rmse_pct_max": 4.0, "terminations": 0}
    assert s["target_block"] == "select"
    assert s["target_met"] is False and s["shipped"] is None  # a miss is never shipped
    assert s["ship_decision"] == "misses its target on the select block"
    assert s["first_heldout_mean_le_5pct"] is None
    on_disk = json.loads((tmp_path / "WedgeClutch-v1" / "ppo-s0-1k.json").read_text())
    assert on_disk == s
    curve = rl_results.read_curve(tmp_path / "WedgeClutch-v1" / "ppo-s0-1k.csv")
    assert len(curve["plant_steps"]) >= 2 and curve["plant_steps"][0] > 0
    assert rl_results.plot(tmp_path) == []  # curves are drawn per cell (test_rl_cells)
    block = readme_tables.rl_block(tmp_path)
    # the yml entry's training weight is named after the algorithm; the block is named
    assert "| WedgeClutch-v1 | ppo (w_pre 1) | 0 |" in block
    assert "(select block 5000000-5000005) |" in block
    assert "| no |" in block and "not reached" in block


def test_report_scores_the_test_block_and_only_it_opens_it(tiny_v1_run, tmp_path):
    from agents.seeds import SEEDS

    before = len(SEEDS.test_reads)
    rl_results.collect(tiny_v1_run.out, results=tmp_path, n_select=3)
    assert len(SEEDS.test_reads) == before  # collecting never reads the test block
    s = rl_results.report(tiny_v1_run.out, results=tmp_path, n_test=4)
    assert SEEDS.test_reads[before:] == [("rl_results report", 4)]
    t = s["test"]
    assert t["seeds"] == [6_000_000, 6_000_003] and t["block"] == "test block 6000000-6000003"
    assert len(t["rmse_pct_per_episode"]) == 4 and t["target_met"] is False
    on_disk = json.loads((tmp_path / "WedgeClutch-v1" / "ppo-s0-1k.json").read_text())
    assert on_disk["test"] == t and on_disk["select"] == s["select"]
    # collected again: the select numbers are recomputed, the report stays
    again = rl_results.collect(tiny_v1_run.out, results=tmp_path, n_select=3)
    assert again["test"] == t
    assert "(test block 6000000-6000003) |" in readme_tables.rl_block(tmp_path)


def test_report_needs_a_collected_run(tiny_v1_run, tmp_path):
    with pytest.raises(FileNotFoundError, match="collect first"):
        rl_results.report(tiny_v1_run.out, results=tmp_path, n_test=2)


def test_a_repeated_run_gets_its_own_result_file(tiny_v1_run, tmp_path):
    """Collecting the same run twice rewrites its file; another run of the same command (same
    algo, seed and steps, another wall time) is written beside it, never over it."""
    first = rl_results.collect(tiny_v1_run.out, results=tmp_path, n_select=2)
    rl_results.collect(tiny_v1_run.out, results=tmp_path, n_select=2)
    env_dir = tmp_path / "WedgeClutch-v1"
    assert sorted(p.name for p in env_dir.glob("*.json")) == ["ppo-s0-1k.json"]
    other = json.loads((env_dir / "ppo-s0-1k.json").read_text())
    other["wall_s"] = first["wall_s"] + 1.0  # as if the same command had run again
    (env_dir / "ppo-s0-1k.json").write_text(json.dumps(other))
    rl_results.collect(tiny_v1_run.out, results=tmp_path, n_select=2)
    assert sorted(p.name for p in env_dir.glob("*.json")) == [
        "ppo-s0-1k-run2.json",
        "ppo-s0-1k.json",
    ]
    assert json.loads((env_dir / "ppo-s0-1k.json").read_text())["wall_s"] == other["wall_s"]
    assert (env_dir / "ppo-s0-1k-run2.csv").exists()


def test_shipping_a_run_unclaims_the_run_it_replaces(tiny_v1_run, tmp_path, monkeypatch):
    """Two runs that met the target, shipped one after the other: the second replaces the first
    only if it scores better on the same select seeds than the policy shipped there; then the
    policy folder holds the second, and only its result file says it is shipped."""
    import agents.policy

    real = rl_results.summarize_run
    gain = {"select": 0.0}

    def met(run_dir, policy_dir, n_select):
        s = real(run_dir, policy_dir, n_select)
        s["target_met"] = True  # (the tiny run misses; the shipping rule is under test)
        s["select"]["rmse_pct_mean"] -= gain["select"]
        return s

    monkeypatch.setattr(rl_results, "summarize_run", met)
    monkeypatch.setattr(agents.policy, "POLICY_ROOT", tmp_path / "policies")
    first = rl_results.collect(tiny_v1_run.out, ship=True, results=tmp_path, n_select=2)
    assert first["shipped"] == "plain/WedgeClutch-v1"
    assert first["ship_decision"].endswith("nothing shipped there")
    assert (tmp_path / "policies" / "plain" / "WedgeClutch-v1" / "policy.json").exists()
    env_dir = tmp_path / "WedgeClutch-v1"
    old = json.loads((env_dir / "ppo-s0-1k.json").read_text())
    old["wall_s"] += 1.0  # the first file now stands for an earlier run of the same command
    (env_dir / "ppo-s0-1k.json").write_text(json.dumps(old))
    same = rl_results.collect(tiny_v1_run.out, ship=True, results=tmp_path, n_select=2)
    assert same["shipped"] is None and ">= shipped" in same["ship_decision"]  # no better
    gain["select"] = 1.0
    second = rl_results.collect(tiny_v1_run.out, ship=True, results=tmp_path, n_select=2)
    assert second["shipped"] == "plain/WedgeClutch-v1" and "< shipped" in second["ship_decision"]
    assert json.loads((env_dir / "ppo-s0-1k.json").read_text())["shipped"] is None
    assert (
        json.loads((env_dir / "ppo-s0-1k-run2.json").read_text())["shipped"]
        == "plain/WedgeClutch-v1"
    )


def _scores(mean, worst=1.0, terminations=0, seeds=(5_000_000, 5_000_099)):
    return {
        "rmse_pct_mean": mean,
        "rmse_pct_max": worst,
        "terminations": terminations,
        "seeds": list(seeds),
    }


#: (candidate select, target met, incumbent select, ships?)
SHIP_CASES = [
    (_scores(1.0), True, None, True),
    (_scores(1.0), False, None, False),
    (_scores(1.0), True, _scores(1.2), True),
    (_scores(1.2), True, _scores(1.0), False),
    (_scores(1.0), True, _scores(1.0), False),  # a tie keeps the shipped policy
    (_scores(1.0), True, _scores(0.5, terminations=1), True),
]


@pytest.mark.parametrize(("cand", "met", "inc", "ships"), SHIP_CASES)
def test_ship_decision_reads_validation_only(cand, met, inc, ships):
    """The decision is the same whatever the test, curve or old held-out numbers say."""
    summary = {"select": cand, "target_met": met}
    assert rl_results.ship_decision(summary, inc)[0] is ships
    for poison in ({"rmse_pct_mean": 0.0}, {"rmse_pct_mean": 99.0}):
        noisy = {**summary, "test": poison, "heldout": poison, "curve": poison}
        assert rl_results.ship_decision(noisy, inc) == rl_results.ship_decision(summary, inc)


def test_ship_decision_refuses_other_select_seeds():
    with pytest.raises(ValueError, match="other select seeds"):
        rl_results.ship_decision(
            {"select": _scores(1.0), "target_met": True}, _scores(2.0, seeds=(5_000_000, 5_000_009))
        )


def test_settings_of_a_run_name_what_differs():
    base = {"train_env_kwargs": {"contact_start_prob": 0.3}, "frame_stack": 1}
    assert rl_results.settings_of(base) == []
    run = {"train_env_kwargs": {"contact_start_prob": 0.3, "w_pre": 1.0}, "frame_stack": 4}
    assert rl_results.settings_of(run) == ["w_pre 1", "frame_stack 4"]
    assert rl_results.settings_of({}) == []  # an older result file


def test_targets_and_first_reached():
    assert rl_results.target_of("WedgeClutchRandom-v1") == (3.0, 8.0)
    assert rl_results.target_of("WedgeClutchUnstable-v1") == (1.5, 4.0)
    hist = [
        {"plant_steps": 10, "wall_s": 1.0, "heldout_rmse_pct_mean": 9.0},
        {"plant_steps": 20, "wall_s": 2.0, "heldout_rmse_pct_mean": 4.0},
        {"plant_steps": 30, "wall_s": 3.0, "heldout_rmse_pct_mean": 3.0},
    ]
    assert rl_results.first_reached(hist) == {"plant_steps": 20, "wall_s": 2.0}
    assert rl_results.first_reached(hist, 1.0) is None


def test_training_callbacks_and_shipping_never_reach_the_test_block(
    tmp_path, monkeypatch, reset_seeds
):
    """Every seed any env is reset with during a training (training envs, EvalCallback, the
    tracking and curve callbacks) and ``collect --ship`` lies in a train, validation or curve
    block; only ``report`` reaches the test block (the spy sees it, so it could fail)."""
    import agents.policy
    from agents.seeds import SEEDS
    from agents.train import train

    seen = reset_seeds
    monkeypatch.setattr(agents.policy, "POLICY_ROOT", tmp_path / "policies")
    before = len(SEEDS.test_reads)
    run = train(
        env="WedgeClutch-v1",
        out=str(tmp_path / "run"),
        seed=999,  # the largest run seed
        timesteps=512,
        eval_freq=256,
        eval_episodes=2,
        track_episodes=2,
        curve_episodes=2,
        no_progress=True,
        hyperparams={"n_envs": 4, "n_steps": 64, "batch_size": 64},
    )
    rl_results.collect(run.out, ship=True, results=tmp_path, n_select=2)
    assert {SEEDS.block_of(s).name for s in seen} == {
        "train",
        "eval_cb",
        "tracking",
        "curve",
        "select",
    }
    assert len(SEEDS.test_reads) == before
    rl_results.report(run.out, results=tmp_path, n_test=2)
    assert {s for s in seen if s in SEEDS.blocks["test"]} == {6_000_000, 6_000_001}


def test_the_callback_refuses_test_block_seeds(tmp_path):
    from agents.callbacks import TrackingEvalCallback

    kw = {"env_id": "WedgeClutch-v1", "frame_stack": 1, "log_path": tmp_path / "l.csv"}
    kw["best_dir"] = tmp_path / "b"
    with pytest.raises(ValueError, match="seeds: seed 6000000 is in the test block"):
        TrackingEvalCallback(seeds=[6_000_000], **kw)
    with pytest.raises(ValueError, match="curve_seeds: seed 6000001 is in the test block"):
        TrackingEvalCallback(seeds=[2_000_000], curve_seeds=[6_000_001], **kw)
    with pytest.raises(ValueError, match="curve_seeds: seed 5000000 is in the select block"):
        TrackingEvalCallback(seeds=[2_000_000], curve_seeds=[5_000_000], **kw)


def test_report_shipped_scores_every_shipped_v1_policy_on_the_test_block():
    from agents.policy import shipped_policies
    from agents.seeds import SEEDS

    before = len(SEEDS.test_reads)
    rows = rl_results.report_shipped(n_test=2)
    want = [f"{v}/{e}" for v in rl_results.FROM_SCRATCH for e in shipped_policies(v) if "-v1" in e]
    assert [r["policy"] for r in rows] == want and len(want) >= 4
    assert {r["block"] for r in rows} == {"test block 6000000-6000001"}
    assert all(len(r["rmse_pct_per_episode"]) == 2 for r in rows)
    assert SEEDS.test_reads[before:] == [("rl_results report --shipped", 2)]
    assert rl_results.main(["report"]) == 2  # neither runs nor --shipped
