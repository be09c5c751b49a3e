"""Measurements of the sensors setting: ``[F_n [N], theta_m [rad], omega_m [rad/s]]``."""

from __future__ import annotations

from typing import Any

import numpy as np

from wedge_env.task import FORCE_SCALE, SENSOR_OBS, STATE_SCALE

_I_F = SENSOR_OBS.index("F_n")
_I_TH = SENSOR_OBS.index("theta_m")
_I_OM = SENSOR_OBS.index("omega_m")


def from_observation(observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
    """Decode the env's ``"sensors"`` observation (scaled, float32) into SI measurements."""
    obs = np.asarray(observation, dtype=float).reshape(-1)
    if obs.size != len(SENSOR_OBS):
        raise ValueError(
            f"expected the {len(SENSOR_OBS)}-entry 'sensors' observation, got {obs.size} entries"
            " (make the env with observation='sensors')"
        )
    return np.array(
        [obs[_I_F] * FORCE_SCALE, obs[_I_TH] * STATE_SCALE[0], obs[_I_OM] * STATE_SCALE[1]]
    )
