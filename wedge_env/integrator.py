"""Exact, event-located integration of the hybrid wedge clutch.

With the current held over a step, every mode's flow is ``z(tau) = expm(M tau) z0`` for
``z = [x, I, 1]``. :class:`Discretisation` caches, per mode and step size, one stacked matrix
that gives in a single product the state at the end of the step AND every guard sampled at
``n_sub + 1`` points inside the step. A sign change of a sampled guard brackets a switch, which is
then refined by safeguarded Newton on the exact flow; the step continues in the new mode.

The same kernel serves :func:`wedge_env.simulate`, the single env and the vectorised env.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from .modes import (
    G_CONTACT,
    G_HOME,
    G_RELEASE,
    G_RELSPEED,
    G_SEPARATE,
    G_SLIP_NEG,
    G_SLIP_POS,
    HOME,
    IN_CONTACT,
    N_GUARDS,
    OM_WB,
    OPEN,
    S_CP,
    SLIP_NEG,
    SLIP_POS,
    STICK,
    TH_M,
    TH_WB,
    V_CP,
    AffineMode,
    build_modes,
)
from .params import WedgeClutchParams

#: guard sub-samples per 1 ms (MODEL.md asks for at least 4; chatter switches are ~0.5 ms apart)
SAMPLES_PER_MS = 8
#: event-time tolerance of the root refinement [s]
EVENT_TOL = 1e-12
#: at most this many switches inside one step (guards against Zeno behaviour)
MAX_EVENTS_PER_STEP = 200


class ZenoError(RuntimeError):
    """Raised when the hybrid model switches too often inside one step."""


def n_samples(h: float) -> int:
    """Number of guard sub-intervals used for a step of ``h`` seconds."""
    return max(4, math.ceil(h * 1e3 * SAMPLES_PER_MS - 1e-9))


@dataclass
class Discretisation:
    """Exact zero-order-hold discretisation of all modes of one parameter set.

    ``stacked(mode, h)`` is an array ``K`` of shape ``(6 + (n_sub+1) N_GUARDS, 8)`` with
    ``K @ [x, I, 1]`` = the state after ``h`` seconds, then the guards at ``tau_k = k h/n_sub``,
    ``k = 0..n_sub`` (guard-major within each sample). Cached for the nominal step size.
    """

    params: WedgeClutchParams
    modes: tuple[AffineMode, ...] = field(init=False)
    _aug: tuple[np.ndarray, ...] = field(init=False, repr=False)
    _cache: dict = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        self.modes = build_modes(self.params)
        self._aug = tuple(m.augmented for m in self.modes)

    def flow(self, mode: int, h: float) -> np.ndarray:
        """8x8 transition matrix ``expm(M h)`` of ``z = [x, I, 1]``."""
        return expm(self._aug[mode] * h)

    def stacked(self, mode: int, h: float) -> np.ndarray:
        key = (mode, h)
        K = self._cache.get(key)
        if K is None:
            K = self._build_stacked(mode, h)
            if len(self._cache) < 64:
                self._cache[key] = K
        return K

    def stacked_all(self, h: float) -> np.ndarray:
        """``(5, rows, 8)`` stacked matrices of all modes for step ``h``."""
        return np.stack([self.stacked(m, h) for m in range(len(self.modes))])

    def _build_stacked(self, mode: int, h: float) -> np.ndarray:
        m = self.modes[mode]
        n_sub = n_samples(h)
        E1 = self.flow(mode, h / n_sub)
        Ggz = np.zeros((N_GUARDS, 8))
        Ggz[:, :6] = m.G
        Ggz[:, 7] = m.g0
        rows = [None, Ggz]
        E = np.eye(8)
        for _ in range(n_sub):
            E = E1 @ E
            rows.append(Ggz @ E)
        rows[0] = self.flow(mode, h)[:6]  # the end state from one accurate expm
        return np.vstack(rows)


def output_force(modes: tuple[AffineMode, ...], mode: int, x: np.ndarray) -> float:
    """Clamp force ``F_n`` [N] (clipped at 0 against rounding) in ``mode`` at state ``x``."""
    if not IN_CONTACT[mode]:
        return 0.0
    m = modes[mode]
    return max(float(m.F @ x + m.f0), 0.0)


def output_torque(modes: tuple[AffineMode, ...], mode: int, x: np.ndarray) -> float:
    """Friction torque ``T_f`` [N m] on the wedge in ``mode`` at state ``x``."""
    m = modes[mode]
    return float(m.T @ x + m.t0)


# ------------------------------------------------------------------------ mode transitions
def _project_contact(p: WedgeClutchParams, x: np.ndarray) -> None:
    """Put the plate on the wedge: ``S_cp = R t theta_wb - S_wb0``, ``v_cp = R t omega_wb``."""
    rt = p.R_cp * p.tan_alpha
    x[S_CP] = rt * x[TH_WB] - p.S_wb0
    x[V_CP] = rt * x[OM_WB]


def _impact(p: WedgeClutchParams, x: np.ndarray, s: int) -> np.ndarray:
    """Plastic, momentum-consistent impact of the plate on the wedge for slip sign ``s``."""
    t, R = p.tan_alpha, p.R_cp
    e = t - s * p.mu_c
    y = x.copy()
    y[OM_WB] = (p.J_w * x[OM_WB] + e * R * p.M_cp * x[V_CP]) / (p.J_w + e * t * R**2 * p.M_cp)
    _project_contact(p, y)
    return y


def _enter_contact_mode(
    p: WedgeClutchParams, modes: tuple[AffineMode, ...], x: np.ndarray, via_impact: bool
) -> tuple[int, np.ndarray, str]:
    """Choose slip (either sign), stick or open when the plate meets (or stays on) the wedge.

    Returns ``(mode, x, kind)`` where kind is the event name for the transition.
    """
    ss = p.slip_speed
    rel = ss - x[OM_WB]
    s_guess = 1 if rel > 0 else -1
    y = _impact(p, x, s_guess) if via_impact else x.copy()
    rel = ss - y[OM_WB]
    if via_impact and (1 if rel > 0 else -1) != s_guess:
        y = _impact(p, x, -s_guess)  # the impact itself reversed the relative speed
        rel = ss - y[OM_WB]
    if abs(rel) <= 1e-12 * max(1.0, abs(ss)) or (via_impact and rel * (ss - x[OM_WB]) <= 0):
        mode, y = _stick_or_slip(p, modes, y)
    else:
        mode = SLIP_POS if rel > 0 else SLIP_NEG
    if output_force_raw(modes, mode, y) < 0.0:
        return OPEN, (y if via_impact else x), "separate"
    return mode, y, "contact"


def output_force_raw(modes: tuple[AffineMode, ...], mode: int, x: np.ndarray) -> float:
    m = modes[mode]
    return float(m.F @ x + m.f0)


def _stick_or_slip(
    p: WedgeClutchParams, modes: tuple[AffineMode, ...], x: np.ndarray
) -> tuple[int, np.ndarray]:
    """At zero relative speed: stick if the needed torque is within static friction, else slip."""
    y = x.copy()
    y[OM_WB] = p.slip_speed
    _project_contact(p, y)
    st = modes[STICK]
    T_c = float(st.T @ y + st.t0)
    lim = p.mu_s * p.R_cp * float(st.F @ y + st.f0)
    if T_c > lim:
        return SLIP_POS, y
    if T_c < -lim:
        return SLIP_NEG, y
    return STICK, y


def _transition(
    p: WedgeClutchParams, modes: tuple[AffineMode, ...], mode: int, kind: int, x: np.ndarray
) -> tuple[int, np.ndarray, str]:
    """New mode, state and event name when guard ``kind`` of ``mode`` fires at state ``x``."""
    if kind == G_RELEASE:
        return OPEN, x.copy(), "release"
    if kind == G_HOME:
        y = x.copy()
        y[TH_WB], y[OM_WB] = 0.0, 0.0  # plastic stop
        net = float(modes[HOME].G[0] @ y + modes[HOME].g0[0])
        return (OPEN if net > 0 else HOME), y, "home"
    if kind == G_CONTACT:
        return _enter_contact_mode(p, modes, x, via_impact=True)
    if kind == G_SEPARATE:
        return OPEN, x.copy(), "separate"
    if kind == G_RELSPEED:
        new, y = _stick_or_slip(p, modes, x)
        if new == mode:  # crossing but the torque keeps pushing the same way: it cannot re-slip
            new = SLIP_NEG if mode == SLIP_POS else SLIP_POS
        return new, y, ("stick" if new == STICK else "slip")
    if kind == G_SLIP_POS:
        return SLIP_POS, x.copy(), "slip"
    if kind == G_SLIP_NEG:
        return SLIP_NEG, x.copy(), "slip"
    raise AssertionError(f"unknown guard kind {kind}")


# ------------------------------------------------------------------------ stepping
def _refine_root(
    disc: Discretisation,
    mode: int,
    z0: np.ndarray,
    row: np.ndarray,
    ta: float,
    tb: float,
    ga: float,
    gb: float,
) -> float:
    """Root of ``g(tau) = row @ expm(M tau) z0`` in ``[ta, tb]`` with ``ga <= 0 < gb``.

    Safeguarded Newton (derivative from the exact flow) with an Illinois fallback.
    """
    M = disc._aug[mode]
    drow = row @ M  # d/dtau (row @ z(tau)) = row @ M @ z(tau)
    tau = ta - ga * (tb - ta) / (gb - ga)
    side = 0
    for _ in range(60):
        z = disc.flow(mode, tau) @ z0
        g = float(row @ z)
        if g > 0:
            tb, gb = tau, g
            if side == 1:
                ga *= 0.5
            side = 1
        else:
            ta, ga = tau, g
            if side == -1:
                gb *= 0.5
            side = -1
        if tb - ta <= EVENT_TOL:
            break
        dg = float(drow @ z)
        new = tau - g / dg if dg != 0.0 else math.nan
        if not (ta < new < tb):
            new = ta - ga * (tb - ta) / (gb - ga)
        if not (ta < new < tb):  # e.g. ga == 0 exactly (a grazing contact): bisect
            new = 0.5 * (ta + tb)
        if abs(new - tau) <= EVENT_TOL * 0.5:
            tau = new
            break
        tau = new
    # the returned time must lie where the guard has crossed (g >= 0 side) within tolerance
    return min(max(tau, ta), tb)


def first_crossing(samples: np.ndarray) -> tuple[int, int] | None:
    """Earliest sub-interval ``k`` (1-based) and guard ``j`` where a sampled guard rises through 0.

    ``samples`` has shape ``(n_sub+1, N_GUARDS)``.
    """
    up = (samples[:-1] <= 0.0) & (samples[1:] > 0.0)
    if not up.any():
        return None
    k = int(np.argmax(up.any(axis=1)))
    return k + 1, int(np.flatnonzero(up[k])[0])


def advance(
    disc: Discretisation,
    x: np.ndarray,
    mode: int,
    current: float,
    h: float,
    t0: float = 0.0,
    events: list | None = None,
) -> tuple[np.ndarray, int]:
    """Advance state ``x`` in ``mode`` by ``h`` seconds at constant ``current`` [A], exactly.

    Switches inside the step are located and the step continued in the new mode. Events are
    appended to ``events`` as ``(time, kind)`` with ``time = t0 + offset``.
    Returns ``(x_new, mode_new)``.
    """
    p, modes = disc.params, disc.modes
    done = 0.0
    z = np.empty(8)
    z[:6], z[6], z[7] = x, current, 1.0
    for _ in range(MAX_EVENTS_PER_STEP):
        rem = h - done
        K = disc.stacked(mode, rem)
        y = K @ z
        n_sub = n_samples(rem)
        samples = y[6:].reshape(n_sub + 1, N_GUARDS)
        hit = first_crossing(samples)
        if hit is None:
            return y[:6], mode
        k, _ = hit
        ta, tb = (k - 1) * rem / n_sub, k * rem / n_sub
        # refine every guard that crosses in this sub-interval; take the earliest root
        best_tau, best_j = math.inf, -1
        m = modes[mode]
        za = disc.flow(mode, ta) @ z if k > 1 else z
        for j in range(N_GUARDS):
            ga, gb = samples[k - 1, j], samples[k, j]
            if ga <= 0.0 < gb:
                row = np.zeros(8)
                row[:6], row[7] = m.G[j], m.g0[j]
                tau = ta + _refine_root(disc, mode, za, row, 0.0, tb - ta, ga, gb)
                if tau < best_tau:
                    best_tau, best_j = tau, j
        xe = (disc.flow(mode, best_tau) @ z)[:6]
        new_mode, xn, kind = _transition(p, modes, mode, m.guard_kinds[best_j], xe)
        done += best_tau
        if events is not None:
            events.append((t0 + done, kind))
        mode = new_mode
        z[:6] = xn
        if h - done <= EVENT_TOL:
            return z[:6].copy(), mode
    raise ZenoError(
        f"more than {MAX_EVENTS_PER_STEP} mode switches inside one {h:g} s step at t={t0:g} s"
    )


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
        mode, y, _ = _enter_contact_mode(p, modes, x, via_impact=False)
        return y, mode
    raise ValueError(f"start must be 'home' or 'contact', got {start!r}")
