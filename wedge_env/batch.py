"""Step kernels of the exact integrator for the envs: one product per step, one or many clutches.

For a step of ``h`` seconds at constant current, the kernel ``K_m`` of mode ``m`` is a matrix
with ``K_m @ [x, I, 1]`` = the state at the end of the step (rows 0-5), ``I`` and ``1`` (rows
6-7, so that the first 8 rows are the next ``z``), the clamp force ``F_n`` at the end (row 8,
before clipping at 0; 0 without contact), then for every sample
``tau_k = k h / n_sub`` (``k = 0..n_sub``) and every guard of the mode ``g + 2 delta g'`` and
``g - 2 delta g'`` (``delta = h / n_sub``, ``g'`` the guard's rate). Their maximum is the
screen of :func:`wedge_env.integrator.advance`, ``g + 2 delta |g'|``: where it stays <= 0 no
switch (sign change or graze) can happen inside the step, and the end state is exact (the fast
path). A flagged step is screened again, on the integrator's own guard samples and rates, with
the test by which ``advance`` dismisses a sub-interval (no sign change, and the rates keep any
maximum below zero: :func:`may_switch`); only steps that pass it are redone by ``advance``,
which locates the switches. That fallback is the only place where events are handled, so the
envs and :func:`wedge_env.simulate` share one integrator. The rows are built from
``Discretisation.kernel`` (its powers ``E^k``).

:class:`BatchKernel` does the same for ``N`` clutches with numpy arrays (states as columns):
envs are grouped by mode, each group takes one matrix product. The flagged envs of a step go
together to the :class:`EventLocator` (:class:`PerEnvLocator` under per-env parameters), which
applies the integrator's screen to all of them at once and locates, batched, the switch of the
common steps with one switch (home/open chatter, contact, separation, stick/slip): the same
sub-interval, the same root on the same local Taylor flow (to ``EVENT_TOL``), the integrator's
own transition law, and the integrator's screens of the rest of the step in the new mode. The
rest (several candidate guards, grazes, a second switch: about 0.5 % of the flagged steps) is
redone by ``advance``. With per-env parameters the kernels are stacked per env and discretised
in one batch at reset (:func:`stacked_kernels`: the integrator's Pade-13 ``expm_pade`` on the
stack of all modes of all envs); an env's ``Discretisation`` is built only if ``advance`` is
needed for it. The screens use the integrator's one screen law (``may_cross``) and its switch
laws (:func:`wedge_env.modes.switch_mode`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .integrator import (
    EVENT_TOL,
    TAYLOR_RADIUS,
    Discretisation,
    ZenoError,
    advance,
    expm_pade,
    may_cross,
    poly_root,
    taylor_order,
)
from .modes import (
    G_NONE,
    GRAZE_ROUNDING,
    IN_CONTACT,
    N_GUARDS,
    AffineMode,
    build_modes,
    output_force,
    switch_mode,
)
from .params import WedgeClutchParams

N_MODES = 5
#: rows before the guard screen: the end state (6), I and 1 (2), the end force (1)
HEAD = 9
#: row of the end force
F_ROW = 8
IN_CONTACT_ARR = np.array(IN_CONTACT, dtype=bool)
#: with a shared discretisation, at most this many flagged envs in a step are left to
#: ``advance`` (one env takes ~70 us there, a call of the batched locator ~250 us and more)
SCALAR_UP_TO = 4
#: :meth:`EventLocator.advance` status: left to ``advance``, no switch possible, located
FALLBACK, DISMISSED, LOCATED = 0, 1, 2


def _active(m: AffineMode) -> list[int]:
    return [j for j, k in enumerate(m.guard_kinds) if k != G_NONE]


def _screen_rows(
    modes: Sequence[AffineMode], delta: np.ndarray, aug: np.ndarray | None = None
) -> np.ndarray:
    """``(n, 2 g, 8)``: rows ``g + 2 delta g'`` then ``g - 2 delta g'`` of the active guards of
    one mode for ``n`` parameter sets (all with the same guard kinds) acting on ``z``."""
    act = _active(modes[0])
    g = np.zeros((len(modes), len(act), 8))
    if act:
        g[:, :, :6] = np.array([m.G[act] for m in modes])
        g[:, :, 7] = np.array([m.g0[act] for m in modes])
    if aug is None:
        aug = np.array([m.augmented for m in modes])
    rate = np.matmul(g, aug)  # d/dt (g z) = g M z
    c = 2.0 * np.asarray(delta)[:, None, None]
    return np.concatenate([g + c * rate, g - c * rate], axis=1)


def _compose(
    modes: Sequence[AffineMode],
    powers: np.ndarray,
    delta: np.ndarray,
    rows: int,
    aug: np.ndarray | None = None,
) -> np.ndarray:
    """Kernels ``(n, rows, 8)`` of one mode for ``n`` parameter sets from the stacked powers
    ``E^k`` (``(n, n_sub + 1, 8, 8)``, the last one the flow over the whole step). Rows beyond
    the mode's own are padding that evaluates to -1 (never flags)."""
    screen = _screen_rows(modes, delta, aug)
    n, s = screen.shape[:2]
    n_samp = powers.shape[1]
    K = np.zeros((n, rows, 8))
    K[:, :6, :] = powers[:, -1, :6, :]
    K[:, 6, 6] = K[:, 7, 7] = 1.0  # I and 1 carried over exactly
    Faug = np.zeros((n, 1, 8))
    Faug[:, 0, :6] = np.array([m.F for m in modes])
    K[:, F_ROW, :] = np.matmul(Faug, powers[:, -1])[:, 0, :]  # F_n = F x + f0 at the end
    K[:, F_ROW, 7] += np.array([m.f0 for m in modes])
    for k in range(n_samp):
        K[:, HEAD + k * s : HEAD + (k + 1) * s, :] = np.matmul(screen, powers[:, k])
    K[:, HEAD + n_samp * s :, 7] = -1.0
    return K


