"""DecisionAdapter: a decision-level policy on the 1 ms sensors env equals the v1 env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401
from wedge_env import task
from wedge_env.decision import DECISION_KWARGS, DecisionAdapter, plant_env, plant_env_kwargs
from wedge_env.registration import DESIGN_V1, SCENARIOS, SCENARIOS_V1
from wedge_env.rollout import contract_of, run_episode
from wedge_env.task import TRAINING_ONLY_KWARGS, config_kwargs, make_config

TASK_METRICS = ("rmse_n", "rmse_pct", "overshoot_pct", "settle_s", "effort", "termination")


class _MLP:
    """A fixed small tanh MLP on the features (random weights), recording what it sees."""

    def __init__(self, seed: int, bias: float = 0.3, full: bool = False):
        rng = np.random.default_rng(seed)
        self.W1 = rng.normal(0, 0.5, (16, 13))
        self.b1 = rng.normal(0, 0.1, 16)
        self.W2 = rng.normal(0, 0.5, (1, 16))
        self.bias, self.full = bias, full
        self.seen: list[np.ndarray] = []
        self.actions: list[float] = []

    def __call__(self, x: np.ndarray) -> np.ndarray:
        self.seen.append(x.copy())
        a = np.tanh(self.W2 @ np.tanh(self.W1 @ x + self.b1) + self.bias).astype(np.float32)
        if self.full and x[12] * 1.5 > 0.25:
            a[:] = 1.0  # full current after 0.25 s: an overload inside a decision
        self.actions.append(float(a[0]))
        return a


class _OnV1:
    """The policy as a controller of the v1 env itself (the features are its observation)."""

    observes, knows = "sensors", "nominal"

    def __init__(self, policy):
        self.policy = policy

    def reset(self, seed=None):
        pass

    def act(self, obs, info):
        return self.policy(obs)


@pytest.mark.parametrize(
    ("env_id", "seed", "full"),
    [
        ("WedgeClutch-v1", 0, False),
        ("WedgeClutch-v1", 4, True),
        ("WedgeClutchUnstable-v1", 1, False),
        ("WedgeClutchRandom-v1", 2, False),
        ("WedgeClutchRandom-v1", 3, True),
    ],
)
def test_adapter_on_the_1ms_env_equals_the_v1_env(env_id, seed, full):
    """Same seed: the same draws, features, actions and task metrics (to the last bit)."""
    p1, p2 = _MLP(seed, full=full), _MLP(seed, full=full)
    rec1 = run_episode(gym.make(env_id), _OnV1(p1), seed=seed)
    one_ms = plant_env(env_id)
    assert one_ms.spec.id == env_id.replace("-v1", "-v0")
    assert one_ms.spec.max_episode_steps == 1500
    ad = DecisionAdapter.for_env(p2, env_id)
    rec2 = run_episode(one_ms, ad, seed=seed)
    assert len(rec2.t) == len(rec1.plant_t) and len(p1.actions) == len(rec1.t)
    np.testing.assert_array_equal(np.array(p1.seen), np.array(p2.seen))
    assert p1.actions == p2.actions
    np.testing.assert_array_equal(rec1.plant_force, rec2.force)
    np.testing.assert_array_equal(rec1.plant_current, rec2.current)
    m1, m2 = rec1.metrics.as_dict(), rec2.metrics.as_dict()
    for key in TASK_METRICS:
        assert m1[key] == m2[key], key
    if full:  # it ended inside a decision
        assert m1["termination"] and round(rec1.t[-1] * 1e3) % 10 != 0
    elif env_id == "WedgeClutch-v1":
        assert m1["termination"] == "" and len(rec2.t) == 1500


def test_same_draws_on_both_sides():
    v1 = gym.make("WedgeClutchRandom-v1").unwrapped
    v0 = plant_env("WedgeClutchRandom-v1").unwrapped
    for seed in range(5):
        v1.reset(seed=seed)
        v0.reset(seed=seed)
        assert v1.params == v0.params and v1.reference == v0.reference
        np.testing.assert_array_equal(v1.episode.noise, v0.episode.noise)
        assert v1.config.sensor_noise == v0.config.sensor_noise == 20.0
        assert v1.config.encoder_counts == v0.config.encoder_counts == 4096


SENSORS_V1 = {"sensor_noise": 20.0, "encoder_counts": 4096}


def test_adapter_contract_and_errors():
    ad = DecisionAdapter(lambda x: 0.2)
    assert contract_of(ad) == ("sensors", "nominal") and ad.decision_steps == 10
    with pytest.raises(ValueError, match="sensor observation"):
        ad.act(np.zeros(13, np.float32), {"t": 0.0})
    with pytest.raises(ValueError, match="policy"):
        DecisionAdapter(3.0)
    with pytest.raises(ValueError, match="decision_steps"):
        DecisionAdapter(lambda x: 0.0, decision_steps=0)
    bad = DecisionAdapter(lambda x: np.zeros(2))
    with pytest.raises(ValueError, match="one action"):
        bad.act(np.zeros(9, np.float32), {"t": 0.0})


def test_adapter_holds_the_action_and_calls_object_policies():
    class Policy:
        def __init__(self):
            self.calls, self.resets = [], []

        def reset(self, seed=None):
            self.resets.append(seed)

        def act(self, features, info):
            self.calls.append(float(info["t"]))
            return [0.1 * len(self.calls)]

    pol = Policy()
    ad = DecisionAdapter(pol, decision_steps=4)
    ad.reset(7)
    env = gym.make("WedgeClutch-v0")
    obs, info = env.reset(seed=0)
    acts = []
    for _ in range(12):
        a = ad.act(obs, info)
        acts.append(float(a[0]))
        obs, *_, info = env.step(a)
    assert pol.calls == pytest.approx([0.0, 0.004, 0.008]) and pol.resets[-1] == 7
    np.testing.assert_allclose(acts, np.repeat([0.1, 0.2, 0.3], 4), rtol=1e-6)


def test_plant_env_kwargs():
    for v0, kw0 in SCENARIOS.items():
        kw = plant_env_kwargs(v0.replace("-v0", "-v1"))
        assert not set(kw) & set(DECISION_KWARGS)
        assert kw == {**kw0, "sensor_noise": 20.0, "encoder_counts": 4096, "on_zeno": "truncate"}
    assert set(DESIGN_V1) - set(DECISION_KWARGS) == {"sensor_noise", "encoder_counts", "on_zeno"}
    env = plant_env("WedgeClutch-v1", sensor_noise=5.0)
    assert env.unwrapped.config.sensor_noise == 5.0
    assert env.unwrapped.config.decision_steps == 1


@pytest.mark.parametrize("env_id", sorted(SCENARIOS) + sorted(SCENARIOS_V1))
def test_kwarg_lists_are_the_dataclass_fields(env_id):
    """The kwarg lists are derived from TaskConfig / RewardWeights: the config of every id is
    made again from its kwargs (no field left out of the lists), and the decision kwargs are
    the presentation, reward and curriculum ones."""
    cfg = make_config(**gym.spec(env_id).kwargs)
    kw = config_kwargs(cfg)
    assert set(kw) == set(task._TASK_KWARGS)
    assert make_config(**kw) == cfg
    assert set(TRAINING_ONLY_KWARGS) <= set(DECISION_KWARGS) < set(kw)
    assert {"w_track", "reward_clip", "decision_steps", "observation"} <= set(DECISION_KWARGS)
