"""Root location of the stepping engine: the guard screen, the graze tolerance and the one root
finder, :func:`poly_roots`, a safeguarded Newton iteration on a guard's local Taylor polynomial.

Both paths use the same functions: the scalar path on Python floats (one polynomial), the
batched event locator on numpy arrays (one lane per polynomial). Every step of the iteration
(:func:`_newton_step`, with :func:`horner`) is written once for both: elementwise numpy float64
operations round as Python's float operations do, so a polynomial's root is the same to the
last bit whichever path locates it, and a batched lane can be finished on floats."""

from __future__ import annotations

import math

import numpy as np

from ..modes import GRAZE_ROUNDING
from .flows import EVENT_TOL

#: most Newton steps of one root (then the bracket's right end is the root)
MAX_NEWTON = 200
#: with at most this many unconverged polynomials left, :func:`poly_roots` finishes them one by
#: one on Python floats (an array step costs about as much as 20 float steps)
FLOAT_LANES = 16


def may_cross(length, ga, gb, da, db):
    """The guard screen: whether a guard with end values ``ga, gb`` and rates ``da, db`` over a
    sub-interval of ``length`` [s] may rise through zero inside it: a positive right end, or
    ``da > 0 > db`` with ``min(ga + 2 length da, gb - 2 length db) > 0`` (a maximum that the
    rates let reach zero). Floats or numpy arrays (elementwise): the one test by which the
    scalar engine and the batched locator dismiss a sub-interval."""
    two = 2.0 * length
    return (gb > 0.0) | ((da > 0.0) & (db < 0.0) & (ga + two * da > 0.0) & (gb - two * db > 0.0))


def graze_tolerance(W: np.ndarray, row: np.ndarray, length: float, k: np.ndarray, c0):
    """The graze rule at a sub-interval's start for the guard ``row`` (``(8,)`` or ``(n, 8)``)
    on the local series ``W`` (``(K, 8)`` or ``(n, K, 8)``, terms ``tau^k``, exponents ``k``)
    over ``length`` [s], ``c0`` the guard's value there (a float or ``(n,)``).

    The rounding level ``tol = GRAZE_ROUNDING sum_k (|W_k| . |row|) length^k`` is the size of
    the terms of the guard's series. A guard above it is already across (a state that entered
    the mode over the guard: the switch is at the start); one within it of zero is on zero
    (e.g. touched by the last switch) and is lowered by ``2 tol``, so that the crossing of a
    level just above the rounding is located and noise cannot fire it. Returns ``(tol,
    across, c0)``, ``c0`` so lowered (an array, 0-d for one guard)."""
    absW = np.abs(W) @ np.abs(row)[..., None]
    tol = GRAZE_ROUNDING * (absW[..., 0] @ (length**k))
    across = c0 > tol
    on_zero = (c0 <= tol) & (c0 >= -tol)
    return tol, across, np.where(on_zero, c0 - 2.0 * tol, c0)


def horner(c, tau):
    """Value and derivative of ``sum_k c[k] tau^k`` by Horner's scheme: ``c`` a sequence of
    floats and ``tau`` a float, or ``c`` a ``(K, n)`` array (column ``i``: polynomial ``i``) and
    ``tau`` ``(n,)``, with the same operations in the same order."""
    p = dp = 0.0
    for ck in reversed(c):
        dp = dp * tau + p
        p = p * tau + ck
    return p, dp


def _choose(cond, a, b):
    """``a if cond else b`` on floats (``np.where`` is its elementwise form)."""
    return a if cond else b


def _newton_step(c, ta, tb, tau, step_old, pick, settle):
    """One step of the safeguarded Newton iteration for the root of the polynomial ``c`` in
    ``[ta, tb]`` (``g(ta) <= 0 < g(tb)``; the bracket keeps it) from ``tau`` (``step_old``: the
    previous step's length): the bracket shrunk to ``tau``'s side, then the Newton point, or
    the bracket's midpoint where that leaves the bracket or would not halve the step before
    last; with ``settle``, a Newton correction below a quarter of ``EVENT_TOL`` is taken even
    so (the point is the root to rounding: see :func:`poly_roots`). On floats (``pick``
    :func:`_choose`) or on arrays, one lane per polynomial (``pick`` ``np.where``; see
    :func:`horner`). Returns ``(ta, tb, tau, step_old)``."""
    g, dg = horner(c, tau)
    up = g > 0.0
    tb = pick(up, tau, tb)
    ta = pick(up, ta, tau)
    newton = g / pick(dg != 0.0, dg, math.nan)  # NaN (bisect) on a flat point
    new = tau - newton
    bad = (new <= ta) | (new >= tb) | (new != new) | (abs(2.0 * g) > abs(step_old * dg))
    if settle:
        bad = pick(abs(newton) <= 0.25 * EVENT_TOL, False, bad)
    new = pick(bad, 0.5 * (ta + tb), new)
    return ta, tb, new, abs(new - tau)