def kernel_rows(n_sub: int) -> int:
    """Rows of a kernel padded for the mode with the most guards."""
    return HEAD + (n_sub + 1) * 2 * N_GUARDS


def mode_kernels(disc: Discretisation, h: float) -> tuple[np.ndarray, ...]:
    """The five mode kernels of one parameter set for step ``h`` [s] (each with its own rows),
    from the integrator's own discretisation ``disc.kernel(mode, h)``."""
    out = []
    for mode, m in enumerate(disc.modes):
        kern = disc.kernel(mode, h)
        powers = np.array(kern.powers)[None]
        rows = HEAD + (kern.n_sub + 1) * 2 * len(_active(m))
        K = _compose([m], powers, np.array([kern.delta]), rows)[0]
        K.flags.writeable = False
        out.append(K)
    return tuple(out)


def stacked_kernels(params: Sequence[WedgeClutchParams], h: float, n_sub: int) -> np.ndarray:
    """Kernels of many parameter sets, ``(5, n, kernel_rows(n_sub), 8)``, discretised in one
    batch (``expm_pade`` on the stack of all modes of all sets)."""
    return _stacked(params, h, n_sub)[0]


def _stacked(params: Sequence[WedgeClutchParams], h: float, n_sub: int):
    """:func:`stacked_kernels`, and the modes, ``M`` (augmented), ``expm(M h / n_sub)`` and
    ``expm(M h)`` of every set (the last three ``(n, 5, 8, 8)``)."""
    modes = [build_modes(p) for p in params]
    n = len(params)
    delta = np.full(n, h / n_sub)
    aug = np.stack([[m.augmented for m in ms] for ms in modes])  # (n, 5, 8, 8)
    flow_h = _flows(aug, h)
    E = _flows(aug, h / n_sub)
    powers = np.empty((n, N_MODES, n_sub + 1, 8, 8))
    powers[:, :, 0] = np.eye(8)
    for k in range(1, n_sub):
        powers[:, :, k] = np.matmul(E, powers[:, :, k - 1])
    powers[:, :, n_sub] = flow_h
    out = np.empty((N_MODES, n, kernel_rows(n_sub), 8))
    for mode in range(N_MODES):
        out[mode] = _compose(
            [ms[mode] for ms in modes], powers[:, mode], delta, out.shape[2], aug[:, mode]
        )
    return out, modes, aug, E, flow_h


