"""Classical baseline controllers (the :class:`wedge_env.rollout.Controller` protocol).

Both have a fill phase and then follow the reference one step ahead
(``info["reference_preview"][0]``, the reference at the end of the coming step).

Information (the contract of :mod:`wedge_env.rollout`): with ``information="sensors"``
(default, ``observes = "sensors"``) they read the clamp force, motor angle and motor speed from
the ``"sensors"`` observation (so the env's force-sensor noise reaches them) and nothing but the
reference from ``info``; with ``information="oracle"`` (``observes = "state"``) the noise-free
``info["F_n"]`` and the true ``info["state"]``. Their model is ``params`` (``knows =
"nominal"``, e.g. to study a friction mismatch: the model sets the feedforward and the fill's
contact angle), or the episode's ``info["params"]`` when ``params`` is None (``knows = "true"``).

Fill phase (``fill="brake"``, default): a time-optimal-like approach of the motor angle to the
contact angle of the model plus a 50 N preload, accelerating and braking at most at
``brake_fraction`` of the current limit's deceleration, until contact is seen (``F_n > 1 N``)
and the reference is positive. ``fill="full"``: full current until contact, which hits the
plate at about 175 rad/s motor speed and overshoots to about 21 kN at 10 deg.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .modes import OM_M, TH_M
from .params import WedgeClutchParams
from .sensing import decode_sensors

#: clamp force [N] above which the noise-free force reports contact (oracle information)
CONTACT_FORCE = 1.0
#: contact threshold [N] of the measured force (sensors information), below the fill preload;
#: contact needs :data:`SENSOR_CONTACT_SAMPLES` samples in a row above it (a 20 N noise alone
#: passes 30 N with 7 % chance per sample, three in a row with 0.03 %)
SENSOR_CONTACT_FORCE = 30.0
SENSOR_CONTACT_SAMPLES = 3
#: ``information`` values: what the baselines read (module docstring)
INFORMATION = ("sensors", "oracle")
#: preload [N] that the braked fill aims at beyond the contact angle
FILL_PRELOAD = 50.0
FILLS = ("brake", "full")


def fill_target(p: WedgeClutchParams) -> float:
    """Motor angle [rad] the braked fill aims at: the contact of ``p`` plus
    :data:`FILL_PRELOAD`."""
    return p.n * p.wedge_angle_at_force(FILL_PRELOAD)


def fill_decel(p: WedgeClutchParams, brake_fraction: float, max_current: float) -> float:
    """Braking deceleration [rad/s^2] of the fill: ``brake_fraction`` of the motor's at
    ``max_current`` [A]."""
    return brake_fraction * p.K_t * max_current / p.J_m


def braked_fill(dist, omega, decel, hold, speed_gain, creep_speed=0.0):
    """The braked fill's current [A] (floats or arrays): the speed loop ``hold + speed_gain
    (v_des - omega)`` towards ``v_des = sign(dist) sqrt(2 decel |dist|)`` (``dist`` [rad] to
    the target, ``omega`` [rad/s] the motor speed); with ``creep_speed > 0``, ``v_des =
    sqrt(creep_speed^2 + 2 decel max(dist, 0))`` (braking to the creep speed, then keeping it)."""
    if creep_speed > 0.0:
        v_des = np.sqrt(creep_speed**2 + 2.0 * decel * np.maximum(dist, 0.0))
    else:
        v_des = np.sign(dist) * np.sqrt(2.0 * decel * np.abs(dist))
    return hold + speed_gain * (v_des - omega)


class FeedforwardController:
    """Open loop from the static force balance: ``I = params.equilibrium_current(F_ref)``.

    Args:
        params: the controller's model; ``None`` = the episode's true parameters (from info).
        max_current: the env's current limit [A] (actions are ``I / max_current``).
        fill: ``"brake"`` or ``"full"`` (see the module docstring).
        brake_fraction: share of the maximum motor deceleration the braked fill plans with.
        speed_gain: speed-loop gain of the braked fill [A/(rad/s)].
        information: ``"sensors"`` (the observation) or ``"oracle"`` (true state and force).
        contact_force: force [N] above which contact is seen; default 1 N (oracle) or
            :data:`SENSOR_CONTACT_FORCE` (sensors, for :data:`SENSOR_CONTACT_SAMPLES` samples).
    """

    def __init__(
        self,
        params: WedgeClutchParams | None = None,
        max_current: float = 5.0,
        fill: str = "brake",
        brake_fraction: float = 0.8,
        speed_gain: float = 1.0,
        information: str = "sensors",
        contact_force: float | None = None,
    ) -> None:
        if information not in INFORMATION:
            raise ValueError(f"information must be one of {INFORMATION}, got {information!r}")
        if params is not None and not isinstance(params, WedgeClutchParams):
            raise ValueError(f"params must be a WedgeClutchParams or None, got {params!r}")
        if fill not in FILLS:
            raise ValueError(f"fill must be one of {FILLS}, got {fill!r}")
        if not 0.0 < brake_fraction <= 1.0:
            raise ValueError(f"brake_fraction must lie in (0, 1], got {brake_fraction!r}")
        if not (math.isfinite(max_current) and max_current > 0):
            raise ValueError(f"max_current must be > 0, got {max_current!r}")
        self.params = params
        self.max_current = float(max_current)
        self.fill = fill
        self.brake_fraction = float(brake_fraction)
        self.speed_gain = float(speed_gain)
        self.information = information
        #: the information contract (see :mod:`wedge_env.rollout`)
        self.observes = "sensors" if information == "sensors" else "state"
        self.knows = "true" if params is None else "nominal"
        if contact_force is None:
            contact_force = SENSOR_CONTACT_FORCE if information == "sensors" else CONTACT_FORCE
        if not (math.isfinite(contact_force) and contact_force > 0):
            raise ValueError(f"contact_force must be > 0 N, got {contact_force!r}")
        self.contact_force = float(contact_force)
        self.contact_samples = SENSOR_CONTACT_SAMPLES if information == "sensors" else 1
        self._above = 0
        self.filling = True
        self.last_stats: dict[str, Any] = {"status": "fill", "wall_s": 0.0}

    def reset(self, seed: int | None = None) -> None:
        self.filling = True
        self._above = 0

    def _model(self, info: dict[str, Any]) -> WedgeClutchParams:
        return self.params if self.params is not None else info["params"]

    def _measure(self, observation: np.ndarray, info: dict[str, Any]) -> tuple[float, ...]:
        """``(F_n [N], theta_m [rad], omega_m [rad/s])`` as the contract allows."""
        if self.observes == "state":
            x = info["state"]
            return float(info["F_n"]), float(x[TH_M]), float(x[OM_M])
        return decode_sensors(observation)

    def _action(self, current: float) -> np.ndarray:
        u = min(max(current / self.max_current, -1.0), 1.0)
        return np.array([u], dtype=np.float32)

    def _fill_current(
        self, p: WedgeClutchParams, info: dict[str, Any], y: tuple[float, ...]
    ) -> float | None:
        """The fill phase's current [A], or None once it is over (``y`` from ``_measure``)."""
        force, theta_m, omega_m = y
        if self.filling:
            self._above = self._above + 1 if force > self.contact_force else 0
            contact = self._above >= self.contact_samples
            if contact and info["reference_preview"][0] > 0.0:
                self.filling = False
        self.last_stats = {"status": "fill" if self.filling else "track", "wall_s": 0.0}
        if not self.filling:
            return None
        if self.fill == "full":
            return self.max_current if force <= self.contact_force else self._hold(p)
        decel = fill_decel(p, self.brake_fraction, self.max_current)
        return braked_fill(fill_target(p) - theta_m, omega_m, decel, self._hold(p), self.speed_gain)

    def _hold(self, p: WedgeClutchParams) -> float:
        return p.equilibrium_current(0.0, p.slip_sign)

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        p = self._model(info)
        fill = self._fill_current(p, info, self._measure(observation, info))
        if fill is not None:
            return self._action(fill)
        f_next = float(info["reference_preview"][0])
        return self._action(p.equilibrium_current(f_next, p.slip_sign))


