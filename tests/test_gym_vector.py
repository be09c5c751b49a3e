"""gymnasium's own vector envs (sync and async ``make_vec``) on every registered id, through an
early termination: every ``info`` entry has a fixed shape on every step (issue 23)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401
from wedge_env.registration import SCENARIOS, SCENARIOS_V1

IDS = sorted(SCENARIOS) + sorted(SCENARIOS_V1)
#: env 0 at 90 % current (terminates early, inside a decision on the -v1 ids), env 1 at rest
ACTIONS = np.array([[0.9], [0.0]], np.float32)


def _run_through_a_termination(envs: gym.vector.VectorEnv, d: int) -> int:
    """Step until env 0 terminates and two steps after (its autoreset); return that step."""
    envs.reset(seed=3)
    ended = None
    for step in range(1600):
        _, _, terminated, truncated, info = envs.step(ACTIONS)
        assert not truncated.any()
        if d > 1 and info["_plant_t"].any():
            assert info["plant_t"].shape == info["plant_F_n"].shape == (2, d)
        if terminated[0] and ended is None:
            ended = step
            assert info["termination"][0] in ("overload", "self_lock")
            if d > 1:  # ended inside a decision: NaN after its last plant step
                made = np.isfinite(info["plant_t"][0])
                assert 0 < made.sum() < d and np.isnan(info["plant_F_n"][0][~made]).all()
                assert np.isfinite(info["plant_t"][1]).all()
        if ended is not None and step >= ended + 2:
            return ended
    raise AssertionError("env 0 did not terminate")


@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_through_an_early_termination(env_id, mode):
    d = int(gym.spec(env_id).kwargs.get("decision_steps", 1))
    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode)
    try:
        ended = _run_through_a_termination(envs, d)
    finally:
        if mode == "async":
            envs.close(timeout=60, terminate=True)  # a hung worker must not hang the test
        else:
            envs.close()
    assert ended > 0
