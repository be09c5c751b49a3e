"""The batched path of the stepping engine: :class:`BatchKernel` steps ``N`` clutches at once.

States are columns; envs are grouped by mode, each group takes one kernel product
(:mod:`wedge_env.stepping.kernels`). The flagged envs of a step go together to the
:class:`~wedge_env.stepping.locator.EventLocator` (:class:`~.locator.PerEnvLocator` under
per-env parameters), which applies the scalar path's screen to all of them at once and locates,
batched, the common steps with one switch; the rest (several candidate guards, grazes, a second
switch: about 0.5 % of the flagged steps) is redone by the scalar path,
:func:`~wedge_env.stepping.scalar.advance`, the only place where other events are handled.
With a shared discretisation and few flagged envs, they go to ``advance`` directly. The single
env is the ``N = 1`` case (:meth:`BatchKernel.step_one`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..modes import AffineMode, build_modes, output_force
from ..params import WedgeClutchParams
from .flows import Discretisation, ZenoError
from .kernels import (
    F_ROW,
    HEAD,
    IN_CONTACT_ARR,
    N_MODES,
    _stacked,
    guard_screen,
    guard_screens,
    kernel_rows,
    may_switch,
    mode_kernels,
)
from .locator import DISMISSED, FALLBACK, LOCATED, EventLocator, PerEnvLocator
from .scalar import advance

#: with a shared discretisation, at most this many flagged envs in a step are left to
#: ``advance`` (one env takes ~70 us there, a call of the batched locator ~250 us and more)
SCALAR_UP_TO = 4


class BatchKernel:
    """The batched path of the stepping engine, for both envs: steps ``N`` clutches at once
    (see the module docstring); :meth:`step_one` is its specialisation to one clutch (the
    single env).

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


_EMPTY = np.empty(0, dtype=np.intp)
