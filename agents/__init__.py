"""PPO agents (stable-baselines3) for the wedge-clutch envs: training, export, numpy policies.

``agents.load_policy(path_or_env_id)`` needs only numpy (no torch / SB3 import); training lives
in :mod:`agents.train`, the export of a trained model in :mod:`agents.export`.
"""

from .policy import PolicyController, PolicySpec, load_policy, shipped_policies

__all__ = ["PolicyController", "PolicySpec", "load_policy", "shipped_policies"]
