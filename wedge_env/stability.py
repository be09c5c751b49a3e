"""Stability of the slipping wedge clutch: the paper's Section 4, with its errors corrected.

The 4-state slip model (25)-(26) has state ``X = [omega_m, theta_m, omega_wb, theta_wb]`` and is
taken from :func:`wedge_env.modes.slip_model_4state` (the one source of the equations). Its
characteristic polynomial ``a0 z^4 + a1 z^3 + a2 z^2 + a3 z + a4`` is computed twice: from the
matrix (sums of principal minors) and from the paper's closed forms (28)-(29) written with the
corrected ``J``, ``A33``, ``A34`` of docs/model.md. The Routh array uses the corrected

    a31 = (a21 a3 - a1 a22) / a21 = a3 - a1 a4 / a21

(the paper prints ``a3 + a1 a4 / a21``: a sign error). ``a4 = (tan(alpha) - mu_c) t R^2 k_wp k_sc
/ (J J_m)`` changes sign exactly at ``alpha* = arctan(mu_c)``; :func:`critical_angle` finds the
crossing independently, by root-finding the largest real part of the eigenvalues over the angle.

Usage: ``from wedge_env import stability; stability.stable(params)``.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .modes import (
    HOME,
    MODE_KEYS,
    OM_M,
    OM_WB,
    OPEN,
    S_CP,
    SLIP_NEG,
    SLIP_POS,
    STICK,
    TH_M,
    TH_WB,
    V_CP,
    build_modes,
    slip_model_4state,
)
from .params import WedgeClutchParams

__all__ = [
    "RouthArray",
    "StateStability",
    "along_trajectory",
    "first_crossing",
    "state_stability",
    "characteristic_polynomial",
    "characteristic_polynomial_closed_form",
    "critical_angle",
    "max_real_part",
    "mode_eigenvalues",
    "paper_a31",
    "routh_array",
    "routh_stable",
    "slip_eigenvalues",
    "slip_matrix",
    "stability_map",
    "stable",
]


def _check_sign(s: int) -> int:
    if s not in (1, -1):
        raise ValueError(f"slip sign s must be +1 or -1, got {s!r}")
    return s


def slip_matrix(p: WedgeClutchParams, s: int = 1) -> np.ndarray:
    """4x4 system matrix ``A`` of the slip model (25)-(26), ``X = [omega_m, theta_m, omega_wb,
    theta_wb]`` [rad/s, rad, rad/s, rad]."""
    return slip_model_4state(p, _check_sign(s))[0]


def characteristic_polynomial(p: WedgeClutchParams, s: int = 1) -> np.ndarray:
    """Coefficients ``[a0, a1, a2, a3, a4]`` of ``det(z I - A)`` from the matrix itself.

    ``a_k = (-1)^k`` times the sum of all ``k x k`` principal minors of ``A`` (``a0 = 1``);
    units ``1/s^k``.
    """
    A = slip_matrix(p, s)
    n = A.shape[0]
    coeffs = [1.0]
    for k in range(1, n + 1):
        total = 0.0
        for idx in itertools.combinations(range(n), k):
            total += float(np.linalg.det(A[np.ix_(idx, idx)]))
        coeffs.append((-1.0) ** k * total)
    return np.array(coeffs)


def _paper_entries(p: WedgeClutchParams, s: int) -> dict[str, float]:
    """``J``, ``A33``, ``A34``, ``c_m/J_m``, ``k_sc/J_m`` of (26), corrected as in docs/model.md."""
    J = p.slip_inertia(_check_sign(s))
    return {
        "J": J,
        "A33": -p.slip_damping(s) / J,
        "A34": -p.slip_stiffness(s) / J,
        "a": p.c_m / p.J_m,
        "b": p.k_sc / p.J_m,
    }


def characteristic_polynomial_closed_form(p: WedgeClutchParams, s: int = 1) -> np.ndarray:
    """``[a0, a1, a2, a3, a4]`` from the paper's closed forms (29), with corrected entries.

    ``a1 = -A33 + c_m/J_m``, ``a2 = -A33 c_m/J_m - A34 + k_sc/J_m``,
    ``a3 = -A34 c_m/J_m - A33 k_sc/J_m``, ``a4 = (t - s mu_c) k_wp k_sc R^2 t / (J J_m)``.
    """
    q = _paper_entries(p, s)
    a, b, A33, A34, J = q["a"], q["b"], q["A33"], q["A34"], q["J"]
    t, R = p.tan_alpha, p.R_cp
    a4 = p.e(s) * p.k_wp * p.k_sc * R**2 * t / (J * p.J_m)
    return np.array([1.0, -A33 + a, -A33 * a - A34 + b, -A34 * a - A33 * b, a4])


@dataclass(frozen=True)
class RouthArray:
    """Routh table of the quartic (the paper's Table 1), corrected ``a31``.

    ``first_column = (a0, a1, a21, a31, a41)``; the system is stable iff all are > 0.
    ``a31_closed`` is the corrected closed form evaluated from ``A33, A34`` (agrees with
    ``a31``); ``a31_paper`` is the paper's printed (wrong-sign) expression.
    """

    coefficients: tuple[float, float, float, float, float]
    a21: float
    a22: float
    a31: float
    a41: float
    a21_closed: float
    a31_closed: float
    a31_paper: float

    @property
    def first_column(self) -> tuple[float, float, float, float, float]:
        a0, a1 = self.coefficients[0], self.coefficients[1]
        return (a0, a1, self.a21, self.a31, self.a41)

    @property
    def stable(self) -> bool:
        """Routh criterion: every coefficient and every first-column entry positive."""
        return all(v > 0 for v in self.coefficients) and all(v > 0 for v in self.first_column)

    @property
    def sign_changes(self) -> int:
        """Sign changes in the first column = number of roots in the right half plane."""
        col = np.sign(self.first_column)
        return int(np.sum(col[:-1] * col[1:] < 0))


def paper_a31(p: WedgeClutchParams, s: int = 1) -> float:
    """The paper's printed (29) ``a31 = -A34 c_m/J_m - A33 k_sc/J_m - (-a4)(c_m/J_m - A33)/a21``
    i.e. ``a3 + a1 a4 / a21`` (wrong sign; kept to show the error)."""
    return routh_array(p, s).a31_paper


def routh_array(p: WedgeClutchParams, s: int = 1) -> RouthArray:
    """Routh array of the slip model from the matrix coefficients (Table 1, corrected a31)."""
    a0, a1, a2, a3, a4 = (float(v) for v in characteristic_polynomial(p, s))
    a21 = (a1 * a2 - a0 * a3) / a1
    a22 = a1 * a4 / a1
    a31 = (a21 * a3 - a1 * a22) / a21
    a41 = a31 * a22 / a31 if a31 != 0.0 else a22
    # closed forms of (29) in the entries of (26)
    q = _paper_entries(p, s)
    a, b, A33, A34 = q["a"], q["b"], q["A33"], q["A34"]
    a21_c = A33 / (a - A33) * A34 + a / (a - A33) * b - A33 * a
    a4_c = float(characteristic_polynomial_closed_form(p, s)[4])
    a31_c = -A34 * a - A33 * b - a4_c * (a - A33) / a21_c
    a31_p = -A34 * a - A33 * b + a4_c * (a - A33) / a21_c
    return RouthArray((a0, a1, a2, a3, a4), a21, a22, a31, a41, a21_c, a31_c, a31_p)


def routh_stable(p: WedgeClutchParams, s: int = 1) -> bool:
    """Stability verdict of the Routh criterion (corrected a31)."""
    return routh_array(p, s).stable


def slip_eigenvalues(p: WedgeClutchParams, s: int = 1) -> np.ndarray:
    """Eigenvalues [1/s] of the 4-state slip model, sorted by decreasing real part."""
    lam = np.linalg.eigvals(slip_matrix(p, s))
    return lam[np.argsort(-lam.real, kind="stable")]


def max_real_part(p: WedgeClutchParams, s: int = 1) -> float:
    """Largest real part [1/s] of the slip-model eigenvalues (< 0: stable)."""
    return float(np.max(np.linalg.eigvals(slip_matrix(p, s)).real))


def stable(p: WedgeClutchParams, s: int = 1) -> bool:
    """Whether the slip model with sign ``s`` is asymptotically stable (all eigenvalues in the
    open left half plane). For ``s = +1`` this is ``tan(alpha) > mu_c``."""
    return max_real_part(p, s) < 0.0


def critical_angle(
    mu_c: float | None = None,
    base: WedgeClutchParams | None = None,
    lo_deg: float = 0.05,
    hi_deg: float = 89.0,
    n_scan: int = 200,
    xtol_deg: float = 1e-11,
) -> float:
    """Wedge angle [deg] where the reinforcing slip model loses stability, found numerically.

    Scans ``max_real_part`` over ``alpha_deg`` in ``[lo_deg, hi_deg]`` for the first sign change
    from unstable (small angles) to stable, then refines it with Brent's method. Compare with
    ``degrees(arctan(mu_c))``. ``base`` supplies the other parameters (defaults of docs/model.md).
    """
    base = base if base is not None else WedgeClutchParams()
    if mu_c is not None:
        base = base.with_changes(mu_c=mu_c)

    def f(alpha_deg: float) -> float:
        return max_real_part(base.replace(alpha_deg=alpha_deg), 1)

    grid = np.linspace(lo_deg, hi_deg, n_scan)
    vals = np.array([f(a) for a in grid])
    idx = np.flatnonzero((vals[:-1] > 0.0) & (vals[1:] <= 0.0))
    if idx.size == 0:
        raise ValueError(
            f"no stability crossing of the slip model in [{lo_deg}, {hi_deg}] deg "
            f"(mu_c={base.mu_c})"
        )
    k = int(idx[0])
    return float(brentq(f, grid[k], grid[k + 1], xtol=xtol_deg, rtol=4 * np.finfo(float).eps))


def stability_map(
    alpha_deg: Sequence[float] | np.ndarray,
    mu_c: Sequence[float] | np.ndarray,
    base: WedgeClutchParams | None = None,
) -> np.ndarray:
    """Boolean array ``(len(mu_c), len(alpha_deg))``: slip model (s=+1) stable at each point,
    from the eigenvalues (the paper's Fig. 4)."""
    base = base if base is not None else WedgeClutchParams()
    out = np.zeros((len(mu_c), len(alpha_deg)), dtype=bool)
    for i, mu in enumerate(mu_c):
        p_mu = base.with_changes(mu_c=float(mu))
        for j, a in enumerate(alpha_deg):
            out[i, j] = stable(p_mu.replace(alpha_deg=float(a)), 1)
    return out


#: state indices that move freely in each mode (the rest are held or algebraic copies)
_FREE = {
    HOME: (TH_M, OM_M, S_CP, V_CP),
    OPEN: (TH_M, OM_M, TH_WB, OM_WB, S_CP, V_CP),
    SLIP_POS: (TH_M, OM_M, TH_WB, OM_WB),
    SLIP_NEG: (TH_M, OM_M, TH_WB, OM_WB),
    STICK: (TH_M, OM_M),
}


def mode_eigenvalues(p: WedgeClutchParams, reduced: bool = False) -> dict[str, np.ndarray]:
    """Eigenvalues [1/s] of every 6-state mode matrix of :func:`wedge_env.modes.build_modes`,
    keyed by :data:`~wedge_env.modes.MODE_KEYS`, sorted by decreasing real part.

    The full 6x6 matrices carry structural zero eigenvalues for held or algebraic coordinates
    (home: the wedge; slip: the plate, a copy of the wedge; stick: wedge and plate).
    ``reduced=True`` drops those coordinates: home = motor + free plate, open = all six (one
    zero eigenvalue: motor and wedge turn together with no restoring force), slip = the 4-state
    model, stick = the motor against the moving wedge.
    """
    out: dict[str, np.ndarray] = {}
    for mid, mode in enumerate(build_modes(p)):
        A = mode.A
        if reduced:
            idx = list(_FREE[mid])
            A = A[np.ix_(idx, idx)]
        lam = np.linalg.eigvals(A)
        out[MODE_KEYS[mid]] = lam[np.argsort(-lam.real, kind="stable")]
    return out


# ----------------------------------------------------------------- along a trajectory (issue 24)
@dataclass(frozen=True)
class StateStability:
    """Stability of the slip model at one state of a plant whose friction varies
    (docs/model.md): the friction ``mu`` = ``mu(omega_s, T)`` in effect, ``alpha* =
    arctan(mu)`` against ``alpha`` [deg], and the eigenvalues of the slip model with that
    friction held [1/s]."""

    slip_speed: float
    temperature: float
    mu: float
    alpha_deg: float
    critical_angle_deg: float
    stable: bool
    eigenvalues: np.ndarray

    @property
    def margin_deg(self) -> float:
        """``alpha - alpha*`` [deg]: positive where the slip model is stable."""
        return self.alpha_deg - self.critical_angle_deg


def state_stability(
    p: WedgeClutchParams,
    slip_speed: float | None = None,
    temperature: float | None = None,
    s: int = 1,
) -> StateStability:
    """:class:`StateStability` of ``p`` at the slip speed [rad/s] (default ``p.slip_speed``) and
    pack temperature [K] (default ``p.T_0``); for a constant-friction plant the state changes
    nothing (``mu = mu_c``)."""
    w = p.slip_speed if slip_speed is None else float(slip_speed)
    T = p.T_0 if temperature is None else float(temperature)
    if not (np.isfinite(w) and np.isfinite(T)):
        raise ValueError(f"slip speed and temperature must be finite, got {w!r}, {T!r}")
    q = p.held(w, T)
    return StateStability(
        slip_speed=w,
        temperature=T,
        mu=q.mu_c,
        alpha_deg=p.alpha_deg,
        critical_angle_deg=q.critical_angle_deg,
        stable=bool(stable(q, s)),
        eigenvalues=slip_eigenvalues(q, s),
    )


def along_trajectory(
    p: WedgeClutchParams, slip_speeds: Sequence[float], temperatures: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """``(alpha*(t) [deg], slip_stable(t))`` along sampled slip speeds [rad/s] and pack
    temperatures [K] (arrays of one length)."""
    w = np.asarray(slip_speeds, dtype=float)
    T = np.asarray(temperatures, dtype=float)
    if w.shape != T.shape:
        raise ValueError(f"slip speeds {w.shape} and temperatures {T.shape} differ in shape")
    crit = np.atleast_1d(p.critical_angle_deg_at(w, T))
    return crit, np.atleast_1d(p.tan_alpha > np.atleast_1d(p.friction(w, T)))


def first_crossing(t: Sequence[float], critical_deg: Sequence[float], alpha_deg: float):
    """The first time [s] at which ``alpha*`` rises through ``alpha`` (linear between samples),
    or None."""
    t, c = np.asarray(t, dtype=float), np.asarray(critical_deg, dtype=float)
    above = c >= alpha_deg
    if not above.any():
        return None
    k = int(np.argmax(above))
    if k == 0:
        return float(t[0])
    f = (alpha_deg - c[k - 1]) / (c[k] - c[k - 1])
    return float(t[k - 1] + f * (t[k] - t[k - 1]))
