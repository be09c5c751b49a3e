"""The hybrid automaton of the wedge clutch: its five affine modes, their guards and every
switch law, built from the parameters in ONE place.

State ``x = [theta_m, omega_m, theta_wb, omega_wb, S_cp, v_cp]`` (rad, rad/s, rad, rad/s, m, m/s),
input the motor current ``I`` [A]. In every mode ``x' = A x + B I + c``. Outputs (clamp force
``F_n`` [N], friction torque ``T_f`` [N m]) and switching guards are affine in ``x`` and never
depend on ``I``. The simulator, the vectorised env and the MPC all use :func:`build_modes`.

Switch laws (what happens when a guard rises through zero): :func:`switch_mode` dispatches on
the guard kind to :func:`home_stop`, :func:`impact` (via :func:`enter_contact`),
:func:`stick_or_slip` and :func:`project_contact` (separation, slip). :func:`initial_state`
gives the initial states. The stepping engine is :mod:`wedge_env.stepping`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import WedgeClutchParams

#: mode ids (index into :data:`MODE_KEYS`)
HOME, OPEN, SLIP_POS, SLIP_NEG, STICK = range(5)
#: short keys of the modes, by id
MODE_KEYS = ("home", "open", "slip+", "slip-", "stick")
#: docs/model.md names of the modes, by id (both slip signs are ``"slip"``)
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
    T_drive0 = -p.release_torque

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
        e = p.e(s)
        J = p.slip_inertia(s)
        A, B, c = np.zeros((6, 6)), np.zeros(6), np.zeros(6)
        _motor_rows(p, A, B)
        A[TH_WB, OM_WB] = 1.0
        A[OM_WB, TH_M] = n * k / J
        A[OM_WB, TH_WB] = -p.slip_stiffness(s) / J
        A[OM_WB, OM_WB] = -p.slip_damping(s) / J
        c[OM_WB] = (-p.release_torque + e * R * p.k_wp * p.S_wb0) / J
        A[S_CP, OM_WB] = R * t  # S_cp = R t theta_wb - S_wb0
        A[V_CP] = R * t * A[OM_WB]  # v_cp = R t omega_wb
        c[V_CP] = R * t * c[OM_WB]
        # F_n = M_cp v_cp' + c_wp v_cp + k_wp S_cp, written in the wedge coordinates
        F = p.M_cp * A[V_CP].copy()
        F[OM_WB] += p.c_wp * R * t
        F[TH_WB] += p.force_per_wedge_rad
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
    F[TH_WB] = p.force_per_wedge_rad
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


# ----------------------------------------------------------------------------- switch laws
# What happens when a guard of a mode rises through zero (docs/model.md): release from the home
# stop, contact (plastic impact with a Coulomb friction impulse), separation, stick/slip and
# the home stop. The stepping engine (:mod:`wedge_env.stepping`) locates the switches and
# calls :func:`switch_mode`; the batched locator of the vector env calls the same function.

#: a guard maximum between samples counts as a crossing only above this many roundings
GRAZE_ROUNDING = 64.0 * np.finfo(float).eps


def output_force(modes: tuple[AffineMode, ...], mode: int, x: np.ndarray) -> float:
    """Clamp force ``F_n`` [N] (clipped at 0 against rounding) in ``mode`` at state ``x``."""
    if not IN_CONTACT[mode]:
        return 0.0
    m = modes[mode]
    return max(float(m.F @ x + m.f0), 0.0)


def output_force_raw(modes: tuple[AffineMode, ...], mode: int, x: np.ndarray) -> float:
    """``F x + f0`` [N] of ``mode`` without clipping (negative: the contact cannot hold)."""
    m = modes[mode]
    return float(m.F @ x + m.f0)


# ------------------------------------------------------------------------ mode transitions
def project_contact(p: WedgeClutchParams, x: np.ndarray) -> None:
    """Put the plate on the wedge: ``S_cp = R t theta_wb - S_wb0``, ``v_cp = R t omega_wb``."""
    rt = p.R_cp * p.tan_alpha
    x[S_CP] = rt * x[TH_WB] - p.S_wb0
    x[V_CP] = rt * x[OM_WB]


def impact_state(p: WedgeClutchParams, x: np.ndarray, s: int) -> np.ndarray:
    """Plastic, momentum-consistent impact of the plate on the wedge for slip sign ``s``."""
    y = x.copy()
    y[OM_WB] = (p.J_w * x[OM_WB] + p.e(s) * p.R_cp * p.M_cp * x[V_CP]) / p.slip_inertia(s)
    project_contact(p, y)
    return y


def impact(
    p: WedgeClutchParams, modes: tuple[AffineMode, ...], x: np.ndarray
) -> tuple[int, np.ndarray]:
    """Contact mode and post-impact state when the plate meets the wedge at state ``x``.

    Plastic impact with a Coulomb friction impulse: the plate takes the wedge's axial speed,
    the friction impulse is ``s mu_c R`` times the normal impulse while sliding continues in
    the pre-impact direction ``s`` (docs/model.md's law). If that impulse would reverse the
    relative speed, the contact sticks when the needed impulse lies inside the static cone
    ``mu_s R`` (then the stick/slip choice of :func:`stick_or_slip`), else it slides the other
    way with that sign's law.
    """
    ss, w = p.slip_speed, x[OM_WB]
    s0 = 1 if ss > w else (-1 if ss < w else 0)
    if s0 != 0:
        y = impact_state(p, x, s0)
        rel = ss - y[OM_WB]
        if rel * s0 > 0:
            return (SLIP_POS if s0 > 0 else SLIP_NEG), y
        if rel == 0.0:
            return stick_or_slip(p, modes, y)
    rt, R = p.R_cp * p.tan_alpha, p.R_cp
    p_n = p.M_cp * (rt * ss - x[V_CP])  # normal impulse [N s] if the wedge sticks
    p_f = p.J_w * (ss - w) + rt * p_n  # friction impulse [N m s] needed to stick
    if p_n >= 0.0 and abs(p_f) <= p.mu_s * R * p_n:
        return stick_or_slip(p, modes, x)
    s1 = -s0 if s0 != 0 else (1 if p_f > 0 else -1)
    return (SLIP_POS if s1 > 0 else SLIP_NEG), impact_state(p, x, s1)


def enter_contact(
    p: WedgeClutchParams, modes: tuple[AffineMode, ...], x: np.ndarray, via_impact: bool
) -> tuple[int, np.ndarray, str]:
    """Choose slip (either sign), stick or open when the plate meets (or is placed on) the wedge.

    ``via_impact``: apply :func:`impact` (a contact event); else the plate is placed on the
    wedge at the wedge's speed (initial states). Returns ``(mode, x, kind)``: kind
    ``"contact"``, or ``"separate"`` when the contact force would be negative (the plate
    touches and leaves at once; the mode is then ``open`` with the post-impact speeds).
    """
    if via_impact:
        mode, y = impact(p, modes, x)
    else:
        rel = p.slip_speed - x[OM_WB]
        if abs(rel) <= 1e-12 * max(1.0, abs(p.slip_speed)):
            mode, y = stick_or_slip(p, modes, x)
        else:
            y = x.copy()
            project_contact(p, y)
            mode = SLIP_POS if rel > 0 else SLIP_NEG
    if output_force_raw(modes, mode, y) < 0.0:
        return OPEN, (y if via_impact else x.copy()), "separate"
    return mode, y, "contact"


def stick_or_slip(
    p: WedgeClutchParams, modes: tuple[AffineMode, ...], x: np.ndarray
) -> tuple[int, np.ndarray]:
    """At zero relative speed: stick if the needed torque is within static friction, else slip.

    Returns the mode and the state with ``omega_wb = slip_speed`` and the plate on the wedge.
    """
    y = x.copy()
    y[OM_WB] = p.slip_speed
    project_contact(p, y)
    st = modes[STICK]
    T_c = float(st.T @ y + st.t0)
    lim = p.mu_s * p.R_cp * float(st.F @ y + st.f0)
    if T_c > lim:
        return SLIP_POS, y
    if T_c < -lim:
        return SLIP_NEG, y
    return STICK, y


def home_stop(modes: tuple[AffineMode, ...], x: np.ndarray) -> tuple[int, np.ndarray]:
    """The wedge reaches its home stop (``theta_wb`` falls to 0): a plastic stop. The wedge
    stays there (``home``) unless the net torque already pushes it off again (``open``)."""
    y = x.copy()
    y[TH_WB], y[OM_WB] = 0.0, 0.0
    G, g0 = modes[HOME].G[0], modes[HOME].g0[0]
    net = float(G @ y + g0)  # net torque on the wedge [N m]
    noise = GRAZE_ROUNDING * float(np.abs(G) @ np.abs(y) + abs(g0))
    return (OPEN if net > noise else HOME), y


def switch_mode(
    p: WedgeClutchParams, modes: tuple[AffineMode, ...], mode: int, kind: int, x: np.ndarray
) -> tuple[int, np.ndarray, list[str]]:
    """New mode, state and event names when guard ``kind`` of ``mode`` fires at state ``x``."""
    if kind == G_RELEASE:
        return OPEN, x.copy(), ["release"]
    if kind == G_HOME:
        new, y = home_stop(modes, x)
        return new, y, ["home"]
    if kind == G_CONTACT:
        new, y, name = enter_contact(p, modes, x, via_impact=True)
        return new, y, [name]
    if kind == G_SEPARATE:
        y = x.copy()
        project_contact(p, y)  # drop rounding drift of the plate copy: the gap starts at 0
        return OPEN, y, ["separate"]
    if kind == G_RELSPEED:
        new, y = stick_or_slip(p, modes, x)
        if new == mode:
            # Rising through zero relative speed in slip s means the needed torque is inside
            # the dynamic cone on that side; only rounding on the cone boundary lands here.
            new = STICK
        names = ["stick" if new == STICK else "slip"]
    elif kind in (G_SLIP_POS, G_SLIP_NEG):
        new, y, names = (SLIP_POS if kind == G_SLIP_POS else SLIP_NEG), x.copy(), ["slip"]
        project_contact(p, y)
    else:
        raise AssertionError(f"unknown guard kind {kind}")
    if output_force_raw(modes, new, y) < 0.0:  # the new contact mode cannot push: it separates
        return OPEN, y, [*names, "separate"]
    return new, y, names


def initial_state(p: WedgeClutchParams, start: str) -> tuple[np.ndarray, int]:
    """Initial state and mode: ``"home"`` (all zero, wedge on its stop) or ``"contact"``
    (wedge at the contact angle, motor unloaded, at rest, plate at rest at 0)."""
    x = np.zeros(6)
    if start == "home":
        return x, HOME
    if start == "contact":
        x[TH_WB] = p.theta_contact
        x[TH_M] = p.n * x[TH_WB]
        modes = build_modes(p)
        mode, y, _ = enter_contact(p, modes, x, via_impact=False)
        return y, mode
    raise ValueError(f"start must be 'home' or 'contact', got {start!r}")
