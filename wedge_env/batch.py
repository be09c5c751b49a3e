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
envs are grouped by mode, each group takes one matrix product, and only the flagged envs fall
back to ``advance``. With per-env parameters the kernels are stacked per env and discretised in
one batch at reset (:func:`stacked_kernels`: ``scipy.linalg.expm`` on the stack of all modes of
all envs); each env's ``Discretisation`` for the fallback is built on first need.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .integrator import Discretisation, ZenoError, advance, output_force
from .modes import G_NONE, N_GUARDS, AffineMode, build_modes
from .params import WedgeClutchParams

N_MODES = 5
#: rows before the guard screen: the end state (6), I and 1 (2), the end force (1)
HEAD = 9
#: row of the end force
F_ROW = 8


def _active(m: AffineMode) -> list[int]:
    return [j for j, k in enumerate(m.guard_kinds) if k != G_NONE]


def _screen_rows(modes: Sequence[AffineMode], delta: np.ndarray) -> np.ndarray:
    """``(n, 2 g, 8)``: rows ``g + 2 delta g'`` then ``g - 2 delta g'`` of the active guards of
    one mode for ``n`` parameter sets (all with the same guard kinds) acting on ``z``."""
    act = _active(modes[0])
    out = np.zeros((len(modes), 2 * len(act), 8))
    for i, m in enumerate(modes):
        g = np.zeros((len(act), 8))
        g[:, :6] = m.G[act]
        g[:, 7] = m.g0[act]
        rate = g @ m.augmented  # d/dt (g z) = g M z
        out[i, : len(act)] = g + 2.0 * delta[i] * rate
        out[i, len(act) :] = g - 2.0 * delta[i] * rate
    return out


def _compose(
    modes: Sequence[AffineMode], powers: np.ndarray, delta: np.ndarray, rows: int
) -> np.ndarray:
    """Kernels ``(n, rows, 8)`` of one mode for ``n`` parameter sets from the stacked powers
    ``E^k`` (``(n, n_sub + 1, 8, 8)``, the last one the flow over the whole step). Rows beyond
    the mode's own are padding that evaluates to -1 (never flags)."""
    screen = _screen_rows(modes, delta)
    n, s = screen.shape[:2]
    n_samp = powers.shape[1]
    K = np.zeros((n, rows, 8))
    K[:, :6, :] = powers[:, -1, :6, :]
    K[:, 6, 6] = K[:, 7, 7] = 1.0  # I and 1 carried over exactly
    Faug = np.zeros((n, 1, 8))
    for i, m in enumerate(modes):
        Faug[i, 0, :6] = m.F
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
    batch (``scipy.linalg.expm`` on the stack of all modes of all sets)."""
    modes = [build_modes(p) for p in params]
    n = len(params)
    delta = np.full(n, h / n_sub)
    aug = np.stack([[m.augmented for m in ms] for ms in modes])  # (n, 5, 8, 8)
    flow_h = expm(aug * h)
    E = expm(aug * (h / n_sub))
    powers = np.empty((n, N_MODES, n_sub + 1, 8, 8))
    powers[:, :, 0] = np.eye(8)
    for k in range(1, n_sub):
        powers[:, :, k] = np.matmul(E, powers[:, :, k - 1])
    powers[:, :, n_sub] = flow_h
    out = np.empty((N_MODES, n, kernel_rows(n_sub), 8))
    for mode in range(N_MODES):
        out[mode] = _compose([ms[mode] for ms in modes], powers[:, mode], delta, out.shape[2])
    return out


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
    ga, gb, da, db = g[:-1], g[1:], d[:-1], d[1:]
    two = 2.0 * screen.delta
    bulge = (da > 0.0) & (db < 0.0) & (np.minimum(ga + two * da, gb - two * db) > 0.0)
    return ((gb > 0.0) | bulge).any(axis=(0, 1))


def guard_screens(disc: Discretisation, h: float) -> tuple[Screen, ...]:
    """The :class:`Screen` of every mode."""
    return tuple(guard_screen(disc, m, h) for m in range(N_MODES))


def step_one(
    disc: Discretisation,
    kernels: Sequence[np.ndarray],
    screens: Sequence[Screen],
    z: np.ndarray,
    mode: int,
    h: float,
    t0: float = 0.0,
) -> tuple[np.ndarray, int, float]:
    """Advance one clutch by ``h`` [s] (``kernels``/``screens`` of ``disc`` for ``h``):
    ``z = [x, I, 1]`` is updated in place. Returns ``(x_new, mode_new, F_n)``, ``x_new`` fresh.
    """
    y = kernels[mode] @ z
    v = y.tolist()
    if max(v[HEAD:]) > 0.0 and may_switch(screens[mode], z[:, None])[0]:
        x, mode = advance(disc, z[:6], mode, z[6], h, t0)
        z[:6] = x
        return x.copy(), mode, output_force(disc.modes, mode, x)
    x = y[:6]
    z[:6] = x
    f = v[F_ROW]
    return x, mode, (f if f > 0.0 else 0.0)


class BatchKernel:
    """Steps ``N`` clutches at once (see the module docstring).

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
        self.n_flagged = 0  # env-steps flagged by the kernel's screen so far
        self.last_slow = _EMPTY
        self.params: list[WedgeClutchParams | None] = [None] * n
        self._discs: list[Discretisation | None] = [disc] * n
        if disc is not None:
            self.kernels = mode_kernels(disc, h)
            self.screens = guard_screens(disc, h)
            self.n_sub = disc.n_sub(h)
        else:
            self.n_sub = 0
            self.stack = np.zeros((N_MODES, n, 0, 8))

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
        return d.modes if d is not None else build_modes(self.params[i])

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
        self.stack[:, idx] = stacked_kernels(params, self.h, self.n_sub)
        for i, p in zip(idx.tolist(), params, strict=True):
            self.params[i] = p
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
        redone by ``advance``). Returns ``(Zt_new, F_n)``: the new columns (a fresh array, or
        ``Zt`` updated in place) and the end clamp forces [N] (N,). ``self.last_slow`` holds
        the envs redone by ``advance``."""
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
        kept = []
        for where, Z0 in redo:
            if skip is not None:
                live = ~skip[where]
                where, Z0 = where[live], Z0[live]
                if not len(where):
                    continue
            self.n_flagged += len(where)
            keep = self._screen(where, Z0, int(mode[where[0]]))
            if keep.any():
                kept.append((where[keep], Z0[keep]))
        self.last_zeno = []
        if not kept:
            self.last_slow = _EMPTY
            return Zt, F
        for where, Z0 in kept:
            self.n_slow += len(where)
            for i, z0 in zip(where.tolist(), Z0, strict=True):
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
        self.last_slow = np.concatenate([w for w, _ in kept])
        return Zt, F


_EMPTY = np.empty(0, dtype=np.intp)

__all__ = [
    "F_ROW",
    "HEAD",
    "BatchKernel",
    "kernel_rows",
    "mode_kernels",
    "stacked_kernels",
    "step_one",
]
