"""The MPC at decisions of several plant steps (issue 21.3, ``MPCConfig.decision_steps``): the
plan holds its current over blocks of d steps, the filters run at 1 ms on the decision's
readings ``info["plant_sensors"]``. Until the env gives that field, the episodes here group
the 1 ms sensors env's steps themselves (:func:`experiments.speed.bench_mpc.run_decisions`)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import wedge_env  # noqa: E402,F401  (registers the ids)
from experiments.speed.bench_mpc import run_decisions  # noqa: E402
from mpc import MPCConfig  # noqa: E402
from mpc.adaptive import AdaptiveMPC  # noqa: E402
from mpc.model import PredictionModels  # noqa: E402
from mpc.qp import CondensedQP, QPWeights  # noqa: E402
from wedge_env.decision import plant_env  # noqa: E402
from wedge_env.params import WedgeClutchParams  # noqa: E402
from wedge_env.rollout import check_fits  # noqa: E402


@pytest.mark.parametrize(
    ("options", "culprit"),
    [
        ({"decision_steps": 0}, "decision_steps"),
        ({"decision_steps": 31}, "decision_steps"),  # beyond the horizon (30)
        ({"decision_steps": 2.0}, "decision_steps"),
        ({"decision_steps": 10, "information": "sensors", "solver": "ipopt-nlp"}, "QP solver"),
    ],
)
def test_bad_decision_steps_are_refused(options, culprit):
    with pytest.raises(ValueError, match=culprit):
        MPCConfig(**options)


@pytest.mark.parametrize(("env_id", "seed"), [("WedgeClutch-v1", 0), ("WedgeClutchUnstable-v1", 2)])
def test_oracle_mpc_decides_every_10_ms(env_id, seed):
    """The oracle MPC at the -v1 ids' 10 ms decisions (the true state at each decision, the
    disturbance observer over the 10-step prediction): it fits the env and tracks (the same
    episodes at 1 ms: 0.1-0.3 %)."""
    from mpc import MPCController
    from wedge_env.rollout import run_episode

    env = gym.make(env_id)
    ctrl = MPCController(MPCConfig(information="oracle", decision_steps=10))
    check_fits(ctrl, env)
    rec = run_episode(env, ctrl, seed)
    assert rec.termination == ""
    assert not any(s["fallback"] for s in rec.stats)
    assert rec.metrics.rmse_pct < 1.0


@pytest.mark.parametrize("steps", [1, 10])
def test_disturbance_observer_over_several_steps_finds_a_constant_disturbance(steps):
    """A constant state disturbance ``w`` of the slip model, seen every ``steps`` model steps
    with the current held: the observer's estimate converges to it (and stays at zero without
    one)."""
    from mpc.estimator import DisturbanceObserver
    from wedge_env.modes import SLIP_POS

    models = PredictionModels.build(WedgeClutchParams(), 1e-3, 1e-2)
    m = models.for_mode(SLIP_POS)
    from mpc.model import steady_state

    for w_true in (np.zeros(4), np.array([1e-5, 2e-3, 1e-7, 1e-4])):
        obs = DisturbanceObserver(models, 0.05, steps)
        x, u = steady_state(m, 5000.0)[0], steady_state(m, 5000.0)[1]
        for _ in range(400):
            obs.update(x, SLIP_POS, float(m.C @ x + m.f0))
            obs.applied(u)
            for _ in range(steps):
                x = m.A @ x + m.B * u + m.c + w_true
        w, d_F = obs.estimate(SLIP_POS)
        np.testing.assert_allclose(w, w_true, rtol=1e-3, atol=1e-12)
        assert abs(d_F) < 1e-6


def _qp_map():
    from mpc.model import steady_state_map

    m = PredictionModels.build(WedgeClutchParams(), 1e-3, 1e-2).slip
    return steady_state_map(m, m.C / 1e3, m.f0 / 1e3)


def _qp(block: int) -> CondensedQP:
    p = WedgeClutchParams()
    models = PredictionModels.build(p, 1e-3, 1e-2)
    m = models.slip
    row = m.C / 1e3
    from mpc.model import lqr, steady_state_map

    P, _ = lqr(m, 100.0 * np.outer(row, row) + np.diag([0, 1e-6, 0, 0]), 0.01)
    return CondensedQP(
        model=m,
        N=30,
        out_row=row,
        out_off=m.f0 / 1e3,
        target_map=steady_state_map(m, row, m.f0 / 1e3),
        weights=QPWeights(100.0, np.array([0, 1e-6, 0, 0]), 0.01, 0.0, P),
        i_max=5.0,
        bounds=(0.0, 22.5),
        block=block,
    )


def test_move_blocking_holds_the_current_and_keeps_the_cost():
    """A blocked QP has ceil(N / block) currents; its optimum, expanded to every step, has
    the full QP's cost plus the same constant (the substitution is exact) and no lower cost
    than the full QP's optimum."""
    full, blocked = _qp(1), _qp(7)
    assert blocked.nu == 5 and blocked.nz == 5 + 2 and full.nu == 30
    S, s0 = _qp_map()
    x0 = (S @ np.array([0.5, 0, 0, 0, 0]) + s0)[:4]  # at rest holding 500 N
    p = full.parameters(x0, np.zeros(4), 0.5, np.linspace(0.5, 0.56, 30))
    rf, rb = full.solve(p), blocked.solve(p)
    assert rf.success and rb.success and rb.plan.shape == (5,)

    def cost(qp, z):
        return 0.5 * z @ qp.H @ z + (qp.Gp @ p + qp.g0) @ z

    zb = np.concatenate([rb.plan, rb.slack])
    z_exp = np.concatenate([np.repeat(rb.plan, 7)[:30], rb.slack])
    zf = np.concatenate([rf.plan, rf.slack])
    assert cost(blocked, zb) == pytest.approx(cost(full, z_exp), rel=1e-9, abs=1e-9)
    assert cost(full, zf) < cost(full, z_exp) - 1e-6  # holding costs something here
    assert np.ptp(rb.plan) > 0.1 and np.all(np.abs(rb.plan) < 5.0)  # not saturated
    assert np.allclose(
        blocked.predict_output(p, rb.plan, full.model.C, 0.0),
        full.predict_output(p, z_exp[:30], full.model.C, 0.0),
    )


