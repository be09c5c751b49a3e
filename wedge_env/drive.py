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


def _pack(modes, m: int) -> np.ndarray:
    """Mode ``m``'s augmented matrix, guards ``G, g0`` and force ``F, f0`` as one vector."""
    a = modes[m]
    g = np.zeros((3, 8))  # the guard rows acting on z = [x, I, 1]
    g[:, :6], g[:, 7] = a.G, a.g0
    return np.concatenate([a.augmented.ravel(), g.ravel(), a.F, [a.f0]])


class HeldModes:
    """The affine modes of ``p``'s held plant (:meth:`WedgeClutchParams.held`) as closed-form
    functions of the held friction ``mu``, the plate speed ``w`` and ``mu_s' = max(mu_s, mu)``,
    built from :func:`~wedge_env.modes.build_modes` at a few points (the modes stay defined in
    one place): ``home`` and ``open`` do not depend on them; in ``slip`` (sign ``s``) every
    entry times the slip inertia ``J(mu) = J_w + (t - s mu) t R^2 M_cp`` is affine in ``mu``
    and ``w`` enters one guard offset linearly; in ``stick`` the entries are bilinear in ``w``
    and ``mu_s'``. ``ok``: the functions reproduce ``build_modes`` at the start of an episode
    to :data:`FIT_RTOL` (else the DriveKernel rebuilds every mode per step)."""

    def __init__(self, p: WedgeClutchParams) -> None:
        self.p = p
        mus0 = max(p.mu_s, 1.0)

        def at(mu: float, mu_s: float, w: float) -> tuple:
            return build_modes(_raw_held(p, mu, mu_s, w))

        m00, m10, m01 = at(0.0, mus0, 0.0), at(1.0, mus0, 0.0), at(0.0, mus0, 1.0)
        self.const = {HOME: _pack(m00, HOME), OPEN: _pack(m00, OPEN)}
        self.kernels: dict = {}  # the kernels of the constant modes (HeldDiscretisation)
        self.slip = {}
        for m, s in ((SLIP_POS, 1), (SLIP_NEG, -1)):
            y0 = p._slip_inertia(s, 0.0) * _pack(m00, m)
            y1 = p._slip_inertia(s, 1.0) * _pack(m10, m)
            self.slip[m] = (s, y0, y1 - y0, _pack(m01, m) - _pack(m00, m))
        a00, a10 = _pack(at(0.0, 0.0, 0.0), STICK), _pack(at(0.0, 0.0, 1.0), STICK)
        a01, a11 = _pack(at(0.0, 1.0, 0.0), STICK), _pack(at(0.0, 1.0, 1.0), STICK)
        self.stick = (a00, a10 - a00, a01 - a00, a11 - a10 - a01 + a00)
        q = p.held(p.slip_speed, p.T_0, 0.5 * p.slip_speed)
        ref = build_modes(q)
        self.ok = all(
            np.allclose(self.pack(m, q.mu_c, q.slip_speed), _pack(ref, m), rtol=0.0,
                        atol=FIT_RTOL * float(np.abs(_pack(ref, m)).max()))
            for m in range(5)
        )  # fmt: skip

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
        super().__init__(n_sub, delta, powers, rows, None, None)

    def _series(self) -> None:
        order = taylor_order(self._norm * self.delta)
        P = [np.eye(8)]
        for k in range(1, order + 1):
            P.append(P[-1] @ self._Mb / k)
        d = self._d
        self._taylor = np.array(P) * d[None, :, None] / d[None, None, :]
        self._k = np.arange(order + 1, dtype=float)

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
    """The five modes of a held plant, built by :func:`build_modes` on first use (a switch)."""

    __slots__ = ("_modes", "_q")

    def __init__(self, q: WedgeClutchParams) -> None:
        self._q, self._modes = q, None

    def __getitem__(self, m):
        if self._modes is None:
            self._modes = build_modes(self._q)
        return self._modes[m]

    def __len__(self) -> int:
        return 5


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
        self.modes = _LazyModes(q)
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


class DriveKernel:
    """Steps ``n`` clutches with varying friction (module docstring), one at a time on the
    engine's scalar path: the single env (``n = 1``) and the vector env share every line, so
    they agree exactly. Per env it holds the parameters, ``omega_s`` [rad/s] and ``T`` [K]."""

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
        self._kernels: OrderedDict = OrderedDict()  # held kernels (HeldDiscretisation.cache)
        self._env_fits: list[tuple[HeldModes, int, float] | None] = [None] * n

    # ------------------------------------------------------------------ episodes
    def set_envs(self, idx: np.ndarray, params: Sequence[WedgeClutchParams]) -> None:
        """Start episodes in envs ``idx``: ``omega_s = slip_speed``, ``T = T_0``."""
        for i, p in zip(np.asarray(idx).tolist(), params, strict=True):
            self.params[i] = p
            self.omega[i] = p.slip_speed
            self.temp[i] = p.T_0
            self.mu[i] = p.friction(p.slip_speed, p.T_0)
            self.force[i] = 0.0  # the envs set the initial force after their reset
            self._env_fits[i] = self._fit(p) if self.fast else None

    def _fit(self, p: WedgeClutchParams) -> tuple[HeldModes, int, float] | None:
        """``p``'s :class:`HeldModes` with the sub-interval count and norm of its start plant
        (cached, least recently used); ``None`` if the functions fail their check."""
        fit = self._fits.get(p)
        if fit is None:
            modes = HeldModes(p)
            start = self.disc(0, p.held(p.slip_speed, p.T_0))
            fit = self._fits[p] = (modes, start.n_sub(self.h), start._norm) if modes.ok else None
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
        p, omega = self.params[i], float(self.omega[i])
        if p.J_d == 0.0 or omega == 0.0:
            return omega
        f = float(self.force[i])
        return drive_step(p, float(self.mu[i]), omega, float(self.temp[i]), f, f, 0.5 * self.h)[0]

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
        """Env ``i``'s affine modes now (friction held at its present value)."""
        return self.disc(i).modes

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
        p = self.params[i]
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
        mu = float(self.mu[i])
        self.omega[i], self.temp[i] = drive_step(p, mu, omega, float(self.temp[i]), f0, f1, self.h)
        self.mu[i] = p.friction(self.omega[i], self.temp[i])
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
        in place; returns ``(Zt, F_n)`` (the skipped envs keep their state and drive)."""
        del uniform  # (every env is stepped on its own)
        F = np.empty(self.n)
        self.last_zeno = []
        for i in range(self.n):
            if skip is not None and skip[i]:
                F[i] = self.output_force(i, int(mode[i]), Zt[:6, i])
                continue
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
