"""experiments.speed.bench_rl: the PPO rows before (the yml entry) and after (batched settings)."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from experiments.speed import bench_rl  # noqa: E402


@pytest.mark.parametrize(("row", "n_envs", "batch"), [("ppo", 32, 512), ("ppo-batched", 512, 2048)])
def test_ppo_rows_resolve_to_valid_trainings(row, n_envs, batch, tmp_path):
    """Each PPO row is the yml entry (plus its overrides) as ``wedge-env train`` resolves it;
    a rollout splits into whole minibatches."""
    from agents.train import build_parser, check_args, load_config, make_argv

    algo, overrides = bench_rl.ROWS[row]
    argv = make_argv(env="WedgeClutch-v1", algo=algo, out=str(tmp_path / "r"), timesteps=1)
    if overrides:
        argv += make_argv(hyperparams=overrides)
    args = build_parser(raise_errors=True).parse_args(argv)
    check_args(args)
    cfg = load_config(args)
    assert (cfg.n_envs, cfg.hp["batch_size"]) == (n_envs, batch)
    assert cfg.n_envs * cfg.hp["n_steps"] % cfg.hp["batch_size"] == 0
    assert cfg.hp["n_epochs"] == 10 and cfg.hp["learning_rate"] == 6e-4  # the same otherwise
    assert bench_rl._rollout(overrides) == (cfg.n_envs * cfg.hp["n_steps"] if overrides else 0)


def test_bench_rows_cover_every_algorithm_once_plus_the_batched_ppo():
    assert [a for a, _ in bench_rl.ROWS.values()] == ["ppo", "ppo", "sac", "tqc", "recurrentppo"]
    assert bench_rl.ROWS["ppo"][1] == {} and "settings" in bench_rl.FIELDS
