"""Root location of the stepping engine: the guard screen and the safeguarded Newton iteration
on a guard's local Taylor polynomial, for one guard (:func:`poly_root`, Horner on Python floats:
the scalar path) and for many at once (:func:`poly_roots`, the batched event locator's)."""

from __future__ import annotations

import math

import numpy as np

from .flows import EVENT_TOL


def may_cross(length, ga, gb, da, db):
    """The guard screen: whether a guard with end values ``ga, gb`` and rates ``da, db`` over a
    sub-interval of ``length`` [s] may rise through zero inside it: a positive right end, or
    ``da > 0 > db`` with ``min(ga + 2 length da, gb - 2 length db) > 0`` (a maximum that the
    rates let reach zero). Floats or numpy arrays (elementwise): the one test by which the
    scalar engine and the batched locator dismiss a sub-interval."""
    two = 2.0 * length
    return (gb > 0.0) | ((da > 0.0) & (db < 0.0) & (ga + two * da > 0.0) & (gb - two * db > 0.0))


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


def _pows(t: np.ndarray, K: int) -> np.ndarray:
    """``(n, K)``: ``t[i] ** k`` for ``k = 0..K-1`` (by cumulative products)."""
    P = np.empty((len(t), K))
    P[:, 0] = 1.0
    P[:, 1:] = t[:, None]
    np.cumprod(P[:, 1:], axis=1, out=P[:, 1:])
    return P


def _candidates(g: np.ndarray, d: np.ndarray, length, active: np.ndarray) -> np.ndarray:
    """The integrator's screen of a guard on a sub-interval (``integrator.may_cross``: a
    positive right end, or a maximum the rates let reach zero) from the guards ``g`` and rates
    ``d`` (``(n, n_samp, N_GUARDS)``) at the samples: ``(n, n_samp - 1, N_GUARDS)``.
    ``length``: the sub-interval length [s] (a float or ``(n, 1, 1)``); ``active``: ``(n, 1,
    N_GUARDS)``, the guards with a kind."""
    return may_cross(length, g[:, :-1], g[:, 1:], d[:, :-1], d[:, 1:]) & active


def poly_roots(
    C: np.ndarray,
    length: float,
    ga: np.ndarray,
    gb: np.ndarray,
    max_iter: int = 4,
) -> np.ndarray:
    """``integrator.poly_root(c, 0, length, ga, gb)`` for the polynomials ``c`` (rows of
    ``C``, ``ga <= 0 < gb`` their end values) at once: the same safeguarded Newton iteration,
    element by element, to ``EVENT_TOL`` (the polynomials evaluated as power sums, not by
    Horner: the same root to ``EVENT_TOL``). One difference: a Newton step below the tolerance
    ends the iteration there, also where it lands on the bracket's end (the scalar iteration
    then bisects on to ``EVENT_TOL``: the same root within it). Elements not converged after
    ``max_iter`` iterations are NaN."""
    n, K = C.shape
    out = np.full(n, np.nan)
    live = np.arange(n)
    ta, tb = np.zeros(n), np.full(n, length)
    dC = C[:, 1:] * np.arange(1.0, K)
    tau = np.where(ga < 0.0, -ga * length / (gb - ga), 0.5 * length)
    step_old = np.full(n, length)
    for _ in range(max_iter):
        pw = _pows(tau, K)
        g = (C * pw).sum(axis=1)
        dg = (dC * pw[:, :-1]).sum(axis=1)
        up = g > 0.0
        tb = np.where(up, tau, tb)
        ta = np.where(up, ta, tau)
        newton = g / np.where(dg != 0.0, dg, np.nan)  # NaN: bisect, as the scalar one
        new = tau - newton
        there = np.abs(newton) <= 0.25 * EVENT_TOL  # converged (to rounding)
        bad = ~((ta < new) & (new < tb)) | (np.abs(2.0 * g) > np.abs(step_old * dg))
        new = np.where(bad & ~there, 0.5 * (ta + tb), new)
        step_old = np.abs(new - tau)
        narrow = tb - ta <= EVENT_TOL
        small = ~narrow & ((step_old <= 0.25 * EVENT_TOL) | there)
        out[live[narrow]] = tb[narrow]
        out[live[small]] = np.minimum(np.maximum(new, ta), tb)[small]
        stop = narrow | small
        if not stop.any():
            tau = new
            continue
        go = ~stop
        if not go.any():
            break
        live, C, dC = live[go], C[go], dC[go]
        ta, tb, tau, step_old = ta[go], tb[go], new[go], step_old[go]
    return out
