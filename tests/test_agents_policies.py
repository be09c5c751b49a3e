"""The shipped PPO policies on 20 held-out episodes each (seeds never used in training)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import wedge_env  # noqa: F401
from agents import PolicyController, load_policy, shipped_policies
from agents.envs import MAX_TRAIN_SEED, SEED_BLOCKS
from agents.evaluate import evaluate_controller
from wedge_env.rollout import Controller

#: the issue's target (rmse_pct below 5 on every held-out episode)
TARGET = 5.0
REQUIRED = ("WedgeClutch-v0", "WedgeClutchUnstable-v0", "WedgeClutchRandom-v0")
N_EPISODES = 20
SEEDS = [SEED_BLOCKS["test"] + i for i in range(N_EPISODES)]


@functools.cache
def _evaluate(env_id: str):
    ctrl = load_policy(env_id)
    return ctrl, *evaluate_controller(ctrl, env_id, SEEDS, ctrl.spec.env_kwargs)


def test_required_policies_are_shipped():
    assert set(REQUIRED) <= set(shipped_policies())


@pytest.mark.parametrize("env_id", REQUIRED)
def test_shipped_policy(env_id):
    ctrl, summary, metrics = _evaluate(env_id)
    assert isinstance(ctrl, PolicyController) and isinstance(ctrl, Controller)
    meta = ctrl.spec.meta
    assert meta["env_id"] == env_id
    lo, hi = meta["train_seeds"]
    assert hi < MAX_TRAIN_SEED and max(SEEDS) > hi >= lo  # test seeds never used in training
    # deterministic: the numbers stored with the policy are reproduced
    stored = meta["evaluation"]["rmse_pct_per_episode"]
    np.testing.assert_allclose([m.rmse_pct for m in metrics], stored, atol=2e-3)
    assert summary["self_lock"] == meta["evaluation"]["self_lock"]
    assert summary["overload"] == meta["evaluation"]["overload"]
    # zero terminations on all three (the Random policy does not track, but never crashes)
    assert summary["self_lock"] == 0 and summary["overload"] == 0


def test_shipped_policy_reaches_target_at_10_deg():
    summary = _evaluate("WedgeClutch-v0")[1]
    assert summary["rmse_pct_max"] < TARGET, summary


def test_shipped_policy_reaches_target_at_6_5_deg():
    summary = _evaluate("WedgeClutchUnstable-v0")[1]
    assert summary["rmse_pct_max"] < TARGET, summary
    assert summary["rmse_pct_mean"] < 0.5 * TARGET, summary


def test_shipped_random_policy_tracks():
    """Not an issue target (the issue asks to report it): a regression bound on the shipped
    Random policy, which tracks with the angle and friction unknown (mean well below 10 %)."""
    summary = _evaluate("WedgeClutchRandom-v0")[1]
    assert summary["rmse_pct_mean"] < 10.0 and summary["rmse_pct_max"] < 25.0, summary


def test_shipped_policies_say_what_they_are():
    for env_id in REQUIRED:
        meta = load_policy(env_id).spec.meta
        assert meta["action_mode"] == "residual_prior" and "RESIDUAL" in meta["action"]
        if meta["prior"].get("k_p"):
            assert "PD controller plus feedforward" in meta["action"]
