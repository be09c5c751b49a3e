"""Measurements of the sensors setting: ``[F_n [N], theta_m [rad], omega_m [rad/s]]``."""

from __future__ import annotations

from typing import Any

import numpy as np

from wedge_env.sensing import decode_sensors
from wedge_env.task import FORCE_SCALE, SENSOR_OBS, STATE_SCALE

_I_F = SENSOR_OBS.index("F_n")
_I_TH = SENSOR_OBS.index("theta_m")
_I_OM = SENSOR_OBS.index("omega_m")
#: the largest plausible magnitudes of ``[F_n [N], theta_m [rad], omega_m [rad/s]]``: 100 times
#: the observation scales (500 kN, 2000 rad, 20000 rad/s, far beyond any force limit and motor);
#: a finite sample beyond them is rejected like a non-finite one (:func:`plausible`)
MEASUREMENT_LIMITS = np.array([100.0 * FORCE_SCALE, 100.0 * STATE_SCALE[0], 100.0 * STATE_SCALE[1]])
_LIMITS = tuple(float(v) for v in MEASUREMENT_LIMITS)


def plausible(y: np.ndarray) -> np.ndarray:
    """Per entry of a measurement ``y`` (:func:`from_observation`): finite and within
    :data:`MEASUREMENT_LIMITS`."""
    y = np.asarray(y, dtype=float)
    if y.shape == (3,):  # the common case, without ufunc calls
        lim = _LIMITS
        return np.array([abs(float(v)) <= lim[i] for i, v in enumerate(y)])
    with np.errstate(invalid="ignore"):
        return np.isfinite(y) & (np.abs(y) <= MEASUREMENT_LIMITS[: y.size])


def plausible3(y: np.ndarray) -> bool:
    """Every entry of a 3-entry measurement ``y`` is plausible (:func:`plausible`), without
    array operations: the per-step check."""
    lim = _LIMITS
    return abs(float(y[0])) <= lim[0] and abs(float(y[1])) <= lim[1] and abs(float(y[2])) <= lim[2]


def from_observation(observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
    """Decode the env's ``"sensors"`` observation (scaled, float32) into SI measurements
    (:func:`wedge_env.sensing.decode_sensors`)."""
    return np.array(decode_sensors(observation))
