"""Step kernels of the exact integrator for the envs: one product per step, one or many clutches.

For a step of ``h`` seconds at constant current, the kernel ``K_m`` of mode ``m`` is an
``(7 + n_sub * n_guards_m, 8)`` matrix with ``K_m @ [x, I, 1]`` = the state at the end of the step
(rows 0-5), the clamp force ``F_n`` at the end (row 6, before clipping at 0; 0 without contact)
and the mode's guards sampled at ``tau_k = k h / n_sub``, ``k = 1..n_sub`` (sample-major). The
rows are built exactly as :meth:`wedge_env.integrator.Discretisation.stacked` builds its own.

If no guard sample is positive, no switch happens inside the step and the end state is exact
(the fast path). Otherwise the step is redone by :func:`wedge_env.integrator.advance`, which
locates the switches: that fallback is the only place where events are handled, so the envs
and :func:`wedge_env.simulate` share one integrator.

:class:`BatchKernel` does the same for ``N`` clutches with numpy arrays: envs are grouped by
mode, each group takes one matrix product, and only envs with a positive guard sample fall back
to ``advance``. With per-env parameters the kernels are stacked per env, and their
discretisation is batched (:func:`stacked_kernels`, one ``scipy.linalg.expm`` call on a stack).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import expm

from .integrator import Discretisation, advance, n_samples, output_force
from .modes import G_NONE, N_GUARDS, AffineMode
from .params import WedgeClutchParams

N_MODES = 5
#: rows before the guard samples: the end state (6) and the end force (1)
HEAD = 7


def _active(m: AffineMode) -> list[int]:
    return [j for j, k in enumerate(m.guard_kinds) if k != G_NONE]


def _compose(m: AffineMode, flow_h: np.ndarray, flow_sub: np.ndarray, n_sub: int, rows: int):
    """Kernel rows of mode ``m`` from ``expm(M h)`` and ``expm(M h / n_sub)``.

    Works on stacks (leading axes) of flows. Rows beyond the mode's own are padding guards
    that evaluate to -1 (never positive).
    """
    lead = flow_h.shape[:-2]
    act = _active(m)
    Ggz = np.zeros((len(act), 8))
    Ggz[:, :6] = m.G[act]
    Ggz[:, 7] = m.g0[act]
    K = np.zeros((*lead, rows, 8))
    K[..., :6, :] = flow_h[..., :6, :]
    Faug = np.zeros(8)
    Faug[:6] = m.F
    K[..., 6, :] = Faug @ flow_h  # F_n = F x + f0 at the end of the step (0 without contact)
    K[..., 6, 7] += m.f0
    E = np.broadcast_to(np.eye(8), flow_sub.shape).copy()
    g = len(act)
    for k in range(n_sub):
        E = flow_sub @ E
        K[..., HEAD + k * g : HEAD + (k + 1) * g, :] = Ggz @ E
    K[..., HEAD + n_sub * g :, 7] = -1.0
    return K


def kernel_rows(h: float) -> int:
    """Rows of a kernel padded for the mode with the most guards."""
    return HEAD + n_samples(h) * N_GUARDS


def mode_kernels(disc: Discretisation, h: float) -> tuple[np.ndarray, ...]:
    """The five mode kernels of one parameter set for step ``h`` [s] (each with its own rows)."""
    n_sub = n_samples(h)
    out = []
    for mode, m in enumerate(disc.modes):
        rows = HEAD + n_sub * len(_active(m))
        K = _compose(m, disc.flow(mode, h), disc.flow(mode, h / n_sub), n_sub, rows)
        K.flags.writeable = False
        out.append(K)
    return tuple(out)


def stacked_kernels(discs: Sequence[Discretisation], h: float) -> np.ndarray:
    """Kernels of many parameter sets, ``(5, n, kernel_rows(h), 8)``, discretised in one batch.

    Every parameter set has the same mode structure (guards and outputs differ in value only),
    so the per-mode composition is applied to a stack of flows.
    """
    n_sub = n_samples(h)
    rows = kernel_rows(h)
    n = len(discs)
    aug = np.stack([[m.augmented for m in d.modes] for d in discs])  # (n, 5, 8, 8)
    flow_h = expm(aug * h)
    flow_sub = expm(aug * (h / n_sub))
    out = np.empty((N_MODES, n, rows, 8))
    for mode in range(N_MODES):
        for i, d in enumerate(discs):
            # guards and outputs are per parameter set: compose env by env on the batched flows
            out[mode, i] = _compose(d.modes[mode], flow_h[i, mode], flow_sub[i, mode], n_sub, rows)
    return out


def step_one(
    disc: Discretisation,
    kernels: Sequence[np.ndarray],
    z: np.ndarray,
    mode: int,
    h: float,
    t0: float = 0.0,
) -> tuple[np.ndarray, int, float]:
    """Advance one clutch by ``h`` [s]: ``z = [x, I, 1]`` is updated in place.

    Returns ``(x_new, mode_new, F_n)`` with ``x_new`` a fresh array.
    """
    y = kernels[mode] @ z
    v = y.tolist()
    if max(v[HEAD:]) > 0.0:
        x, mode = advance(disc, z[:6], mode, z[6], h, t0)
        z[:6] = x
        return x.copy(), mode, output_force(disc.modes, mode, x)
    x = y[:6]
    z[:6] = x
    f = v[6]
    return x, mode, (f if f > 0.0 else 0.0)


__all__ = ["BatchKernel", "kernel_rows", "mode_kernels", "stacked_kernels", "step_one"]


class BatchKernel:
    """Steps ``N`` clutches at once (see the module docstring).

    ``discs``: one :class:`Discretisation` shared by all envs (nominal parameters) or a list of
    ``N`` (per-env parameters, updated with :meth:`set_envs`).
    """

    def __init__(self, n: int, h: float, disc: Discretisation | None = None) -> None:
        self.n, self.h = n, h
        self.shared = disc is not None
        self.discs: list[Discretisation | None] = [disc] * n
        if disc is not None:
            self.kts = tuple(np.ascontiguousarray(K.T) for K in mode_kernels(disc, h))
        else:
            self.stack = np.zeros((N_MODES, n, kernel_rows(h), 8))
            self.stack[:, :, HEAD:, 7] = -1.0

    def set_envs(self, idx: np.ndarray, discs: Sequence[Discretisation]) -> None:
        """Per-env parameters: new discretisations for envs ``idx`` (batched)."""
        if self.shared:
            raise RuntimeError("set_envs needs a BatchKernel built without a shared disc")
        if len(idx):
            self.stack[:, idx] = stacked_kernels(discs, self.h)
        for i, d in zip(idx, discs, strict=True):
            self.discs[i] = d

    def _products(self, Z: np.ndarray, idx: np.ndarray | None, m: int) -> np.ndarray:
        if self.shared:
            return (Z if idx is None else Z[idx]) @ self.kts[m]
        if idx is None:
            return np.matmul(self.stack[m], Z[:, :, None])[:, :, 0]
        return np.matmul(self.stack[m][idx], Z[idx, :, None])[:, :, 0]

    def step(self, Z: np.ndarray, mode: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance all envs by ``h``: ``Z`` (N, 8) rows ``[x, I, 1]`` and ``mode`` (N,) are
        updated in place. Returns ``(F_n, slow)``: the end clamp forces [N] (N,) and the indices
        of the envs that fell back to ``advance``."""
        F = np.empty(self.n)
        m0 = int(mode[0])
        if (mode == m0).all():
            groups = [(m0, None)]
        else:
            groups = [(m, np.flatnonzero(mode == m)) for m in np.unique(mode).tolist()]
        redo = []
        for m, idx in groups:
            Y = self._products(Z, idx, m)
            hit = Y[:, HEAD:].max(axis=1) > 0.0
            if hit.any():
                where = np.flatnonzero(hit) if idx is None else idx[hit]
                redo.append((where, Z[where].copy()))
            if idx is None:
                Z[:, :6] = Y[:, :6]
                F[:] = Y[:, 6]
            else:
                Z[idx, :6] = Y[:, :6]
                F[idx] = Y[:, 6]
        np.maximum(F, 0.0, out=F)
        if not redo:
            return F, np.empty(0, dtype=np.intp)
        for where, Z0 in redo:
            for i, z0 in zip(where.tolist(), Z0, strict=True):
                d = self.discs[i]
                x, m = advance(d, z0[:6], int(mode[i]), float(z0[6]), self.h)
                Z[i, :6] = x
                mode[i] = m
                F[i] = output_force(d.modes, m, x)
        return F, np.concatenate([w for w, _ in redo])


def make_discretisation(params: WedgeClutchParams) -> Discretisation:
    """A fresh :class:`Discretisation` (kept here so the envs build it in one place)."""
    return Discretisation(params)
