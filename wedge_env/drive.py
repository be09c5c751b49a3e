"""Plants whose friction changes during an engagement (docs/model.md, "Friction that changes
during an engagement"): the driveline's slip speed ``omega_s`` and the pack temperature ``T``
as states beside the wedge's six, and ``mu(omega_s, T)``.

:class:`DriveKernel` steps them for both envs (one clutch or ``N``), in place of the
:class:`~wedge_env.stepping.BatchKernel` of a constant-friction plant (the subset of its
interface the task core uses: ``step_one``, ``step``, ``modes``, ``set_envs``, ``last_zeno``,
``last_slow``). Each 1 ms plant step holds the friction at its value at the step start: the
wedge is stepped exactly by the engine (:func:`~wedge_env.stepping.advance`) on the paper's
plant :meth:`WedgeClutchParams.held` (``mu_c = mu(omega_s, T)`` at the step start, the plate
at ``omega_s`` of the step's middle, :meth:`DriveKernel.plate_speed`); then ``omega_s`` and
``T`` are advanced over the step with the clamp force linear between its
values at the step's ends (exponential integrators of the drag and of the cooling, the force
and slip power by the trapezoid rule). Lock-up (``omega_s`` reaches 0) is absorbing: the slip
speed stays 0 and the wedge sticks or slips on a resting plate (the paper's bench case).

The held plant changes every step, so its discretisation cannot be cached whole. The fast path
(:class:`HeldDiscretisation`, the default) builds only the kernels of the modes a step visits
(an event's new mode when it is located), at the held ``mu`` and plate speed, from closed forms
of the modes in them (:class:`HeldModes`), with one balancing and one engine exponential each,
cached by their exact arguments (``home`` and ``open`` never change, ``stick`` on a locked
plate neither). ``DriveKernel(fast=False)`` rebuilds every mode per step instead (a full
:class:`~wedge_env.stepping.Discretisation`): the same plant and steps, to 1e-10 relative
(tests/test_fade_fast.py), about 30x the CPU (experiments/speed/bench_fade.py).

The vector env's step (:meth:`DriveKernel.step`, ``N`` > 1) makes the fast path for all envs at
once (:meth:`DriveKernel._step_batch`): the plate speeds, held packs, forces, the drive and the
friction as arrays over envs (the same operations on each element as the scalar path), the
``home``/``open`` screens of the episode (shared by envs with equal modes), the ``slip`` and
``stick`` kernels built together (:func:`_build_kernels`: per kernel the same BLAS and LAPACK
calls as the one-kernel build) and each env's end state the BLAS product of its own screen (a
``gemv``, as :func:`~wedge_env.stepping.advance` makes it). An env whose screen sees a possible
switch is stepped alone by the scalar path (:meth:`DriveKernel._advance`, the single env's), so
the vector env gives the single env's floats bit for bit (tests/test_drive_batch.py,
tests/test_fade_golden.py), about 4.5x faster at 32 envs and 10x at 256 than one env at a time.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

from .modes import (
    HOME,
    IN_CONTACT,
    OM_WB,
    OPEN,
    SLIP_NEG,
    SLIP_POS,
    STICK,
    build_modes,
    output_force,
)
from .params import WedgeClutchParams
from .stepping import Discretisation, ZenoError, advance, balance, taylor_order
from .stepping.flows import TAYLOR_RADIUS, _Kernel, balanced_flow, screen_rows

#: held-friction discretisations a kernel keeps (a flat curve or a locked plate reuses them)
DISC_CACHE = 16
#: info fields of a varying-friction plant (true information: ``observes="state"``)
FRICTION_INFO = ("mu_c", "slip_speed", "slip_stable", "temperature")


def drive_step(
    p: WedgeClutchParams, mu: float, omega: float, temp: float, f0: float, f1: float, h: float
) -> tuple[float, float]:
    """``(omega_s, T)`` after a step of ``h`` [s] from ``omega`` [rad/s] and ``temp`` [K] with
    the friction ``mu`` held and the clamp force linear from ``f0`` to ``f1`` [N].

    ``J_d omega_s' = -n_faces mu R F_n sign(omega_s) - c_d omega_s`` (no driveline: ``J_d =
    0``, the slip speed is held) and ``C_th T' = n_faces mu R F_n |omega_s| - h_th (T -
    T_amb)``; the drag and the cooling exactly (exponential integrator), the force and the
    slip power as the mean of their values at the step's ends. ``omega_s`` reaching 0 is
    lock-up: it stays 0."""
    torque = p.n_faces * mu * p.R_cp  # clutch torque per newton of clamp force [N m/N]
    u0 = abs(omega)
    if p.J_d > 0.0 and u0 > 0.0:
        a = p.c_d / p.J_d
        phi = -math.expm1(-a * h) / a if a > 0.0 else h
        u1 = math.exp(-a * h) * u0 - torque * 0.5 * (f0 + f1) / p.J_d * phi
        u1 = max(u1, 0.0)
    else:
        u1 = u0
    power = 0.5 * torque * (f0 * u0 + f1 * u1)  # mean slip power over the step [W]
    g = p.h_th * h / p.C_th
    psi = -math.expm1(-g) / p.h_th if p.h_th > 0.0 else h / p.C_th
    temp1 = p.T_amb + math.exp(-g) * (temp - p.T_amb) + psi * power
    return math.copysign(u1, omega) if u1 > 0.0 else 0.0, temp1


# ---------------------------------------------------------------------- the held plant, fast
#: kernels of held slip and stick modes a DriveKernel keeps (keyed by the exact friction and
#: plate speed; those of home and open stay with their HeldModes)
KERNEL_CACHE = 64
#: parameter sets whose held-mode functions (:class:`HeldModes`) a DriveKernel keeps
FIT_CACHE = 16
#: largest relative difference of :class:`HeldModes` from :func:`build_modes` at its check
FIT_RTOL = 1e-11


_EYE8 = np.eye(8)
_EYE8.flags.writeable = False


def _powers(E: np.ndarray, n: int) -> np.ndarray:
    """``(n + 1, 8, 8)``: ``E^k`` for ``k = 0..n``, by doubling (one product per doubling)."""
    P = np.empty((n + 1, 8, 8))
    P[0], P[1] = _EYE8, E
    k = 1
    while k < n:
        m = min(k, n - k)
        np.matmul(P[k], P[1 : m + 1], out=P[k + 1 : k + m + 1])
        k += m
    return P


def _raw_held(p: WedgeClutchParams, mu: float, mu_s: float, plate: float) -> WedgeClutchParams:
    """``p`` as the paper's plant with ``mu_c = mu``, ``mu_s`` and ``slip_speed = plate``, the
    varying-friction model off, without the validation of ``__post_init__`` (``p`` was
    validated, and its slip inertia for every ``mu`` in [0, 1] with it)."""
    q = object.__new__(WedgeClutchParams)
    q.__dict__.update(p.__dict__)
    q.__dict__.update(mu_c=mu, mu_s=mu_s, slip_speed=plate, J_d=0.0, dmu_v=0.0, dmu_dT=0.0)
    return q


def _held(
    p: WedgeClutchParams, slip_speed: float, temperature: float, plate_speed: float | None = None
) -> WedgeClutchParams:
    """:meth:`WedgeClutchParams.held` (the same fields) without its validation (see
    :func:`_raw_held`)."""
    if not p.friction_varies:
        return p
    mu = p.friction(slip_speed, temperature)
    return _raw_held(
        p, mu, max(p.mu_s, mu), float(slip_speed if plate_speed is None else plate_speed)
    )


def _pack(modes, m: int) -> np.ndarray:
    """Mode ``m``'s augmented matrix, guards ``G, g0`` and force ``F, f0`` as one vector."""
    a = modes[m]
    g = np.zeros((3, 8))  # the guard rows acting on z = [x, I, 1]
    g[:, :6], g[:, 7] = a.G, a.g0
    return np.concatenate([a.augmented.ravel(), g.ravel(), a.F, [a.f0]])


