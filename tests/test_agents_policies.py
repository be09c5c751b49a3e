"""The shipped 1 ms PPO policies (the residual ones on a physics prior, ``residual/<id>``, and the
from-scratch 1 ms ones, ``ppo-1ms/<id>``) on held-out episodes (seeds never used in training)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import wedge_env  # noqa: F401
from agents import PolicyController, load_policy, shipped_policies
from agents.evaluate import evaluate_controller
from agents.seeds import SEEDS as PROTOCOL
from wedge_env.rollout import Controller

#: the issue's target (rmse_pct below 5 on every held-out episode)
TARGET = 5.0
REQUIRED = ("WedgeClutch-v0", "WedgeClutchUnstable-v0", "WedgeClutchRandom-v0")
N_EPISODES = 20
SEEDS = PROTOCOL.curve(N_EPISODES)  # the old held-out block the policies were scored on
MAX_TRAIN_SEED = PROTOCOL.blocks["train"].stop


@functools.cache
def _evaluate(env_id: str):
    ctrl = load_policy(f"residual/{env_id}")
    return ctrl, *evaluate_controller(ctrl, env_id, SEEDS, ctrl.spec.env_kwargs)


def test_required_policies_are_shipped():
    assert set(REQUIRED) <= set(shipped_policies("residual"))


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
        meta = load_policy(f"residual/{env_id}").spec.meta
        assert meta["action_mode"] == "residual_prior" and "RESIDUAL" in meta["action"]
        if meta["prior"].get("k_p"):
            assert "PD controller plus feedforward" in meta["action"]


# ------------------------------------------------ PPO from scratch at 1 ms (the v0 design)
PLAIN_ENVS = ("WedgeClutch-v0", "WedgeClutchUnstable-v0")
#: held-out seeds for the plain policies (the first of the stored 20-episode block)
PLAIN_SEEDS = SEEDS[:5]
#: regression bounds (mean, max) on the shipped plain policies' rmse_pct over PLAIN_SEEDS: what
#: they reached (policy.json "evaluation") plus a margin; NOT the 5 % target, which plain PPO
#: does not meet. Reached on these 5 seeds (all 20 in brackets), mean / max:
#: WedgeClutch-v0 14.4 / 17.5 (16.0 / 32.2), WedgeClutchUnstable-v0 17.2 / 19.7 (18.0 / 30.8)
PLAIN_RMSE_BOUNDS = {"WedgeClutch-v0": (20.0, 25.0), "WedgeClutchUnstable-v0": (23.0, 26.0)}


@pytest.mark.parametrize("env_id", PLAIN_ENVS)
def test_plain_policy_loads_by_name_and_variant(env_id):
    assert env_id in shipped_policies("ppo-1ms")
    a = load_policy(f"ppo-1ms/{env_id}")
    b = load_policy(env_id, variant="ppo-1ms")
    assert a.spec.source == b.spec.source != load_policy(f"residual/{env_id}").spec.source
    meta = a.spec.meta
    assert meta["env_id"] == env_id
    assert meta["action_mode"] == "direct" and meta["prior"] is None and a.spec.prior is None
    assert meta["label"] == "plain PPO, no prior" and meta["notes"].startswith(meta["label"])


def test_plain_policy_loader_errors():
    with pytest.raises(ValueError, match="variant"):
        load_policy("WedgeClutch-v0", variant="no-such-variant")
    with pytest.raises(FileNotFoundError, match="no policy"):
        load_policy("plain/NoSuchEnv-v0")
    with pytest.raises(FileNotFoundError, match="no policy"):
        load_policy("no-such-variant/WedgeClutch-v0")


@pytest.mark.parametrize("env_id", PLAIN_ENVS)
def test_plain_policy_on_held_out_seeds(env_id):
    ctrl = load_policy(env_id, variant="ppo-1ms")
    lo, hi = ctrl.spec.meta["train_seeds"]
    assert hi < MAX_TRAIN_SEED and min(PLAIN_SEEDS) > hi >= lo
    summary, metrics = evaluate_controller(ctrl, env_id, PLAIN_SEEDS, ctrl.spec.env_kwargs)
    stored = ctrl.spec.meta["evaluation"]["rmse_pct_per_episode"][: len(PLAIN_SEEDS)]
    np.testing.assert_allclose([m.rmse_pct for m in metrics], stored, atol=2e-3)
    assert summary["self_lock"] == 0 and summary["overload"] == 0
    mean_bound, max_bound = PLAIN_RMSE_BOUNDS[env_id]
    assert summary["rmse_pct_mean"] < mean_bound, summary
    assert summary["rmse_pct_max"] < max_bound, summary
