"""The batched event locator of the stepping engine: the scalar path's one-switch steps for
many clutches at once.

:class:`EventLocator` follows :func:`~wedge_env.stepping.scalar.advance` on the same kernels
(``Discretisation.kernel``: the same samples, rates and local Taylor flows) for the steps with at
most one switch of the common kind (home/open chatter, contact, separation, stick/slip): the
same sub-interval, the same guard screen (:func:`~.roots.may_cross`), the same graze tolerance,
the root by the same root finder (:func:`~.roots.poly_roots` on arrays: the same root to the
last bit for the same polynomial), the same transition law; every other step comes back as
``FALLBACK`` for ``advance``. :class:`PerEnvLocator` does it for envs with their own parameters
from their batched flows (:func:`~.kernels.stacked_kernels`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..modes import G_NONE, N_GUARDS, AffineMode, switch_mode
from ..params import WedgeClutchParams
from . import roots
from .flows import (
    EVENT_TOL,
    TAYLOR_RADIUS,
    Discretisation,
    guard_rate_rows,
    taylor_order,
    taylor_terms,
)
from .kernels import N_MODES
from .roots import _candidates, graze_tolerance, horner

#: :meth:`EventLocator.advance` status: left to ``advance``, no switch possible, located
FALLBACK, DISMISSED, LOCATED = 0, 1, 2


def _pows(t: np.ndarray, K: int) -> np.ndarray:
    """``(n, K)``: ``t[i] ** k`` for ``k = 0..K-1``, by cumulative products (to evaluate local
    series at many times: far cheaper than ``np.power``)."""
    P = np.empty((len(t), K))
    P[:, 0] = 1.0
    P[:, 1:] = t[:, None]
    np.cumprod(P[:, 1:], axis=1, out=P[:, 1:])
    return P


class EventLocator:
    """Batched :func:`~wedge_env.stepping.scalar.advance` of many clutches of ONE parameter set (in
    any modes) for the steps with at most one switch of the common kind (home/open chatter,
    contact, separation, stick/slip).

    :meth:`advance` follows ``advance`` on its own kernels (``Discretisation.kernel``: the same
    samples, rates and local Taylor flows): the first sub-interval where a guard passes the
    integrator's screen, the root of that guard on the local flow by the same root finder
    (:func:`~.roots.poly_roots`, batched), the transition law
    (``modes.switch_mode``, per env: cheap), then the integrator's screens of the rest of
    that sub-interval and of the remaining ones in the new mode. Envs for which ``advance``
    would do anything else (several candidate guards in the sub-interval, a guard falling
    first or grazing, a second switch, a switch within ``EVENT_TOL`` of the sub-interval's
    end) come back as ``FALLBACK``: the caller steps them with ``advance``. So there is one
    definition of when a switch happens: the integrator's.
    """

    def __init__(self, disc: Discretisation, h: float) -> None:
        self.disc, self.h = disc, h
        kerns = [disc.kernel(m, h) for m in range(N_MODES)]
        if len({(kn.n_sub, len(kn.k)) for kn in kerns}) != 1:
            raise RuntimeError("the modes' kernels must share the sub-interval grid")
        self.n_sub, self.delta = kerns[0].n_sub, kerns[0].delta
        self.powers = np.array([kn.powers for kn in kerns])  # (5, n_sub + 1, 8, 8)
        self.taylor = np.array([kn.taylor for kn in kerns])  # (5, K, 8, 8)
        self.rows = np.array([kn.rows for kn in kerns])  # (5, 2 N_GUARDS, 8)
        # (5, 8, (n_sub + 1) 2 N_GUARDS): guards and rates at the samples, acting on z
        self.samples = np.array([kn.tail(kn.n_sub)[6:].T for kn in kerns])
        # the same for all modes side by side, so that one product serves envs in any modes
        self._samples_all = np.ascontiguousarray(self.samples.transpose(1, 0, 2).reshape(8, -1))
        self._taylor_all = np.ascontiguousarray(self.taylor.transpose(3, 0, 1, 2).reshape(8, -1))
        self.kinds = np.array([m.guard_kinds for m in disc.modes])  # (5, N_GUARDS)
        self.active = self.kinds != G_NONE
        self.K = self.taylor.shape[1]
        self.k = np.arange(self.K, dtype=float)
        self.last_times = np.empty(0)

    def _local(self, z: np.ndarray, modes: np.ndarray, envs) -> np.ndarray:
        """``(n, K, 8)``: the Taylor coefficients of the flow from the rows ``z`` (n, 8)."""
        W = (z @ self._taylor_all).reshape(len(z), N_MODES, self.K, 8)
        return W[np.arange(len(z)), modes]

    def _guards(self, z: np.ndarray, modes: np.ndarray, envs):
        """Guards and rates ``(n, n_sub + 1, N_GUARDS)`` at the samples from the rows ``z``,
        and ``flow(sel, k)``: the states ``(len(sel), 8)`` after ``k`` sub-intervals."""
        gd = (z @ self._samples_all).reshape(len(z), N_MODES, self.n_sub + 1, 2 * N_GUARDS)
        gd = gd[np.arange(len(z)), modes]

        def flow(sel: np.ndarray, k: np.ndarray) -> np.ndarray:
            return np.matmul(self.powers[modes[sel], k], z[sel, :, None])[..., 0]

        return gd[:, :, :N_GUARDS], gd[:, :, N_GUARDS:], flow

    def _rows(self, modes: np.ndarray, envs) -> np.ndarray:
        """``(n, 2 N_GUARDS, 8)``: guard and rate rows of the modes."""
        return self.rows[modes]

    def _transition(self, env: int, mode: int, kind: int, x: np.ndarray):
        return switch_mode(self.disc.params, self.disc.modes, mode, kind, x)[:2]

    def advance(
        self, Z: np.ndarray, modes: np.ndarray, envs: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step the rows ``Z = [x, I, 1]`` (n, 8) in ``modes`` (n,) by ``h``
        (``last_times``: the located switch times [s] from the step's start, NaN elsewhere).
        Returns
        ``(X (n, 6), modes (n,), status (n,))``: ``LOCATED`` (one switch, located: ``X`` and
        ``modes`` hold the end), ``DISMISSED`` (the integrator's screen finds no possible
        switch: the end state is the unswitched flow, ``X``) or ``FALLBACK`` (step it with
        ``advance``; entries unset)."""
        n, ng = len(Z), N_GUARDS
        n_sub, delta = self.n_sub, self.delta
        X = np.zeros((n, 6))
        new_modes = modes.copy()
        ok = np.zeros(n, dtype=np.int8)  # FALLBACK
        self.last_times = np.full(n, np.nan)
        g, d, flow = self._guards(Z, modes, envs)
        act = self.active[modes][:, None, :]
        cand = _candidates(g, d, delta, act)  # (n, n_sub, ng)
        per_k = cand.sum(axis=2)  # (n, n_sub)
        has = per_k.any(axis=1)
        if not has.all():  # no guard can switch: the unswitched end state, as advance
            none = np.flatnonzero(~has)
            X[none] = flow(none, np.full(len(none), n_sub))[:, :6]
            ok[none] = DISMISSED
        idx = np.flatnonzero(has)
        k = per_k[idx].argmax(axis=1)  # the first sub-interval with a candidate
        single = per_k[idx, k] == 1
        idx, k = idx[single], k[single]
        if not len(idx):
            return X, new_modes, ok
        m0 = modes[idx]
        jg = cand[idx, k].argmax(axis=1)  # its guard
        e0 = None if envs is None else envs[idx]
        za = flow(idx, k)  # at the sub-interval start
        W = self._local(za, m0, e0)
        row = self._rows(m0, e0)[np.arange(len(idx)), jg]  # (n, 8)
        C = np.matmul(W, row[:, :, None])[..., 0]  # (n, K): the guard's series
        # already across: the switch is at the sub-interval's start; on zero: lowered
        _, at_start, C[:, 0] = graze_tolerance(W, row, delta, self.k, C[:, 0])
        gb, db = horner(C.T, delta)
        da = C[:, 1]
        simple = at_start | ((gb > 0.0) & ~((da <= 0.0) & (db > 0.0)))
        tau = np.zeros(len(idx))
        root = np.flatnonzero(simple & ~at_start)
        if len(root):
            tau[root] = roots.poly_roots(C[root], 0.0, delta, C[root, 0], gb[root], settle=True)
        rest = delta - tau
        simple &= rest > EVENT_TOL
        idx, k, jg, m0, W = idx[simple], k[simple], jg[simple], m0[simple], W[simple]
        e0 = None if envs is None else envs[idx]
        tau, rest = tau[simple], rest[simple]
        if not len(idx):
            return X, new_modes, ok
        ze = np.matmul(_pows(tau, self.K)[:, None, :], W)[:, 0]  # the state at the switch
        m1 = np.empty(len(idx), dtype=np.intp)
        kinds = self.kinds[m0, jg].tolist()
        env_list = idx.tolist() if envs is None else e0.tolist()
        for r, (er, mr, kr) in enumerate(zip(env_list, m0.tolist(), kinds, strict=True)):
            m1[r], ze[r, :6] = self._transition(er, mr, kr, ze[r, :6])
        # the rest of the sub-interval in the new mode: no second switch?
        W2 = self._local(ze, m1, e0)
        zb = np.matmul(_pows(rest, self.K)[:, None, :], W2)[:, 0]
        R = self._rows(m1, e0)  # (n, 2 ng, 8)
        ra = np.matmul(R, ze[:, :, None])[..., 0]
        rb = np.matmul(R, zb[:, :, None])[..., 0]
        g2 = np.stack([ra[:, :ng], rb[:, :ng]], axis=1)
        d2 = np.stack([ra[:, ng:], rb[:, ng:]], axis=1)
        act2 = self.active[m1][:, None, :]
        again = _candidates(g2, d2, rest[:, None, None], act2).any(axis=(1, 2))
        # ... and none in the remaining whole sub-intervals (advance's outer loop)
        rem = n_sub - 1 - k
        g2, d2, flow2 = self._guards(zb, m1, e0)
        c2 = _candidates(g2, d2, delta, act2).any(axis=2)
        c2 &= np.arange(n_sub)[None, :] < rem[:, None]
        again |= c2.any(axis=1)
        fine = ~again
        cols = idx[fine]
        X[cols] = flow2(np.flatnonzero(fine), rem[fine])[:, :6]
        new_modes[cols] = m1[fine]
        ok[cols] = LOCATED
        self.last_times[cols] = k[fine] * delta + tau[fine]
        return X, new_modes, ok


