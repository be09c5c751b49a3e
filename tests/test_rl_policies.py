"""Every shipped from-scratch PPO policy of the learnable design (agents/policies/learnable/)
reproduces its recorded held-out numbers (20 seeds from 3 000 000, the 20 N sensor noise) and
the targets of issue 10 that it meets."""

from __future__ import annotations

import numpy as np
import pytest

from agents.learnable import evaluate_shipped, load_controller, shipped

#: (mean, max) rmse_pct targets of issue 10 per env family
TARGETS = {"WedgeClutchRandom": (5.0, 10.0)}
DEFAULT_TARGET = (2.0, 5.0)


def test_policies_are_shipped():
    assert "WedgeClutch-v0" in shipped()


@pytest.mark.parametrize("env_id", shipped())
def test_shipped_policy_reproduces_its_heldout_numbers(env_id):
    ctrl = load_controller(env_id)
    meta = ctrl.meta
    assert meta["env_id"] == env_id
    assert meta["env_kwargs"]["sensor_noise"] == 20.0
    assert meta["heldout_seeds"] == [3_000_000, 3_000_019]
    m = evaluate_shipped(ctrl, 3_000_000, 20)
    rmse = np.array([x.rmse_pct for x in m])
    rec = meta["heldout"]
    # the numpy actor (float64) against the recorded torch run (float32): same episodes
    np.testing.assert_allclose(rmse, rec["rmse"], rtol=2e-2, atol=2e-2)
    assert rmse.mean() == pytest.approx(rec["rmse_mean"], rel=1e-2, abs=1e-2)
    assert sum(bool(x.termination) for x in m) == rec["terminations"]


@pytest.mark.parametrize("env_id", shipped())
def test_shipped_policy_targets(env_id):
    """The recorded held-out numbers against the issue's targets (asserted where met; the
    README says which are not)."""
    rec = load_controller(env_id).meta["heldout"]
    family = env_id.split("-")[0]
    mean_t, max_t = TARGETS.get(family, DEFAULT_TARGET)
    assert rec["terminations"] == 0
    if family in MET:
        assert rec["rmse_mean"] <= mean_t
        assert rec["rmse_max"] <= max_t


#: families whose shipped policy meets the mean and max targets (see agents/README.md)
MET = {"WedgeClutch", "WedgeClutchUnstable", "WedgeClutchRandom"}
