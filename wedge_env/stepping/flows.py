"""The flows of the stepping engine: exact zero-order-hold discretisation of every mode.

With the current held over a step, every mode's flow is ``z(tau) = expm(M tau) z0`` for
``z = [x, I, 1]``. The one matrix exponential (:func:`expm_pade`), the one balancing
(:func:`balance`), the one balanced flow (:func:`balanced_flow`), the guard and guard-rate rows
(:func:`guard_rate_rows`) and the step's sub-interval count (:func:`n_samples`) are defined here,
for one parameter set (:class:`Discretisation`: cached kernels per mode and step size) and for
stacks of many (the batched kernels of :mod:`wedge_env.stepping.kernels`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..modes import N_GUARDS, AffineMode, build_modes
from ..params import WedgeClutchParams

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


#: gebal's limits of safe scaling (LAPACK ``dlamch('S') / dlamch('P')``)
_SFMIN1 = np.finfo(float).tiny / (np.finfo(float).eps / 2)
_SFMAX1 = 1.0 / _SFMIN1
#: row and column norms the batched balancing scales without over- or underflow
_SAFE_NORM = (1e-250, 1e250)


def _doublings(a: np.ndarray, b: np.ndarray, strict: bool) -> np.ndarray:
    """Smallest ``k >= 0`` with ``a 4^k >= b`` (``> b`` if ``strict``), elementwise (a, b > 0)."""
    reach = np.greater if strict else np.greater_equal
    k = np.maximum(np.ceil(0.5 * np.log2(b / a)), 0.0).astype(np.int64)
    k = np.where(reach(np.ldexp(a, 2 * k), b), k, k + 1)
    low = np.maximum(k - 1, 0)
    return np.where((k > 0) & reach(np.ldexp(a, 2 * low), b), low, k)


def balance(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal balancing ``Mb = D^-1 M D``, ``D = diag(d)`` of powers of two (exact in floating
    point), of a square matrix or of each of a stack ``(..., m, m)``: LAPACK's ``gebal`` (job
    ``'S'``, as ``scipy.linalg.matrix_balance(M, permute=False)``). A single matrix goes to
    LAPACK; a stack to the same algorithm batched in numpy (the same sweeps, 2-norms, doubling
    loops in closed form and 0.95 acceptance: bit-identical to LAPACK, tests/test_simulate.py).
    Returns ``(Mb, d)``."""
    if M.ndim == 2:
        # LAPACK's dgebal itself (what matrix_balance(permute=False) calls, without its checks
        # and copies: the same numbers); lazy: scipy.linalg is slow to import
        from scipy.linalg.lapack import dgebal

        Mb, _, _, d, info = dgebal(np.asarray(M, dtype=float), scale=1, permute=0)
        if info != 0:
            raise ValueError(f"balance: LAPACK dgebal failed (info {info})")
        return Mb, d
    Mb = np.array(M, dtype=float, copy=True)
    d = np.ones(Mb.shape[:-1])
    for _ in range(1000):
        changed = False
        for i in range(Mb.shape[-1]):
            col, row = Mb[..., :, i], Mb[..., i, :]
            c = np.sqrt((col * col).sum(axis=-1))
            r = np.sqrt((row * row).sum(axis=-1))
            ok = (c != 0.0) & (r != 0.0)
            if not ok.any():
                continue
            c, r = np.where(ok, c, 1.0), np.where(ok, r, 1.0)
            lo, hi = _SAFE_NORM
            if not ((c > lo) & (c < hi) & (r > lo) & (r < hi)).all():
                raise ValueError("balance: a row or column norm lies outside [1e-250, 1e250]")
            # gebal doubles c (halving r) while c < r/2, then halves c while c/2 >= r
            up = _doublings(c, 0.5 * r, strict=False)
            e = up - _doublings(np.ldexp(r, -up), 0.5 * np.ldexp(c, up), strict=True)
            f = np.ldexp(1.0, e)
            s = d[..., i]
            go = ok & ~(np.ldexp(c, e) + np.ldexp(r, -e) >= 0.95 * (c + r))
            go &= ~((f < 1.0) & (s < 1.0) & (f * s <= _SFMIN1))
            go &= ~((f > 1.0) & (s > 1.0) & (s >= _SFMAX1 / f))
            if not go.any():
                continue
            changed = True
            f = np.where(go, f, 1.0)
            d[..., i] = s * f
            Mb[..., i, :] *= (1.0 / f)[..., None]
            Mb[..., :, i] *= f[..., None]
        if not changed:
            return Mb, d
    raise RuntimeError("balance: no convergence after 1000 sweeps")


