"""The MPC's sensor robustness (issue 21.5): persistent contact evidence that can be revised, the
force-noise std estimated online, a flagged hand-over to the PI baseline when the loop has lost
track, at 60 N and 100 N force noise."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import wedge_env  # noqa: E402,F401  (registers the ids)
from mpc import MPCConfig  # noqa: E402
from mpc.adaptive import AdaptiveMPC  # noqa: E402
from mpc.estimator import ModeAwareKalmanFilter  # noqa: E402
from mpc.model import PredictionModels  # noqa: E402
from wedge_env.params import WedgeClutchParams  # noqa: E402
from wedge_env.rollout import run_episode  # noqa: E402


def _kf(force_std: float = 20.0) -> ModeAwareKalmanFilter:
    cfg = MPCConfig()
    models = PredictionModels.build(WedgeClutchParams(), cfg.control_dt, cfg.fill_dt)
    return ModeAwareKalmanFilter(
        models, np.asarray(cfg.kf_q_std), np.array([force_std, 1e-4, 1e-2])
    )


def _feed(kf, forces) -> None:
    for f in forces:
        kf.update(np.array([f, 0.0, 0.0]))
        kf.predict(0.0)


def test_first_contact_needs_persistent_evidence():
    """Isolated samples above the first-contact threshold do not anchor; two in a row do."""
    kf = _kf()
    assert kf.contact_samples == 2
    spike = kf.force_first + 10.0
    _feed(kf, [0.0, spike, 0.0, spike, 0.0, spike, 0.0])
    assert not kf._anchored
    _feed(kf, [spike, spike])
    assert kf._anchored


@pytest.mark.parametrize(("true_std", "spec", "want"), [(60.0, 20.0, 60.0), (5.0, 20.0, 20.0)])
def test_force_noise_is_estimated_before_contact(true_std, spec, want):
    """Before the first contact the force reads noise: its RMS raises the std in use above the
    spec's (never below it); the thresholds follow."""
    kf = _kf(spec)
    rng = np.random.default_rng(0)
    _feed(kf, rng.normal(0.0, true_std, 400).clip(-3 * true_std, 3 * true_std))
    assert not kf._anchored
    assert kf.noise_std == pytest.approx(want, rel=0.1)
    assert kf.force_first == pytest.approx(1.0 + 5.0 * kf.noise_std)
    assert kf.Rn[0, 0] == pytest.approx(kf.noise_std**2)


def test_a_false_first_contact_is_revised():
    """A first contact the force does not confirm (its mean over the next samples stays within
    a standard error of zero) is revised: un-anchored, the shift undone, counted."""
    kf = _kf()
    spike = kf.force_first + 10.0
    _feed(kf, [spike] * 2)
    assert kf._anchored
    rng = np.random.default_rng(1)
    _feed(kf, rng.normal(-5.0, 20.0, kf.revise_samples))
    assert not kf._anchored and kf.shift == 0.0 and kf.revisions == 1


def _episodes(noise: float, seeds, spec: float | None = None):
    env = gym.make("WedgeClutchRandom-v0", sensor_noise=noise)
    opts = {} if spec is None else {"sensor_noise": spec}
    ctrl = AdaptiveMPC.for_env("WedgeClutchRandom-v0", **opts)
    return [run_episode(env, ctrl, s) for s in seeds]


def test_60N_noise_tracks_with_the_20N_spec():
    """60 N noise on a controller told 20 N (it estimates the noise): tracks (measured 1.0 %
    and 0.7 %; it used to miss by 45-80 %: one noisy sample anchored a false contact)."""
    for rec in _episodes(60.0, (1, 2), spec=20.0):
        assert rec.termination == ""
        assert rec.metrics.rmse_pct < 2.0, rec.metrics
        assert not any(s["lost_track"] for s in rec.stats)


def test_100N_noise_never_terminates_and_flags_a_lost_track():
    """100 N noise: no termination; where the MPC loses track (seed 0: the clutch would stay
    open, 60 % RMSE) the PI baseline takes over for the rest of the episode and the stats say
    so; the other seed tracks without it."""
    lost, kept = _episodes(100.0, (0, 1))
    assert lost.termination == "" and kept.termination == ""
    flags = [s["lost_track"] for s in lost.stats]
    k = flags.index(True)  # the call that detected it; the PI acts from the next one on
    assert all(flags[k:]) and {s["phase"] for s in lost.stats[k + 1 :]} == {"rescue"}
    assert all(s["fallback"] for s in lost.stats[k + 1 :])
    assert lost.metrics.rmse_pct < 30.0
    assert not any(s["lost_track"] for s in kept.stats) and kept.metrics.rmse_pct < 5.0


def test_rescue_can_be_switched_off():
    ctrl = AdaptiveMPC.for_env("WedgeClutch-v0", config=MPCConfig(rescue=False))
    assert ctrl._rescue is None
    with pytest.raises(ValueError, match="rescue"):
        MPCConfig(rescue="yes")


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [5.5, 12.0])
def test_plants_outside_the_family_track(alpha):
    """The Random family's MPC (6-10 deg) on a 5.5 or 12 deg plant: it used to predict with
    the nearest fine grid point (4-9 % RMSE); the coarse points beyond it track within 2 %."""
    ctrl = AdaptiveMPC.for_env("WedgeClutchRandom-v0")
    env = gym.make("WedgeClutch-v0", alpha_deg=alpha, sensor_noise=20.0)
    rec = run_episode(env, ctrl, 1)
    assert rec.termination == "" and rec.metrics.rmse_pct < 2.0, rec.metrics
    assert abs(rec.stats[-1]["model"][0] - alpha) < 0.3
