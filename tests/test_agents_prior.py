"""The physics prior of the residual policies: feedforward terms, backward compatibility, fill."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401
from agents.hyperparams import load_hyperparams
from agents.prior import PriorSpec, ramp_feedforward


@pytest.mark.parametrize("alpha_deg", [6.0, 6.5, 8.0, 10.0])
def test_ramp_feedforward_static_gain_is_the_force_balance(alpha_deg):
    p = gym.make("WedgeClutch-v0").unwrapped.config.params.replace(alpha_deg=alpha_deg)
    k_f, k_r = ramp_feedforward(p)
    want = (p.equilibrium_current(1000.0) - p.equilibrium_current(0.0)) / 1000.0
    assert k_f == pytest.approx(want, rel=1e-9)
    assert k_r > 0.0  # moving the wedge against damping needs extra current


@pytest.mark.parametrize("alpha_deg", [6.5, 10.0])
def test_ramp_feedforward_holds_a_ramp_on_the_slip_model(alpha_deg):
    """With I = I_0 + k_F F_ref + k_r r the 4-state slip model follows F = F_0 + r t exactly
    (from its ramp state; integrated with the exact matrix exponential over 0.3 s)."""
    from scipy.linalg import expm

    from wedge_env.modes import OM_M, OM_WB, SLIP_POS, TH_M, TH_WB, build_modes, slip_model_4state

    p = gym.make("WedgeClutch-v0").unwrapped.config.params.replace(alpha_deg=alpha_deg)
    k_f, k_r = ramp_feedforward(p)
    A, B, C = slip_model_4state(p, 1)
    mode = build_modes(p)[SLIP_POS]
    cf, f0 = mode.F[[OM_M, TH_M, OM_WB, TH_WB]], mode.f0
    rate, force0 = 8e3, 2000.0
    i_at0 = p.equilibrium_current(force0)
    # affine ODE in z = [X, t, 1]: X' = A X + B (i_at0 + k_F r t + k_r r) + C
    M = np.zeros((6, 6))
    M[:4, :4], M[:4, 4], M[:4, 5] = A, B * k_f * rate, B * (i_at0 + k_r * rate) + C
    M[4, 5] = 1.0
    # ramp state at t = 0: the particular solution X = P0 + P1 t
    p1 = -np.linalg.solve(A, B * k_f * rate)
    p0 = np.linalg.solve(A, p1 - B * (i_at0 + k_r * rate) - C)
    assert cf @ p0 + f0 == pytest.approx(force0, rel=1e-9)
    z = np.r_[p0, 0.0, 1.0]
    step = expm(M * 0.01)
    for _ in range(30):
        z = step @ z
        assert cf @ z[:4] + f0 == pytest.approx(force0 + rate * z[4], rel=1e-6)
    # without the rate term the same start drifts off the ramp (at least 1 N in 0.3 s)
    M[:4, 5] = B * i_at0 + C
    z = expm(M * 0.3) @ np.r_[p0, 0.0, 1.0]
    assert abs(cf @ z[:4] + f0 - (force0 + rate * 0.3)) > 1.0


def test_old_prior_fields_load_unchanged():
    spec = PriorSpec.for_env("WedgeClutch-v0")
    old = {
        k: v
        for k, v in spec.as_dict().items()
        if k not in ("k_rate", "k_p", "k_d", "force_per_rad", "creep_speed")
    }
    back = PriorSpec.from_dict(old)
    assert back == dataclasses.replace(spec, force_per_rad=0.0)
    obs = np.random.default_rng(0).normal(size=(50, 9))
    np.testing.assert_array_equal(back.action(obs), spec.action(obs))
    with pytest.raises(ValueError, match="prior option"):
        PriorSpec.for_env("WedgeClutch-v0", None, {"k_q": 1.0})


def test_random_prior_creeps_into_contact_at_6_deg():
    """Fill aimed at the 9 deg contact: a 6 deg plant (contact 12 rad further) is still reached."""
    opts = load_hyperparams("WedgeClutchRandom-v0-residual")["prior"]
    prior = PriorSpec.for_env("WedgeClutchRandom-v0", None, opts)
    for alpha in (6.0, 10.0):
        env = gym.make("WedgeClutch-v0", alpha_deg=alpha, mu_c=0.12)
        obs, info = env.reset(seed=1)
        t_contact = None
        while t_contact is None and info["t"] < 0.5:
            obs, _, term, _, info = env.step(prior.action(obs).astype(np.float32))
            assert not term
            if info["F_n"] > 1.0:
                t_contact = info["t"]
        assert t_contact is not None and t_contact < 0.42, (alpha, t_contact)


def test_prior_is_built_from_a_parameter_object_without_making_an_env(monkeypatch):
    from wedge_env import WedgeClutchParams

    def no_make(*args, **kwargs):
        raise AssertionError("PriorSpec must not build an env")

    monkeypatch.setattr(gym, "make", no_make)
    spec = PriorSpec.for_env("WedgeClutchRandom-v0", {"max_current": 4.0})
    # the Random id's nominal parameters: the centre of its randomize ranges
    nominal = WedgeClutchParams(alpha_deg=0.5 * (6.0 + 10.0), mu_c=0.5 * (0.10 + 0.14))
    assert spec == PriorSpec.from_params(nominal, 4.0)
    assert spec.max_current == 4.0
    assert spec.force_per_rad == pytest.approx(nominal.force_per_motor_rad, rel=1e-15)
    assert spec.theta_target == pytest.approx(nominal.n * nominal.wedge_angle_at_force(50.0))
    with pytest.raises(ValueError, match="params"):
        PriorSpec.from_params({"alpha_deg": 8.0})
    with pytest.raises(ValueError, match="max_current"):
        PriorSpec.from_params(nominal, 1e300)


@pytest.mark.parametrize(
    ("dist", "omega", "creep", "v_des"),
    [
        (2.0, 0.0, 0.0, math.sqrt(2.0 * 50.0 * 2.0)),  # far from the target: full approach speed
        (-2.0, 0.0, 0.0, -math.sqrt(2.0 * 50.0 * 2.0)),  # beyond it: back
        (0.0, 3.0, 0.0, 0.0),  # on it: the speed loop brakes the motion to rest
        (0.0, 0.0, 4.0, 4.0),  # with a creep speed: keep creeping
        (-1.0, 0.0, 4.0, 4.0),  # ... also beyond the (unknown) contact
        (2.0, 0.0, 4.0, math.sqrt(16.0 + 2.0 * 50.0 * 2.0)),
    ],
)
def test_braked_fill_is_one_law_for_the_baselines_and_the_prior(dist, omega, creep, v_des):
    """wedge_env.baselines.braked_fill: the speed loop towards sign(d) sqrt(2 a d) (or the creep
    speed), the same for a float (the baselines) and an array (the prior, batched)."""
    from wedge_env.baselines import braked_fill

    i = braked_fill(dist, omega, 50.0, 0.25, 2.0, creep)
    assert i == pytest.approx(0.25 + 2.0 * (v_des - omega), rel=1e-15)
    arr = braked_fill(np.array([dist, dist]), np.array([omega, omega]), 50.0, 0.25, 2.0, creep)
    assert np.array_equal(arr, [i, i])
