"""A short from-scratch PPO run on WedgeClutch-v1 improves the held-out RMSE (slow)."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")


@pytest.mark.slow
def test_short_ppo_from_scratch_improves_heldout_rmse(tmp_path):
    """Budget: 64k decisions (640k plant steps of 1 ms; ppo.yml's WedgeClutch-v1 entry, seed 0,
    evaluations every 32k), about 1-2 min on 2 cores. Untrained, the policy stays at home (held-out
    mean about 72 %). Asserted: the last evaluation's held-out mean is at least 30 points below
    the first one's, with no termination."""
    from agents.train import train

    run = train(
        env="WedgeClutch-v1",
        algo="ppo",
        out=str(tmp_path / "run"),
        timesteps=64_000,
        eval_freq=32_000,
        no_progress=True,
    )
    hist = run.record["tracking_history"]
    assert len(hist) >= 2 and run.record["timesteps"] >= 64_000
    first, last = hist[0], hist[-1]
    assert first["heldout_rmse_pct_mean"] > 60.0
    assert last["heldout_rmse_pct_mean"] < first["heldout_rmse_pct_mean"] - 30.0
    assert last["heldout_terminations"] == 0