class PIController(FeedforwardController):
    """Force PI with feedforward, motor-speed damping and anti-windup; fixed gains (10 deg).

    ``I = I_ff(F_ref) + kp e + ki integral(e) - kd (omega_m - omega_ref)`` with
    ``e = F_ref - F_n`` [N]. The speed term damps the lightly damped slip mode (motor inertia on
    the plate stiffness, about 11 rad/s at 10 deg); ``omega_ref`` is the motor speed that the
    reference's slope needs (``dF_ref/dt / force_per_motor_rad``, see
    :class:`~wedge_env.params.WedgeClutchParams`). The integrator stops while the current
    saturates in the direction of the error (conditional integration).

    Args:
        kp: proportional gain [A/N]. ki: integral gain [A/(N s)]. kd: speed gain [A/(rad/s)].
        dt: control period [s]. Others as :class:`FeedforwardController`.
    """

    #: gains tuned once at 10 deg (default parameters): near the smallest spectral radius of
    #: the discrete (1 ms) closed loop on the slip model, about 40 ms time constant
    KP, KI, KD = 7.5e-3, 0.1, 0.3

    def __init__(
        self,
        params: WedgeClutchParams | None = None,
        max_current: float = 5.0,
        kp: float = KP,
        ki: float = KI,
        kd: float = KD,
        dt: float = 1e-3,
        **fill_kwargs: Any,
    ) -> None:
        super().__init__(params, max_current, **fill_kwargs)
        self.kp, self.ki, self.kd, self.dt = float(kp), float(ki), float(kd), float(dt)
        self.integral = 0.0

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.integral = 0.0

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        p = self._model(info)
        y = self._measure(observation, info)
        fill = self._fill_current(p, info, y)
        if fill is not None:
            return self._action(fill)
        f_next = float(info["reference_preview"][0])
        err = float(info["reference"]) - y[0]
        ff = p.equilibrium_current(f_next, p.slip_sign)
        # motor speed that the reference's slope needs (plate stiffness through wedge and worm)
        slope = (float(info["reference_preview"][1]) - f_next) / self.dt
        speed_ref = p.n * slope / p.force_per_wedge_rad
        current = ff + self.kp * err + self.ki * self.integral
        current -= self.kd * (y[2] - speed_ref)
        saturated = abs(current) >= self.max_current and (current > 0) == (err > 0)
        if not saturated:
            self.integral += err * self.dt
        return self._action(current)
