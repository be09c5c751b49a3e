"""Prediction models of the MPC: the simulator's own mode matrices, reduced and discretised.

Every matrix here comes from :func:`wedge_env.modes.build_modes` through
:class:`wedge_env.integrator.Discretisation` (exact zero-order hold): there is no second copy of
the equations. The MPC works on the 4 states ``xr = [theta_m, omega_m, theta_wb, omega_wb]``
(rad, rad/s, rad, rad/s). That reduction is exact for the modes it uses: in ``home``, ``open`` and
``slip`` the rows of these four states do not depend on the plate states ``S_cp, v_cp`` (in slip
the plate is rigidly attached and eliminated; when open it does not act on the wedge).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from wedge_env.integrator import Discretisation
from wedge_env.modes import HOME, OM_M, OM_WB, OPEN, SLIP_POS, TH_M, TH_WB
from wedge_env.params import WedgeClutchParams

#: indices of the reduced state in the full 6-state
REDUCED = (TH_M, OM_M, TH_WB, OM_WB)
NX = len(REDUCED)


@dataclass(frozen=True)
class DiscreteModel:
    """``xr+ = A xr + B I + c`` over one step of ``h`` seconds, and the clamp force
    ``F_n = C xr + f0`` [N] (meaningful in slip only; zero rows otherwise)."""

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


def discrete_model(disc: Discretisation, mode: int, h: float) -> DiscreteModel:
    """Exact ZOH model of ``mode`` over ``h`` seconds, reduced to :data:`REDUCED`."""
    if mode not in (HOME, OPEN, SLIP_POS):
        raise ValueError(f"the MPC models only home, open and slip+ (got mode id {mode})")
    if not h > 0:
        raise ValueError(f"step h must be > 0, got {h!r}")
    Phi = disc.flow(mode, h)
    idx = list(REDUCED)
    other = [i for i in range(6) if i not in REDUCED]
    leak = np.abs(Phi[np.ix_(idx, other)]).max()
    if leak > 1e-12:  # the reduction must be exact
        raise AssertionError(f"mode {mode} couples the plate into the reduced state ({leak:g})")
    m = disc.modes[mode]
    return DiscreteModel(
        mode=mode,
        h=float(h),
        A=Phi[np.ix_(idx, idx)].copy(),
        B=Phi[idx, 6].copy(),
        c=Phi[idx, 7].copy(),
        C=m.F[idx].copy(),
        f0=float(m.f0),
    )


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
    """The MPC's models of one parameter set: slip (``slip``, step ``dt``), open mode at the
    control step (``open_dt``, for the estimator) and at the coarse fill step (``open_fill``),
    and home (``home_dt``)."""

    params: WedgeClutchParams
    slip: DiscreteModel
    open_dt: DiscreteModel
    home_dt: DiscreteModel
    open_fill: DiscreteModel

    @classmethod
    def build(cls, params: WedgeClutchParams, dt: float, fill_dt: float) -> PredictionModels:
        disc = Discretisation(params)
        return cls(
            params=params,
            slip=discrete_model(disc, SLIP_POS, dt),
            open_dt=discrete_model(disc, OPEN, dt),
            home_dt=discrete_model(disc, HOME, dt),
            open_fill=discrete_model(disc, OPEN, fill_dt),
        )

    def for_mode(self, mode: int) -> DiscreteModel:
        """The control-step model of ``mode`` (stick and slip- fall back to slip+)."""
        if mode == HOME:
            return self.home_dt
        if mode == OPEN:
            return self.open_dt
        return self.slip
