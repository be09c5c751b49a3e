"""Physics prior for residual PPO: braked fill + static feedforward, from the observation only.

Used only where plain PPO did not reach the target in the time budget (see the policy
metadata ``action_mode``). The applied action is ``clip(u_prior(obs) + a, -1, 1)`` with ``a``
the (clipped) PPO action, ``u_prior`` computed from the raw sensor observation and the
scenario's NOMINAL parameters (never the episode's true ones):

- fill (no contact seen, ``F_n <= 1 N``, or no positive reference 5 ms ahead): a speed loop
  towards the nominal contact angle plus a 50 N preload, braking at half the maximum motor
  deceleration: ``I = I_0 + k_s (v_des - omega_m)``, ``v_des = sign(d) sqrt(2 a_b |d|)``;
- track: the static force balance ``I = I_0 + k_F F_ref(t + 5 ms)`` (affine in the force).

Every number the prior needs is a plain float in :class:`PriorSpec` (stored in policy.json).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: clamp force [N] above which contact is assumed
CONTACT_FORCE = 1.0
#: preload [N] the fill aims at beyond the contact angle
FILL_PRELOAD = 50.0
#: share of the maximum motor deceleration used for braking in the fill
BRAKE_FRACTION = 0.5
#: speed-loop gain of the fill [A/(rad/s)]
SPEED_GAIN = 1.0


@dataclass(frozen=True)
class PriorSpec:
    """Numbers of the prior (SI units) and the sensor-observation scales."""

    i0: float  # equilibrium current at zero force [A]
    k_force: float  # equilibrium current per newton [A/N]
    theta_target: float  # fill target motor angle [rad]
    decel: float  # braking deceleration [rad/s^2]
    speed_gain: float  # [A/(rad/s)]
    max_current: float  # [A]
    force_scale: float  # observation scale of forces [N]
    theta_scale: float  # [rad]
    omega_scale: float  # [rad/s]
    contact_force: float = CONTACT_FORCE  # [N]
    ref_index: int = 5  # observation entry of the reference used (t + 5 ms)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PriorSpec:
        try:
            spec = cls(**{k: (int(v) if k == "ref_index" else float(v)) for k, v in d.items()})
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bad prior spec {d!r}: {exc}") from exc
        vals = np.array([v for k, v in asdict(spec).items() if k != "ref_index"], dtype=float)
        if not np.all(np.isfinite(vals)) or spec.max_current <= 0:
            raise ValueError(f"bad prior spec {d!r}: non-finite or non-positive values")
        return spec

    @classmethod
    def for_env(cls, env_id: str, env_kwargs: dict[str, Any] | None = None) -> PriorSpec:
        """The prior of a scenario from its nominal parameters (``randomize`` ranges: centre)."""
        import gymnasium as gym

        import wedge_env  # noqa: F401
        from wedge_env.task import FORCE_SCALE, STATE_SCALE

        env = gym.make(env_id, **(env_kwargs or {}))
        base = env.unwrapped
        p = base.config.params
        centre = {name: 0.5 * (lo + hi) for name, lo, hi in base.config.randomize}
        if centre:
            p = p.replace(**centre)
        max_current = float(base.max_current)
        env.close()
        s = p.slip_sign
        i0 = p.equilibrium_current(0.0, s)
        k_force = (p.equilibrium_current(1000.0, s) - i0) / 1000.0
        target = p.n * (p.theta_contact + FILL_PRELOAD / (p.k_wp * p.R_cp * p.tan_alpha))
        return cls(
            i0=float(i0),
            k_force=float(k_force),
            theta_target=float(target),
            decel=float(BRAKE_FRACTION * p.K_t * max_current / p.J_m),
            speed_gain=SPEED_GAIN,
            max_current=max_current,
            force_scale=float(FORCE_SCALE),
            theta_scale=float(STATE_SCALE[0]),
            omega_scale=float(STATE_SCALE[1]),
        )

    def action(self, obs: np.ndarray) -> np.ndarray:
        """Prior action in ``[-1, 1]`` of raw sensor observations ``(..., 9)`` -> ``(..., 1)``."""
        obs = np.asarray(obs, dtype=np.float64)
        force = obs[..., 0] * self.force_scale
        theta = obs[..., 1] * self.theta_scale
        omega = obs[..., 2] * self.omega_scale
        f_ref = obs[..., self.ref_index] * self.force_scale
        d = self.theta_target - theta
        v_des = np.sign(d) * np.sqrt(2.0 * self.decel * np.abs(d))
        i_fill = self.i0 + self.speed_gain * (v_des - omega)
        i_track = self.i0 + self.k_force * f_ref
        track = (force > self.contact_force) & (f_ref > 0.0)
        current = np.where(track, i_track, i_fill)
        return np.clip(current / self.max_current, -1.0, 1.0)[..., None]


def residual_action(prior: PriorSpec, raw_obs: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Applied action ``clip(u_prior(raw_obs) + clip(a, -1, 1), -1, 1)`` (float32)."""
    u = prior.action(raw_obs) + np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
    return np.clip(u, -1.0, 1.0).astype(np.float32)
