"""Gymnasium registration of the wedge-clutch scenarios: one env class, ids differing by kwargs."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

ENTRY_POINT = "wedge_env.env:WedgeClutchEnv"
VECTOR_ENTRY_POINT = "wedge_env.vector_env:WedgeClutchVectorEnv"
#: control steps per episode (1.5 s at 1 ms)
MAX_EPISODE_STEPS = 1500

#: registered ids and their kwargs (JSON-native: lists, not tuples, so that
#: ``EnvSpec.from_json(spec.to_json()) == spec``)
SCENARIOS: dict[str, dict[str, Any]] = {
    "WedgeClutch-v0": {"alpha_deg": 10.0},
    "WedgeClutchNearCritical-v0": {"alpha_deg": 7.0},
    "WedgeClutchUnstable-v0": {"alpha_deg": 6.5},
    "WedgeClutchRandom-v0": {
        "alpha_deg": 10.0,
        "randomize": {"alpha_deg": [6.0, 10.0], "mu_c": [0.10, 0.14]},
    },
}


def register_envs() -> None:
    """Register every id of :data:`SCENARIOS` (idempotent)."""
    for env_id, kwargs in SCENARIOS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs=kwargs,
        )
