"""Prediction models of the MPC: the simulator's own mode matrices, reduced and discretised.

Every matrix here comes from :func:`wedge_env.modes.build_modes` through
:class:`wedge_env.stepping.Discretisation` (exact zero-order hold): there is no second copy of
the equations. The MPC works on the 4 states ``xr = [theta_m, omega_m, theta_wb, omega_wb]``
(rad, rad/s, rad, rad/s). The reduction is exact in every mode: in ``home`` and ``open`` the
rows of these four states do not depend on the plate states ``S_cp, v_cp`` (the plate does not
act on the wedge); in ``slip+``/``slip-`` the plate is rigidly attached and eliminated; in
``stick`` the wedge turns with the friction plate, so that mode lives on ``omega_wb =
slip_speed``: its state is ``[theta_m, omega_m, theta_wb]``, its clamp force depends on
``theta_wb`` alone, and its 4-state model maps any ``xr`` onto the manifold (``omega_wb+ =
slip_speed``). :func:`reduce_flow` checks these properties on the simulator's own flow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from wedge_env.modes import (
    HOME,
    OM_M,
    OM_WB,
    OPEN,
    SLIP_NEG,
    SLIP_POS,
    STICK,
    TH_M,
    TH_WB,
    AffineMode,
    project_contact,
    stick_or_slip,
)
from wedge_env.params import WedgeClutchParams
from wedge_env.stepping import Discretisation, flows

#: indices of the reduced state in the full 6-state
REDUCED = (TH_M, OM_M, TH_WB, OM_WB)
NX = len(REDUCED)
#: modes of the reduced state: the MPC has a model of every mode
MODES = (HOME, OPEN, SLIP_POS, SLIP_NEG, STICK)
#: the contact modes whose models the tracking QP predicts with (a stick is predicted with the
#: slip it will break into: its force does not respond to the current)
ENGAGED = (SLIP_POS, SLIP_NEG)
_I_OMWB = REDUCED.index(OM_WB)


@dataclass(frozen=True)
class DiscreteModel:
    """``xr+ = A xr + B I + c`` over one step of ``h`` seconds, and the clamp force
    ``F_n = C xr + f0`` [N] (meaningful in contact only; zero rows otherwise)."""

    mode: int
    h: float
    A: np.ndarray  # (4, 4)
    B: np.ndarray  # (4,)
    c: np.ndarray  # (4,)
    C: np.ndarray  # (4,) force output row
    f0: float

    def step(self, x: np.ndarray, current: float) -> np.ndarray:
        """Next reduced state for current ``current`` [A] held over the step."""
        return self.A @ x + self.B * current + self.c


def reduce_state(x: np.ndarray) -> np.ndarray:
    """The 4 MPC states of a full 6-state ``x``."""
    return np.asarray(x, dtype=float)[list(REDUCED)]


def full_state(p: WedgeClutchParams, xr: np.ndarray) -> np.ndarray:
    """The 6-state of a reduced ``xr`` in contact: the plate on the wedge [SI]."""
    x = np.zeros(6)
    x[list(REDUCED)] = xr
    project_contact(p, x)
    return x


def reduce_flow(
    mode: int, Phi: np.ndarray, am: AffineMode, slip_speed: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, c)`` of the reduced state from the 8x8 flow ``Phi`` of ``z = [x, I, 1]`` over
    one step of ``mode`` (whose matrices are ``am``), checking that the reduction is exact.

    In ``stick`` the flow is composed with the projection ``omega_wb := slip_speed`` onto the
    mode's manifold; exact because stick's dynamics do not read ``omega_wb`` and keep it."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    idx = list(REDUCED)
    other = [i for i in range(6) if i not in REDUCED]
    leak = np.abs(Phi[np.ix_(idx, other)]).max()
    if leak > 1e-12:  # the reduced rows must not read the plate
        raise AssertionError(f"mode {mode} couples the plate into the reduced state ({leak:g})")
    if mode == STICK:
        keep = np.zeros(8)
        keep[OM_WB] = 1.0
        if np.any(am.A[:, OM_WB]) or not np.array_equal(Phi[OM_WB], keep):
            raise AssertionError("stick must neither read nor change omega_wb")
        onto = np.eye(8)  # z -> z with omega_wb = slip_speed
        onto[OM_WB, OM_WB], onto[OM_WB, 7] = 0.0, slip_speed
        Phi = Phi @ onto
    return Phi[np.ix_(idx, idx)].copy(), Phi[idx, 6].copy(), Phi[idx, 7].copy()


def discrete_model(disc: Discretisation, mode: int, h: float) -> DiscreteModel:
    """Exact ZOH model of ``mode`` (any of :data:`MODES`) over ``h`` seconds, reduced to
    :data:`REDUCED` (see the module docstring for stick)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES} (home..stick), got {mode!r}")
    if not h > 0:
        raise ValueError(f"step h must be > 0, got {h!r}")
    return reduced_model(disc.modes[mode], mode, h, disc.params.slip_speed, disc.flow(mode, h))


def reduced_model(
    am: AffineMode, mode: int, h: float, slip_speed: float, Phi: np.ndarray | None = None
) -> DiscreteModel:
    """:func:`discrete_model` of the mode ``mode`` with matrices ``am`` (from
    :func:`wedge_env.modes.build_modes`) from its flow ``Phi`` over ``h`` [s] (default: the
    engine's, :func:`wedge_env.stepping.flows`, as ``Discretisation.flow`` gives it)."""
    if Phi is None:
        Phi = flows(am.augmented, h)
    A, B, c = reduce_flow(mode, Phi, am, slip_speed)
    idx = list(REDUCED)
    return DiscreteModel(mode=mode, h=float(h), A=A, B=B, c=c, C=am.F[idx].copy(), f0=float(am.f0))


