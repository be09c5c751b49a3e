"""Which policy each RL controller of the benchmark must load, read from the policy files in
``agents/policies/`` (not through ``agents``, so a broken loader or listing cannot choose the
expectation): the scenario's own id where one is shipped, else the controller's fallback."""

from __future__ import annotations

import importlib.util
from pathlib import Path

POLICIES = Path(__file__).resolve().parents[1] / "agents" / "policies"
#: RL controller -> (policy variant, whether its policies are the -v1 twins, fallback id)
RL = {
    "ppo": ("plain", True, "WedgeClutchRandom-v1"),
    "sac": ("sac", True, "WedgeClutchRandom-v1"),
    "tqc": ("tqc", True, "WedgeClutchRandom-v1"),
    "recurrentppo": ("recurrentppo", True, "WedgeClutchRandom-v1"),
    "ppo-1ms": ("ppo-1ms", False, "WedgeClutch-v0"),
    "ppo-residual": ("residual", True, "WedgeClutchRandom-v1"),
    "ppo-residual-1ms": ("residual", False, "WedgeClutchRandom-v0"),
    "prior": ("residual", False, "WedgeClutchRandom-v0"),
    "prior-1ms": ("residual", False, "WedgeClutchRandom-v0"),
}
#: controllers that need casadi
MPC = ("mpc", "mpc-1ms", "mpc-oracle")


def policy_for(controller: str, env_id: str) -> str | None:
    """``variant/id`` that ``controller`` runs on a plant with ``env_id``'s own geometry, or
    None when neither that id's policy nor the fallback is shipped."""
    variant, v1, fallback = RL[controller]
    own = env_id.replace("-v0", "-v1") if v1 else env_id
    for candidate in (own, fallback):
        if (POLICIES / variant / candidate / "policy.json").is_file():
            return f"{variant}/{candidate}"
    return None


def must_run(controller: str, env_id: str) -> bool:
    """Whether ``controller`` must build for ``env_id`` here (its package and policy exist)."""
    if controller in MPC:
        if importlib.util.find_spec("casadi") is None:
            return False
        return controller != "mpc" or mpc_has_decision_steps()
    if controller in RL:
        return policy_for(controller, env_id) is not None
    return True  # the classical controllers need nothing


def mpc_has_decision_steps() -> bool:
    """Whether the installed ``mpc.MPCConfig`` plans with a hold of several plant steps (the
    10 ms ``mpc`` row: issue 21 item 1)."""
    import dataclasses

    import mpc

    return "decision_steps" in {f.name for f in dataclasses.fields(mpc.MPCConfig)}