def balanced_flow(Mb: np.ndarray, d: np.ndarray, held: np.ndarray, h: float) -> np.ndarray:
    """``expm(M h)`` of ``M = D Mb D^-1`` (from :func:`balance`; one matrix or a stack): the
    Pade-13 exponential of the balanced matrix, scaled back exactly; the rows ``held`` (bool,
    ``(..., 8)``: coordinates without dynamics, ``I`` and ``1``) kept exactly (identity)."""
    E = expm_pade(Mb * h) * d[..., :, None] / d[..., None, :]
    return np.where(held[..., None], np.eye(E.shape[-1]), E)


def flows(aug: np.ndarray, h: float) -> np.ndarray:
    """``expm(M h)`` of an augmented mode matrix ``M`` (8, 8) or a stack ``(..., 8, 8)``, as
    :meth:`Discretisation.flow` does it: :func:`balance`, then :func:`balanced_flow`."""
    Mb, d = balance(aug)
    return balanced_flow(Mb, d, ~aug.any(axis=-1), h)


def taylor_terms(M: np.ndarray, order: int, start: np.ndarray | None = None) -> np.ndarray:
    """The terms ``T_k = start M^k / k!``, ``k = 0..order``, of ``start expm(M tau) = sum_k
    tau^k T_k``, by ``T_k = T_{k-1} M / k`` from ``T_0 = start`` (default the identity), for a
    matrix ``M`` ``(m, m)`` or each of a stack ``(..., m, m)`` (``start``: ``(r, m)`` or
    ``(..., r, m)``): ``(..., order + 1, r, m)``. The one builder of the local Taylor series:
    the :class:`Discretisation`'s (the terms of its balanced matrices) and the per-env event
    locator's (the series of a state: ``start = z^T``, ``M`` transposed)."""
    T0 = np.eye(M.shape[-1]) if start is None else start
    T = np.empty((*M.shape[:-2], order + 1, T0.shape[-2], M.shape[-1]))
    T[..., 0, :, :] = T0
    for k in range(1, order + 1):
        T[..., k, :, :] = T[..., k - 1, :, :] @ M / k
    return T


def screen_rows(g: np.ndarray, rate: np.ndarray, delta) -> np.ndarray:
    """The guard screen's rows ``g + 2 delta g'`` then ``g - 2 delta g'`` (concatenated along
    the second-to-last axis) from guard rows ``g`` and their rate rows ``rate`` (``(..., j,
    8)``; ``delta``: the sub-interval length [s], a float or broadcasting): a guard with both
    bounds <= 0 at every sample cannot reach zero in the step. For one parameter set
    (``_Kernel.screen``) and stacks of many (the batched kernels)."""
    c = 2.0 * delta
    return np.concatenate([g + c * rate, g - c * rate], axis=-2)


def guard_rate_rows(modes: Sequence[AffineMode], aug: np.ndarray) -> np.ndarray:
    """``(len(modes), 2 N_GUARDS, 8)``: rows giving every guard ``g`` of each mode and its time
    derivative ``g M`` from ``z`` (``aug``: the modes' augmented matrices ``M``)."""
    g = np.zeros((len(modes), N_GUARDS, 8))
    if len(modes):
        g[:, :, :6] = np.array([m.G for m in modes])
        g[:, :, 7] = np.array([m.g0 for m in modes])
    return np.concatenate([g, np.matmul(g, aug)], axis=1)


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
            bounds = screen_rows(self.rows[:N_GUARDS], self.rows[N_GUARDS:], self.delta)
            up, down = bounds[:N_GUARDS], bounds[N_GUARDS:]
            S = np.vstack(
                [self.powers[j][:6]]
                + [up @ P for P in self.powers[: j + 1]]
                + [down @ P for P in self.powers[: j + 1]]
            )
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
        self.modes = build_modes(self.params)
        self._aug = tuple(m.augmented for m in self.modes)
        if not all(np.isfinite(M).all() for M in self._aug):
            raise ValueError(
                f"the parameters give non-finite mode matrices (an overflow: check the "
                f"inertias, masses and stiffnesses): {self.params}"
            )
        rows = guard_rate_rows(self.modes, np.array(self._aug))  # guards and their rates
        bal, taylor = [], []
        for M in self._aug:
            Mb, sc = balance(M)
            bal.append((Mb, sc))
            with np.errstate(over="ignore", invalid="ignore"):  # too fast: n_sub refuses it
                P = taylor_terms(Mb, TAYLOR_MAX_ORDER)
            # back to the original coordinates: exact, the scaling is by powers of two
            taylor.append(P * sc[None, :, None] / sc[None, None, :])
        self._guard_rows = tuple(rows)
        self._held = tuple(~M.any(axis=1) for M in self._aug)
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
        return balanced_flow(Mb, sc, self._held[mode], h)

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
