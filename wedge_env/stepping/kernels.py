"""Step kernels of the stepping engine: one matrix product gives a step's end state, force and
guard screen, for one clutch or a stack of parameter sets.

For a step of ``h`` seconds at constant current, the kernel ``K_m`` of mode ``m`` is a matrix
with ``K_m @ [x, I, 1]`` = the state at the end of the step (rows 0-5), ``I`` and ``1`` (rows
6-7, so that the first 8 rows are the next ``z``), the clamp force ``F_n`` at the end (row 8,
before clipping at 0; 0 without contact), then for every sample
``tau_k = k h / n_sub`` (``k = 0..n_sub``) and every guard of the mode ``g + 2 delta g'`` and
``g - 2 delta g'`` (``delta = h / n_sub``, ``g'`` the guard's rate). Their maximum bounds the
screen of :func:`~wedge_env.stepping.scalar.advance`: where it stays <= 0 no switch (sign
change or graze) can happen inside the step, and the end state is exact (the fast path). The
rows of one parameter set come from ``Discretisation.kernel`` (its powers ``E^k``); those of
many from the same flows batched (:func:`stacked_kernels`: :func:`~.flows.flows` on the stack
of all modes of all sets). A flagged step is screened again with the scalar path's own test
(:func:`may_switch`, built on :func:`~.roots.may_cross`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..modes import G_NONE, IN_CONTACT, N_GUARDS, AffineMode, build_modes
from ..params import WedgeClutchParams
from .flows import Discretisation, flows, guard_rate_rows, screen_rows
from .roots import may_cross

N_MODES = 5
#: rows before the guard screen: the end state (6), I and 1 (2), the end force (1)
HEAD = 9
#: row of the end force
F_ROW = 8
IN_CONTACT_ARR = np.array(IN_CONTACT, dtype=bool)


def _active(m: AffineMode) -> list[int]:
    return [j for j, k in enumerate(m.guard_kinds) if k != G_NONE]


def _screen_rows(
    modes: Sequence[AffineMode], delta: np.ndarray, aug: np.ndarray | None = None
) -> np.ndarray:
    """``(n, 2 g, 8)``: rows ``g + 2 delta g'`` then ``g - 2 delta g'`` of the active guards of
    one mode for ``n`` parameter sets (all with the same guard kinds) acting on ``z``."""
    act = _active(modes[0])
    if aug is None:
        aug = np.array([m.augmented for m in modes])
    rows = guard_rate_rows(modes, aug)
    g, rate = rows[:, act], rows[:, [N_GUARDS + j for j in act]]  # d/dt (g z) = g M z
    return screen_rows(g, rate, np.asarray(delta)[:, None, None])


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
    flow_h = flows(aug, h)
    E = flows(aug, h / n_sub)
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
