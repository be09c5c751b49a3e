"""A short from-scratch PPO run on the learnable design improves the held-out RMSE (slow)."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("stable_baselines3")


@pytest.mark.slow
def test_short_ppo_from_scratch_improves_heldout_rmse(tmp_path):
    """Budget: 64k decisions (640k env-steps of 1 ms, 32 envs, the shipped WedgeClutch-v0
    design, seed 0). Measured when written: held-out mean 71.7 % untrained, 65.6 % after 32k
    and 17.2 % (max 27.3 %) after 64k decisions, 40 s on 2 free cores. Asserted: the
    best-by-validation policy is at least 30 points better on the 20 held-out seeds than the
    untrained one, and never terminates."""
    from agents.learnable_train import main

    out = tmp_path / "run"
    args = [
        "--env", "WedgeClutch-v0", "--out", str(out), "--seed", "0",
        "--timesteps", "64000", "--minutes", "60", "--eval-every", "32000",
        "--p-contact", "0.3", "--repeat", "10", "--w-fill", "2.0",
        "--fill-force", "100", "--w-pre", "0.2",
        "--ppo", "gamma=0.98", "n_steps=64", "batch_size=512", "learning_rate=6e-4",
    ]  # fmt: skip
    assert main(args) == 0
    rows = (out / "log.csv").read_text().splitlines()
    first = dict(zip(rows[0].split(","), rows[1].split(","), strict=True))
    untrained = float(first["test_mean"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["total_decisions"] >= 64000
    assert untrained > 60.0
    assert summary["test"]["rmse_mean"] < untrained - 30.0
    assert summary["test"]["terminations"] == 0
