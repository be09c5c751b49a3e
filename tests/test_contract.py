"""The information contract of wedge_env.rollout: what each controller may read from info."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401  (registers the ids)
from wedge_env.baselines import FeedforwardController, PIController
from wedge_env.params import WedgeClutchParams
from wedge_env.rollout import InfoView, allowed_fields, contract_of, restrict, run_episode


class _Reader:
    """Reads one info field on its first act (declares ``contract`` unless None)."""

    def __init__(self, field: str, contract: tuple[str, str] | None = None) -> None:
        self.field = field
        if contract is not None:
            self.observes, self.knows = contract

    def reset(self, seed=None) -> None:
        pass

    def act(self, observation, info):
        info[self.field]
        return np.zeros(1, dtype=np.float32)


@pytest.fixture(scope="module")
def env():
    return gym.make("WedgeClutch-v0", episode_seconds=0.01)


@pytest.mark.parametrize("field", ["params", "state", "mode", "F_n"])
def test_undeclared_controller_reading_hidden_fields_fails(env, field):
    with pytest.raises(KeyError, match=rf"{field}.*observes='sensors', knows='nominal'"):
        run_episode(env, _Reader(field), seed=0)


def test_sensors_true_may_read_params_not_state(env):
    run_episode(env, _Reader("params", ("sensors", "true")), seed=0)
    with pytest.raises(KeyError, match="'state'.*knows='true'"):
        run_episode(env, _Reader("state", ("sensors", "true")), seed=0)
    with pytest.raises(KeyError, match="'params'"):
        run_episode(env, _Reader("params", ("state", "nominal")), seed=0)
    for field in ("state", "mode", "F_n"):
        run_episode(env, _Reader(field, ("state", "nominal")), seed=0)


@pytest.mark.parametrize("field", ["t", "reference", "reference_preview", "current"])
def test_every_contract_reads_time_and_reference(env, field):
    run_episode(env, _Reader(field), seed=0)


def test_info_view_mapping_behaviour():
    info = {"t": 0.0, "state": np.zeros(6), "params": WedgeClutchParams(), "reference": 1.0}
    view = InfoView(info, "sensors", "nominal")
    assert "state" not in view and "t" in view and set(view) == {"t", "reference"}
    assert len(view) == 2 and view["reference"] == 1.0
    with pytest.raises(KeyError, match="state"):
        view.get("state")
    assert view.get("reference_preview", 7) == 7  # allowed but absent: the default
    assert set(InfoView(info, "state", "true")) == set(info)
    assert "params" in allowed_fields("sensors", "true")
    assert "state" not in allowed_fields("sensors", "true")


def test_invalid_declarations_raise_value_error():
    bad = _Reader("t", ("camera", "nominal"))
    with pytest.raises(ValueError, match="observes"):
        contract_of(bad)
    with pytest.raises(ValueError, match="knows"):
        restrict({}, _Reader("t", ("sensors", "everything")))
    with pytest.raises(ValueError, match="information"):
        PIController(information="psychic")


def test_baseline_declarations():
    p = WedgeClutchParams()
    assert contract_of(PIController(p)) == ("sensors", "nominal")
    assert contract_of(FeedforwardController(p)) == ("sensors", "nominal")
    assert contract_of(PIController()) == ("sensors", "true")  # model from info["params"]
    assert contract_of(PIController(information="oracle")) == ("state", "true")
    assert contract_of(object()) == ("sensors", "nominal")  # undeclared: the strictest


def test_mpc_and_policy_declarations():
    mpc = pytest.importorskip("mpc")
    p = WedgeClutchParams()
    assert contract_of(mpc.MPCController.make(information="oracle")) == ("state", "true")
    sensors = mpc.MPCController.make(information="sensors", params=p)
    assert contract_of(sensors) == ("sensors", "nominal")
    from agents.policy import PolicyController

    assert (PolicyController.observes, PolicyController.knows) == ("sensors", "nominal")


def test_pi_and_feedforward_run_on_noisy_sensors_with_a_nominal_model():
    """Measured (seed 0, 20 N noise, 10 deg, model = plant): PI 1.61 % RMSE (oracle 1.57 %),
    feedforward 22.3 % (oracle 21.9 %: open loop after the fill, it misses either way)."""
    env = gym.make("WedgeClutch-v0", sensor_noise=20.0)
    p = env.unwrapped.params
    pi = run_episode(env, PIController(p), seed=0)
    ff = run_episode(env, FeedforwardController(p), seed=0)
    assert pi.termination == "" and ff.termination == ""
    assert pi.metrics.rmse_pct < 3.0, pi.metrics.rmse_pct
    ff_oracle = run_episode(env, FeedforwardController(p, information="oracle"), seed=0)
    assert abs(ff.metrics.rmse_pct - ff_oracle.metrics.rmse_pct) < 2.0
    # the noise reaches the PI (it reads the observation): its current is noisier than oracle
    oracle = run_episode(env, PIController(p, information="oracle"), seed=0)
    assert abs(pi.metrics.rmse_pct - oracle.metrics.rmse_pct) < 0.5
    late = pi.t > 1.0
    assert np.std(np.diff(pi.current[late])) > 2 * np.std(np.diff(oracle.current[late]))
