"""Decoding of the ``"sensors"`` observation into SI measurements (the controllers' one reader)."""

from __future__ import annotations

import numpy as np

from .task import FORCE_SCALE, SENSOR_OBS, STATE_SCALE

_I_F, _I_TH, _I_OM = (SENSOR_OBS.index(k) for k in ("F_n", "theta_m", "omega_m"))


def decode_sensors(observation: np.ndarray) -> tuple[float, float, float]:
    """``(F_n [N], theta_m [rad], omega_m [rad/s])`` of the env's ``"sensors"`` observation
    (scaled, float32); ``ValueError`` for an observation of another size."""
    obs = np.asarray(observation, dtype=float).reshape(-1)
    if obs.size != len(SENSOR_OBS):
        raise ValueError(
            f"expected the {len(SENSOR_OBS)}-entry 'sensors' observation, got {obs.size} entries"
            " (make the env with observation='sensors')"
        )
    return obs[_I_F] * FORCE_SCALE, obs[_I_TH] * STATE_SCALE[0], obs[_I_OM] * STATE_SCALE[1]