def _done(ta, tb, step_old):
    """Whether the iteration has converged: the bracket below ``EVENT_TOL`` or the last step
    below a quarter of it (floats or arrays)."""
    return (tb - ta <= EVENT_TOL) | (step_old <= 0.25 * EVENT_TOL)


def _root(ta, tb, tau, pick):
    """The root once :func:`_done`: the bracket's right end if it is narrow, else the last
    point kept in the bracket."""
    kept = pick(ta > tau, ta, tau)
    return pick(tb - ta <= EVENT_TOL, tb, pick(tb < kept, tb, kept))


def _iterate(c, ta: float, tb: float, tau: float, step_old: float, steps: int, settle) -> float:
    """:func:`_newton_step` on floats until :func:`_done` (at most ``steps``; then ``tb``)."""
    for _ in range(steps):
        ta, tb, tau, step_old = _newton_step(c, ta, tb, tau, step_old, _choose, settle)
        if _done(ta, tb, step_old):
            return _root(ta, tb, tau, _choose)
    return tb


def poly_roots(c, ta, tb, ga, gb, settle: bool = False):
    """Root in ``[ta, tb]`` of a polynomial with values ``ga <= 0 < gb`` at the ends: Newton
    safeguarded by bisection (:func:`_newton_step`) to ``EVENT_TOL``, from the secant point (a
    left end exactly on zero, a touch, starts from the midpoint so it cannot be taken for the
    root). The one root finder of the stepping engine, for one polynomial (``c`` a sequence of
    floats, the rest floats: returns a float) or for many (``c`` ``(n, K)``, ``ga, gb`` ``(n,)``,
    ``ta, tb`` floats or ``(n,)``: returns ``(n,)``), each root the same to the last bit.

    ``settle``: stop where the Newton correction falls below a quarter of ``EVENT_TOL`` even
    when it lands on the bracket's end (a point whose guard rounds to zero): without it the
    iteration bisects on until the bracket is below ``EVENT_TOL`` (some 27 more steps on a
    1/8 ms sub-interval), with it the root differs from that one by less than ``EVENT_TOL``.
    The batched event locator settles (those bisections would cost it more than the rest of
    its step); the scalar path does not."""
    if not isinstance(ga, np.ndarray):
        tau = ta - ga * (tb - ta) / (gb - ga) if ga < 0.0 else 0.5 * (ta + tb)
        return _iterate(c, ta, tb, tau, tb - ta, MAX_NEWTON, settle)
    n = len(ga)
    ta = np.broadcast_to(np.asarray(ta, dtype=float), (n,))
    tb = np.broadcast_to(np.asarray(tb, dtype=float), (n,))
    cols = np.ascontiguousarray(np.asarray(c, dtype=float).T)  # (K, n)
    tau = np.where(ga < 0.0, ta - ga * (tb - ta) / (gb - ga), 0.5 * (ta + tb))
    step_old = tb - ta
    out = np.empty(n)
    live = np.arange(n)
    for it in range(MAX_NEWTON):
        if len(live) <= FLOAT_LANES:  # the rest on floats, each from where it stands
            for r, i in enumerate(live.tolist()):
                out[i] = _iterate(
                    cols[:, r].tolist(),
                    float(ta[r]),
                    float(tb[r]),
                    float(tau[r]),
                    float(step_old[r]),
                    MAX_NEWTON - it,
                    settle,
                )
            return out
        ta, tb, tau, step_old = _newton_step(cols, ta, tb, tau, step_old, np.where, settle)
        done = _done(ta, tb, step_old)
        if done.any():
            out[live[done]] = _root(ta, tb, tau, np.where)[done]
            go = ~done
            live, cols = live[go], cols[:, go]
            ta, tb, tau, step_old = ta[go], tb[go], tau[go], step_old[go]
    out[live] = tb
    return out


def _candidates(g: np.ndarray, d: np.ndarray, length, active: np.ndarray) -> np.ndarray:
    """The guard screen :func:`may_cross` of every sub-interval from the guards ``g`` and rates
    ``d`` (``(n, n_samp, N_GUARDS)``) at the samples: ``(n, n_samp - 1, N_GUARDS)``.
    ``length``: the sub-interval length [s] (a float or ``(n, 1, 1)``); ``active``: ``(n, 1,
    N_GUARDS)``, the guards with a kind."""
    return may_cross(length, g[:, :-1], g[:, 1:], d[:, :-1], d[:, 1:]) & active
