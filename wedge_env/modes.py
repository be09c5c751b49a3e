"""The five affine modes of the hybrid wedge clutch, built from the parameters in ONE place.

State ``x = [theta_m, omega_m, theta_wb, omega_wb, S_cp, v_cp]`` (rad, rad/s, rad, rad/s, m, m/s),
input the motor current ``I`` [A]. In every mode ``x' = A x + B I + c``. Outputs (clamp force
``F_n`` [N], friction torque ``T_f`` [N m]) and switching guards are affine in ``x`` and never
depend on ``I``. The simulator, the vectorised env and the MPC all use :func:`build_modes`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import WedgeClutchParams

#: mode ids (index into :data:`MODE_KEYS`)
HOME, OPEN, SLIP_POS, SLIP_NEG, STICK = range(5)
#: short keys of the modes, by id
MODE_KEYS = ("home", "open", "slip+", "slip-", "stick")
#: MODEL.md names of the modes, by id (both slip signs are ``"slip"``)
MODE_NAMES = ("home", "open", "slip", "slip", "stick")
#: whether the plate is in contact with the wedge, by mode id
IN_CONTACT = (False, False, True, True, True)
#: state indices
TH_M, OM_M, TH_WB, OM_WB, S_CP, V_CP = range(6)
STATE_NAMES = ("theta_m", "omega_m", "theta_wb", "omega_wb", "S_cp", "v_cp")
#: maximum number of guards of any mode (guards are padded to this count)
N_GUARDS = 3
#: guard kinds (what happens when a guard rises through zero)
G_NONE, G_RELEASE, G_CONTACT, G_HOME, G_SEPARATE, G_RELSPEED, G_SLIP_POS, G_SLIP_NEG = range(8)


@dataclass(frozen=True)
class AffineMode:
    """One mode: ``x' = A x + B I + c``, outputs ``F_n = F x + f0``, ``T_f = T x + t0`` and
    guards ``g = G x + g0`` (an event fires when a guard rises through zero)."""

    A: np.ndarray  # (6, 6)
    B: np.ndarray  # (6,)
    c: np.ndarray  # (6,)
    F: np.ndarray  # (6,)
    f0: float
    T: np.ndarray  # (6,)
    t0: float
    G: np.ndarray  # (N_GUARDS, 6)
    g0: np.ndarray  # (N_GUARDS,)
    guard_kinds: tuple[int, ...]  # (N_GUARDS,)

    @property
    def augmented(self) -> np.ndarray:
        """8x8 matrix ``M`` with ``z' = M z`` for ``z = [x, I, 1]`` (current held constant)."""
        M = np.zeros((8, 8))
        M[:6, :6] = self.A
        M[:6, 6] = self.B
        M[:6, 7] = self.c
        return M


def _motor_rows(p: WedgeClutchParams, A: np.ndarray, B: np.ndarray) -> None:
    A[TH_M, OM_M] = 1.0
    A[OM_M, TH_M] = -p.k_sc / p.J_m
    A[OM_M, OM_M] = -p.c_m / p.J_m
    A[OM_M, TH_WB] = p.n * p.k_sc / p.J_m
    B[OM_M] = p.K_t / p.J_m


def _free_plate_rows(p: WedgeClutchParams, A: np.ndarray) -> None:
    A[S_CP, V_CP] = 1.0
    A[V_CP, S_CP] = -p.k_wp / p.M_cp
    A[V_CP, V_CP] = -p.c_wp / p.M_cp


def _guards(rows: list[tuple[np.ndarray, float, int]]) -> tuple[np.ndarray, np.ndarray, tuple]:
    G = np.zeros((N_GUARDS, 6))
    g0 = -np.ones(N_GUARDS)  # padded guards are constant -1: never fire
    kinds = [G_NONE] * N_GUARDS
    for i, (row, off, kind) in enumerate(rows):
        G[i], g0[i], kinds[i] = row, off, kind
    return G, g0, tuple(kinds)


