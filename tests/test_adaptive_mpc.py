"""The adaptive MPC (mpc.adaptive) from noisy sensors on a plant of unknown angle and friction."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import wedge_env  # noqa: E402,F401  (registers the ids)
from mpc.adaptive import AdaptiveMPC  # noqa: E402
from mpc.ekf import ParameterEKF  # noqa: E402
from wedge_env.params import WedgeClutchParams  # noqa: E402
from wedge_env.rollout import contract_of, run_episode  # noqa: E402

#: held-out seeds of the Random target (tuning used seeds 0..7)
HELD_OUT = tuple(range(3_000_000, 3_000_020))
#: tolerances of the converged estimates at the end of an episode
ALPHA_TOL_DEG, MU_TOL = 0.02, 0.001


def _random_env():
    return gym.make("WedgeClutchRandom-v0", sensor_noise=20.0)


def _run(env, ctrl, seeds):
    out = []
    for s in seeds:
        rec = run_episode(env, ctrl, s)
        p = env.unwrapped.params
        out.append((rec, p))
    return out


def test_contract_and_construction():
    ctrl = AdaptiveMPC.for_env("WedgeClutchRandom-v0")
    assert contract_of(ctrl) == ("sensors", "nominal")
    # the nominal model is the centre of the id's ranges
    assert ctrl.params.alpha_deg == pytest.approx(8.0) and ctrl.params.mu_c == pytest.approx(0.12)
    assert ctrl.config.information == "sensors" and ctrl.config.params is ctrl.params
    with pytest.raises(ValueError, match="env id"):
        AdaptiveMPC.for_env("NoSuchClutch-v9")
    with pytest.raises(ValueError, match="params"):
        AdaptiveMPC(params="10 deg")
    with pytest.raises(ValueError, match="sensor_noise"):
        AdaptiveMPC(sensor_noise=-1.0)
    with pytest.raises(ValueError, match="alpha_range"):
        ParameterEKF(WedgeClutchParams(), alpha_range=(9.0, 7.0))


def test_random_two_seeds_track_and_estimates_converge():
    """Fast version of the held-out target: 2 held-out seeds, the tracking and the estimates.
    Measured: rmse 0.22 % and 0.10 %, estimates within 0.001 deg and 0.0001 of the plant."""
    env = _random_env()
    ctrl = AdaptiveMPC.for_env("WedgeClutchRandom-v0")
    for rec, p in _run(env, ctrl, HELD_OUT[:2]):
        assert rec.termination == ""
        assert rec.metrics.rmse_pct <= 3.0, (p, rec.metrics.rmse_pct)
        st = rec.stats[-1]
        assert abs(st["alpha_hat"] - p.alpha_deg) < ALPHA_TOL_DEG, (p.alpha_deg, st)
        assert abs(st["mu_hat"] - p.mu_c) < MU_TOL, (p.mu_c, st)
        # the MPC predicts with the estimate: its model is on the grid point next to the plant
        a_model, mu_model = st["model"]
        assert abs(a_model - p.alpha_deg) <= 0.1 and abs(mu_model - p.mu_c) <= 0.005


@pytest.mark.slow
def test_friction_mismatch_is_estimated():
    """Plant mu_c 0.14 at 7 deg (slip unstable), the controller's model 0.12 (stable)."""
    env = gym.make("WedgeClutchNearCritical-v0", mu_c=0.14, sensor_noise=20.0)
    nominal = env.unwrapped.config.params.replace(mu_c=0.12)
    ctrl = AdaptiveMPC(params=nominal)
    rec = run_episode(env, ctrl, HELD_OUT[0])
    assert rec.termination == "" and rec.metrics.rmse_pct <= 2.0, rec.metrics.rmse_pct
    assert abs(rec.stats[-1]["mu_hat"] - 0.14) < MU_TOL


@pytest.mark.slow
def test_random_target_on_20_held_out_seeds():
    """Issue 11.3: WedgeClutchRandom-v0 with 20 N force noise, 20 held-out seeds: mean rmse
    <= 3 %, worst <= 6 %, no termination."""
    env = _random_env()
    ctrl = AdaptiveMPC.for_env("WedgeClutchRandom-v0")
    runs = _run(env, ctrl, HELD_OUT)
    rmse = np.array([rec.metrics.rmse_pct for rec, _ in runs])
    assert sum(rec.termination != "" for rec, _ in runs) == 0
    assert rmse.mean() <= 3.0 and rmse.max() <= 6.0, rmse
    err_a = [abs(rec.stats[-1]["alpha_hat"] - p.alpha_deg) for rec, p in runs]
    err_mu = [abs(rec.stats[-1]["mu_hat"] - p.mu_c) for rec, p in runs]
    assert max(err_a) < ALPHA_TOL_DEG and max(err_mu) < MU_TOL


