"""The scalar path of the stepping engine: :func:`advance`, one clutch over one step, exactly.

A switch is found in a sub-interval either by a sign change of a sampled guard or, when a guard
has a local maximum between two negative samples that may reach zero (a graze: stick-slip
chatter makes these common), by locating that maximum on the exact flow. The root is then refined
by safeguarded Newton on the exact flow (:func:`~wedge_env.stepping.roots.poly_roots`), the
transition law of docs/model.md is applied, and the step continues in the new mode on the same
sub-interval grid. The modes, guards and switch laws are those of the hybrid automaton,
:mod:`wedge_env.modes`. The work of one step is bounded: at most
:data:`~wedge_env.stepping.flows.MAX_SUB_INTERVALS` guard sub-intervals (else ``ValueError``)
and :data:`MAX_EVENTS_PER_STEP` switches (else :class:`ZenoError`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from ..modes import G_NONE, MODE_KEYS, N_GUARDS, switch_mode
from . import roots
from .flows import EVENT_TOL, MAX_EVENTS_PER_STEP, Discretisation, ZenoError, _Kernel
from .roots import graze_tolerance, horner, may_cross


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
    tol0, across, c0 = graze_tolerance(loc.W, row, length, loc.k, c[0])
    if across:
        return 0.0  # already across (a state that entered the mode over the guard)
    c[0], tol0 = float(c0), float(tol0)  # on zero within rounding: lowered by 2 tol0
    dc = [k * ck for k, ck in enumerate(c)][1:]
    ga, da = c[0], dc[0]
    gb, db = horner(c, length)
    root = roots.poly_roots  # the one root finder (looked up here: tests patch it)
    if gb > 0.0:
        if da <= 0.0 < db:  # falling first: the crossing comes after the minimum
            t_min = root(dc, 0.0, length, da, db)
            g_min = horner(c, t_min)[0]
            if g_min <= 0.0:
                return root(c, t_min, length, g_min, gb)
            return root(c, 0.0, t_min, ga, g_min)
        return root(c, 0.0, length, ga, gb)
    if not da > 0.0 > db:
        return None
    # a local maximum between two non-positive ends: locate it, then its height
    t_max = root([-v for v in dc], 0.0, length, -da, -db)
    g_max = horner(c, t_max)[0]
    if g_max <= tol0:
        return None
    return root(c, 0.0, t_max, ga, g_max)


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