#: the fields that :func:`_raw_held` sets: :class:`HeldModes`' functions do not depend on them
#: (but for ``mu_s`` through ``max(mu_s, 1)``)
_HELD_FIELDS = frozenset(("mu_c", "mu_s", "slip_speed", "J_d", "dmu_v", "dmu_dT"))


def _held_key(p: WedgeClutchParams) -> tuple:
    """What the closed forms of :class:`HeldModes` are made of: every field of ``p`` but those
    :func:`_raw_held` sets, and ``max(mu_s, 1)`` (plants with equal keys, e.g. draws of the
    random fade family, have equal functions: the same held plants go into them)."""
    d = p.__dict__
    return (*((k, v) for k, v in d.items() if k not in _HELD_FIELDS), max(p.mu_s, 1.0))


class HeldModes:
    """The affine modes of ``p``'s held plant (:meth:`WedgeClutchParams.held`) as closed-form
    functions of the held friction ``mu``, the plate speed ``w`` and ``mu_s' = max(mu_s, mu)``,
    built from :func:`~wedge_env.modes.build_modes` at a few points (the modes stay defined in
    one place): ``home`` and ``open`` do not depend on them; in ``slip`` (sign ``s``) every
    entry times the slip inertia ``J(mu) = J_w + (t - s mu) t R^2 M_cp`` is affine in ``mu``
    and ``w`` enters one guard offset linearly; in ``stick`` the entries are bilinear in ``w``
    and ``mu_s'``. ``ok``: the functions reproduce ``build_modes`` at the start of an episode
    to :data:`FIT_RTOL` (else the DriveKernel rebuilds every mode per step)."""

    def __init__(self, p: WedgeClutchParams, like: HeldModes | None = None) -> None:
        self.p = p
        self.kernels: dict = {}  # the kernels of the constant modes (HeldDiscretisation)
        if like is not None:  # the same functions (see :func:`_held_key`)
            self.const, self.slip, self.stick = like.const, like.slip, like.stick
            self.kinds = like.kinds
        else:
            self._fit_forms(p)
        q = _held(p, p.slip_speed, p.T_0, 0.5 * p.slip_speed)
        ref = build_modes(q)
        got = np.array([self.pack(m, q.mu_c, q.slip_speed) for m in range(5)])
        want = np.array([_pack(ref, m) for m in range(5)])
        atol = FIT_RTOL * np.abs(want).max(axis=1)  # (each mode's own scale)
        if np.isfinite(got).all() and np.isfinite(want).all():
            # np.allclose(got[m], want[m], rtol=0, atol=atol[m]) for every m, on finite values
            self.ok = bool((np.abs(got - want) <= atol[:, None]).all())
        else:
            self.ok = all(
                np.allclose(got[m], want[m], rtol=0.0, atol=float(atol[m])) for m in range(5)
            )

    def _fit_forms(self, p: WedgeClutchParams) -> None:
        """The closed forms, from :func:`build_modes` at a few held plants of ``p``."""
        mus0 = max(p.mu_s, 1.0)

        def at(mu: float, mu_s: float, w: float) -> tuple:
            return build_modes(_raw_held(p, mu, mu_s, w))

        m00, m10, m01 = at(0.0, mus0, 0.0), at(1.0, mus0, 0.0), at(0.0, mus0, 1.0)
        self.kinds = tuple(m.guard_kinds for m in m00)  # (the same in every held plant)
        self.const = {HOME: _pack(m00, HOME), OPEN: _pack(m00, OPEN)}
        self.slip = {}
        for m, s in ((SLIP_POS, 1), (SLIP_NEG, -1)):
            y0 = p._slip_inertia(s, 0.0) * _pack(m00, m)
            y1 = p._slip_inertia(s, 1.0) * _pack(m10, m)
            self.slip[m] = (s, y0, y1 - y0, _pack(m01, m) - _pack(m00, m))
        a00, a10 = _pack(at(0.0, 0.0, 0.0), STICK), _pack(at(0.0, 0.0, 1.0), STICK)
        a01, a11 = _pack(at(0.0, 1.0, 0.0), STICK), _pack(at(0.0, 1.0, 1.0), STICK)
        self.stick = (a00, a10 - a00, a01 - a00, a11 - a10 - a01 + a00)

    def pack(self, mode: int, mu: float, w: float) -> np.ndarray:
        """Packed mode ``mode`` of the held plant at friction ``mu`` and plate speed ``w``."""
        if mode in self.const:
            return self.const[mode]
        if mode == STICK:
            a0, aw, am, awm = self.stick
            mus = max(self.p.mu_s, mu)
            return a0 + w * aw + mus * am + (w * mus) * awm
        s, y0, y1, yw = self.slip[mode]
        return (y0 + mu * y1) / self.p._slip_inertia(s, mu) + w * yw

    def key(self, mode: int, mu: float, w: float) -> tuple:
        """What mode ``mode``'s held kernel depends on (a cache key)."""
        if mode in self.const:
            return (self, mode)
        if mode == STICK:
            return (self, mode, w, max(self.p.mu_s, mu))
        return (self, mode, mu, w)


class _LazyKernel(_Kernel):
    """A :class:`~wedge_env.stepping.flows._Kernel` whose local Taylor series (needed only
    where a switch is located) is made on first use, of the order for the norm ``norm``."""

    def __init__(self, n_sub, delta, powers, rows, Mb, d, norm) -> None:
        self._taylor = self._k = None
        self._Mb, self._d, self._norm = Mb, d, norm
        self._series_of: dict[int, tuple] = {}  # the series by order (shared by with_norm)
        super().__init__(n_sub, delta, powers, rows, None, None)

    def _series(self) -> None:
        order = taylor_order(self._norm * self.delta)
        series = self._series_of.get(order)
        if series is None:
            P = [np.eye(8)]
            for k in range(1, order + 1):
                P.append(P[-1] @ self._Mb / k)
            d = self._d
            taylor = np.array(P) * d[None, :, None] / d[None, None, :]
            series = self._series_of[order] = (taylor, np.arange(order + 1, dtype=float))
        self._taylor, self._k = series

    def with_norm(self, norm: float) -> _LazyKernel:
        """This kernel with the local series for the norm ``norm``: its arrays, partial
        kernels and series of each order shared (the same numbers: none depends on ``norm``
        but the series' order)."""
        kern = _LazyKernel(self.n_sub, self.delta, self.powers, self.rows, self._Mb, self._d, norm)
        kern.tails, kern.screens, kern._series_of = self.tails, self.screens, self._series_of
        return kern

    @property
    def taylor(self) -> np.ndarray:
        if self._taylor is None:
            self._series()
        return self._taylor

    @taylor.setter
    def taylor(self, value) -> None:
        if value is not None:
            self._taylor = value

    @property
    def k(self) -> np.ndarray:
        if self._k is None:
            self._series()
        return self._k

    @k.setter
    def k(self, value) -> None:
        if value is not None:
            self._k = value


