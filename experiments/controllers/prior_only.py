"""The physics prior of a residual PPO policy alone: what the learned residual adds."""

from __future__ import annotations

from typing import Any

import numpy as np


class PriorOnly:
    """The physics prior of a residual PPO policy alone (the learned residual set to zero).

    Shows what the residual adds: ``agents`` applies ``clip(u_prior(obs) + a, -1, 1)``; this
    controller applies ``u_prior(obs)`` (:meth:`agents.prior.PriorSpec.action`, stateless, from
    the raw sensor observation and the policy's nominal parameters).
    """

    def __init__(self, policy: Any) -> None:
        prior = getattr(policy.spec, "prior", None)
        if prior is None:
            raise ValueError(f"policy {policy.spec.env_id} has no physics prior")
        self.prior = prior
        self.env_id = policy.spec.env_id

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the prior is a static map of the observation."""

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self.prior.action(observation).astype(np.float32).reshape(1)
