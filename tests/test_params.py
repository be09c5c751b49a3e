"""WedgeClutchParams: defaults, validation, derived quantities (MODEL.md acceptance values)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wedge_env import WedgeClutchParams
from wedge_env.modes import OM_WB, SLIP_NEG, SLIP_POS, build_modes

P = WedgeClutchParams()


def test_defaults_are_model_md_table():
    expected = {
        "J_m": 4e-4,
        "J_wg": 3.6e-3,
        "J_wb": 8.2e-3,
        "M_wb": 0.87,
        "M_cp": 0.75,
        "K_t": 0.105,
        "c_m": 8e-5,
        "c_wg": 9.5,
        "c_wb": 10.0,
        "c_swb": 120.0,
        "c_wp": 100.0,
        "k_sc": 20.0,
        "k_wp": 1.3e7,
        "n": 164.0,
        "R_cp": 0.105,
        "S_wb0": 2e-3,
        "F_rs": 200.0,
        "alpha_deg": 10.0,
        "mu_c": 0.12,
        "mu_s": 0.15,
        "slip_speed": 100.0,
    }
    assert P.to_dict() == expected
    assert P.field_names() == tuple(expected)


@pytest.mark.parametrize("name", WedgeClutchParams.field_names())
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0", None, True])
def test_non_finite_or_non_numbers_raise_naming_the_field(name, bad):
    with pytest.raises(ValueError, match=name):
        WedgeClutchParams(**{name: bad})


@pytest.mark.parametrize(
    "name", ["J_m", "J_wg", "J_wb", "M_wb", "M_cp", "K_t", "k_sc", "k_wp", "n", "R_cp"]
)
def test_masses_inertias_stiffnesses_must_be_positive(name):
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match=name):
            WedgeClutchParams(**{name: bad})


@pytest.mark.parametrize("name", ["c_m", "c_wg", "c_wb", "c_swb", "c_wp", "S_wb0", "F_rs"])
def test_damping_and_offsets_must_be_non_negative(name):
    with pytest.raises(ValueError, match=name):
        WedgeClutchParams(**{name: -1e-9})
    assert getattr(WedgeClutchParams(**{name: 0.0}), name) == 0.0


def test_friction_and_angle_ranges():
    for bad in (0.0, 90.0, -5.0, 120.0):
        with pytest.raises(ValueError, match="alpha_deg"):
            WedgeClutchParams(alpha_deg=bad)
    with pytest.raises(ValueError, match="mu_c"):
        WedgeClutchParams(mu_c=-0.1)
    with pytest.raises(ValueError, match="mu_s"):
        WedgeClutchParams(mu_c=0.2, mu_s=0.15)
    assert WedgeClutchParams(mu_c=0.15, mu_s=0.15).mu_s == 0.15


def test_replace_validates_and_rejects_unknown_fields():
    q = P.replace(alpha_deg=7.0)
    assert q.alpha_deg == 7.0 and P.alpha_deg == 10.0
    with pytest.raises(ValueError, match="alpha"):
        P.replace(alpha=7.0)
    with pytest.raises(ValueError, match="k_wp"):
        P.replace(k_wp=-1.0)
    with pytest.raises(AttributeError):
        P.alpha_deg = 5.0  # frozen


def test_ints_are_stored_as_floats():
    q = WedgeClutchParams(n=164, alpha_deg=10)
    assert isinstance(q.n, float) and isinstance(q.alpha_deg, float)


def test_critical_angle_and_self_reinforcement_ratios():
    assert P.critical_angle_deg == pytest.approx(6.8427734, abs=1e-7)
    assert P.critical_angle == pytest.approx(math.atan(0.12), rel=1e-15)
    # eq. (3) and eq. (4) of the paper
    assert P.self_reinforcement_ratio(1) == pytest.approx(2.1304, abs=1e-4)
    assert P.replace(alpha_deg=7.3).self_reinforcement_ratio(1) == pytest.approx(14.809, abs=1e-3)
    assert P.replace(alpha_deg=6.5).self_reinforcement_ratio(1) == pytest.approx(-19.788, abs=1e-3)
    t = P.tan_alpha
    assert P.self_reinforcement_ratio(-1) == pytest.approx(-0.12 / (t + 0.12), rel=1e-14)
    assert P.slip_stable and not P.replace(alpha_deg=6.5).slip_stable


def test_derived_inertia_damping_contact_angle():
    t, R = math.tan(math.radians(10.0)), 0.105
    assert P.J_w == pytest.approx(3.6e-3 + 8.2e-3 + 0.87 * R**2 * t**2, rel=1e-14)
    assert P.c_w == pytest.approx(9.5 + 10.0 + 120.0 * R**2 * t**2, rel=1e-14)
    assert P.theta_contact * R * t == pytest.approx(2e-3, rel=1e-14)
    assert P.e(1) == pytest.approx(t - 0.12) and P.e(-1) == pytest.approx(t + 0.12)


def test_static_force_acceptance_values():
    assert P.static_force(3.0, 1) == pytest.approx(8108.6, abs=5.0)
    assert P.static_force(3.0, -1) == pytest.approx(1541.3, abs=5.0)
    # MODEL.md Known paper errors: 57,557 N at 7.3 deg (paper: about 20 kN)
    assert P.replace(alpha_deg=7.3).static_force(3.0) == pytest.approx(57557, rel=5e-3)


@pytest.mark.parametrize("alpha", [6.5, 8.0, 10.0, 15.0])
@pytest.mark.parametrize("s", [1, -1])
def test_equilibrium_current_inverts_static_force(alpha, s):
    q = P.replace(alpha_deg=alpha)
    for force in (500.0, 5000.0, 21617.0):
        current = q.equilibrium_current(force, s)
        assert q.static_force(current, s) == pytest.approx(force, rel=1e-12)
    # static balance n K_t I = R t F_rs + (t - s mu_c) R F_n
    current = q.equilibrium_current(4000.0, s)
    lhs = q.n * q.K_t * current
    rhs = q.R_cp * q.tan_alpha * q.F_rs + (q.tan_alpha - s * q.mu_c) * q.R_cp * 4000.0
    assert lhs == pytest.approx(rhs, rel=1e-12)


@pytest.mark.parametrize("alpha", [6.5, 10.0, 15.0])
@pytest.mark.parametrize("s", [1, -1])
def test_equilibrium_state_is_a_rest_point_of_the_slip_mode(alpha, s):
    q = P.replace(alpha_deg=alpha)
    x, current = q.equilibrium_state(8000.0, s)
    x = np.array(x)
    mode = build_modes(q)[SLIP_POS if s == 1 else SLIP_NEG]
    xdot = mode.A @ x + mode.B * current + mode.c
    np.testing.assert_allclose(xdot, 0.0, atol=1e-6)
    assert float(mode.F @ x + mode.f0) == pytest.approx(8000.0, rel=1e-10)
    assert x[OM_WB] == 0.0


def test_slip_sign_follows_slip_speed():
    assert P.slip_sign == 1
    assert P.replace(slip_speed=0.0).slip_sign == 1
    assert P.replace(slip_speed=-3.0).slip_sign == -1