def build_modes(p: WedgeClutchParams) -> tuple[AffineMode, ...]:
    """The five modes (ids ``HOME, OPEN, SLIP_POS, SLIP_NEG, STICK``) for parameters ``p``."""
    t, R, n, k = p.tan_alpha, p.R_cp, p.n, p.k_sc
    J_w, c_w, ss = p.J_w, p.c_w, p.slip_speed
    zero6 = np.zeros(6)
    modes: list[AffineMode] = []

    # net torque on the wedge from the shaft and the return spring (no contact)
    T_drive = np.zeros(6)
    T_drive[TH_M], T_drive[TH_WB] = n * k, -(n**2) * k
    T_drive0 = -R * t * p.F_rs

    # home: wedge held on its end stop, motor and plate free
    A, B, c = np.zeros((6, 6)), np.zeros(6), np.zeros(6)
    _motor_rows(p, A, B)
    _free_plate_rows(p, A)
    G, g0, kinds = _guards([(T_drive, T_drive0, G_RELEASE)])
    modes.append(AffineMode(A, B, c, zero6, 0.0, zero6, 0.0, G, g0, kinds))

    # open: wedge free, no contact
    A, B, c = np.zeros((6, 6)), np.zeros(6), np.zeros(6)
    _motor_rows(p, A, B)
    _free_plate_rows(p, A)
    A[TH_WB, OM_WB] = 1.0
    A[OM_WB] = T_drive / J_w
    A[OM_WB, OM_WB] = -c_w / J_w
    c[OM_WB] = T_drive0 / J_w
    gap = np.zeros(6)
    gap[TH_WB], gap[S_CP] = R * t, -1.0
    minus_theta = np.zeros(6)
    minus_theta[TH_WB] = -1.0
    G, g0, kinds = _guards([(gap, -p.S_wb0, G_CONTACT), (minus_theta, 0.0, G_HOME)])
    modes.append(AffineMode(A, B, c, zero6, 0.0, zero6, 0.0, G, g0, kinds))

    # slip with sign s: plate rigidly follows the wedge, F_n eliminated
    for s in (1, -1):
        e = t - s * p.mu_c
        J = J_w + e * t * R**2 * p.M_cp
        A, B, c = np.zeros((6, 6)), np.zeros(6), np.zeros(6)
        _motor_rows(p, A, B)
        A[TH_WB, OM_WB] = 1.0
        A[OM_WB, TH_M] = n * k / J
        A[OM_WB, TH_WB] = -(n**2 * k + e * t * R**2 * p.k_wp) / J
        A[OM_WB, OM_WB] = -(c_w + e * t * R**2 * p.c_wp) / J
        c[OM_WB] = (-R * t * p.F_rs + e * R * p.k_wp * p.S_wb0) / J
        A[S_CP, OM_WB] = R * t  # S_cp = R t theta_wb - S_wb0
        A[V_CP] = R * t * A[OM_WB]  # v_cp = R t omega_wb
        c[V_CP] = R * t * c[OM_WB]
        # F_n = M_cp v_cp' + c_wp v_cp + k_wp S_cp, written in the wedge coordinates
        F = p.M_cp * A[V_CP].copy()
        F[OM_WB] += p.c_wp * R * t
        F[TH_WB] += p.k_wp * R * t
        f0 = p.M_cp * c[V_CP] - p.k_wp * p.S_wb0
        rel = np.zeros(6)
        rel[OM_WB] = float(s)  # relative speed slip_speed - omega_wb changes sign
        G, g0, kinds = _guards([(-F, -f0, G_SEPARATE), (rel, -s * ss, G_RELSPEED)])
        modes.append(
            AffineMode(A, B, c, F, f0, s * p.mu_c * R * F, s * p.mu_c * R * f0, G, g0, kinds)
        )

    # stick: the wedge turns with the plate, omega_wb = slip_speed
    A, B, c = np.zeros((6, 6)), np.zeros(6), np.zeros(6)
    _motor_rows(p, A, B)
    c[TH_WB] = ss
    c[S_CP] = R * t * ss
    F = np.zeros(6)
    F[TH_WB] = p.k_wp * R * t
    f0 = p.c_wp * R * t * ss - p.k_wp * p.S_wb0
    # T_c = R t (F_n + F_rs) + c_w slip_speed - n k_sc (theta_m - n theta_wb)
    T = R * t * F - T_drive
    t0 = R * t * (f0 + p.F_rs) + c_w * ss
    lim = p.mu_s * R * F
    lim0 = p.mu_s * R * f0
    G, g0, kinds = _guards(
        [
            (T - lim, t0 - lim0, G_SLIP_POS),
            (-T - lim, -t0 - lim0, G_SLIP_NEG),
            (-F, -f0, G_SEPARATE),
        ]
    )
    modes.append(AffineMode(A, B, c, F, f0, T, t0, G, g0, kinds))
    return tuple(modes)


def slip_model_4state(
    p: WedgeClutchParams, s: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's 4-state slip model (25)-(26) with corrected coefficients.

    State ``X = [omega_m, theta_m, omega_wb, theta_wb]``; returns ``(A, B, C)`` with
    ``X' = A X + B I + C``.
    """
    full = build_modes(p)[SLIP_POS if s == 1 else SLIP_NEG]
    idx = [OM_M, TH_M, OM_WB, TH_WB]
    return full.A[np.ix_(idx, idx)].copy(), full.B[idx].copy(), full.c[idx].copy()