class _Unfit(Exception):
    """The held kernel needs more sub-intervals than the episode's grid: rebuild instead."""


class _LazyModes:
    """The five modes of a held plant, built by :func:`build_modes` on first use (a switch):
    before that, ``modes[m].guard_kinds`` (what the engine reads of a mode where no switch
    happens) comes from ``kinds`` without building them."""

    __slots__ = ("_kinds", "_modes", "_q")

    def __init__(self, q: WedgeClutchParams, kinds: tuple | None = None) -> None:
        self._q, self._modes, self._kinds = q, None, kinds

    def built(self) -> tuple:
        if self._modes is None:
            self._modes = build_modes(self._q)
        return self._modes

    def __getitem__(self, m):
        if self._modes is None and self._kinds is not None:
            return _LazyMode(self, m)
        return self.built()[m]

    def __len__(self) -> int:
        return 5


class _LazyMode:
    """Mode ``m`` of a :class:`_LazyModes`: its guard kinds, anything else from the built mode."""

    __slots__ = ("_m", "_owner", "guard_kinds")

    def __init__(self, owner: _LazyModes, m: int) -> None:
        self._owner, self._m, self.guard_kinds = owner, m, owner._kinds[m]

    def __getattr__(self, name: str):
        return getattr(self._owner.built()[self._m], name)


class _GuardRows:
    __slots__ = ("_disc",)

    def __init__(self, disc: HeldDiscretisation) -> None:
        self._disc = disc

    def __getitem__(self, mode: int) -> np.ndarray:
        return self._disc.kernel(mode, self._disc.h).rows


class HeldDiscretisation:
    """What :func:`~wedge_env.stepping.advance` reads of a
    :class:`~wedge_env.stepping.Discretisation` (``params``, ``modes``, ``kernel``, the guard
    rows), for one step of a held plant: only the kernels of the modes the step visits, from
    :class:`HeldModes` at the held friction ``mu`` and plate speed ``w``, each by one balancing
    and the engine's exponential (:func:`~wedge_env.stepping.flows.balanced_flow`), cached by
    exact ``(mode, mu, w)`` in ``cache``. The sub-interval grid ``n_sub`` and the Taylor
    order's norm are the episode's (its start plant, :class:`Discretisation`); a mode whose
    series would need a finer grid raises :class:`_Unfit`."""

    def __init__(self, fit, q, mu, w, h, n_sub, norm, cache) -> None:
        self.fit, self.params, self.mu, self.w, self.h = fit, q, mu, w, h
        self.n_sub, self.norm, self.cache = n_sub, norm, cache
        self.modes = _LazyModes(q, fit.kinds)
        self._guard_rows = _GuardRows(self)
        self._packs: dict[int, np.ndarray] = {}

    def force(self, mode: int, x: np.ndarray) -> float:
        """Clamp force [N] in ``mode`` at ``x`` (as :func:`~wedge_env.modes.output_force`)."""
        if not IN_CONTACT[mode]:
            return 0.0
        pk = self._packs.get(mode)
        if pk is None:
            pk = self._packs[mode] = self.fit.pack(mode, self.mu, self.w)
        return max(float(pk[88:94] @ x + pk[94]), 0.0)

    def kernel(self, mode: int, h: float) -> _Kernel:
        const = mode in self.fit.const  # home and open: kept by the HeldModes, for good
        key = (*self.fit.key(mode, self.mu, self.w), h)
        kern = self.fit.kernels.get(key) if const else self.cache.get(key)
        if kern is not None:
            if not const:
                self.cache.move_to_end(key)
            return kern
        pk = self._packs.get(mode)
        if pk is None:
            pk = self._packs[mode] = self.fit.pack(mode, self.mu, self.w)
        M, g = pk[:64].reshape(8, 8), pk[64:88].reshape(3, 8)
        dg = g @ M  # the guards' rates
        Mb, d = balance(M)
        norm = max(self.norm, float(np.abs(Mb).sum(axis=0).max()))
        n_sub = self.n_sub if h == self.h else math.ceil(self.n_sub * h / self.h)
        delta = h / n_sub
        if norm * delta > TAYLOR_RADIUS * (1.0 + 1e-12):
            raise _Unfit
        P = _powers(balanced_flow(Mb, d, ~M.any(axis=1), delta), n_sub)
        kern = _LazyKernel(n_sub, delta, list(P), np.concatenate([g, dg]), Mb, d, norm)
        ud = screen_rows(g, dg, delta)  # (6, 8): the screen's bounds
        # ud @ P_k for every k in one product, ordered as Kernel.screen (bound, sample, guard)
        bounds = (ud @ P.transpose(1, 0, 2).reshape(8, -1)).reshape(2, 3, n_sub + 1, 8)
        kern.screens[n_sub] = np.concatenate(
            [P[n_sub, :6], bounds.transpose(0, 2, 1, 3).reshape(-1, 8)]
        )
        if const:
            self.fit.kernels[key] = kern
            return kern
        self.cache[key] = kern
        if len(self.cache) > KERNEL_CACHE:
            self.cache.popitem(last=False)
        return kern


class _Grid:
    """What :meth:`Discretisation.n_sub` reads of a :class:`Discretisation`."""

    __slots__ = ("_norm", "_rate")

    def __init__(self, norm: float, rate: float) -> None:
        self._norm, self._rate = norm, rate


def _start_grid(q: WedgeClutchParams, h: float) -> tuple[int, float]:
    """``(Discretisation(q).n_sub(h), Discretisation(q)._norm)``, from the same balancing and
    eigenvalues without the rest of a :class:`Discretisation` (its local series)."""
    aug = [m.augmented for m in build_modes(q)]
    if not all(np.isfinite(M).all() for M in aug):
        Discretisation(q)  # (raises the ValueError naming the parameters)
    norm = max(float(np.abs(balance(M)[0]).sum(axis=0).max()) for M in aug)
    rate = float(np.abs(np.linalg.eigvals(np.array(aug))).max())  # (LAPACK per matrix)
    return Discretisation.n_sub(_Grid(norm, rate), h), norm


#: the per-env constants of DriveKernel's batched step (:func:`_constants`)
_CONSTS = (
    "J_d", "E_h", "phi_h", "E_half", "phi_half", "n_faces", "R_cp", "E_g", "psi", "T_amb",
    "mu_c", "dmu_v", "omega_v", "dmu_dT", "mu_s", "tan_alpha", "J_w", "R2", "M_cp", "J_div",
)  # fmt: skip
_C = {name: k for k, name in enumerate(_CONSTS)}


