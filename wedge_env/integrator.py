"""The stepping engine: exact, event-located integration of the hybrid wedge clutch.

With the current held over a step, every mode's flow is ``z(tau) = expm(M tau) z0`` for
``z = [x, I, 1]``. :class:`Discretisation` caches, per mode and step size, kernels that give in
a single product the state at the end of the step AND every guard and its time derivative sampled
at ``n_sub + 1`` points inside the step (sub-intervals short against the fastest mode).

A switch is found in a sub-interval either by a sign change of a sampled guard or, when a guard
has a local maximum between two negative samples that may reach zero (a graze: stick-slip
chatter makes these common), by locating that maximum on the exact flow. The root is then refined
by safeguarded Newton on the exact flow, the transition law of docs/model.md is applied, and the
step continues in the new mode on the same sub-interval grid. The modes, guards and switch laws
are those of the hybrid automaton, :mod:`wedge_env.modes`.

The same engine serves :func:`wedge_env.simulate`, both envs (their one-product fast path,
:mod:`wedge_env.batch`, falls back to :func:`advance`) and the MPC's prediction model
(:class:`Discretisation`). The work of one step is bounded: at most
:data:`MAX_SUB_INTERVALS` guard sub-intervals (else ``ValueError``) and
:data:`MAX_EVENTS_PER_STEP` switches (else :class:`ZenoError`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .modes import (
    G_NONE,
    GRAZE_ROUNDING,
    MODE_KEYS,
    N_GUARDS,
    AffineMode,
    build_modes,
    impact,
    initial_state,
    output_force,
    output_force_raw,
    stick_or_slip,
    switch_mode,
)
from .params import WedgeClutchParams

#: guard sub-samples per 1 ms (docs/model.md asks for at least 4; chatter switches come ~0.5 ms
#: apart)
SAMPLES_PER_MS = 8
#: largest phase [rad] of the fastest mode over one guard sub-interval
MAX_SUB_PHASE = 1.0
#: event-time tolerance of the root refinement [s]
EVENT_TOL = 1e-12
#: at most this many switches inside one step (guards against Zeno behaviour)
MAX_EVENTS_PER_STEP = 200
#: largest balanced norm times sub-interval length: the local Taylor series converges fast
TAYLOR_RADIUS = 2.5
#: highest Taylor order kept for the flow inside a sub-interval
TAYLOR_MAX_ORDER = 40
#: kernels cached per Discretisation (nominal step sizes; remainders reuse them)
MAX_CACHED_KERNELS = 256
#: most guard sub-intervals of one step: bounds the work and memory of a step (a larger count
#: means a step far longer than the fastest mode: refused with a ValueError)
MAX_SUB_INTERVALS = 1024
#: per-mode caches of partial kernels (``tail``/``screen``) are kept up to this many
#: sub-intervals (their memory grows with the square of the count)
MAX_CACHED_SUB = 64


class ZenoError(RuntimeError):
    """Raised when the hybrid model switches too often inside one step."""


def n_samples(h: float, rate: float = 0.0) -> int:
    """Number of guard sub-intervals for a step of ``h`` seconds: at least 4, at least
    ``SAMPLES_PER_MS`` per ms, and at least ``h rate / MAX_SUB_PHASE`` (``rate`` [1/s]: how
    fast the fastest mode turns, see :attr:`Discretisation.rate`). More than
    :data:`MAX_SUB_INTERVALS` raises ``ValueError`` (the step is too long)."""
    n = _check_sub_count(h * 1e3 * SAMPLES_PER_MS, h, "SAMPLES_PER_MS per ms")
    n = max(4, n)
    if rate > 0.0:
        n = max(
            n, _check_sub_count(h * rate / MAX_SUB_PHASE, h, f"the fastest mode, {rate:.3g} 1/s")
        )
    return n


def _check_sub_count(need: float, h: float, why: str) -> int:
    """``ceil(need)`` sub-intervals, or ValueError naming the step ``h`` when over the cap."""
    if not need <= MAX_SUB_INTERVALS + 1e-9:  # also NaN and inf
        raise ValueError(
            f"a step of h={h:g} s needs {need:.3g} guard sub-intervals ({why}), more than "
            f"MAX_SUB_INTERVALS={MAX_SUB_INTERVALS}: use a shorter step (dt / control_dt) or "
            "parameters with slower dynamics (the fastest mode is set by k_wp, k_sc, c_wp, c_m, "
            "M_cp, J_m, J_w)"
        )
    return math.ceil(need - 1e-9)


def taylor_order(nu: float) -> int:
    """Highest Taylor order kept for a local flow of norm ``nu`` (terms ``nu^k / k!``): the
    first whose term falls below 1e-18, at most :data:`TAYLOR_MAX_ORDER`."""
    order, term = 1, nu
    while order < TAYLOR_MAX_ORDER and term > 1e-18:
        order += 1
        term *= nu / order
    return order


# Pade(13) coefficients and the norm bound of Higham (2005) for the scaling and squaring expm
_PADE13 = (
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
    40840800.0, 960960.0, 16380.0, 182.0, 1.0,
)  # fmt: skip
_THETA13 = 5.371920351148152


def expm_pade(A: np.ndarray) -> np.ndarray:
    """``expm(A)`` of a small matrix, or of each of a stack ``(..., m, m)``: scaling and squaring
    with Pade(13), numpy only (no threaded BLAS calls: ``scipy.linalg.expm`` can take
    milliseconds on a busy machine). The one matrix exponential of the package: the
    :class:`Discretisation` (on balanced matrices) and the batched kernels of the vector env."""
    if A.ndim == 2:
        nrm = float(np.abs(A).sum(axis=0).max())
        s = max(0, math.ceil(math.log2(nrm / _THETA13))) if nrm > _THETA13 else 0
        A = A / 2.0**s
        s_each = None
    else:
        nrm = np.abs(A).sum(axis=-2).max(axis=-1)
        over = nrm > _THETA13
        s_each = np.zeros(nrm.shape, dtype=np.int64)
        s_each[over] = np.ceil(np.log2(nrm[over] / _THETA13)).astype(np.int64)
        s = int(s_each.max(initial=0))
        A = A / (2.0**s_each)[..., None, None]
    b = _PADE13
    ident = np.eye(A.shape[-1])
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2
             + b[1] * ident)  # fmt: skip
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2
    V = V + b[0] * ident
    E = np.linalg.solve(V - U, V + U)
    if s_each is None:
        for _ in range(s):
            E = E @ E
        return E
    for i in range(s):
        E = np.where((s_each > i)[..., None, None], E @ E, E)
    return E


@dataclass
class _Kernel:
    """Cached discretisation of one mode for one step size ``h``."""

    n_sub: int
    delta: float  # sub-interval length [s]
    powers: list[np.ndarray]  # E^k, E = expm(M delta), k = 0..n_sub (E^n_sub = expm(M h))
    rows: np.ndarray  # (2 N_GUARDS, 8): guards then guard rates, acting on z
    taylor: np.ndarray  # (order+1, 8, 8): M^k / k!, the local flow on one sub-interval
    k: np.ndarray  # 0..order as floats
    tails: dict[int, np.ndarray] = field(default_factory=dict)
    screens: dict[int, np.ndarray] = field(default_factory=dict)

    def tail(self, j: int) -> np.ndarray:
        """``(6 + 2 N_GUARDS (j+1), 8)``: end state after ``j`` sub-intervals, then guards and
        guard rates at the ``j + 1`` samples (sample-major)."""
        T = self.tails.get(j)
        if T is None:
            blocks = [self.powers[j][:6]]
            blocks += [self.rows @ self.powers[k] for k in range(j + 1)]
            T = np.vstack(blocks)
            if self.n_sub <= MAX_CACHED_SUB or j == self.n_sub:
                self.tails[j] = T
        return T

    def screen(self, j: int) -> np.ndarray:
        """``(6 + 2 N_GUARDS (j+1), 8)``: end state after ``j`` sub-intervals, then the bounds
        ``g + 2 delta d`` and ``g - 2 delta d`` of the guards ``g`` with rates ``d`` at the
        samples: if none is positive, no guard can reach zero in the step (:func:`_flagged`)."""
        S = self.screens.get(j)
        if S is None:
            g, d = self.rows[:N_GUARDS], self.rows[N_GUARDS:]
            c = 2.0 * self.delta
            up = np.vstack([(g + c * d) @ P for P in self.powers[: j + 1]])
            down = np.vstack([(g - c * d) @ P for P in self.powers[: j + 1]])
            S = np.vstack([self.powers[j][:6], up, down])
            if self.n_sub <= MAX_CACHED_SUB or j == self.n_sub:
                self.screens[j] = S
        return S


@dataclass
class Discretisation:
    """Exact zero-order-hold discretisation of all modes of one parameter set.

    ``stacked(mode, h)`` is an array ``K`` of shape ``(6 + (n_sub+1) N_GUARDS, 8)`` with
    ``K @ [x, I, 1]`` = the state after ``h`` seconds, then the guards at ``tau_k = k h/n_sub``,
    ``k = 0..n_sub`` (guard-major within each sample). Cached per step size.

    Internally every mode matrix is balanced by a diagonal similarity of powers of two, which
    makes the flow over one guard sub-interval an entire series of small norm (at most
    ``TAYLOR_RADIUS``): inside a sub-interval, states and guards are evaluated from that
    series (exact to rounding), without a matrix exponential per evaluation.
    """

    params: WedgeClutchParams
    modes: tuple[AffineMode, ...] = field(init=False)
    _aug: tuple[np.ndarray, ...] = field(init=False, repr=False)
    _bal: tuple[tuple[np.ndarray, np.ndarray], ...] = field(init=False, repr=False)
    _held: tuple[np.ndarray, ...] = field(init=False, repr=False)
    _taylor: tuple[np.ndarray, ...] = field(init=False, repr=False)
    _guard_rows: tuple[np.ndarray, ...] = field(init=False, repr=False)
    _rate: float = field(init=False, repr=False)
    _cache: dict = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        from scipy.linalg import matrix_balance  # lazy: scipy.linalg is slow to import

        self.modes = build_modes(self.params)
        self._aug = tuple(m.augmented for m in self.modes)
        if not all(np.isfinite(M).all() for M in self._aug):
            raise ValueError(
                f"the parameters give non-finite mode matrices (an overflow: check the "
                f"inertias, masses and stiffnesses): {self.params}"
            )
        rows, bal, taylor = [], [], []
        for m, M in zip(self.modes, self._aug, strict=True):
            g = np.zeros((N_GUARDS, 8))
            g[:, :6] = m.G
            g[:, 7] = m.g0
            rows.append(np.vstack([g, g @ M]))  # guards and their time derivatives
            Mb, (sc, _) = matrix_balance(M, permute=False, separate=True)
            bal.append((Mb, sc))
            P = [np.eye(8)]
            with np.errstate(over="ignore", invalid="ignore"):  # too fast: n_sub refuses it
                for k in range(1, TAYLOR_MAX_ORDER + 1):
                    P.append(P[-1] @ Mb / k)
            # back to the original coordinates: exact, the scaling is by powers of two
            taylor.append(np.array(P) * sc[None, :, None] / sc[None, None, :])
        self._guard_rows = tuple(rows)
        self._held = tuple(np.flatnonzero(~M.any(axis=1)) for M in self._aug)
        self._bal = tuple(bal)
        self._taylor = tuple(taylor)
        # the largest balanced 1-norm bounds the Taylor terms of the flow [1/s]
        self._norm = max(float(np.abs(Mb).sum(axis=0).max()) for Mb, _ in bal)
        self._rate = max(float(np.max(np.abs(np.linalg.eigvals(M)))) for M in self._aug)

    @property
    def rate(self) -> float:
        """Largest eigenvalue modulus of all modes [1/s] (the fastest mode)."""
        return self._rate

    def n_sub(self, h: float) -> int:
        """Guard sub-intervals used by :func:`advance` for a step of ``h`` seconds: those of
        :func:`n_samples`, and short enough for the local Taylor series."""
        taylor = _check_sub_count(h * self._norm / TAYLOR_RADIUS, h, "the local Taylor series")
        return max(n_samples(h, self._rate), taylor)

    def flow(self, mode: int, h: float) -> np.ndarray:
        """8x8 transition matrix ``expm(M h)`` of ``z = [x, I, 1]``."""
        Mb, sc = self._bal[mode]
        E = expm_pade(Mb * h) * sc[:, None] / sc[None, :]
        held = self._held[mode]
        E[held] = np.eye(8)[held]  # coordinates without dynamics stay exactly where they are
        return E

    def guard_rows(self, mode: int) -> np.ndarray:
        """``(2 N_GUARDS, 8)``: rows giving the guards and their time derivatives from ``z``."""
        return self._guard_rows[mode]

    def kernel(self, mode: int, h: float) -> _Kernel:
        """The cached kernel of ``mode`` for steps of ``h`` seconds (see :func:`advance`)."""
        key = (mode, h)
        kern = self._cache.get(key)
        if kern is None:
            n_sub = self.n_sub(h)
            delta = h / n_sub
            E = self.flow(mode, delta)
            powers = [np.eye(8), E]
            for _ in range(n_sub - 2):
                powers.append(E @ powers[-1])
            if n_sub > 1:
                powers.append(self.flow(mode, h))  # the end state from one accurate expm
            order = taylor_order(self._norm * delta)  # nu <= TAYLOR_RADIUS
            kern = _Kernel(
                n_sub,
                delta,
                powers[: n_sub + 1],
                self._guard_rows[mode],
                self._taylor[mode][: order + 1],
                np.arange(order + 1, dtype=float),
            )
            if len(self._cache) < MAX_CACHED_KERNELS:
                self._cache[key] = kern
        return kern

    def stacked(self, mode: int, h: float) -> np.ndarray:
        """End state and guard samples of ``mode`` for a step ``h`` (layout in the class doc)."""
        kern = self.kernel(mode, h)
        g = self._guard_rows[mode][:N_GUARDS]
        return np.vstack([kern.powers[-1][:6]] + [g @ P for P in kern.powers])

    def stacked_all(self, h: float) -> np.ndarray:
        """``(5, rows, 8)`` stacked matrices of all modes for step ``h``."""
        return np.stack([self.stacked(m, h) for m in range(len(self.modes))])


# ------------------------------------------------------------------------ root location
def _peval(c: list[float], tau: float) -> tuple[float, float]:
    """Value and derivative of ``sum_k c[k] tau^k`` (Horner)."""
    p = dp = 0.0
    for ck in reversed(c):
        dp = dp * tau + p
        p = p * tau + ck
    return p, dp


def poly_root(c: list[float], ta: float, tb: float, ga: float, gb: float) -> float:
    """Root of the polynomial ``c`` in ``[ta, tb]`` with ``ga <= 0 < gb`` (its values there).

    Newton safeguarded by bisection (the bracket always keeps ``g(ta) <= 0 < g(tb)``). A left
    end exactly on zero (a touch) starts from the midpoint so it cannot be taken for the root.
    """
    tau = ta - ga * (tb - ta) / (gb - ga) if ga < 0.0 else 0.5 * (ta + tb)
    step_old = tb - ta
    for _ in range(200):
        g, dg = _peval(c, tau)
        if g > 0.0:
            tb = tau
        else:
            ta = tau
        if tb - ta <= EVENT_TOL:
            return tb
        new = tau - g / dg if dg != 0.0 else math.nan
        if not (ta < new < tb) or abs(2.0 * g) > abs(step_old * dg):
            new = 0.5 * (ta + tb)
        step_old = abs(new - tau)
        if step_old <= 0.25 * EVENT_TOL:
            return min(max(new, ta), tb)
        tau = new
    return tb


class _Local:
    """The exact flow of one mode from ``z_a`` over one sub-interval, as its Taylor series
    ``z(tau) = sum_k tau^k W[k]`` (converged to rounding: see ``TAYLOR_RADIUS``)."""

    __slots__ = ("W", "k")

    def __init__(self, kern: _Kernel, za: np.ndarray) -> None:
        self.W = kern.taylor @ za  # (order + 1, 8)
        self.k = kern.k

    def state(self, tau: float) -> np.ndarray:
        return (tau**self.k) @ self.W

    def poly(self, row: np.ndarray) -> list[float]:
        return (self.W @ row).tolist()


def _root_in(
    loc: _Local,
    row: np.ndarray,
    length: float,
    ga: float,
    gb: float,
    da: float,
    db: float,
) -> float | None:
    """Earliest time in ``[0, length]`` where the guard ``row`` rises through zero on the local
    flow ``loc``; ``None`` if it does not. ``ga, gb, da, db`` (sampled values and rates at both
    ends) only screen: the answer comes from the series."""
    if not may_cross(length, ga, gb, da, db):
        return None  # no sign change, and the rates keep any maximum in between below zero
    c = loc.poly(row)
    absrow = np.abs(row)
    # rounding level of the guard over the interval: the size of the terms of its series
    tol0 = GRAZE_ROUNDING * float(np.abs(loc.W) @ absrow @ (length**loc.k))
    if c[0] > tol0:
        return 0.0  # already across (a state that entered the mode over the guard)
    if c[0] >= -tol0:
        # on zero within rounding (e.g. a guard touched by the last switch): look for the
        # crossing of a level just above the rounding instead, so noise cannot fire it
        c[0] -= 2.0 * tol0
    dc = [k * ck for k, ck in enumerate(c)][1:]
    ga, da = c[0], dc[0]
    gb, db = _peval(c, length)
    if gb > 0.0:
        if da <= 0.0 < db:  # falling first: the crossing comes after the minimum
            t_min = poly_root(dc, 0.0, length, da, db)
            g_min = _peval(c, t_min)[0]
            if g_min <= 0.0:
                return poly_root(c, t_min, length, g_min, gb)
            return poly_root(c, 0.0, t_min, ga, g_min)
        return poly_root(c, 0.0, length, ga, gb)
    if not da > 0.0 > db:
        return None
    # a local maximum between two non-positive ends: locate it, then its height
    t_max = poly_root([-v for v in dc], 0.0, length, -da, -db)
    g_max = _peval(c, t_max)[0]
    if g_max <= tol0:
        return None
    return poly_root(c, 0.0, t_max, ga, g_max)


def may_cross(length, ga, gb, da, db):
    """The guard screen: whether a guard with end values ``ga, gb`` and rates ``da, db`` over a
    sub-interval of ``length`` [s] may rise through zero inside it: a positive right end, or
    ``da > 0 > db`` with ``min(ga + 2 length da, gb - 2 length db) > 0`` (a maximum that the
    rates let reach zero). Floats or numpy arrays (elementwise): the one test by which the
    scalar engine and the batched locator dismiss a sub-interval."""
    two = 2.0 * length
    return (gb > 0.0) | ((da > 0.0) & (db < 0.0) & (ga + two * da > 0.0) & (gb - two * db > 0.0))


def _earliest(
    disc: Discretisation,
    mode: int,
    kern: _Kernel,
    za: np.ndarray | Callable[[], np.ndarray],
    length: float,
    g_a: Sequence[float],
    g_b: Sequence[float],
    d_a: Sequence[float],
    d_b: Sequence[float],
) -> tuple[float, int, _Local] | None:
    """Earliest switch ``(tau, guard, local flow)`` over the guards of ``mode`` in
    ``[0, length]`` from the state ``za`` (or a function giving it, called only if a guard
    passes the screen)."""
    kinds = disc.modes[mode].guard_kinds
    cands = [
        j
        for j in range(N_GUARDS)
        if kinds[j] != G_NONE and may_cross(length, g_a[j], g_b[j], d_a[j], d_b[j])
    ]
    if not cands:
        return None
    loc = _Local(kern, za() if callable(za) else za)
    rows = disc._guard_rows[mode]
    best: tuple[float, int, _Local] | None = None
    for j in cands:
        tau = _root_in(loc, rows[j], length, g_a[j], g_b[j], d_a[j], d_b[j])
        if tau is not None and (best is None or tau < best[0]):
            best = (tau, j, loc)
    return best


def _flagged(g: np.ndarray, d: np.ndarray, delta: float) -> np.ndarray:
    """Sub-intervals (0-based) where a guard may rise through zero: a sign change, or a rate
    bound that lets a maximum between two samples reach zero. ``g, d``: (n+1, N_GUARDS)."""
    reach = g + 2.0 * delta * np.abs(d)
    return np.flatnonzero(((reach[:-1] > 0.0) | (reach[1:] > 0.0)).any(axis=1))


def first_crossing(samples: np.ndarray) -> tuple[int, int] | None:
    """Earliest sub-interval ``k`` (1-based) and guard ``j`` where a sampled guard rises through 0.

    ``samples`` has shape ``(n_sub+1, N_GUARDS)``. (Sign changes only; :func:`advance` also
    locates grazes between samples.)
    """
    up = (samples[:-1] <= 0.0) & (samples[1:] > 0.0)
    if not up.any():
        return None
    k = int(np.argmax(up.any(axis=1)))
    return k + 1, int(np.flatnonzero(up[k])[0])


# ------------------------------------------------------------------------ stepping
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

    Switches inside the step are located (sign changes and grazes of the guards) and the step
    continued in the new mode. Events are appended to ``events`` as ``(time, kind)`` with
    ``time = t0 + offset`` (a float). Returns ``(x_new, mode_new)``.
    """
    if not math.isfinite(current):
        raise ValueError(f"current must be finite, got {current!r}")
    if not (h > 0.0 and math.isfinite(h)):
        raise ValueError(f"step h must be a finite number > 0, got {h!r}")
    p, modes = disc.params, disc.modes
    z = np.empty(8)
    z[:6], z[6], z[7] = x, current, 1.0
    kern = disc.kernel(mode, h)
    n_sub, delta = kern.n_sub, kern.delta
    ng = N_GUARDS
    pos = 0  # sub-intervals completed
    n_events = 0
    t0 = float(t0)
    while True:
        # ---- whole sub-intervals pos..n_sub in the current mode: one product
        j = n_sub - pos
        y = kern.screen(j) @ z
        if y[6:].max() <= 0.0:  # no guard can reach zero inside the step
            return y[:6], mode
        gd = (kern.tail(j) @ z)[6:].reshape(j + 1, 2 * ng)
        g, d = gd[:, :ng], gd[:, ng:]
        gl, dl = g.tolist(), d.tolist()
        hit = None
        for k in _flagged(g, d, delta).tolist():
            za = (lambda k=k, P=kern.powers, z0=z: P[k] @ z0) if k else z
            hit = _earliest(disc, mode, kern, za, delta, gl[k], gl[k + 1], dl[k], dl[k + 1])
            if hit is not None:
                break
        if hit is None:
            return y[:6], mode
        pos += k
        tau, jg, loc = hit
        offset = tau  # time into sub-interval ``pos``
        z = loc.state(tau)
        # ---- switch(es), then the rest of this sub-interval in the new mode(s)
        while True:
            mode, xn, names = switch_mode(p, modes, mode, modes[mode].guard_kinds[jg], z[:6])
            n_events += 1
            if n_events > MAX_EVENTS_PER_STEP:
                raise ZenoError(
                    f"more than {MAX_EVENTS_PER_STEP} mode switches inside one {h:g} s step "
                    f"at t={t0:g} s (last: {names}, mode {MODE_KEYS[mode]})"
                )
            if events is not None:
                t_ev = float(t0 + pos * delta + offset)
                events.extend((t_ev, name) for name in names)
            z[:6] = xn
            kern = disc.kernel(mode, h)
            rest = delta - offset
            loc = _Local(kern, z)
            if rest <= EVENT_TOL:
                z = loc.state(max(rest, 0.0))
                break
            zb = loc.state(rest)
            ra, rb = (kern.rows @ z).tolist(), (kern.rows @ zb).tolist()
            hit = _earliest(disc, mode, kern, z, rest, ra[:ng], rb[:ng], ra[ng:], rb[ng:])
            if hit is None:
                z = zb
                break
            tau, jg, loc = hit
            z = loc.state(tau)
            offset += tau
        pos += 1
        if pos >= n_sub:
            return z[:6].copy(), mode


__all__ = [
    "MAX_SUB_INTERVALS",
    "Discretisation",
    "ZenoError",
    "advance",
    "expm_pade",
    "first_crossing",
    "may_cross",
    "n_samples",
    "taylor_order",
    # the switch laws live in wedge_env.modes (re-exported for old import paths)
    "impact",
    "initial_state",
    "output_force",
    "output_force_raw",
    "stick_or_slip",
]
