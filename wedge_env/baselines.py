"""Classical baseline controllers (the :class:`wedge_env.rollout.Controller` protocol).

Both have a fill phase and then follow the reference one step ahead
(``info["reference_preview"][0]``, the reference at the end of the coming step). They read the
measured clamp force ``info["F_n"]``, the motor angle and speed (``info["state"]``, which the
sensors observe too; the env's optional sensor noise does not reach them), the reference, and
for their model ``info["params"]`` unless a fixed model ``params`` is given (e.g. to study a
friction mismatch: the model then sets the feedforward and the fill's contact angle).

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

#: clamp force [N] above which the force sensor reports contact
CONTACT_FORCE = 1.0
#: preload [N] that the braked fill aims at beyond the contact angle
FILL_PRELOAD = 50.0
FILLS = ("brake", "full")


class FeedforwardController:
    """Open loop from the static force balance: ``I = params.equilibrium_current(F_ref)``.

    Args:
        params: the controller's model; ``None`` = the episode's true parameters (from info).
        max_current: the env's current limit [A] (actions are ``I / max_current``).
        fill: ``"brake"`` or ``"full"`` (see the module docstring).
        brake_fraction: share of the maximum motor deceleration the braked fill plans with.
        speed_gain: speed-loop gain of the braked fill [A/(rad/s)].
    """

    def __init__(
        self,
        params: WedgeClutchParams | None = None,
        max_current: float = 5.0,
        fill: str = "brake",
        brake_fraction: float = 0.8,
        speed_gain: float = 1.0,
    ) -> None:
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
        self.filling = True
        self.last_stats: dict[str, Any] = {"status": "fill", "wall_s": 0.0}

    def reset(self, seed: int | None = None) -> None:
        self.filling = True

    def _model(self, info: dict[str, Any]) -> WedgeClutchParams:
        return self.params if self.params is not None else info["params"]

    def _action(self, current: float) -> np.ndarray:
        u = min(max(current / self.max_current, -1.0), 1.0)
        return np.array([u], dtype=np.float32)

    def _fill_current(self, p: WedgeClutchParams, info: dict[str, Any]) -> float | None:
        """The fill phase's current [A], or None once it is over."""
        if self.filling:
            contact = info["F_n"] > CONTACT_FORCE
            if contact and info["reference_preview"][0] > 0.0:
                self.filling = False
        self.last_stats = {"status": "fill" if self.filling else "track", "wall_s": 0.0}
        if not self.filling:
            return None
        if self.fill == "full":
            return self.max_current if info["F_n"] <= CONTACT_FORCE else self._hold(p)
        x = info["state"]
        target = p.n * p.wedge_angle_at_force(FILL_PRELOAD)
        dist = target - x[TH_M]
        decel = self.brake_fraction * p.K_t * self.max_current / p.J_m  # [rad/s^2]
        speed = math.copysign(math.sqrt(2.0 * decel * abs(dist)), dist)
        return self._hold(p) + self.speed_gain * (speed - x[OM_M])

    def _hold(self, p: WedgeClutchParams) -> float:
        return p.equilibrium_current(0.0, p.slip_sign)

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        p = self._model(info)
        fill = self._fill_current(p, info)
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
        fill = self._fill_current(p, info)
        if fill is not None:
            return self._action(fill)
        f_next = float(info["reference_preview"][0])
        err = float(info["reference"]) - float(info["F_n"])
        ff = p.equilibrium_current(f_next, p.slip_sign)
        # motor speed that the reference's slope needs (plate stiffness through wedge and worm)
        slope = (float(info["reference_preview"][1]) - f_next) / self.dt
        speed_ref = p.n * slope / p.force_per_wedge_rad
        current = ff + self.kp * err + self.ki * self.integral
        current -= self.kd * (info["state"][OM_M] - speed_ref)
        saturated = abs(current) >= self.max_current and (current > 0) == (err > 0)
        if not saturated:
            self.integral += err * self.dt
        return self._action(current)
