"""Stability of the slip model: eigenvalues, characteristic polynomial, Routh array, crossing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wedge_env import WedgeClutchParams
from wedge_env import stability as st

P = WedgeClutchParams()
GRID_ALPHA = [1.0, 3.0, 5.0, 6.0, 6.5, 6.8, 6.9, 7.0, 7.3, 8.0, 10.0, 15.0, 30.0, 60.0, 85.0]
GRID_MU = [0.05, 0.1, 0.12, 0.14, 0.2, 0.4]


def test_slip_eigenvalues_at_10_deg():
    lam = st.slip_eigenvalues(P)
    fast = lam[np.argmax(np.abs(lam.imag))]
    slow = lam[np.argmin(np.abs(lam))]
    assert fast.real == pytest.approx(-801.71, abs=0.01)
    assert abs(fast.imag) == pytest.approx(6609.39, abs=0.01)
    assert slow.real == pytest.approx(-1.00284, abs=1e-5)
    assert abs(slow.imag) == pytest.approx(11.4377, abs=1e-4)
    # conjugate pairs
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(lam.conj()), atol=1e-9)
    assert st.stable(P) and st.routh_stable(P)


def test_slip_eigenvalues_at_6_5_deg_one_unstable_real_root():
    q = P.replace(alpha_deg=6.5)
    lam = st.slip_eigenvalues(q)
    positive = lam[lam.real > 0]
    assert len(positive) == 1 and positive[0].imag == 0.0
    assert positive[0].real == pytest.approx(2.18895, abs=1e-5)
    assert st.max_real_part(q) == pytest.approx(2.18895, abs=1e-5)
    assert not st.stable(q) and not st.routh_stable(q)
    assert st.routh_array(q).sign_changes == 1  # one root in the right half plane


def test_slip_matrix_is_the_4_state_model_of_the_modes():
    A = st.slip_matrix(P)
    t, R, J_m = P.tan_alpha, P.R_cp, P.J_m
    e = t - P.mu_c
    J = P.J_w + e * t * R**2 * P.M_cp
    expected = np.array(
        [
            [-P.c_m / J_m, -P.k_sc / J_m, 0.0, P.n * P.k_sc / J_m],
            [1.0, 0.0, 0.0, 0.0],
            [
                0.0,
                P.n * P.k_sc / J,
                -(P.c_w + e * t * R**2 * P.c_wp) / J,
                -(P.n**2 * P.k_sc + e * t * R**2 * P.k_wp) / J,
            ],
            [0.0, 0.0, 1.0, 0.0],
        ]
    )
    np.testing.assert_allclose(A, expected, rtol=1e-14)


@pytest.mark.parametrize("alpha", GRID_ALPHA)
@pytest.mark.parametrize("s", [1, -1])
def test_characteristic_polynomial_matrix_vs_closed_form(alpha, s):
    q = P.replace(alpha_deg=alpha)
    a = st.characteristic_polynomial(q, s)
    b = st.characteristic_polynomial_closed_form(q, s)
    assert a[0] == 1.0
    np.testing.assert_allclose(a[:4], b[:4], rtol=1e-11)
    # a4 is small near the critical angle: compare on the scale of its terms
    scale = q.k_sc / q.J_m * q.n**2 * q.k_sc / (q.J_w * q.J_m)
    assert abs(a[4] - b[4]) <= 1e-12 * scale
    # and the polynomial has the eigenvalues as roots
    lam = st.slip_eigenvalues(q, s)
    np.testing.assert_allclose(np.sort_complex(np.roots(a)), np.sort_complex(lam), rtol=1e-6)


def test_a4_is_proportional_to_tan_alpha_minus_mu_c():
    for alpha in GRID_ALPHA:
        q = P.replace(alpha_deg=alpha)
        a4 = st.characteristic_polynomial_closed_form(q)[4]
        J = q.J_w + q.e(1) * q.tan_alpha * q.R_cp**2 * q.M_cp
        k = q.k_wp * q.k_sc * q.R_cp**2 * q.tan_alpha / (J * q.J_m)
        assert a4 == pytest.approx((q.tan_alpha - q.mu_c) * k, rel=1e-13)
        assert np.sign(a4) == np.sign(q.tan_alpha - q.mu_c)


@pytest.mark.parametrize("alpha", GRID_ALPHA)
def test_routh_array_corrected_a31(alpha):
    q = P.replace(alpha_deg=alpha)
    r = st.routh_array(q)
    a0, a1, a2, a3, a4 = r.coefficients
    assert r.a21 == pytest.approx((a1 * a2 - a0 * a3) / a1, rel=1e-14)
    assert r.a22 == pytest.approx(a4, rel=1e-14)
    assert r.a31 == pytest.approx(a3 - a1 * a4 / r.a21, rel=1e-12)
    assert r.a41 == pytest.approx(a4, rel=1e-12)
    # the closed forms of (29) in A33, A34 agree with the matrix route
    assert r.a21_closed == pytest.approx(r.a21, rel=1e-10)
    assert r.a31_closed == pytest.approx(r.a31, rel=1e-9)
    # the printed (29) has the a4 term with the wrong sign: off by exactly 2 a1 a4 / a21
    assert r.a31_paper - r.a31 == pytest.approx(2 * a1 * a4 / r.a21, rel=1e-6)
    assert r.a31_paper == st.paper_a31(q)


def test_routh_verdict_equals_eigenvalue_verdict_on_a_grid():
    for mu in GRID_MU:
        for alpha in GRID_ALPHA:
            q = P.replace(mu_c=mu, mu_s=max(mu, P.mu_s), alpha_deg=alpha)
            if abs(q.tan_alpha - mu) < 1e-9:
                continue
            expected = q.tan_alpha > mu
            assert st.stable(q) == expected, (mu, alpha)
            assert st.routh_stable(q) == expected, (mu, alpha)
            r = st.routh_array(q)
            assert r.sign_changes == (0 if expected else 1)


def test_weakening_direction_always_stable():
    for alpha in GRID_ALPHA:
        q = P.replace(alpha_deg=alpha)
        assert st.stable(q, -1) and st.routh_stable(q, -1)


@pytest.mark.parametrize("mu", [0.05, 0.1, 0.12, 0.14, 0.3, 0.6])
def test_eigenvalue_crossing_at_arctan_mu_c(mu):
    alpha_star = st.critical_angle(mu)
    assert alpha_star == pytest.approx(math.degrees(math.atan(mu)), abs=1e-6)
    # on either side of it: unstable below, stable above
    q = P.replace(mu_c=mu, mu_s=max(mu, P.mu_s))
    assert not st.stable(q.replace(alpha_deg=alpha_star - 1e-4))
    assert st.stable(q.replace(alpha_deg=alpha_star + 1e-4))


def test_critical_angle_other_parameters_and_default():
    assert st.critical_angle() == pytest.approx(6.8427734, abs=1e-6)
    # the boundary does not depend on the stiffnesses or inertias
    base = P.replace(k_wp=3e6, J_m=1e-3, c_wp=20.0)
    assert st.critical_angle(0.12, base) == pytest.approx(6.8427734, abs=1e-6)


def test_stability_map_matches_the_line_mu_equals_tan_alpha():
    alpha = np.linspace(2.0, 20.0, 19)
    mu = np.linspace(0.05, 0.3, 6)
    grid = st.stability_map(alpha, mu)
    assert grid.shape == (6, 19)
    np.testing.assert_array_equal(grid, np.tan(np.radians(alpha))[None, :] > mu[:, None])


def test_mode_eigenvalues():
    full = st.mode_eigenvalues(P)
    red = st.mode_eigenvalues(P, reduced=True)
    assert set(full) == {"home", "open", "slip+", "slip-", "stick"}
    assert [len(v) for v in full.values()] == [6] * 5
    assert [len(red[k]) for k in ("home", "open", "slip+", "slip-", "stick")] == [4, 6, 4, 4, 2]
    np.testing.assert_allclose(red["slip+"], st.slip_eigenvalues(P, 1), rtol=1e-10)
    np.testing.assert_allclose(red["slip-"], st.slip_eigenvalues(P, -1), rtol=1e-10)
    # stick: the motor against a wedge moving at a given speed
    a, b = P.c_m / P.J_m, P.k_sc / P.J_m
    motor = np.roots([1.0, a, b])
    np.testing.assert_allclose(np.sort_complex(red["stick"]), np.sort_complex(motor), rtol=1e-12)
    # home: motor and the free plate
    plate = np.roots([1.0, P.c_wp / P.M_cp, P.k_wp / P.M_cp])
    np.testing.assert_allclose(
        np.sort_complex(red["home"]), np.sort_complex(np.r_[motor, plate]), rtol=1e-12
    )
    # open: free plate, motor + wedge with a rigid-body (zero) eigenvalue, all others stable
    lam = red["open"]
    assert np.min(np.abs(lam)) < 1e-6
    assert np.all(lam.real[np.abs(lam) > 1e-6] < 0)
    # every mode is at least marginally stable except unstable slip below the critical angle
    for key, lam in st.mode_eigenvalues(P.replace(alpha_deg=6.5), reduced=True).items():
        assert (lam.real.max() > 1e-6) == (key == "slip+"), key


def test_bad_slip_sign():
    with pytest.raises(ValueError, match="slip sign"):
        st.slip_eigenvalues(P, 0)
    with pytest.raises(ValueError, match="no stability crossing"):
        st.critical_angle(0.12, lo_deg=20.0, hi_deg=40.0)