@pytest.fixture(scope="module")
def mpc10() -> AdaptiveMPC:
    return AdaptiveMPC.for_env("WedgeClutchRandom-v1")


def test_for_env_takes_the_v1_period_and_fits_its_sensors_env(mpc10):
    assert mpc10.config.decision_steps == 10 and mpc10.env_decision_steps == 10
    env = gym.make("WedgeClutchRandom-v1", observation="sensors")
    check_fits(env, mpc10)  # no error: 9 sensor entries at 10 plant steps per env step
    with pytest.raises(ValueError, match="10 plant step"):
        check_fits(plant_env("WedgeClutchRandom-v1"), mpc10)
    assert AdaptiveMPC.for_env("WedgeClutchRandom-v1", decision_steps=1).env_decision_steps == 1


def test_ten_ms_decisions_track_a_random_plant(mpc10):
    """One fresh Random plant (v1 sensors: 20 N, 4096 counts) at 10 ms decisions: tracks
    within 1 %, no termination, no fallback; one call per 10 plant steps."""
    env = plant_env("WedgeClutchRandom-v1", observation="sensors")
    stats, metrics, termination = run_decisions(env, mpc10, 2, 10)
    assert termination == "" and len(stats) == 150
    assert metrics.rmse_pct < 1.0
    assert not any(s["fallback"] for s in stats)
    assert not any(s["rejected"] for s in stats)
    assert [s["plant_readings"] for s in stats] == [0] + [9] * 149


def test_bad_plant_readings_are_rejected_and_named(mpc10):
    """A non-finite row of plant_sensors is skipped (named in last_stats["rejected"]), a
    missing field leaves the filter predicting, NaN rows after an early end are not steps."""
    env = plant_env("WedgeClutchRandom-v1", observation="sensors")
    obs, info = env.reset(seed=0)
    mpc10.reset(0)
    view = dict(info)
    mpc10.act(obs, view)
    rows = np.zeros((10, 3))
    rows[3] = np.nan
    a = mpc10.act(obs, {**view, "plant_sensors": rows, "plant_current": np.zeros(10)})
    assert mpc10.last_stats["rejected"] == ("plant_sensors",) and np.isfinite(a).all()
    assert mpc10.last_stats["plant_readings"] == 9
    a = mpc10.act(obs, view)  # no plant fields: prediction over the decision
    assert mpc10.last_stats["rejected"] == () and np.isfinite(a).all()
    assert mpc10.last_stats["plant_readings"] == 0
    rows = np.full((10, 3), np.nan)
    rows[:4] = 0.0
    cur = np.full(10, np.nan)
    cur[:4] = 0.0
    a = mpc10.act(obs, {**view, "plant_sensors": rows, "plant_current": cur})
    assert mpc10.last_stats["rejected"] == () and np.isfinite(a).all()
    assert mpc10.last_stats["plant_readings"] == 3
