"""experiments.speed.bench_rl: the PPO rows before (the yml entry) and after (the fast recipe)."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from experiments.speed import bench_rl  # noqa: E402


@pytest.mark.parametrize(
    ("row", "n_envs", "n_steps", "batch", "epochs"),
    [
        ("ppo", 32, 64, 512, 10),
        ("ppo-fast", 128, 64, 256, 2),
        ("ppo-fast-large-batch", 128, 64, 2048, 5),
        ("ppo-batched", 512, 16, 2048, 10),
    ],
)
def test_ppo_rows_resolve_to_valid_trainings(row, n_envs, n_steps, batch, epochs, tmp_path):
    """Each PPO row is the yml entry (plus its overrides) as ``wedge-env train`` resolves it;
    a rollout splits into whole minibatches; nothing else of the entry changes."""
    from agents.train import build_parser, check_args, load_config, make_argv

    algo, overrides = bench_rl.ROWS[row]
    argv = make_argv(env="WedgeClutch-v1", algo=algo, out=str(tmp_path / "r"), timesteps=1)
    yml = load_config(build_parser(raise_errors=True).parse_args(argv)).hp
    if overrides:
        argv += make_argv(hyperparams=overrides)
    args = build_parser(raise_errors=True).parse_args(argv)
    check_args(args)
    hp = load_config(args).hp
    assert (hp["n_envs"], hp["n_steps"], hp["batch_size"], hp["n_epochs"]) == (
        n_envs,
        n_steps,
        batch,
        epochs,
    )
    assert hp["n_envs"] * hp["n_steps"] % hp["batch_size"] == 0
    assert {k: v for k, v in hp.items() if k not in overrides} == {
        k: v for k, v in yml.items() if k not in overrides
    }


def test_bench_rows_cover_every_algorithm_and_the_fast_ppo_by_default():
    assert bench_rl.DEFAULT_ROWS == ("ppo", "ppo-fast", "sac", "tqc", "recurrentppo")
    assert [bench_rl.ROWS[r][0] for r in bench_rl.DEFAULT_ROWS] == [
        "ppo",
        "ppo",
        "sac",
        "tqc",
        "recurrentppo",
    ]
    assert bench_rl.ROWS["ppo"][1] == {} and "settings" in bench_rl.FIELDS


def test_throughput_is_timed_over_whole_rollouts():
    """The budget stops ``learn`` at a rollout start: every rollout and its update are timed."""
    row = bench_rl.measure("WedgeClutch-v1", "ppo", 0.3)
    assert row["env_steps"] > 0 and row["env_steps"] % (32 * 64) == 0
    assert row["env_steps_per_cpu_s"] > 0 and row["cpu_s"] >= 0.3


def test_learning_rows_score_snapshots_on_the_validation_block():
    rows = bench_rl.learning("WedgeClutch-v1", "ppo", 0.6, 0.3, seed=0, episodes=2)
    assert len(rows) >= 2
    assert [r["timesteps"] for r in rows] == sorted({r["timesteps"] for r in rows})
    assert all(r["val_seeds"] == "select block 5000000-5000001" for r in rows)
    assert all(0 < r["val_rmse_pct_mean"] <= r["val_rmse_pct_max"] for r in rows)


def test_speed_rows_compare_the_fast_recipe_with_the_yml_entry():
    common = {"env_id": "WedgeClutch-v1", "load_avg": 3.0}
    rows = [
        {**common, "algo": "ppo", "settings": "yml", "env_steps_per_s": 2000,
         "env_steps_per_cpu_s": 5000},
        {**common, "algo": "ppo-fast", "settings": "n_envs=128", "env_steps_per_s": 7000,
         "env_steps_per_cpu_s": 17000},
    ]  # fmt: skip

    def snap(recipe, cpu, steps, mean, seed=0):
        return {"recipe": recipe, "env_id": "WedgeClutch-v1", "seed": seed, "cpu_s": cpu,
                "timesteps": steps, "val_rmse_pct_mean": mean, "val_rmse_pct_max": 2 * mean,
                "val_seeds": "select block 5000000-5000049"}  # fmt: skip

    learned = [
        snap("ppo", 40.0, 200_000, 5.0),
        snap("ppo", 80.0, 400_000, 1.9),
        snap("ppo-fast", 80.0, 1_200_000, 1.5),
        snap("ppo-fast", 40.0, 600_000, 2.0),  # out of order: sorted by CPU time
        snap("ppo-fast", 80.0, 1_200_000, 9.0, seed=1),  # a second seed: not in the row
    ]
    fast, learning = bench_rl.speed_rows(rows, learned, ["--seconds", "30"])
    assert fast["key"] == "bench_rl:ppo-fast" and fast["ratio"] == "3.5x wall, 3.4x CPU"
    assert learning["key"] == "bench_rl:ppo-fast-learning"
    assert learning["ours"] == (
        "fast recipe 1.5 / 3 % after 80 CPU s (1,200,000 decisions); <= 2 % after 40 CPU s"
    )
    assert learning["reference"].startswith("yml entry 1.9 / 3.8 % after 80 CPU s")
    assert learning["ratio"] == "0.79x the final RMSE, 2.00x as fast to 2 %"
    learned[1]["val_rmse_pct_mean"] = 2.5
    assert bench_rl.speed_rows([], learned, [])[0]["reference"].endswith("<= 2 % not reached")
    assert bench_rl.speed_rows(rows[:1], [], []) == []


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seconds", "0"], "--seconds must be > 0"),
        (["--learning", "-1"], "--learning must be > 0"),
        (["--episodes", "0"], "--episodes must be in"),
        (["--learning", "5", "--algos", "sac"], "PPO recipes"),
    ],
)
def test_bad_arguments_exit_2_naming_them(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        bench_rl.main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_the_fast_variant_is_the_plain_entry_with_the_bench_settings():
    """``wedge-env train --variant fast`` trains what the bench's ``ppo-fast`` row measures."""
    from agents.hyperparams import load_hyperparams

    plain, fast = load_hyperparams("WedgeClutch-v1"), load_hyperparams("WedgeClutch-v1-fast")
    assert fast == {**plain, **bench_rl.FAST}
    assert plain["n_envs"] == 32 and plain["n_epochs"] == 10  # the shipped entry unchanged


def test_profile_splits_the_cpu_time_of_learn_into_its_phases():
    rows = bench_rl.profile_split("WedgeClutch-v1", "ppo", 0.3)
    assert [r["phase"] for r in rows] == list(bench_rl.PHASES)
    assert all(r["cpu_s"] >= 0 for r in rows)
    assert abs(sum(r["share_pct"] for r in rows) - 100) < 0.5
    by = {r["phase"]: r for r in rows}
    assert by["gradient updates (PPO.train)"]["cpu_s"] > 0  # a whole rollout and its update
    assert by["env step (wedge_env vector env)"]["cpu_s"] > 0
