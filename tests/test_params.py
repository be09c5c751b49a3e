"""WedgeClutchParams: defaults, validation, derived quantities (docs/model.md acceptance values)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wedge_env import WedgeClutchParams
from wedge_env.modes import OM_WB, SLIP_NEG, SLIP_POS, TH_WB, build_modes
from wedge_env.params import (
    CURRENT_LIMIT,
    RANGES,
    check_current,
    self_reinforcement_ratio,
    slip_stable,
)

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
        # the varying-friction model of docs/model.md (issue 24), off by default
        "J_d": 0.0,
        "c_d": 0.0,
        "n_faces": 1.0,
        "dmu_v": 0.0,
        "omega_v": 50.0,
        "dmu_dT": 0.0,
        "C_th": 500.0,
        "h_th": 10.0,
        "T_amb": 353.15,
        "T_0": 353.15,
    }
    assert not P.friction_varies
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
    # docs/model.md Known paper errors: 57,557 N at 7.3 deg (paper: about 20 kN)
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


# ---------------------------------------------------------------- ranges (issue 12.1)
@pytest.mark.parametrize("name", WedgeClutchParams.field_names())
def test_every_field_has_a_finite_range_naming_field_and_range(name):
    lo, hi = RANGES[name]
    assert math.isfinite(lo) and math.isfinite(hi) and lo < hi
    default = getattr(P, name)
    assert lo <= default <= hi
    for bad in (hi * 10.0 + 1.0, hi + abs(hi) * 1e-6 + 1e-12, 1e300, -1e300):
        if name == "mu_s" and bad < P.mu_c:
            continue
        with pytest.raises(ValueError, match=rf"{name} must lie in \[") as exc:
            WedgeClutchParams(**{name: bad})
        assert f"{hi:g}" in str(exc.value)
    # both ends are accepted (mu_s needs mu_c below it; alpha's ends keep the slip inertia)
    kw = {"mu_c": 0.0} if name == "mu_s" else {}
    for ok in (lo, hi):
        if name == "mu_c" and ok > P.mu_s:
            kw = {"mu_s": ok}
        try:
            WedgeClutchParams(**{name: ok, **kw})
        except ValueError as exc:  # only the slip-inertia consistency check may object
            assert "slip inertia" in str(exc), (name, ok, exc)


def test_huge_values_that_used_to_overflow_or_hang_are_refused():
    # n = 1e300 and R_cp = 1e300 raised OverflowError; J_m = 1e-300 and k_wp = 1e12 hung reset
    for kw in ({"n": 1e300}, {"R_cp": 1e300}, {"J_m": 1e-300}, {"k_wp": 1e12}, {"M_cp": 1e-6}):
        (name,) = kw
        with pytest.raises(ValueError, match=name):
            WedgeClutchParams(**kw)


def test_numpy_and_other_real_scalars_are_accepted_as_floats():
    from fractions import Fraction

    q = WedgeClutchParams(J_m=np.float32(4e-4), n=np.int64(164), alpha_deg=Fraction(21, 2))
    assert q.n == 164.0 and q.alpha_deg == 10.5 and q.J_m == pytest.approx(4e-4, rel=1e-7)
    assert all(type(v) is float for v in q.to_dict().values())
    for bad in (np.bool_(True), np.array([1.0, 2.0]), 1 + 2j):
        with pytest.raises(ValueError, match="J_m"):
            WedgeClutchParams(J_m=bad)


def test_slip_inertia_must_not_vanish():
    # a heavy plate on a large radius with high friction cancels the wedge inertia for s = +1
    with pytest.raises(ValueError, match="slip inertia"):
        WedgeClutchParams(M_cp=100.0, R_cp=1.0, mu_c=1.0, mu_s=1.0, alpha_deg=10.0)


def test_check_current():
    assert check_current(5, "max_current") == 5.0
    assert check_current(np.float32(2.5), "max_current") == 2.5
    for bad in (1e300, 0.0, -1.0, math.nan, math.inf, "5", True, CURRENT_LIMIT * 1.01):
        with pytest.raises(ValueError, match="max_current"):
            check_current(bad, "max_current")
    with pytest.raises(ValueError, match="i_fill"):
        check_current(-2.0, "i_fill")


# ---------------------------------------------------------------- derived quantities (issue 9.3)
def test_slip_coefficients_are_those_of_the_slip_mode():
    for alpha in (6.5, 10.0):
        q = P.replace(alpha_deg=alpha)
        for s, mid in ((1, SLIP_POS), (-1, SLIP_NEG)):
            A = build_modes(q)[mid].A
            J = q.slip_inertia(s)
            assert A[OM_WB, OM_WB] == pytest.approx(-q.slip_damping(s) / J, rel=1e-14)
            assert A[OM_WB, TH_WB] == pytest.approx(-q.slip_stiffness(s) / J, rel=1e-14)
            t, R = q.tan_alpha, q.R_cp
            assert J == pytest.approx(q.J_w + (t - s * q.mu_c) * t * R**2 * q.M_cp, rel=1e-15)


def test_force_per_motor_radian_and_wedge_angle_at_force():
    # docs/task.md: about 1.5 kN of clamp force per motor radian at 10 deg
    assert P.force_per_motor_rad == pytest.approx(1467.6, rel=1e-4)
    assert P.force_per_motor_rad * P.n == pytest.approx(P.force_per_wedge_rad, rel=1e-15)
    theta = P.wedge_angle_at_force(3000.0)
    x, _ = P.equilibrium_state(3000.0)
    assert theta == pytest.approx(x[2], rel=1e-12)
    assert P.wedge_angle_at_force(0.0) == P.theta_contact


def test_release_margin_is_the_home_guard():
    home = build_modes(P)[0]
    x = np.array([3.0, 0.0, 0.001, 0.0, 0.0, 0.0])
    guard = float(home.G[0] @ x + home.g0[0])
    assert P.release_margin(x[0], x[2]) == pytest.approx(guard, rel=1e-14)
    assert P.release_margin(0.0, 0.0) == -P.release_torque < 0


def test_vectorised_ratio_and_stability_line_match_the_methods():
    alpha = np.array([6.5, 7.3, 10.0])
    mu = np.array([0.12, 0.10, 0.14])
    for s in (1, -1):
        r = self_reinforcement_ratio(alpha, mu, s)
        for a, m, v in zip(alpha, mu, r, strict=True):
            q = P.replace(alpha_deg=float(a), mu_c=float(m))
            assert v == pytest.approx(q.self_reinforcement_ratio(s), rel=1e-13)
    stable = slip_stable(alpha, mu)
    assert stable.tolist() == [
        P.replace(alpha_deg=float(a), mu_c=float(m)).slip_stable
        for a, m in zip(alpha, mu, strict=True)
    ]


@pytest.mark.parametrize(
    ("changes", "mu_c", "mu_s"),
    [
        ({"mu_c": 0.10}, 0.10, 0.15),  # below mu_s: mu_s kept
        ({"mu_c": 0.20}, 0.20, 0.20),  # above: mu_s raised to it
        ({"mu_c": 0.20, "mu_s": 0.30}, 0.20, 0.30),  # mu_s given: taken as given
        ({"alpha_deg": 7.0}, 0.12, 0.15),  # no new mu_c: friction untouched
    ],
)
def test_with_changes_raises_mu_s_to_a_new_mu_c(changes, mu_c, mu_s):
    q = P.with_changes(**changes)
    assert (q.mu_c, q.mu_s) == (mu_c, mu_s)
    assert q == P.replace(**{**changes, "mu_c": mu_c, "mu_s": mu_s})


def test_with_changes_names_a_bad_field():
    with pytest.raises(ValueError, match="no_such"):
        P.with_changes(no_such=1.0)
    with pytest.raises(ValueError, match="mu_s"):
        P.with_changes(mu_c=0.2, mu_s=0.1)  # mu_s given below mu_c: refused, not raised


@pytest.mark.parametrize(
    ("env_id", "env_kwargs", "expect"),
    [
        ("WedgeClutch-v0", None, {"alpha_deg": 10.0}),
        ("WedgeClutchUnstable-v1", None, {"alpha_deg": 6.5}),
        ("WedgeClutchRandom-v0", None, {"alpha_deg": 8.0, "mu_c": 0.12}),
        ("WedgeClutchRandom-v1", None, {"alpha_deg": 8.0, "mu_c": 0.12}),
        (
            "WedgeClutch-v0",
            {"randomize": {"k_wp": [1e7, 2e7]}, "max_current": 4.0},
            {"k_wp": 1.5e7},
        ),
    ],
)
def test_nominal_params_centre_the_randomised_ranges(env_id, env_kwargs, expect):
    from wedge_env.registration import nominal_params

    p, max_current = nominal_params(env_id, env_kwargs)
    for name, value in expect.items():
        assert getattr(p, name) == pytest.approx(value, rel=1e-15), name
    assert max_current == (env_kwargs or {}).get("max_current", 5.0)


def test_nominal_params_refuse_an_unknown_id():
    from wedge_env.registration import nominal_params

    with pytest.raises(ValueError, match="CartPole-v1"):
        nominal_params("CartPole-v1")
    with pytest.raises(ValueError, match="NoSuch-v0"):
        nominal_params("NoSuch-v0")
