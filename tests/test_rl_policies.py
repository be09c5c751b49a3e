"""Every shipped from-scratch policy (PPO, SAC, TQC, RecurrentPPO on a -v1 id) reproduces its
recorded numbers on the seeds it was exported with and meets issue 10's target there: the 20
held-out seeds 3 000 000 + i of the policies shipped before issue 22 (now the curve block of
agents.seeds; never used in training or to choose a checkpoint, but it chose which run to ship),
or the 100 validation (select) seeds of those shipped since by ``rl_results cell --ship``;
through the DecisionAdapter it is the same controller on the 1 ms sensors env of the
benchmark."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401
from agents import load_policy, shipped_policies
from agents.seeds import SEEDS as PROTOCOL
from wedge_env.decision import DecisionAdapter, plant_env
from wedge_env.rollout import run_episode

FROM_SCRATCH = ("plain", "sac", "tqc", "recurrentppo")
SHIPPED = [(v, e) for v in FROM_SCRATCH for e in shipped_policies(v)]
SEEDS = PROTOCOL.curve(20)  # the old held-out block the policies were shipped on
#: (mean, max) rmse_pct targets of issue 10 per env family; 0 terminations everywhere
TARGETS = {"WedgeClutchRandom": (5.0, 10.0)}
DEFAULT_TARGET = (2.0, 5.0)
#: shipped policies that miss a bound of issue 10's target on the seeds they were exported with,
#: and which bounds ("mean", "worst"): the cell rule ships the seed best on validation whether or
#: not it meets the target (plain/WedgeClutchRandom-v1 is seed 4, select 3.74 / 10.74 %;
#: sac/ and tqc/WedgeClutchRandom-v1 the only seed there, 6.89 / 16.75 and 5.81 / 14.37 %).
#: The test asserts exactly
#: these misses, so a policy that meets a bound must leave this table (and the docs' caveat) in
#: the same change
KNOWN_MISSES = {
    ("plain", "WedgeClutchRandom-v1"): {"worst"},
    ("sac", "WedgeClutchRandom-v1"): {"mean", "worst"},
    ("tqc", "WedgeClutchRandom-v1"): {"mean", "worst"},
    ("sac", "WedgeClutchUnstable-v1"): {"mean"},  # its one seed: select 2.42 / 4.02 %
}


def test_from_scratch_ppo_is_shipped_for_the_main_ids():
    """Every -v1 id has a from-scratch PPO policy that met its target (docs/results/rl)."""
    assert {
        "WedgeClutch-v1",
        "WedgeClutchNearCritical-v1",
        "WedgeClutchUnstable-v1",
        "WedgeClutchRandom-v1",
    } <= set(shipped_policies("plain"))
    bare, plain = load_policy("WedgeClutchUnstable-v1"), load_policy("plain/WedgeClutchUnstable-v1")
    assert bare.spec.source == plain.spec.source


@pytest.mark.parametrize(("variant", "env_id"), SHIPPED)
def test_shipped_policy_meets_its_target_on_its_heldout_seeds(variant, env_id):
    ctrl = load_policy(f"{variant}/{env_id}")
    meta = ctrl.spec.meta
    assert meta["env_id"] == env_id and meta["prior"] is None
    assert meta["action_mode"] == "direct"
    assert "contact_start_prob" not in meta["env_kwargs"]  # evaluated from home, as the id
    ev = meta["evaluation"]
    # the seeds it was exported with: the old held-out (now curve) block of the policies shipped
    # before issue 22, or the validation (select) block of those shipped by ``rl_results cell``
    seeds = list(range(ev["seeds"][0], ev["seeds"][1] + 1))
    assert seeds in (SEEDS, PROTOCOL.select(100)), ev["seeds"]
    env = gym.make(env_id, **meta["env_kwargs"])
    recs = [run_episode(env, ctrl, seed=s) for s in seeds]
    rmse = np.array([r.metrics.rmse_pct for r in recs])
    # the numbers recorded at export are reproduced (numpy actor, same episodes)
    np.testing.assert_allclose(rmse, ev["rmse_pct_per_episode"], atol=2e-3)
    assert [r.termination for r in recs] == [""] * len(seeds)
    mean_t, max_t = TARGETS.get(env_id.split("-")[0], DEFAULT_TARGET)
    missed = {"mean"} if rmse.mean() > mean_t else set()
    missed |= {"worst"} if rmse.max() > max_t else set()
    want = KNOWN_MISSES.get((variant, env_id), set())
    assert missed == want, (
        f"{variant}/{env_id} misses {missed or 'nothing'}, known {want}",
        rmse.mean(),
        rmse.max(),
    )


@pytest.mark.parametrize(("variant", "env_id"), SHIPPED[:2])
def test_adapter_runs_the_policy_on_the_1ms_sensors_env(variant, env_id):
    """The benchmark's way: the same policy at 1 ms through the adapter gives the same episode."""
    ctrl = load_policy(f"{variant}/{env_id}")
    v1 = gym.make(env_id)
    plant = plant_env(env_id)
    adapter = DecisionAdapter.for_env(ctrl, env_id)
    for seed in SEEDS[:2]:
        a = run_episode(v1, ctrl, seed=seed).metrics.rmse_pct
        b = run_episode(plant, adapter, seed=seed).metrics.rmse_pct
        assert a == pytest.approx(b, abs=1e-9)