def _balance(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal balancing of a stack of square matrices by powers of two (the scaling of
    LAPACK's ``gebal``, batched): ``Mb = D^-1 M D`` with ``D = diag(d)``; exact in floating
    point. Returns ``(Mb, d)``."""
    Mb = M.copy()
    d = np.ones(M.shape[:-1])
    n = M.shape[-1]
    off = ~np.eye(n, dtype=bool)
    for _ in range(40):
        changed = False
        for i in range(n):
            c = np.sqrt((Mb[..., :, i] ** 2 * off[i]).sum(axis=-1))  # column i off the diagonal
            r = np.sqrt((Mb[..., i, :] ** 2 * off[i]).sum(axis=-1))  # row i off the diagonal
            ok = (c > 0.0) & (r > 0.0)
            f = np.exp2(np.round(0.5 * np.log2(np.where(ok, r, 1.0) / np.where(ok, c, 1.0))))
            better = ok & (c * f + r / f < 0.95 * (c + r))
            if not better.any():
                continue
            changed = True
            f = np.where(better, f, 1.0)
            Mb[..., :, i] *= f[..., None]
            Mb[..., i, :] /= f[..., None]
            d[..., i] *= f
        if not changed:
            break
    return Mb, d


def _flows(aug: np.ndarray, h: float) -> np.ndarray:
    """``expm(M h)`` of a stack of augmented mode matrices ``M`` (``(..., 8, 8)``), as
    ``Discretisation.flow`` does it: balanced, the integrator's ``expm_pade``, rows without
    dynamics (``I``, ``1``, held coordinates) kept exactly."""
    Mb, d = _balance(aug)
    E = expm_pade(Mb * h) * d[..., :, None] / d[..., None, :]
    held = ~aug.any(axis=-1)  # (..., 8)
    return np.where(held[..., None], np.eye(8), E)


@dataclass(frozen=True)
class Screen:
    """The guards ``g`` and rates ``d`` of one mode's active guards at the integrator's samples
    ``tau_k = k delta``, ``k = 0..n_samp-1``: ``S @ z`` gives ``g`` (sample-major) then ``d``."""

    S: np.ndarray
    n_samp: int
    n_act: int
    delta: float


def guard_screen(disc: Discretisation, mode: int, h: float) -> Screen:
    """:class:`Screen` of ``mode`` for steps of ``h`` from ``disc.guard_rows`` and the powers
    ``E^k`` of ``disc.kernel`` (the integrator's own samples)."""
    kern = disc.kernel(mode, h)
    act = _active(disc.modes[mode])
    rows = disc.guard_rows(mode)
    g_rows, d_rows = rows[act], rows[[N_GUARDS + j for j in act]]
    P = kern.powers[: kern.n_sub + 1]
    S = np.vstack([g_rows @ Pk for Pk in P] + [d_rows @ Pk for Pk in P]) if act else None
    return Screen(S, len(P), len(act), kern.delta)


def may_switch(screen: Screen, Z: np.ndarray) -> np.ndarray:
    """Whether ``advance`` could find a switch in the step from the columns ``[x, I, 1]`` of
    ``Z`` (8, n): on the samples of the guards ``g`` and rates ``d`` at both ends ``a, b`` of
    every sub-interval, ``g_b > 0``, or ``d_a > 0 > d_b`` with
    ``min(g_a + 2 delta d_a, g_b - 2 delta d_b) > 0`` (a maximum that may reach zero), the test
    by which the integrator dismisses a sub-interval. Where this is False, ``advance`` returns
    the unswitched end state. Returns a bool array (n,)."""
    if screen.S is None:
        return np.zeros(Z.shape[1], dtype=bool)
    Y = (screen.S @ Z).reshape(2, screen.n_samp, screen.n_act, -1)
    g, d = Y[0], Y[1]
    return may_cross(screen.delta, g[:-1], g[1:], d[:-1], d[1:]).any(axis=(0, 1))


def guard_screens(disc: Discretisation, h: float) -> tuple[Screen, ...]:
    """The :class:`Screen` of every mode."""
    return tuple(guard_screen(disc, m, h) for m in range(N_MODES))


class BatchKernel:
    """The stepping engine of both envs: steps ``N`` clutches at once (see the module
    docstring); :meth:`step_one` is its specialisation to one clutch (the single env).

    The states are columns: ``Zt`` is ``(8, N)`` with column ``i = [x_i, I_i, 1]``. ``disc``:
    one :class:`Discretisation` shared by all envs, or ``None`` for per-env parameters (set
    with :meth:`set_envs`).
    """

    def __init__(
        self, n: int, h: float, disc: Discretisation | None = None, on_zeno: str = "raise"
    ) -> None:
        self.n, self.h = n, h
        self.on_zeno = on_zeno
        self.last_zeno: list[int] = []
        self.shared = disc is not None
        self.n_slow = 0  # env-steps redone by ``advance`` so far
        self.n_batched = 0  # env-steps with a switch located by the batched EventLocator
        self.n_flagged = 0  # env-steps flagged by the kernel's screen so far
        self.last_slow = _EMPTY
        self.params: list[WedgeClutchParams | None] = [None] * n
        self._discs: list[Discretisation | None] = [disc] * n
        self._modes: list[tuple[AffineMode, ...] | None] = [None] * n
        self._locator: EventLocator | None = None
        if disc is not None:
            self.kernels = mode_kernels(disc, h)
            self._F_rows = np.array([m.F for m in disc.modes])
            self._f0 = np.array([m.f0 for m in disc.modes])
            self.screens = guard_screens(disc, h)
            self.n_sub = disc.n_sub(h)
        else:
            self.n_sub = 0
            self.stack = np.zeros((N_MODES, n, 0, 8))

    @property
    def locator(self) -> EventLocator | None:
        """The batched event locator (built on first use under a shared discretisation)."""
        if self._locator is None and self.shared:
            self._locator = EventLocator(self._discs[0], self.h)
        return self._locator

    def step_one(self, z: np.ndarray, mode: int, t0: float = 0.0) -> tuple[np.ndarray, int, float]:
        """:meth:`step` of one clutch (shared discretisation), as Python scalars: ``z = [x, I,
        1]`` (8,) is updated in place. The kernel of ``mode`` gives the end state, force and
        screen in one product; a flagged step that :func:`may_switch` keeps is redone by
        ``advance``. Returns ``(x_new, mode_new, F_n)``, ``x_new`` a fresh array."""
        y = self.kernels[mode] @ z
        v = y.tolist()
        if max(v[HEAD:]) > 0.0 and may_switch(self.screens[mode], z[:, None])[0]:
            disc = self._discs[0]
            x, mode = advance(disc, z[:6], mode, z[6], self.h, t0)
            z[:6] = x
            return x.copy(), mode, output_force(disc.modes, mode, x)
        x = y[:6]
        z[:6] = x
        f = v[F_ROW]
        return x, mode, (f if f > 0.0 else 0.0)

    def disc(self, i: int) -> Discretisation:
        """Env ``i``'s discretisation (built on first need under per-env parameters)."""
        d = self._discs[i]
        if d is None:
            d = self._discs[i] = Discretisation(self.params[i])
            if d.n_sub(self.h) != self.n_sub:
                raise RuntimeError(
                    f"env {i}: the integrator samples guards {d.n_sub(self.h)} times per step "
                    f"for {self.params[i]}, the batched kernels {self.n_sub}: randomise fewer "
                    "parameters at once"
                )
        return d

    def modes(self, i: int):
        """Env ``i``'s affine modes."""
        d = self._discs[i]
        if d is not None:
            return d.modes
        return self._modes[i] if self._modes[i] is not None else build_modes(self.params[i])

    def set_envs(self, idx: np.ndarray, params: Sequence[WedgeClutchParams]) -> None:
        """Per-env parameters: discretise envs ``idx`` for ``params`` (batched)."""
        if self.shared:
            raise RuntimeError("set_envs needs a BatchKernel built without a shared disc")
        if not len(idx):
            return
        # the integrator's sub-interval count for these parameters (it flags on that grid)
        if not self.n_sub:
            self.n_sub = Discretisation(params[0]).n_sub(self.h)
            self.stack = np.zeros((N_MODES, self.n, kernel_rows(self.n_sub), 8))
            self.stack[:, :, HEAD:, 7] = -1.0
        K, modes, aug, E, flow_h = _stacked(params, self.h, self.n_sub)
        self.stack[:, idx] = K
        if self._locator is None:
            self._locator = PerEnvLocator(self.n, self.h, self.n_sub, modes[0])
        self._locator.set(idx, params, modes, aug, E, flow_h)
        for i, p, ms in zip(idx.tolist(), params, modes, strict=True):
            self.params[i] = p
            self._modes[i] = ms
            self._discs[i] = None

    def _products(self, Zt: np.ndarray, idx: np.ndarray | None, m: int) -> np.ndarray:
        """``(rows, n)`` kernel outputs of mode ``m`` for envs ``idx`` (None: all)."""
        if self.shared:
            return self.kernels[m] @ (Zt if idx is None else Zt[:, idx])
        K = self.stack[m] if idx is None else self.stack[m][idx]
        Z = (Zt if idx is None else Zt[:, idx]).T[:, :, None]
        return np.matmul(K, Z)[:, :, 0].T

    def _screen(self, where: np.ndarray, Z0: np.ndarray, m: int) -> np.ndarray:
        """:func:`may_switch` for the flagged envs ``where`` (rows of ``Z0``) in mode ``m``."""
        if self.shared:
            return may_switch(self.screens[m], Z0.T)
        return np.array(
            [
                may_switch(guard_screen(self.disc(i), m, self.h), z[:, None])[0]
                for i, z in zip(where, Z0, strict=True)
            ],
            dtype=bool,
        )

    def step(
        self,
        Zt: np.ndarray,
        mode: np.ndarray,
        uniform: bool | None = None,
        skip: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance all envs by ``h`` from the columns ``[x, I, 1]`` of ``Zt`` (8, N) in
        ``mode`` (N,, updated in place). ``uniform``: whether all envs are known to share
        ``mode[0]`` (None: check). ``skip``: bool mask of envs whose result is discarded (not
        redone). Returns ``(Zt_new, F_n)``: the new columns (a fresh array, or ``Zt`` updated
        in place) and the end clamp forces [N] (N,). ``self.last_slow`` holds the envs whose
        step was redone with its switches located (by the :class:`EventLocator` or by
        ``advance``): only these can have changed mode."""
        m0 = int(mode[0])
        if uniform is None:
            uniform = bool((mode == m0).all())
        redo = []
        if uniform:
            Y = self._products(Zt, None, m0)
            screen = Y[HEAD:]
            if screen.max() > 0.0:
                where = np.flatnonzero(screen.max(axis=0) > 0.0)
                redo.append((where, Zt[:, where].T.copy()))
            Zt = Y[:8]
            F = np.maximum(Y[F_ROW], 0.0)
        else:
            F = np.empty(self.n)
            for m in np.unique(mode).tolist():
                idx = np.flatnonzero(mode == m)
                Y = self._products(Zt, idx, m)
                hit = Y[HEAD:].max(axis=0) > 0.0
                if hit.any():
                    where = idx[hit]
                    redo.append((where, Zt[:, where].T.copy()))
                Zt[:6, idx] = Y[:6]
                F[idx] = Y[F_ROW]
            np.maximum(F, 0.0, out=F)
        if skip is not None:
            redo = [(w[~skip[w]], Z0[~skip[w]]) for w, Z0 in redo]
            redo = [(w, Z0) for w, Z0 in redo if len(w)]
        self.last_zeno = []
        if not redo:
            self.last_slow = _EMPTY
            return Zt, F
        where = np.concatenate([w for w, _ in redo]) if len(redo) > 1 else redo[0][0]
        Z0 = np.concatenate([z for _, z in redo]) if len(redo) > 1 else redo[0][1]
        self.n_flagged += len(where)
        if (not self.shared or len(where) > SCALAR_UP_TO) and self.locator is not None:
            # the integrator's screen, and the common one-switch steps located, batched
            X, M, status = self.locator.advance(Z0, mode[where], None if self.shared else where)
            hit = status == LOCATED
            if hit.any():
                done = where[hit]
                Zt[:6, done] = X[hit].T
                mode[done] = M[hit]
                if self.shared:
                    F[done] = self._forces(X[hit], M[hit])
                else:
                    for i, x, m in zip(done.tolist(), X[hit], M[hit].tolist(), strict=True):
                        F[i] = output_force(self._modes[i], m, x)
                self.n_batched += len(done)
            keep = status != DISMISSED
            slow = status == FALLBACK
        else:
            keep = np.zeros(len(where), dtype=bool)
            for m in np.unique(mode[where]).tolist():
                sel = np.flatnonzero(mode[where] == m)
                keep[sel] = self._screen(where[sel], Z0[sel], m)
            slow = keep
        self.last_slow = where[keep]
        self.n_slow += int(slow.sum())
        for i, z0 in zip(where[slow].tolist(), Z0[slow], strict=True):
            d = self.disc(i)
            try:
                x, m = advance(d, z0[:6], int(mode[i]), float(z0[6]), self.h)
            except ZenoError:
                if self.on_zeno == "raise":
                    raise
                # hold the state of the step's start; the env ends the episode
                self.last_zeno.append(i)
                x, m = z0[:6], int(mode[i])
            Zt[:6, i] = x
            mode[i] = m
            F[i] = output_force(d.modes, m, x)
        return Zt, F

    def _forces(self, X: np.ndarray, M: np.ndarray) -> np.ndarray:
        """End clamp forces [N] of the rows ``X`` (n, 6) in modes ``M`` (shared disc):
        ``output_force`` batched (0 without contact, clipped at 0)."""
        F = (self._F_rows[M] * X).sum(axis=1) + self._f0[M]
        return np.where(IN_CONTACT_ARR[M], np.maximum(F, 0.0), 0.0)


# ------------------------------------------------------------------------ batched events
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


def _poly_roots(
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


class EventLocator:
    """Batched :func:`~wedge_env.integrator.advance` of many clutches of ONE parameter set (in
    any modes) for the steps with at most one switch of the common kind (home/open chatter,
    contact, separation, stick/slip).

    :meth:`advance` follows ``advance`` on its own kernels (``Discretisation.kernel``: the same
    samples, rates and local Taylor flows): the first sub-interval where a guard passes the
    integrator's screen, the root of that guard on the local flow by the same safeguarded
    Newton iteration (batched; the same root to ``EVENT_TOL``), the transition law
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
        n_sub, delta, K = self.n_sub, self.delta, self.K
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
        lpow = delta ** np.arange(K, dtype=float)
        absC = np.matmul(np.abs(W), np.abs(row)[:, :, None])[..., 0]
        tol0 = GRAZE_ROUNDING * (absC @ lpow)
        c0 = C[:, 0]
        at_start = c0 > tol0  # already across: the switch is at the sub-interval's start
        shift = ~at_start & (c0 >= -tol0)
        C[shift, 0] -= 2.0 * tol0[shift]
        gb = C @ lpow
        da = C[:, 1]
        db = (C[:, 1:] * np.arange(1.0, K)) @ lpow[:-1]
        simple = at_start | ((gb > 0.0) & ~((da <= 0.0) & (db > 0.0)))
        tau = np.zeros(len(idx))
        root = np.flatnonzero(simple & ~at_start)
        if len(root):
            tau[root] = _poly_roots(C[root], delta, C[root, 0], gb[root])
            for r in root[np.isnan(tau[root])].tolist():  # slow ones: the integrator's own
                tau[r] = poly_root(C[r].tolist(), 0.0, delta, float(C[r, 0]), float(gb[r]))
        rest = delta - tau
        simple &= rest > EVENT_TOL
        idx, k, jg, m0, W = idx[simple], k[simple], jg[simple], m0[simple], W[simple]
        e0 = None if envs is None else envs[idx]
        tau, rest = tau[simple], rest[simple]
        if not len(idx):
            return X, new_modes, ok
        ze = np.matmul(_pows(tau, K)[:, None, :], W)[:, 0]  # the state at the switch
        m1 = np.empty(len(idx), dtype=np.intp)
        kinds = self.kinds[m0, jg].tolist()
        env_list = idx.tolist() if envs is None else e0.tolist()
        for r, (er, mr, kr) in enumerate(zip(env_list, m0.tolist(), kinds, strict=True)):
            m1[r], ze[r, :6] = self._transition(er, mr, kr, ze[r, :6])
        # the rest of the sub-interval in the new mode: no second switch?
        W2 = self._local(ze, m1, e0)
        zb = np.matmul(_pows(rest, K)[:, None, :], W2)[:, 0]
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
    their local Taylor flows from ``M`` (``W_k = M W_{k-1} / k``), so no per-env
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
        self.last_times = np.empty(0)

    def set(self, idx, params, modes, aug, E, flow_h) -> None:
        """Envs ``idx`` now have ``params`` (their ``modes`` and matrices from ``_stacked``)."""
        self.aug[idx], self.E[idx], self.Fh[idx] = aug, E, flow_h
        g = np.zeros((len(idx), N_MODES, N_GUARDS, 8))
        for r, ms in enumerate(modes):
            for m, mode in enumerate(ms):
                g[r, m, :, :6] = mode.G
                g[r, m, :, 7] = mode.g0
        self.rows_env[idx] = np.concatenate([g, np.matmul(g, aug)], axis=2)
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
        M = self.aug[envs, modes]
        W = np.empty((len(z), self.K, 8))
        W[:, 0] = z
        for k in range(1, self.K):
            W[:, k] = np.matmul(M, W[:, k - 1, :, None])[..., 0] / k
        return W

    def _rows(self, modes, envs):
        return self.rows_env[envs, modes]

    def _transition(self, env, mode, kind, x):
        return switch_mode(self.params[env], self.modes_env[env], mode, kind, x)[:2]


_EMPTY = np.empty(0, dtype=np.intp)

__all__ = [
    "F_ROW",
    "HEAD",
    "BatchKernel",
    "EventLocator",
    "PerEnvLocator",
    "kernel_rows",
    "guard_screens",
    "may_switch",
    "mode_kernels",
    "stacked_kernels",
]
