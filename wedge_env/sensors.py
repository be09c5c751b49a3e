"""What the agent observes: the observation layouts and scales, the sensor models (force noise
as measured, the incremental encoder, the float32 force reading), the decision-level features
with their memory, and the fill potential of the observed motor angle.

Part of the task core (:mod:`wedge_env.task` re-exports every name); floats (one env) or numpy
arrays over envs alike.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .rewards import RewardWeights
    from .task import TaskConfig

# ----------------------------------------------------------------------------- observation
#: force scale of the observation [N] (the sensors' range is 0.5-6 kN)
FORCE_SCALE = 5000.0
#: scales of the state ``[theta_m, omega_m, theta_wb, omega_wb, S_cp, v_cp]`` in the observation
#: [rad, rad/s, rad, rad/s, m, m/s]: contact is at theta_m ~ 18-30 rad, theta_wb ~ 0.1-0.2 rad;
#: S_cp = 5e-4 m is 6.5 kN of plate force at the default k_wp
STATE_SCALE = (20.0, 200.0, 0.2, 2.0, 5e-4, 0.05)
#: reference preview offsets of the observation [s] (besides the reference at t itself)
PREVIEW_S = (0.005, 0.010, 0.020, 0.050)
#: every observation entry is clipped to [-OBS_BOUND, OBS_BOUND] (the Box bounds)
OBS_BOUND = 100.0
#: observation layouts, by name
SENSOR_OBS = ("F_n", "theta_m", "omega_m", "current", "F_ref") + tuple(
    f"F_ref+{int(round(s * 1e3))}ms" for s in PREVIEW_S
)
STATE_OBS = (
    "theta_m",
    "omega_m",
    "theta_wb",
    "omega_wb",
    "S_cp",
    "v_cp",
    "current",
    "F_ref",
) + SENSOR_OBS[5:]
#: the decision-level feature observation (``observation="features"``), built from the sensor
#: readings of the decision's plant steps by :func:`features`
FEATURE_OBS = (
    (
        "F_avg/5kN",
        "e/1kN",
        "de/1kN",
        "int_e/(1kN s)",
        "theta_m/20rad",
        "omega_m/200rad/s",
        "u_prev",
        "F_ref/5kN",
    )
    + tuple(f"dF_ref+{int(round(s * 1e3))}ms/1kN" for s in PREVIEW_S)
    + ("t/1.5s",)
)
OBSERVATIONS = {"sensors": SENSOR_OBS, "state": STATE_OBS, "features": FEATURE_OBS}
#: force scale of the tracking error in the features [N]
ERROR_SCALE = 1000.0
#: the integral of the error in the features is clipped to +-INT_CLIP [kN s]
INT_CLIP = 0.5
#: motor angle [rad] at which the fill potential of the shaping saturates (a round scale below
#: the contact angles of 18-30 rad, not a plant-derived gain)
FILL_ANGLE = 15.0
_INV_F = 1.0 / FORCE_SCALE
_INV_TH = 1.0 / STATE_SCALE[0]
_INV_OM = 1.0 / STATE_SCALE[1]
_INV_STATE = 1.0 / np.array(STATE_SCALE)


def ref_obs_values(forces: np.ndarray) -> np.ndarray:
    """Reference forces [N] as observation entries (over 5 kN, clipped, float32)."""
    return np.clip(forces * _INV_F, -OBS_BOUND, OBS_BOUND).astype(np.float32)


# ----------------------------------------------------------------------------- observation
def observation(config: TaskConfig, out: np.ndarray, force, x, u, ref_obs, encoder=None):
    """Fill ``out`` (``(d,)`` or ``(N, d)`` float32) with the configured observation.

    ``force`` [N] (as measured: noise added), ``x`` the state ((6,) or (N, 6)), ``u`` the
    last action, ``ref_obs`` the reference part (:func:`ref_obs_values`). ``encoder``:
    ``(theta_m, omega_m)`` as the encoder measures them (:func:`encoder_reading`) when
    ``config.encoder_counts`` is set. ``observation="features"`` has a memory: see
    :func:`features` (from this function's sensor observation)."""
    if config.observation == "features":
        raise ValueError("observation='features' is built by task.features(), not observation()")
    if config.observation == "sensors":
        xt = x.T  # (6,) or (6, N): state i is xt[i]
        th, om = (xt[0], xt[1]) if encoder is None else encoder
        return observe_sensors(out, force, th, om, u, ref_obs)
    return observe_state(out, x, u, ref_obs)


def encoder_angle(config: TaskConfig, theta_m):
    """The motor angle [rad] an incremental encoder of ``config.encoder_counts`` counts per
    revolution reports: ``theta_m`` floored to the count grid (floats or arrays)."""
    pitch = 2.0 * math.pi / config.encoder_counts
    return np.floor(theta_m / pitch) * pitch


def encoder_reading(config: TaskConfig, theta_m, theta_prev):
    """``(angle, speed)`` from the encoder: the quantised angle [rad] and the speed [rad/s]
    from the quantised angle difference to ``theta_prev`` (the last reading) over the control
    step."""
    q = encoder_angle(config, theta_m)
    return q, (q - theta_prev) / config.control_dt


def observe_sensors(out: np.ndarray, force, theta_m, omega_m, u, ref_obs) -> np.ndarray:
    """Fill ``out`` (``(..., 9)`` float32) with the sensor observation :data:`SENSOR_OBS`:
    ``F_n / 5 kN``, ``theta_m / 20 rad``, ``omega_m / 200 rad/s``, ``I / max_current`` (the
    clipped action), and the reference at ``t, t+5, +10, +20, +50 ms`` over 5 kN (``ref_obs``,
    from :func:`ref_obs_values`, already inside the bounds). Clipped to the bounds."""
    if out.ndim == 1:  # one env: clipped as floats (the bound is a float32: the same values)
        b = OBS_BOUND
        q = force * _INV_F
        out[0] = -b if q < -b else (b if q > b else q)
        q = theta_m * _INV_TH
        out[1] = -b if q < -b else (b if q > b else q)
        q = omega_m * _INV_OM
        out[2] = -b if q < -b else (b if q > b else q)
        out[3] = u
        out[4:] = ref_obs
        return out
    out[..., 0] = force * _INV_F
    out[..., 1] = theta_m * _INV_TH
    out[..., 2] = omega_m * _INV_OM
    _clip_obs(out[..., :3])
    out[..., 3] = u
    out[..., 4:] = ref_obs
    return out


def observe_state(out: np.ndarray, x, u, ref_obs) -> np.ndarray:
    """Fill ``out`` (``(..., 12)`` float32) with :data:`STATE_OBS`: the state over
    :data:`STATE_SCALE`, ``I / max_current`` and the reference part as in the sensors."""
    out[..., :6] = x * _INV_STATE
    _clip_obs(out[..., :6])
    out[..., 6] = u
    out[..., 7:] = ref_obs
    return out


def _clip_obs(out: np.ndarray) -> np.ndarray:
    """Clip to the observation bounds in place (two ufuncs: cheaper than ``np.clip``)."""
    np.minimum(out, OBS_BOUND, out=out)
    return np.maximum(out, -OBS_BOUND, out=out)


def angle_reading(theta_m):
    """The motor angle [rad] as the sensor observation reports it: entry 1 of
    :data:`SENSOR_OBS` (``theta_m / 20 rad`` as float32, clipped to the bounds) times 20 rad;
    equals ``float(obs[1]) * 20``. Floats or arrays."""
    if isinstance(theta_m, float):  # (one env: Python scalars)
        q = float(np.float32(theta_m * _INV_TH))
        return (
            -OBS_BOUND if q < -OBS_BOUND else (OBS_BOUND if q > OBS_BOUND else q)
        ) * STATE_SCALE[0]
    q = np.asarray(theta_m * _INV_TH, dtype=np.float32)
    q = np.maximum(np.minimum(q, OBS_BOUND), -OBS_BOUND)
    return q.astype(float) * STATE_SCALE[0]


def fill_potential(w: RewardWeights, theta_m):
    """The shaping potential ``w.fill min(max(theta_m, 0) / FILL_ANGLE, 1)`` of the observed
    motor angle ``theta_m`` [rad]; floats or arrays."""
    if isinstance(theta_m, float):  # (one env)
        q = theta_m / FILL_ANGLE
        return w.fill * (0.0 if q < 0.0 else (1.0 if q > 1.0 else q))
    return w.fill * np.clip(theta_m / FILL_ANGLE, 0.0, 1.0)


def fill_shaping(w: RewardWeights, phi_prev, phi, terminated):
    """``shaping_gamma Phi(s') - Phi(s)`` with ``Phi(s') = 0`` where the step terminated."""
    if isinstance(phi, float):  # (one env)
        return w.shaping_gamma * (0.0 if terminated else phi) - phi_prev
    return w.shaping_gamma * np.where(terminated, 0.0, phi) - phi_prev


# ----------------------------------------------------------------------------- features
@dataclass
class FeatureMemory:
    """What :data:`FEATURE_OBS` remembers between decisions, of one env (floats) or ``N``
    (arrays): the sum [N] and number of the force readings since the last decision, the last
    error ``e_prev`` [kN] and the clipped integral of the error [kN s]."""

    f_sum: Any = 0.0
    count: Any = 0
    e_prev: Any = 0.0
    integral: Any = 0.0

    @classmethod
    def zeros(cls, n: int | None = None) -> FeatureMemory:
        """A fresh memory (episode start) of one env (``n`` None) or of ``n``."""
        if n is None:
            return cls()
        return cls(np.zeros(n), np.zeros(n, dtype=np.intp), np.zeros(n), np.zeros(n))

    def clear(self, idx) -> None:
        """Start new episodes in envs ``idx`` (arrays)."""
        for f in dataclasses.fields(self):
            getattr(self, f.name)[idx] = 0

    def take(self, idx) -> FeatureMemory:
        """The memory of envs ``idx`` (copies)."""
        return FeatureMemory(*(getattr(self, f.name)[idx] for f in dataclasses.fields(self)))

    def put(self, idx, other: FeatureMemory) -> None:
        """Write ``other`` (from :meth:`take`) back into envs ``idx``."""
        for f in dataclasses.fields(self):
            getattr(self, f.name)[idx] = getattr(other, f.name)


def force_reading(force):
    """The clamp force [N] as the sensor observation reports it: entry 0 of :data:`SENSOR_OBS`
    (``F / 5 kN`` as float32, clipped to the bounds) times 5 kN; ``force`` as measured (noise
    added). Equals ``float(obs[0]) * 5000`` of the sensor observation. Floats or arrays."""
    if isinstance(force, float):  # (one env: Python scalars, the per-plant-step hot path)
        q = float(np.float32(force * _INV_F))
        return (-OBS_BOUND if q < -OBS_BOUND else (OBS_BOUND if q > OBS_BOUND else q)) * FORCE_SCALE
    q = np.asarray(force * _INV_F, dtype=np.float32)
    q = np.minimum(np.maximum(q, -OBS_BOUND), OBS_BOUND).astype(float) * FORCE_SCALE
    return float(q) if q.ndim == 0 else q


def feature_add(mem: FeatureMemory, reading) -> None:
    """Add one plant step's force reading [N] (:func:`force_reading`) to the decision's sum."""
    mem.f_sum += reading
    mem.count += 1


def features(config: TaskConfig, out: np.ndarray, mem: FeatureMemory, sensors, t) -> np.ndarray:
    """Fill ``out`` (``(13,)`` or ``(N, 13)`` float32) with :data:`FEATURE_OBS` at a decision
    and update ``mem``. ``sensors``: the sensor observation (:data:`SENSOR_OBS`, float32) after
    the decision's last plant step, ``t`` [s] the time then.

    The force is the mean of the decision's readings (``mem``; at the episode start, the reset
    reading), ``e = (F_ref - F_avg) / 1 kN``, ``de = e - e_prev``, the integral ``+= e count dt``
    clipped to :data:`INT_CLIP`, then ``theta_m / 20 rad``, ``omega_m / 200 rad/s``, the last
    action and ``F_ref / 5 kN`` as in the sensors, the preview as ``(F_ref(t + h) - F_ref(t)) /
    1 kN`` for the :data:`PREVIEW_S` offsets, and ``t / episode_seconds``; clipped to the bounds.
    Floats or arrays (``mem`` of one env or of ``N``)."""
    r = sensors
    scalar = not isinstance(mem.count, np.ndarray)
    f_now = np.asarray(r[..., 0], dtype=float) * FORCE_SCALE
    ref = np.asarray(r[..., 4], dtype=float) * FORCE_SCALE
    count = mem.count
    f_avg = np.where(count > 0, mem.f_sum / np.maximum(count, 1), f_now)
    e = (ref - f_avg) / ERROR_SCALE
    integral = np.clip(mem.integral + e * count * config.control_dt, -INT_CLIP, INT_CLIP)
    out[..., 0] = f_avg / FORCE_SCALE
    out[..., 1] = e
    out[..., 2] = e - mem.e_prev
    out[..., 3] = integral
    out[..., 4:8] = r[..., 1:5]
    out[..., 8:12] = (r[..., 5:9] - r[..., 4:5]) * np.float32(FORCE_SCALE / ERROR_SCALE)
    out[..., 12] = t / config.episode_seconds
    _clip_obs(out)
    if scalar:
        mem.e_prev, mem.integral, mem.f_sum, mem.count = float(e), float(integral), 0.0, 0
    else:
        mem.e_prev, mem.integral = e, integral
        mem.f_sum[...] = 0.0
        mem.count[...] = 0
    return out