def contact_mode(
    p: WedgeClutchParams,
    modes: tuple[AffineMode, ...],
    prev: int,
    xr: np.ndarray,
    speed_band: float = 0.0,
) -> int:
    """The contact mode (``SLIP_POS``, ``SLIP_NEG`` or ``STICK``) of an estimate ``xr`` in
    contact after the mode ``prev``, by the automaton's own switch laws with a hysteresis of
    ``speed_band`` [rad/s] on the relative speed for a noisy estimate (0: the simulator's law).

    A slip of sign ``s`` lasts until ``s (slip_speed - omega_wb)`` falls below ``-speed_band``;
    entering contact (``prev`` not in contact) with a relative speed beyond the band slides
    that way; otherwise (a stick, or zero relative speed) the static friction decides
    (:func:`wedge_env.modes.stick_or_slip`: stick while the torque needed ``|T_c| <= mu_s R
    F_n``, else the slip it breaks into)."""
    rel = p.slip_speed - float(xr[_I_OMWB])
    if prev in ENGAGED:
        s = 1 if prev == SLIP_POS else -1
        if s * rel > -speed_band:
            return prev
    elif prev != STICK and abs(rel) > speed_band:
        return SLIP_POS if rel > 0 else SLIP_NEG
    return stick_or_slip(p, modes, full_state(p, xr))[0]


def steady_state(
    model: DiscreteModel,
    value: float,
    w: np.ndarray | None = None,
    row: np.ndarray | None = None,
    off: float | None = None,
) -> tuple[np.ndarray, float]:
    """Equilibrium ``(xr, I)`` of ``model`` with additive state disturbance ``w`` (4,) at which
    the output ``row xr + off`` equals ``value``: ``x = A x + B I + c + w``. The default output
    is the clamp force ``C xr + f0`` [N]."""
    if model.mode == STICK:
        raise ValueError("stick has no equilibrium target: its force does not respond to I")
    w = np.zeros(NX) if w is None else np.asarray(w, dtype=float)
    row = model.C if row is None else np.asarray(row, dtype=float)
    off = model.f0 if off is None else float(off)
    M = np.zeros((NX + 1, NX + 1))
    M[:NX, :NX] = model.A - np.eye(NX)
    M[:NX, NX] = model.B
    M[NX, :NX] = row
    rhs = np.concatenate([-model.c - w, [value - off]])
    sol = np.linalg.solve(M, rhs)
    return sol[:NX], float(sol[NX])


def steady_state_map(
    model: DiscreteModel, row: np.ndarray | None = None, off: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Affine map of the equilibrium: ``[xr; I] = S @ [value, w] + s0`` (see
    :func:`steady_state`). Returns ``(S (5, 5), s0 (5,))``."""
    x0, u0 = steady_state(model, 0.0, None, row, off)
    s0 = np.concatenate([x0, [u0]])
    cols = []
    for j in range(NX + 1):
        v = np.zeros(NX + 1)
        v[j] = 1.0
        xj, uj = steady_state(model, v[0], v[1:], row, off)
        cols.append(np.concatenate([xj, [uj]]) - s0)
    return np.column_stack(cols), s0


def lqr(model: DiscreteModel, Q: np.ndarray, R: float) -> tuple[np.ndarray, np.ndarray]:
    """Infinite-horizon discrete LQR of ``(A, B)``: Riccati solution ``P`` (4, 4) and gain
    ``K`` (4,) with ``I = I_ss - K (xr - xr_ss)``."""
    B = model.B.reshape(-1, 1)
    P = solve_discrete_are(model.A, B, Q, np.array([[R]]))
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ model.A).ravel()
    return P, K


@dataclass(frozen=True)
class PredictionModels:
    """The MPC's models of one parameter set: the control-step (``dt``) models of every mode
    (``slip`` = slip+, ``slip_neg``, ``stick``, ``open_dt``, ``home_dt``; :meth:`for_mode`), the
    open mode at the coarse fill step (``open_fill``), and the simulator's modes (``modes``,
    for the switch laws)."""

    params: WedgeClutchParams
    slip: DiscreteModel
    open_dt: DiscreteModel
    home_dt: DiscreteModel
    open_fill: DiscreteModel
    slip_neg: DiscreteModel
    stick: DiscreteModel
    modes: tuple[AffineMode, ...]

    @classmethod
    def build(cls, params: WedgeClutchParams, dt: float, fill_dt: float) -> PredictionModels:
        disc = Discretisation(params)
        return cls(
            params=params,
            slip=discrete_model(disc, SLIP_POS, dt),
            open_dt=discrete_model(disc, OPEN, dt),
            home_dt=discrete_model(disc, HOME, dt),
            open_fill=discrete_model(disc, OPEN, fill_dt),
            slip_neg=discrete_model(disc, SLIP_NEG, dt),
            stick=discrete_model(disc, STICK, dt),
            modes=disc.modes,
        )

    def for_mode(self, mode: int) -> DiscreteModel:
        """The control-step model of ``mode`` (any of :data:`MODES`)."""
        models = {
            HOME: self.home_dt,
            OPEN: self.open_dt,
            SLIP_POS: self.slip,
            SLIP_NEG: self.slip_neg,
            STICK: self.stick,
        }
        if mode not in models:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        return models[mode]