def _constants(p: WedgeClutchParams, h: float) -> tuple[float, ...]:
    """The :data:`_CONSTS` of ``p`` for steps of ``h`` [s]: the factors of :func:`drive_step`
    that do not change over an episode (its exponentials over ``h`` and ``h / 2``, by the same
    expressions), the friction curve's and the slip inertia's parameters."""
    out = []
    for hh in (h, 0.5 * h):
        if p.J_d > 0.0:
            a = p.c_d / p.J_d
            out += [math.exp(-a * hh), -math.expm1(-a * hh) / a if a > 0.0 else hh]
        else:
            out += [1.0, 0.0]
    g = p.h_th * h / p.C_th
    psi = -math.expm1(-g) / p.h_th if p.h_th > 0.0 else h / p.C_th
    E_h, phi_h, E_half, phi_half = out
    return (
        p.J_d, E_h, phi_h, E_half, phi_half, p.n_faces, p.R_cp, math.exp(-g), psi, p.T_amb,
        p.mu_c, p.dmu_v, p.omega_v, p.dmu_dT, p.mu_s, p.tan_alpha, p.J_w, p.R_cp**2, p.M_cp,
        p.J_d if p.J_d > 0.0 else 1.0,  # (J_d to divide by: no 0 where it is not used)
    )  # fmt: skip


def _build_kernels(fits: list, packs: np.ndarray, h: float):
    """The held kernels of :meth:`HeldDiscretisation.kernel` for many (mode, friction, plate
    speed) at once, all on one sub-interval grid: ``fits`` the ``(HeldModes, n_sub, norm)`` of
    each, ``packs`` ``(G, 95)`` their packed modes. The same operations as the one-kernel
    build, batched over the first axis (each matrix product the same BLAS call per kernel, the
    balancing LAPACK's per matrix): the same floats. Returns ``(n_sub, delta, P, rows, Mb, d,
    norm, S, fit)``: the powers ``(G, n_sub + 1, 8, 8)``, guard rows ``(G, 6, 8)``, balanced
    matrices and scalings, norms ``(G,)``, the screens ``(G, 6 + 6 (n_sub + 1), 8)`` and
    whether each fits the grid (else :class:`_Unfit`)."""
    G = len(packs)
    n_sub = fits[0][1]
    delta = h / n_sub
    M = packs[:, :64].reshape(G, 8, 8)
    g = packs[:, 64:88].reshape(G, 3, 8)
    dg = g @ M  # the guards' rates
    Mb, d = np.empty((G, 8, 8)), np.empty((G, 8))
    dgebal = _lapack_dgebal()
    for r in range(G):  # balance(M[r]): LAPACK's dgebal, called as balance calls it
        Mb[r], _, _, d[r], info = dgebal(M[r], scale=1, permute=0)
        if info != 0:
            raise ValueError(f"balance: LAPACK dgebal failed (info {info})")
    norm = np.abs(Mb).sum(axis=1).max(axis=1)
    norm = np.maximum(np.array([f[2] for f in fits]), norm)
    fit = ~(norm * delta > TAYLOR_RADIUS * (1.0 + 1e-12))
    P = np.empty((G, n_sub + 1, 8, 8))
    P[:, 0] = _EYE8
    P[:, 1] = balanced_flow(Mb, d, ~M.any(axis=2), delta)
    k = 1
    while k < n_sub:  # _powers, batched
        m = min(k, n_sub - k)
        np.matmul(P[:, k : k + 1], P[:, 1 : m + 1], out=P[:, k + 1 : k + m + 1])
        k += m
    ud = screen_rows(g, dg, delta)  # (G, 6, 8)
    bounds = (ud @ P.transpose(0, 2, 1, 3).reshape(G, 8, -1)).reshape(G, 2, 3, n_sub + 1, 8)
    S = np.concatenate([P[:, n_sub, :6], bounds.transpose(0, 1, 3, 2, 4).reshape(G, -1, 8)], axis=1)
    rows = np.concatenate([g, dg], axis=1)
    return n_sub, delta, P, rows, Mb, d, norm, S, fit


def _lapack_dgebal():
    """LAPACK's dgebal (scipy.linalg, imported on first use: slow to import)."""
    global _DGEBAL
    if _DGEBAL is None:
        from scipy.linalg.lapack import dgebal

        _DGEBAL = dgebal
    return _DGEBAL


_DGEBAL = None


def _kernel_of(built, r: int) -> _LazyKernel:
    """Kernel ``r`` of a :func:`_build_kernels` batch as the :class:`_LazyKernel` that
    :meth:`HeldDiscretisation.kernel` builds (its own copies of the arrays)."""
    n_sub, delta, P, rows, Mb, d, norm, S, _ = built
    kern = _LazyKernel(
        n_sub, delta, list(P[r].copy()), rows[r].copy(), Mb[r].copy(), d[r].copy(), float(norm[r])
    )
    kern.screens[n_sub] = S[r].copy()
    return kern


def _max0(v: np.ndarray) -> np.ndarray:
    """``max(v, 0.0)`` of Python, elementwise (``v`` unless ``0.0 > v``: -0.0 and NaN kept)."""
    return v if (v >= 0.0).all() else np.where(0.0 > v, 0.0, v)


