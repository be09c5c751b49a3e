"""Physics prior for residual PPO: braked fill, feedforward and (optionally) PD force feedback.

Used only where plain PPO did not reach the target in the time budget (see the policy
metadata ``action_mode``). The applied action is ``clip(u_prior(obs) + a, -1, 1)`` with ``a``
the (clipped) PPO action, ``u_prior`` computed from the raw sensor observation and the
scenario's NOMINAL parameters (never the episode's true ones):

- fill (no contact seen, ``F_n <= 1 N``; without creep also while the reference 5 ms ahead is
  not positive): a speed loop towards a fill target (the contact angle of the nominal or a
  chosen wedge angle plus a 50 N preload), braking at a share of the maximum motor
  deceleration: ``I = I_0 + k_s (v_des - omega_m)``, ``v_des = sign(d) sqrt(2 a_b |d|)``, with
  with a creep speed ``v_c`` set: ``v_des = sqrt(v_c^2 + 2 a_b max(d, 0))`` (braking towards
  ``v_c`` at the target, then advancing at ``v_c`` until contact: the angle, hence the contact
  position, is unknown);
- track: ``I = I_0 + k_F F_ref(t+5 ms) + k_r dF_ref/dt + k_p (F_ref(t) - F_n)
  + k_d (dF_ref/dt - (dF/dtheta_m) omega_m)``: the static force balance, the ramp
  feedforward of the slip model (:func:`ramp_feedforward`) and a PD force feedback whose
  rate is measured through the motor speed. With ``k_p = k_d = 0`` (the original policies) it
  is a pure feedforward; with them the prior is a PD controller plus feedforward.

Every number the prior needs is a plain float in :class:`PriorSpec` (stored in policy.json);
fields added later default to 0 (off), so older policy files load and act unchanged.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from wedge_env.baselines import CONTACT_FORCE, braked_fill, fill_decel, fill_target
from wedge_env.params import CURRENT_LIMIT, WedgeClutchParams, check_current
from wedge_env.registration import nominal_params

#: share of the maximum motor deceleration used for braking in the fill
BRAKE_FRACTION = 0.5
#: preview spacing of the reference at t and t + 10 ms used for the rate [s]
PREVIEW_STEP = 0.010
#: speed-loop gain of the fill [A/(rad/s)]
SPEED_GAIN = 1.0


#: keys of the ``prior`` options (ppo.yml) understood by :meth:`PriorSpec.for_env`
PRIOR_OPTIONS = (
    "brake_fraction",
    "fill_alpha_deg",
    "creep_speed",
    "force_gain",
    "rate_feedforward",
    "k_p",
    "k_d",
)


def ramp_feedforward(p: WedgeClutchParams, s: int | None = None) -> tuple[float, float]:
    """Steady ramp response of the 4-state slip model: ``(dI/dF, dI/d(dF/dt))``.

    For ``F = F_0 + r t`` the particular solution needs ``I = I_0 + k_F F + k_r r`` with
    ``k_F = 1/G(0)``, ``k_r = -G'(0)/G(0)^2`` and ``G(s) = C (sI - A)^-1 B`` the transfer
    function current -> clamp force of :func:`wedge_env.modes.slip_model_4state` (``C`` the
    slip mode's force row). Units A/N and A/(N/s).
    """
    from wedge_env.modes import (
        OM_M,
        OM_WB,
        SLIP_NEG,
        SLIP_POS,
        TH_M,
        TH_WB,
        build_modes,
        slip_model_4state,
    )

    s = p.slip_sign if s is None else s
    A, B, _ = slip_model_4state(p, s)
    C = build_modes(p)[SLIP_POS if s == 1 else SLIP_NEG].F[[OM_M, TH_M, OM_WB, TH_WB]]
    Ainv_B = np.linalg.solve(A, B)
    g0 = -C @ Ainv_B
    g1 = -C @ np.linalg.solve(A, Ainv_B)
    return float(1.0 / g0), float(-g1 / g0**2)


#: accepted range of each number of a :class:`PriorSpec` read from a file (SI units): about
#: 100 times the shipped and any physical value, so that ``action`` stays finite for any finite
#: observation (a ``creep_speed`` of 1e308 would overflow in ``creep_speed**2``)
PRIOR_RANGES: dict[str, tuple[float, float]] = {
    "i0": (-CURRENT_LIMIT, CURRENT_LIMIT),  # [A]
    "k_force": (-1.0, 1.0),  # [A/N]
    "theta_target": (-1e4, 1e4),  # [rad]
    "decel": (0.0, 1e7),  # [rad/s^2]
    "speed_gain": (0.0, 1e3),  # [A/(rad/s)]
    "max_current": (0.0, CURRENT_LIMIT),  # [A]
    "force_scale": (0.0, 1e7),  # [N]
    "theta_scale": (0.0, 1e4),  # [rad]
    "omega_scale": (0.0, 1e5),  # [rad/s]
    "contact_force": (0.0, 1e6),  # [N]
    "k_rate": (-1.0, 1.0),  # [A/(N/s)]
    "k_p": (-10.0, 10.0),  # [A/N]
    "k_d": (-1.0, 1.0),  # [A/(N/s)]
    "force_per_rad": (0.0, 1e7),  # [N/rad]
    "creep_speed": (0.0, 1e4),  # [rad/s]
}
#: fields that must be > 0 (their range starts at 0, excluded)
POSITIVE_FIELDS = ("max_current", "force_scale", "theta_scale", "omega_scale")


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
    # optional terms (0: off; policies exported before they existed load unchanged)
    k_rate: float = 0.0  # rate feedforward [A/(N/s)] on dF_ref/dt at t + 5 ms
    k_p: float = 0.0  # proportional force feedback [A/N] on F_ref(t) - F_n
    k_d: float = 0.0  # damping [A/(N/s)] on dF_ref/dt - force_per_rad * omega_m
    force_per_rad: float = 0.0  # clamp force per motor radian in slip [N/rad]
    creep_speed: float = 0.0  # fill: minimum motor speed [rad/s] until contact is seen

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PriorSpec:
        try:
            spec = cls(**{k: (int(v) if k == "ref_index" else float(v)) for k, v in d.items()})
            if spec.ref_index not in range(5, 8):
                raise ValueError(f"ref_index must be 5, 6 or 7, got {spec.ref_index}")
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bad prior spec {d!r}: {exc}") from exc
        for key, (lo, hi) in PRIOR_RANGES.items():
            v = getattr(spec, key)
            if not (lo <= v <= hi) or (lo == 0.0 and key in POSITIVE_FIELDS and v == 0.0):
                low = "(0" if key in POSITIVE_FIELDS else f"[{lo:g}"
                raise ValueError(f"{key!r} must lie in {low}, {hi:g}], got {v!r}")
        return spec

    @classmethod
    def from_params(
        cls,
        params: WedgeClutchParams,
        max_current: float = 5.0,
        options: dict[str, Any] | None = None,
    ) -> PriorSpec:
        """The prior for the nominal parameters ``params`` and the env's current limit
        ``max_current`` [A].

        ``options`` (the ``prior`` mapping of ppo.yml; all optional, defaults = the original
        prior): ``brake_fraction`` (share of the maximum motor deceleration in the fill, 0.5),
        ``fill_alpha_deg`` (wedge angle whose contact the fill aims at: default the nominal
        one), ``creep_speed`` [rad/s] (keep advancing at least this fast until contact is
        seen), ``force_gain`` (``"nominal"``: static balance of the nominal parameters, or
        ``"zero"``: only the zero-force current), ``rate_feedforward`` (bool: the ramp term of
        the slip model), ``k_p`` [A/N] and ``k_d`` [A/(N/s)] (PD feedback on the force error).
        """
        from wedge_env.task import FORCE_SCALE, STATE_SCALE

        if not isinstance(params, WedgeClutchParams):
            raise ValueError(f"params must be a WedgeClutchParams, got {type(params).__name__}")
        p = params
        max_current = check_current(max_current, "max_current")
        opt = dict(options or {})
        unknown = set(opt) - set(PRIOR_OPTIONS)
        if unknown:
            raise ValueError(f"unknown prior option(s) {sorted(unknown)}; known: {PRIOR_OPTIONS}")
        s = p.slip_sign
        i0 = p.equilibrium_current(0.0, s)
        k_force = (p.equilibrium_current(1000.0, s) - i0) / 1000.0
        force_gain = opt.get("force_gain", "nominal")
        if force_gain not in ("nominal", "zero"):
            raise ValueError(f"force_gain must be 'nominal' or 'zero', got {force_gain!r}")
        if force_gain == "zero":
            k_force = 0.0
        k_rate = ramp_feedforward(p)[1] if opt.get("rate_feedforward", False) else 0.0
        pf = p.replace(alpha_deg=float(opt["fill_alpha_deg"])) if "fill_alpha_deg" in opt else p
        target = fill_target(pf)
        brake = float(opt.get("brake_fraction", BRAKE_FRACTION))
        if not 0.0 < brake <= 1.0:
            raise ValueError(f"brake_fraction must be in (0, 1], got {brake}")
        return cls(
            i0=float(i0),
            k_force=float(k_force),
            theta_target=float(target),
            decel=float(fill_decel(p, brake, max_current)),
            speed_gain=SPEED_GAIN,
            max_current=max_current,
            force_scale=float(FORCE_SCALE),
            theta_scale=float(STATE_SCALE[0]),
            omega_scale=float(STATE_SCALE[1]),
            k_rate=float(k_rate),
            k_p=float(opt.get("k_p", 0.0)),
            k_d=float(opt.get("k_d", 0.0)),
            force_per_rad=float(p.force_per_motor_rad),
            creep_speed=float(opt.get("creep_speed", 0.0)),
        )

    @classmethod
    def for_env(
        cls,
        env_id: str,
        env_kwargs: dict[str, Any] | None = None,
        options: dict[str, Any] | None = None,
    ) -> PriorSpec:
        """:meth:`from_params` for a registered scenario: its nominal parameters
        (:func:`nominal_params`) and current limit."""
        params, max_current = nominal_params(env_id, env_kwargs)
        return cls.from_params(params, max_current, options)

    def action(self, obs: np.ndarray) -> np.ndarray:
        """Prior action in ``[-1, 1]`` of raw sensor observations ``(..., 9)`` -> ``(..., 1)``."""
        obs = np.asarray(obs, dtype=np.float64)
        force = obs[..., 0] * self.force_scale
        theta = obs[..., 1] * self.theta_scale
        omega = obs[..., 2] * self.omega_scale
        f_ref = obs[..., self.ref_index] * self.force_scale
        i_fill = braked_fill(
            self.theta_target - theta, omega, self.decel, self.i0, self.speed_gain, self.creep_speed
        )
        i_track = self.i0 + self.k_force * f_ref
        # reference slope at t + 5 ms from the preview at t and t + 10 ms [N/s]
        rate = (obs[..., 6] - obs[..., 4]) * (self.force_scale / PREVIEW_STEP)
        if self.k_rate:
            i_track = i_track + self.k_rate * rate
        if self.k_d:
            i_track = i_track + self.k_d * (rate - self.force_per_rad * omega)
        if self.k_p:
            err = obs[..., 4] * self.force_scale - force
            i_track = i_track + self.k_p * err
        if self.creep_speed > 0.0:
            track = force > self.contact_force
        else:
            track = (force > self.contact_force) & (f_ref > 0.0)
        current = np.where(track, i_track, i_fill)
        return np.clip(current / self.max_current, -1.0, 1.0)[..., None]


def residual_action(prior: PriorSpec, raw_obs: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Applied action ``clip(u_prior(raw_obs) + clip(a, -1, 1), -1, 1)`` (float32)."""
    u = prior.action(raw_obs) + np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
    return np.clip(u, -1.0, 1.0).astype(np.float32)