def test_ekf_skips_non_finite_samples_and_keeps_bounds():
    ekf = ParameterEKF(WedgeClutchParams(), alpha_range=(6.0, 10.0), mu_range=(0.1, 0.14))
    ekf.step(np.array([0.0, 0.0, 0.0]), False, 5.0)
    for _ in range(20):
        ekf.step(np.array([np.nan, 0.5, np.inf]), True, 5.0)  # force and speed missing
    assert np.all(np.isfinite(ekf.z)) and np.all(np.isfinite(ekf.P))
    assert 6.0 <= ekf.alpha_deg <= 10.0 and 0.1 <= ekf.mu_c <= 0.14
    p = ekf.params()
    assert p.alpha_deg == ekf.alpha_deg and p.mu_s >= p.mu_c


#: (observation entry, value) fed at a few steps (float64: 1e300 stays finite): out-of-range
#: finite samples are rejected like non-finite ones (issue 19.14)
BAD_SAMPLES = [
    (0, 1e5),
    (1, 1e5),
    (2, -1e5),
    (0, 1e300),
    (1, -1e300),
    (2, 1e300),
    (0, np.nan),
    (1, np.inf),
]
BAD_STEPS = (0, 3, 450, 451, 470)


@pytest.mark.parametrize(("entry", "value"), BAD_SAMPLES)
def test_out_of_range_observations_are_held_and_flagged(entry, value):
    env = gym.make("WedgeClutchRandom-v0", observation="sensors", sensor_noise=20.0)
    ctrl = AdaptiveMPC.for_env("WedgeClutchRandom-v0")
    obs, info = env.reset(seed=HELD_OUT[0])
    ctrl.reset(HELD_OUT[0])
    for k in range(520):
        o = obs.astype(float)
        if k in BAD_STEPS:
            o[entry] = value
        action = ctrl.act(o, info)  # never raises
        assert np.all(np.isfinite(action)), k
        assert ("observation" in ctrl.last_stats["rejected"]) == (k in BAD_STEPS), k
        obs, _, term, _, info = env.step(action)
        assert not term, k
    assert abs(info["F_n"] - info["reference"]) < 0.05 * info["reference"]


def test_an_info_without_the_reference_preview_names_the_field():
    env = gym.make("WedgeClutchRandom-v0", observation="sensors")
    ctrl = AdaptiveMPC.for_env("WedgeClutchRandom-v0")
    obs, info = env.reset(seed=0)
    ctrl.reset(0)
    info = {k: v for k, v in info.items() if k != "reference_preview"}
    with pytest.raises(ValueError, match="reference_preview"):
        ctrl.act(obs, info)


def test_fill_aims_at_the_estimated_plate():
    """Before contact the fill's target follows the estimated wedge angle, not the model's
    grid point (``fill_trim``): on a Random plant whose angle (8.27 deg) lies between grid
    points, the trim is the estimate's contact-angle ratio, and the wedge meets the plate
    slower and overshoots the low reference less than with the grid point's target."""
    import math

    env = gym.make("WedgeClutchRandom-v0", sensor_noise=20.0)
    runs = {}
    for trim in (True, False):
        rng = ((8.0, 8.5), (0.11, 0.13))  # the grid points around the plant (fast to build)
        ctrl = AdaptiveMPC.for_env("WedgeClutchRandom-v0", model_range=rng, fill_trim=trim)
        rec = run_episode(env, ctrl, 16)
        low = np.asarray(rec.reference) < 50.0  # before the reference rises
        runs[trim] = (np.max(np.asarray(rec.force)[low]), ctrl, rec)
    assert abs(env.unwrapped.params.alpha_deg - 8.27) < 0.01
    (peak_on, ctrl, rec), (peak_off, *_) = runs[True], runs[False]
    assert peak_on < 0.7 * peak_off
    # the trim left at the first contact: the last fill step's estimate against its model
    last = next(k for k, st in enumerate(rec.stats) if st["phase"] == "track") - 1
    alpha_hat, model_alpha = rec.stats[last]["alpha_hat"], rec.stats[last]["model"][0]
    ratio = math.tan(math.radians(model_alpha)) / math.tan(math.radians(alpha_hat))
    assert ratio < 1.0 and ctrl._kf._anchored  # the plate nearer than the grid point's
    assert ctrl._fill_trim == pytest.approx(ratio - 1.0, rel=0.05)  # fill target about 1