class DriveKernel:
    """Steps ``n`` clutches with varying friction (module docstring): one at a time on the
    engine's scalar path (:meth:`step_one`, the single env; a step of the vector env that may
    switch mode), or all at once (:meth:`step`), with the same floats. Per env it holds the
    parameters, ``omega_s`` [rad/s] and ``T`` [K] (and the batched step's tables)."""

    def __init__(self, n: int, h: float, on_zeno: str = "raise", fast: bool = True) -> None:
        self.n, self.h, self.on_zeno, self.fast = n, h, on_zeno, fast
        self.params: list[WedgeClutchParams | None] = [None] * n
        self.omega = np.zeros(n)
        self.temp = np.zeros(n)
        self.mu = np.zeros(n)
        self.force = np.zeros(n)  # clamp force at the end of the last step [N]
        self.last_zeno: list[int] = []
        self.last_slow = np.arange(n)
        self._discs: OrderedDict = OrderedDict()
        self._fits: OrderedDict = OrderedDict()  # HeldModes and the episode grid, per params
        self._forms_of: OrderedDict = OrderedDict()  # HeldModes per _held_key (their functions)
        self._modes: OrderedDict = OrderedDict()  # build_modes of held plants (:meth:`modes`)
        self._kernels: OrderedDict = OrderedDict()  # held kernels (HeldDiscretisation.cache)
        self._env_fits: list[tuple[HeldModes, int, float] | None] = [None] * n
        self._cl: list[tuple | None] = [None] * n  # (the constants of _c, as floats)
        #: per-env constants of the batched step (:meth:`_set_table`), one row per env
        self._c = np.zeros((len(_CONSTS), n))
        self._c[[_C["R2"], _C["J_div"], _C["omega_v"]]] = 1.0  # (envs not yet started)
        #: per-env closed forms of the held slip and stick modes (HeldModes: slip y0, y1, yw
        #: for slip+ and slip-, then stick a0, aw, am, awm), (10, n, 95)
        self._forms: np.ndarray | None = None
        #: envs on the batched fast path (a HeldModes fit), as a mask, their indices and the
        #: others' (a list)
        self._batched = np.zeros(n, dtype=bool)
        self._batch = np.zeros(0, dtype=np.intp)
        self._each: list[int] = list(range(n))
        #: the screens of the modes home and open of each env (their kernels do not change
        #: over an episode): an index into ``_screens`` per mode and env; equal screens (of
        #: equal parameters of these modes) share one, so that one product serves their envs
        self._screen_of = np.full((2, n), -1, dtype=np.intp)
        self._screens: list[np.ndarray | None] = []
        self._screen_kernels: list[_LazyKernel | None] = []  # a kernel of each screen
        self._screen_ids: dict[tuple, int] = {}  # screen index by (mode, grid, packed mode)
        self._screen_keys: list[tuple | None] = []
        self._screen_users: list[int] = []  # envs using each screen (freed at none)
        self._screen_free: list[int] = []

    # ------------------------------------------------------------------ episodes
    def set_envs(self, idx: np.ndarray, params: Sequence[WedgeClutchParams]) -> None:
        """Start episodes in envs ``idx``: ``omega_s = slip_speed``, ``T = T_0``."""
        for i, p in zip(np.asarray(idx).tolist(), params, strict=True):
            self.params[i] = p
            self.omega[i] = p.slip_speed
            self.temp[i] = p.T_0
            self.mu[i] = p.friction(p.slip_speed, p.T_0)
            self.force[i] = 0.0  # the envs set the initial force after their reset
            self._env_fits[i] = fit = self._fit(p) if self.fast else None
            self._batched[i] = self._set_table(i, p, fit)
        self._batch = self._batched.nonzero()[0]
        self._each = (~self._batched).nonzero()[0].tolist()

    def _set_table(self, i: int, p: WedgeClutchParams, fit) -> bool:
        """Env ``i``'s row of the batched step's tables: the constants of :func:`drive_step`
        over a step and half a step, of ``friction`` and of the slip inertia (each computed as
        :func:`drive_step` and :class:`WedgeClutchParams` compute them, so that the batched
        step gives the same floats), its held modes' closed forms and the screens of its
        constant modes. Returns whether the env can be stepped batched (a fit whose constant
        modes' kernels fit the episode's grid)."""
        self._c[:, i] = self._cl[i] = _constants(p, self.h)
        self._release_screens(i)
        if fit is None:
            return False
        if self._forms is None:
            self._forms = np.zeros((10, self.n, 95))
        modes = fit[0]
        for r, m in enumerate((SLIP_POS, SLIP_NEG)):
            _, y0, y1, yw = modes.slip[m]
            self._forms[3 * r : 3 * r + 3, i] = (y0, y1, yw)
        self._forms[6:, i] = modes.stick
        for m in (HOME, OPEN):  # the constant modes' screens (equal ones shared)
            pk = modes.const[m]
            sk = (m, fit[1], pk.tobytes())
            sid = self._screen_ids.get(sk)
            if sid is None:
                built = _build_kernels([fit], pk[None], self.h)
                sid = self._screen_free.pop() if self._screen_free else len(self._screens)
                if sid == len(self._screens):
                    self._screens.append(None)
                    self._screen_kernels.append(None)
                    self._screen_keys.append(None)
                    self._screen_users.append(0)
                self._screen_ids[sk], self._screen_keys[sid] = sid, sk
                self._screens[sid] = built[7][0]
                self._screen_kernels[sid] = _kernel_of(built, 0)
            self._screen_of[m, i] = sid
            self._screen_users[sid] += 1
            # the kernel's norm and grid check, as _build_kernels (the fit's norm may differ)
            shared = self._screen_kernels[sid]
            norm = max(fit[2], float(np.abs(shared._Mb).sum(axis=0).max()))
            if norm * (self.h / fit[1]) > TAYLOR_RADIUS * (1.0 + 1e-12):
                return False  # (_Unfit: the env is stepped alone, and rebuilt)
            key = (modes, m, self.h)
            if key not in modes.kernels:  # (for _advance: the same arrays, the fit's norm)
                modes.kernels[key] = shared.with_norm(norm)
        return True

    def _release_screens(self, i: int) -> None:
        """Env ``i`` no longer uses its screens (one used by no env is freed: the memory stays
        bounded by the envs' distinct parameter sets)."""
        for m in (HOME, OPEN):
            sid = int(self._screen_of[m, i])
            if sid < 0:
                continue
            self._screen_of[m, i] = -1
            self._screen_users[sid] -= 1
            if not self._screen_users[sid]:
                del self._screen_ids[self._screen_keys[sid]]
                self._screens[sid] = self._screen_kernels[sid] = self._screen_keys[sid] = None
                self._screen_free.append(sid)

    def _fit(self, p: WedgeClutchParams) -> tuple[HeldModes, int, float] | None:
        """``p``'s :class:`HeldModes` with the sub-interval count and norm of its start plant
        (cached, least recently used); ``None`` if the functions fail their check. Plants of
        one :func:`_held_key` share the functions (built once)."""
        fit = self._fits.get(p)
        if fit is None:
            key = _held_key(p)
            like = self._forms_of.get(key)
            modes = HeldModes(p, like)
            if like is None:
                self._forms_of[key] = modes
                if len(self._forms_of) > FIT_CACHE:
                    self._forms_of.popitem(last=False)
            else:
                self._forms_of.move_to_end(key)
            if modes.ok:
                n_sub, norm = _start_grid(_held(p, p.slip_speed, p.T_0), self.h)
                fit = (modes, n_sub, norm)
            self._fits[p] = fit
            if len(self._fits) > FIT_CACHE:
                self._fits.popitem(last=False)
        else:
            self._fits.move_to_end(p)
        return fit

    def held_disc(self, i: int) -> HeldDiscretisation | None:
        """Env ``i``'s plant over the next step as a :class:`HeldDiscretisation` (the fast
        path; ``None`` where it does not apply: then :meth:`disc`)."""
        if not self.fast:
            return None
        p, fit = self.params[i], self._env_fits[i]
        if fit is None:
            return None
        mu, w = float(self.mu[i]), self.plate_speed(i)
        q = _raw_held(p, mu, max(p.mu_s, mu), w)
        return HeldDiscretisation(fit[0], q, mu, w, self.h, fit[1], fit[2], self._kernels)

    def output_force(self, i: int, mode: int, x: np.ndarray) -> float:
        """Clamp force [N] of env ``i`` in ``mode`` at ``x`` with the friction held now."""
        hd = self.held_disc(i)
        return output_force(self.modes(i), mode, x) if hd is None else hd.force(mode, x)

    def plate_speed(self, i: int) -> float:
        """The plate speed the wedge sees over env ``i``'s next step [rad/s]: ``omega_s`` at the
        step's middle, predicted with the clamp force of the last step's end (second order for
        the wedge's angle in ``stick``; 0 after lock-up)."""
        omega = float(self.omega[i])
        if self.params[i].J_d == 0.0 or omega == 0.0:
            return omega
        f = float(self.force[i])
        return self._drive_one(i, float(self.mu[i]), omega, float(self.temp[i]), f, f, True)[0]

    def _drive_one(self, i: int, mu, omega, temp, f0, f1, half: bool = False):
        """:func:`drive_step` of env ``i`` over a step (``half``: half a step) from its
        constants (:func:`_constants`: the same floats); ``(omega_s, T)``."""
        J_d, E_h, phi_h, E_half, phi_half, n_faces, R_cp, E_g, psi, T_amb = self._cl[i][:10]
        E, phi = (E_half, phi_half) if half else (E_h, phi_h)
        torque = n_faces * mu * R_cp
        u0 = abs(omega)
        if J_d > 0.0 and u0 > 0.0:
            u1 = E * u0 - torque * 0.5 * (f0 + f1) / J_d * phi
            u1 = max(u1, 0.0)
        else:
            u1 = u0
        power = 0.5 * torque * (f0 * u0 + f1 * u1)
        temp1 = T_amb + E_g * (temp - T_amb) + psi * power
        return math.copysign(u1, omega) if u1 > 0.0 else 0.0, temp1

    def _friction_one(self, i: int, omega: float, temp: float) -> float:
        """``params.friction`` of env ``i`` (the same operations; numpy's exp, np.clip's
        comparisons)."""
        mu_c, dmu_v, omega_v, dmu_dT = self._cl[i][10:14]
        mu = mu_c + dmu_v * float(np.exp(-abs(omega) / omega_v)) + dmu_dT * (temp - self._cl[i][9])
        mu = mu if mu > 0.0 or mu != mu else 0.0
        return mu if mu < 1.0 or mu != mu else 1.0

    def held(self, i: int) -> WedgeClutchParams:
        """Env ``i``'s plant over the next step (:meth:`WedgeClutchParams.held`): the friction
        at the step start, the plate at :meth:`plate_speed`."""
        return self.params[i].held(float(self.omega[i]), float(self.temp[i]), self.plate_speed(i))

    def disc(self, i: int, q: WedgeClutchParams | None = None) -> Discretisation:
        """The discretisation of env ``i``'s held plant ``q`` (default :meth:`held`; cached,
        least recently used)."""
        q = self.held(i) if q is None else q
        d = self._discs.get(q)
        if d is None:
            d = self._discs[q] = Discretisation(q)
            if len(self._discs) > DISC_CACHE:
                self._discs.popitem(last=False)
        else:
            self._discs.move_to_end(q)
        return d

    def modes(self, i: int):
        """Env ``i``'s affine modes now (friction held at its present value): those of
        :meth:`disc` (built alone, cached, least recently used)."""
        q = _held(self.params[i], float(self.omega[i]), float(self.temp[i]), self.plate_speed(i))
        d = self._discs.get(q)
        if d is not None:
            return d.modes
        modes = self._modes.get(q)
        if modes is None:
            modes = self._modes[q] = build_modes(q)
            if len(self._modes) > DISC_CACHE:
                self._modes.popitem(last=False)
        else:
            self._modes.move_to_end(q)
        return modes

    def slip_stable(self) -> np.ndarray:
        """Whether each env's reinforcing slip model is stable now, ``tan(alpha) > mu``."""
        return np.array([p.tan_alpha > m for p, m in zip(self.params, self.mu, strict=True)])

    def info(self, i: int | None = None) -> dict:
        """The :data:`FRICTION_INFO` fields of env ``i`` (floats), or of all envs (arrays)."""
        if i is None:
            return {
                "mu_c": self.mu.copy(),
                "slip_speed": self.omega.copy(),
                "slip_stable": self.slip_stable(),
                "temperature": self.temp.copy(),
            }
        p = self.params[i]
        mu = float(self.mu[i])
        return {
            "mu_c": mu,
            "slip_speed": float(self.omega[i]),
            "slip_stable": bool(p.tan_alpha > mu),
            "temperature": float(self.temp[i]),
        }

    # ------------------------------------------------------------------ steps
    def _advance(
        self, i: int, z: np.ndarray, mode: int, t0: float
    ) -> tuple[np.ndarray, int, float]:
        """One plant step of env ``i`` from ``z = [x, I, 1]`` in ``mode``: on the fast path
        (:meth:`held_disc`) where it applies, else on a :class:`Discretisation` of the held
        plant (:meth:`_advance_rebuild`, the same plant and step)."""
        hd = self.held_disc(i)
        if hd is None:
            return self._advance_rebuild(i, z, mode, t0)
        x = z[:6].copy()
        omega = float(self.omega[i])
        if mode == STICK:
            x[OM_WB] = hd.w  # the wedge turns with the plate
        try:
            f0 = hd.force(mode, x)
            x, mode = advance(hd, x, mode, float(z[6]), self.h, t0)
        except _Unfit:
            return self._advance_rebuild(i, z, mode, t0)
        f1 = hd.force(mode, x)
        omega, temp = self._drive_one(i, float(self.mu[i]), omega, float(self.temp[i]), f0, f1)
        self.omega[i], self.temp[i] = omega, temp
        self.mu[i] = self._friction_one(i, omega, temp)
        self.force[i] = f1
        return x, mode, f1

    def _advance_rebuild(
        self, i: int, z: np.ndarray, mode: int, t0: float
    ) -> tuple[np.ndarray, int, float]:
        """:meth:`_advance` on a full :class:`Discretisation` of the held plant (every mode
        rebuilt: the reference of the fast path, ``fast=False``)."""
        p = self.params[i]
        q = self.held(i)
        disc = self.disc(i, q)
        x = z[:6].copy()
        omega = float(self.omega[i])
        if mode == STICK:
            x[OM_WB] = q.slip_speed  # the wedge turns with the plate
        f0 = output_force(disc.modes, mode, x)
        x, mode = advance(disc, x, mode, float(z[6]), self.h, t0)
        f1 = output_force(disc.modes, mode, x)
        mu = float(self.mu[i])
        self.omega[i], self.temp[i] = drive_step(p, mu, omega, float(self.temp[i]), f0, f1, self.h)
        self.mu[i] = p.friction(self.omega[i], self.temp[i])
        self.force[i] = f1
        return x, mode, f1

    def step_one(self, z: np.ndarray, mode: int, t0: float = 0.0) -> tuple[np.ndarray, int, float]:
        """One plant step of env 0: ``z`` (8,) updated in place; ``(x_new, mode_new, F_n)``.
        ``ZenoError`` propagates (the state and the drive are then unchanged)."""
        x, mode, force = self._advance(0, z, mode, t0)
        z[:6] = x
        return x.copy(), mode, force

    def step(
        self,
        Zt: np.ndarray,
        mode: np.ndarray,
        uniform: bool | None = None,
        skip: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One plant step of every env not in ``skip``: ``Zt`` (8, N) and ``mode`` (N,) updated
        in place; returns ``(Zt, F_n)`` (the skipped envs keep their state and drive).

        On the fast path the envs are stepped together (:meth:`_step_batch`: the held modes,
        kernels, end states, forces and the drive as arrays over envs); an env whose step may
        switch mode is stepped alone, as the single env (:meth:`_advance`). Either way the
        same floats as stepping each env alone."""
        del uniform  # (each env's own mode)
        F = np.empty(self.n)
        self.last_zeno = []
        slow: list[int] = []
        if not self.fast:
            run = np.ones(self.n, dtype=bool) if skip is None else ~np.asarray(skip, dtype=bool)
            each, rest = run.nonzero()[0].tolist(), (~run).nonzero()[0].tolist()
        elif skip is None or not skip.any():
            each, rest = self._each, []
            if len(self._batch) > 1:
                slow = self._step_batch(self._batch, Zt, mode, F)
            elif len(self._batch):
                slow = self._batch.tolist()  # (one env: cheaper alone)
        else:
            run = ~np.asarray(skip, dtype=bool)
            fits = self._batched
            held = (~run & fits).nonzero()[0]
            if len(held):  # the skipped envs' forces, with the friction held now
                F[held] = self._held_forces(held, mode[held], Zt[:6, held].T.copy())
            batch = (run & fits).nonzero()[0]
            if len(batch):
                slow = self._step_batch(batch, Zt, mode, F)
            each, rest = (run & ~fits).nonzero()[0].tolist(), (~run & ~fits).nonzero()[0].tolist()
        for i in rest:
            F[i] = self.output_force(i, int(mode[i]), Zt[:6, i])
        for i in sorted(slow + each) if slow else each:  # (in env order, as one at a time)
            try:
                x, m, f = self._advance(i, Zt[:, i], int(mode[i]), 0.0)
            except ZenoError:
                if self.on_zeno == "raise":
                    raise
                self.last_zeno.append(i)
                x, m = Zt[:6, i].copy(), int(mode[i])
                f = self.output_force(i, m, x)
            Zt[:6, i] = x
            mode[i] = m
            F[i] = f
        return Zt, F

    # ------------------------------------------------------------------ the batched step
    def _plate_batch(self, c: np.ndarray, mu, omega, temp, f) -> np.ndarray:
        """:meth:`plate_speed` of envs with the constants ``c`` (``_c[:, idx]``) and drive
        ``mu, omega, temp``, ``f`` the force at the last step's end (the same floats)."""
        half = self._drive_batch(c, mu, omega, temp, f, f, half=True)[0]
        held = (c[_C["J_d"]] == 0.0) | (omega == 0.0)
        return np.where(held, omega, half) if held.any() else half

    @staticmethod
    def _drive_batch(c: np.ndarray, mu, omega, temp, f0, f1, half: bool = False):
        """:func:`drive_step` of envs with the constants ``c`` over a step (``half``: half a
        step), elementwise with the same operations in the same order: ``(omega_s, T)``
        (``T`` None for half a step)."""
        E, phi = (c[_C["E_half"]], c[_C["phi_half"]]) if half else (c[_C["E_h"]], c[_C["phi_h"]])
        torque = c[_C["n_faces"]] * mu * c[_C["R_cp"]]
        u0 = np.abs(omega)
        u1 = E * u0 - torque * 0.5 * (f0 + f1) / c[_C["J_div"]] * phi
        # max(u1, 0.0) where J_d > 0 and u0 > 0, else u0 (u1 is never -0.0: E u0 >= +0)
        u1 = np.maximum(u1, 0.0)
        moving = (c[_C["J_d"]] > 0.0) & (u0 > 0.0)
        if not moving.all():
            u1 = np.where(moving, u1, u0)
        # copysign(u1, omega) if u1 > 0 else 0.0 (u1 >= 0; + 0.0 turns a -0.0 into 0.0)
        omega1 = np.copysign(u1, omega) + 0.0
        if half:
            return omega1, None
        power = 0.5 * torque * (f0 * u0 + f1 * u1)
        T_amb = c[_C["T_amb"]]
        return omega1, T_amb + c[_C["E_g"]] * (temp - T_amb) + c[_C["psi"]] * power

    @staticmethod
    def _friction_batch(c: np.ndarray, omega, temp) -> np.ndarray:
        """``params.friction`` of envs with the constants ``c`` (the same operations)."""
        mu = (
            c[_C["mu_c"]]
            + c[_C["dmu_v"]] * np.exp(-np.abs(omega) / c[_C["omega_v"]])
            + c[_C["dmu_dT"]] * (temp - c[_C["T_amb"]])
        )
        if (mu > 0.0).all() and (mu < 1.0).all():
            return mu  # (np.clip leaves it)
        return np.clip(mu, 0.0, 1.0)

    def _pack_rows(self, m: int, e: np.ndarray, c: np.ndarray, mu, w) -> np.ndarray:
        """``(len(e), 95)``: :meth:`HeldModes.pack` of envs ``e`` (constants ``c``) in the
        contact mode ``m`` at friction ``mu`` and plate speed ``w`` (elementwise, the same
        operations)."""
        forms, mu_m, w_m = self._forms, mu[:, None], w[:, None]
        if m == STICK:
            a0, aw, am, awm = forms[6:, e]
            mus = np.maximum(c[_C["mu_s"]], mu)[:, None]  # max(mu_s, mu)
            return a0 + w_m * aw + mus * am + (w_m * mus) * awm
        r, s = (0, 1) if m == SLIP_POS else (3, -1)
        y0, y1, yw = forms[r : r + 3, e]
        t = c[_C["tan_alpha"]]
        J = c[_C["J_w"]] + (t - s * mu) * t * c[_C["R2"]] * c[_C["M_cp"]]
        return (y0 + mu_m * y1) / J[:, None] + w_m * yw

    @staticmethod
    def _force_rows(X: np.ndarray, packs: np.ndarray) -> np.ndarray:
        """:meth:`HeldDiscretisation.force` in contact: ``max(F x + f0, 0)`` at the rows ``X``
        (n, 6) of the packed modes ``packs`` (each product the BLAS dot of ``F @ x``)."""
        return _max0(np.matmul(packs[:, None, 88:94], X[:, :, None])[:, 0, 0] + packs[:, 94])

    def _held_forces(self, idx: np.ndarray, mode: np.ndarray, X: np.ndarray) -> np.ndarray:
        """:meth:`output_force` of envs ``idx`` (on the fast path) in ``mode`` at ``X``."""
        c = self._c[:, idx]
        mu = self.mu[idx]
        w = self._plate_batch(c, mu, self.omega[idx], self.temp[idx], self.force[idx])
        F = np.zeros(len(idx))
        for m in set(mode.tolist()) - {HOME, OPEN}:
            r = (mode == m).nonzero()[0]
            F[r] = self._force_rows(X[r], self._pack_rows(m, idx[r], c[:, r], mu[r], w[r]))
        return F

    def _step_batch(self, idx: np.ndarray, Zt: np.ndarray, mode: np.ndarray, F: np.ndarray):
        """One plant step of the envs ``idx`` (all on the fast path) as :meth:`_advance` makes
        it, batched: the plate speeds, held packs, forces at the start, kernels (the slip
        ones built together, :func:`_build_kernels`) and end states of all envs at once (each
        end state the BLAS product of its own kernel's screen, as ``advance`` makes it). The
        envs whose screen sees a possible switch (or whose kernel does not fit its grid) are
        returned, unstepped, for :meth:`_advance` (their kernels cached for it); the others'
        states, forces and drive are written (``Zt``, ``F``, ``omega``, ``temp``, ``mu``,
        ``force``)."""
        h = self.h
        md = mode[idx]
        counts = np.bincount(md, minlength=5).tolist()
        if max(counts) < len(idx):  # the envs by mode (stable): a slice per mode
            order = md.argsort(kind="stable")
            idx, md = idx[order], md[order]
        G = len(idx)
        ends = [0]
        for k in counts:
            ends.append(ends[-1] + k)
        c = self._c[:, idx]
        mu, omega, temp = self.mu[idx], self.omega[idx], self.temp[idx]
        Z = Zt[:, idx].T.copy()  # (G, 8): [x, I, 1], rows contiguous
        a_st = ends[STICK]
        a_c = ends[SLIP_POS]  # the contact modes: rows a_c..G
        # the plate speed enters the contact modes only (home and open do not depend on it)
        w = np.zeros(G)
        if a_c < G:
            w[a_c:] = self._plate_batch(
                c[:, a_c:], mu[a_c:], omega[a_c:], temp[a_c:], self.force[idx[a_c:]]
            )
        if a_st < G:
            Z[a_st:, OM_WB] = w[a_st:]  # the wedge turns with the plate
        packs = np.zeros((G, 95))
        for m in (SLIP_POS, SLIP_NEG, STICK):
            lo, hi = ends[m], ends[m + 1]
            if hi > lo:
                packs[lo:hi] = self._pack_rows(m, idx[lo:hi], c[:, lo:hi], mu[lo:hi], w[lo:hi])
        f0 = np.zeros(G)
        if a_c < G:
            f0[a_c:] = self._force_rows(Z[a_c:, :6], packs[a_c:])
        X = np.empty((G, 6))
        quiet = np.zeros(G, dtype=bool)

        def product(rows, S) -> None:  # ``S @ z`` of each row: one gemv each (np.matmul)
            Y = np.matmul(S, Z[rows][:, :, None])[..., 0]
            X[rows] = Y[:, :6]
            quiet[rows] = Y[:, 6:].max(axis=1) <= 0.0  # no guard can reach zero in the step

        # home and open: the episode's kernels, one product per distinct screen
        for m in (HOME, OPEN):
            lo, hi = ends[m], ends[m + 1]
            if hi == lo:
                continue
            sid = self._screen_of[m, idx[lo:hi]]
            k0 = int(sid[0])
            if (sid == k0).all():
                product(slice(lo, hi), self._screens[k0][None])
                continue
            for k in set(sid.tolist()):
                product(lo + (sid == k).nonzero()[0], self._screens[k][None])
        # stick: cached by (plate speed, mu_s') (a locked plate repeats); slip: new each step
        build = list(range(a_c, a_st))
        fits = [self._env_fits[i] for i in idx[a_c:a_st].tolist()]
        cached: dict = {}
        for r in range(a_st, G):
            fit = self._env_fits[idx[r]]
            key = (*fit[0].key(STICK, float(mu[r]), float(w[r])), h)
            kern = self._kernels.get(key)
            if kern is None:
                build.append(r)
                fits.append(fit)
            else:
                self._kernels.move_to_end(key)
                cached.setdefault(id(kern), (kern, []))[1].append(r)
        for kern, rows in cached.values():
            product(rows, kern.screen(kern.n_sub)[None])
        built = {}
        if build:
            grid = fits[0][1]
            groups = (
                [(build, fits)]
                if all(f[1] == grid for f in fits)
                else [
                    (
                        [r for r, f in zip(build, fits, strict=True) if f[1] == n],
                        [f for f in fits if f[1] == n],
                    )
                    for n in {f[1] for f in fits}
                ]
            )
            for rows, fs in groups:
                b = _build_kernels(fs, packs[rows], h)
                ok = b[-1]
                if ok.all():
                    product(rows, b[7])
                elif ok.any():
                    product(np.array(rows)[ok], b[7][ok])  # (the others: _Unfit, for _advance)
                for q, r in enumerate(rows):
                    if ok[q]:
                        built[r] = (b, q)
            for r in range(a_st, G):  # (a locked plate's stick kernel comes again)
                if r in built:
                    self._cache_kernel(idx[r], r, md, mu, w, built)
        if quiet.all():
            e, cd, f1 = idx, c, np.zeros(G)
            if a_c < G:
                f1[a_c:] = self._force_rows(X[a_c:], packs[a_c:])
            omega1, temp1 = self._drive_batch(c, mu, omega, temp, f0, f1)
            Xd, slow = X, []
        else:
            slow_rows = (~quiet).nonzero()[0].tolist()
            for r in slow_rows:  # (the kernels _advance will look up)
                if r in built and r < a_st:
                    self._cache_kernel(idx[r], r, md, mu, w, built)
            slow = idx[slow_rows].tolist()
            done = quiet.nonzero()[0]
            e, Xd, cd = idx[done], X[done], c[:, done]
            f1 = np.zeros(len(done))
            touch = (done >= a_c).nonzero()[0]
            if len(touch):
                f1[touch] = self._force_rows(Xd[touch], packs[done[touch]])
            omega1, temp1 = self._drive_batch(cd, mu[done], omega[done], temp[done], f0[done], f1)
        self.omega[e], self.temp[e] = omega1, temp1
        self.mu[e] = self._friction_batch(cd, omega1, temp1)
        self.force[e] = f1
        Zt[:6, e] = Xd.T
        F[e] = f1
        return slow

    def _cache_kernel(self, i: int, r: int, md, mu, w, built) -> None:
        """Put row ``r``'s (env ``i``'s) built kernel in the held-kernel cache."""
        b, q = built[r]
        modes = self._env_fits[i][0]
        cache = self._kernels
        cache[(*modes.key(int(md[r]), float(mu[r]), float(w[r])), self.h)] = _kernel_of(b, q)
        if len(cache) > KERNEL_CACHE:
            cache.popitem(last=False)


def uses_drive(params: WedgeClutchParams, randomize: Sequence = ()) -> bool:
    """Whether episodes of ``params`` (with the ``(name, lo, hi)`` draws of ``randomize``) have
    varying friction: the nominal plant has it, or a draw can switch it on."""
    if params.friction_varies:
        return True
    return any(
        name in ("J_d", "dmu_v", "dmu_dT") and (lo, hi) != (0, 0) for name, lo, hi in randomize
    )


__all__ = [
    "FRICTION_INFO",
    "DriveKernel",
    "HeldDiscretisation",
    "HeldModes",
    "drive_step",
    "uses_drive",
]
