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
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

from .modes import OM_WB, STICK, output_force
from .params import WedgeClutchParams
from .stepping import Discretisation, ZenoError, advance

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


class DriveKernel:
    """Steps ``n`` clutches with varying friction (module docstring), one at a time on the
    engine's scalar path: the single env (``n = 1``) and the vector env share every line, so
    they agree exactly. Per env it holds the parameters, ``omega_s`` [rad/s] and ``T`` [K]."""

    def __init__(self, n: int, h: float, on_zeno: str = "raise") -> None:
        self.n, self.h, self.on_zeno = n, h, on_zeno
        self.params: list[WedgeClutchParams | None] = [None] * n
        self.omega = np.zeros(n)
        self.temp = np.zeros(n)
        self.mu = np.zeros(n)
        self.force = np.zeros(n)  # clamp force at the end of the last step [N]
        self.last_zeno: list[int] = []
        self.last_slow = np.arange(n)
        self._discs: OrderedDict = OrderedDict()

    # ------------------------------------------------------------------ episodes
    def set_envs(self, idx: np.ndarray, params: Sequence[WedgeClutchParams]) -> None:
        """Start episodes in envs ``idx``: ``omega_s = slip_speed``, ``T = T_0``."""
        for i, p in zip(np.asarray(idx).tolist(), params, strict=True):
            self.params[i] = p
            self.omega[i] = p.slip_speed
            self.temp[i] = p.T_0
            self.mu[i] = p.friction(p.slip_speed, p.T_0)
            self.force[i] = 0.0  # the envs set the initial force after their reset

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
        """One plant step of env ``i`` from ``z = [x, I, 1]`` in ``mode``."""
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
                F[i] = output_force(self.modes(i), int(mode[i]), Zt[:6, i])
                continue
            try:
                x, m, f = self._advance(i, Zt[:, i], int(mode[i]), 0.0)
            except ZenoError:
                if self.on_zeno == "raise":
                    raise
                self.last_zeno.append(i)
                x, m = Zt[:6, i].copy(), int(mode[i])
                f = output_force(self.modes(i), m, x)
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


__all__ = ["FRICTION_INFO", "DriveKernel", "drive_step", "uses_drive"]
