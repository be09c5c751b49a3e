"""RL agents (stable-baselines3) for the wedge-clutch envs: training, export, numpy policies.

``agents.load_policy(path_or_env_id)`` needs only numpy (no torch / SB3 import); training lives
in :mod:`agents.train` (PPO; SAC, TQC, RecurrentPPO through :mod:`agents.algos`), checkpoints
that load without unpickling in :mod:`agents.checkpoint`, the export of a trained PPO model to
a numpy policy in :mod:`agents.export`.
"""

from .policy import PolicyController, PolicySpec, load_policy, shipped_policies

__all__ = ["PolicyController", "PolicySpec", "load_policy", "shipped_policies"]