class PerEnvLocator(EventLocator):
    """:class:`EventLocator` for envs with their own parameters (``randomize``): the flows of
    the flagged envs' modes are taken from their batched discretisation (``expm(M h/n_sub)``,
    ``expm(M h)`` from :func:`stacked_kernels`, states at the samples by repeated products),
    their local Taylor flows from ``M`` (:func:`~.flows.taylor_terms`), so no per-env
    ``Discretisation`` is built. All envs share the sub-interval grid ``n_sub`` (as the
    batched kernels do; the fallback ``advance`` checks it)."""

    def __init__(self, n: int, h: float, n_sub: int, modes: Sequence[AffineMode]) -> None:
        self.h, self.n_sub, self.delta = h, n_sub, h / n_sub
        self.aug = np.zeros((n, N_MODES, 8, 8))
        self.E = np.zeros((n, N_MODES, 8, 8))
        self.Fh = np.zeros((n, N_MODES, 8, 8))
        self.rows_env = np.zeros((n, N_MODES, 2 * N_GUARDS, 8))
        self.params: list[WedgeClutchParams | None] = [None] * n
        self.modes_env: list[tuple[AffineMode, ...] | None] = [None] * n
        self.kinds = np.array([m.guard_kinds for m in modes])
        self.active = self.kinds != G_NONE
        # Taylor order for the largest local norm the integrator allows (TAYLOR_RADIUS)
        self.K = taylor_order(TAYLOR_RADIUS) + 1
        self.k = np.arange(self.K, dtype=float)
        self.last_times = np.empty(0)

    def set(self, idx, params, modes, aug, E, flow_h) -> None:
        """Envs ``idx`` now have ``params`` (their ``modes`` and matrices from ``_stacked``)."""
        self.aug[idx], self.E[idx], self.Fh[idx] = aug, E, flow_h
        flat = [mode for ms in modes for mode in ms]
        rows = guard_rate_rows(flat, aug.reshape(-1, 8, 8))
        self.rows_env[idx] = rows.reshape(len(idx), N_MODES, 2 * N_GUARDS, 8)
        for i, p, ms in zip(idx.tolist(), params, modes, strict=True):
            self.params[i], self.modes_env[i] = p, ms

    def _guards(self, z, modes, envs):
        n, S = len(z), self.n_sub + 1
        Em = self.E[envs, modes]
        zs = np.empty((n, S, 8))
        zs[:, 0] = z
        for k in range(1, S - 1):
            zs[:, k] = np.matmul(Em, zs[:, k - 1, :, None])[..., 0]
        zs[:, S - 1] = np.matmul(self.Fh[envs, modes], z[:, :, None])[..., 0]
        gd = np.matmul(zs, self.rows_env[envs, modes].transpose(0, 2, 1))  # (n, S, 2 ng)

        def flow(sel: np.ndarray, k: np.ndarray) -> np.ndarray:
            return zs[sel, k]

        return gd[:, :, :N_GUARDS], gd[:, :, N_GUARDS:], flow

    def _local(self, z, modes, envs):
        Mt = self.aug[envs, modes].transpose(0, 2, 1)
        return taylor_terms(Mt, self.K - 1, z[:, None, :])[:, :, 0]  # rows z^T (M^T)^k / k!

    def _rows(self, modes, envs):
        return self.rows_env[envs, modes]

    def _transition(self, env, mode, kind, x):
        return switch_mode(self.params[env], self.modes_env[env], mode, kind, x)[:2]
