"""Measurements of the sensors setting: ``[F_n [N], theta_m [rad], omega_m [rad/s]]``."""

from __future__ import annotations

from typing import Any

import numpy as np

from wedge_env.sensing import decode_sensors


def from_observation(observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
    """Decode the env's ``"sensors"`` observation (scaled, float32) into SI measurements
    (:func:`wedge_env.sensing.decode_sensors`)."""
    return np.array(decode_sensors(observation))
