"""The algorithms ``agents.train --algo`` can run: name -> SB3 / sb3-contrib class, lazily imported.

=============  ==========================================  ============  ==========
name           class                                       policy        kind
=============  ==========================================  ============  ==========
ppo            ``stable_baselines3.PPO``                   MlpPolicy     on-policy
sac            ``stable_baselines3.SAC``                   MlpPolicy     off-policy
tqc            ``sb3_contrib.TQC``                         MlpPolicy     off-policy
recurrentppo   ``sb3_contrib.RecurrentPPO``                MlpLstmPolicy on-policy
=============  ==========================================  ============  ==========

Constructor arguments (:func:`algo_kwargs`): from the algorithm's own rl-zoo3 file
``agents/hyperparams/<algo>.yml`` where it has an entry for the env id (every key of it). Else
from ``ppo.yml``: RecurrentPPO takes its PPO keys; that file is tuned for PPO, so SAC and TQC take
only what is a property of the task (``gamma``, a list ``net_arch``, ``activation_fn``) and SB3's
defaults for the rest, and ``--hyperparams key=value`` sets any other constructor argument.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Algo:
    """One registry entry: where the class lives and how it is used."""

    name: str
    module: str
    cls: str
    policy: str
    on_policy: bool
    recurrent: bool = False

    def load(self) -> type:
        """The algorithm class (imports its module; ValueError if the package is missing)."""
        try:
            mod = importlib.import_module(self.module)
        except ImportError as exc:
            pkg = self.module.replace("_", "-")
            raise ValueError(
                f'--algo {self.name} needs {pkg} ({exc}): pip install "wedge-env[rl]"'
            ) from None
        return getattr(mod, self.cls)

    def arguments(self) -> set[str]:
        """Names of the constructor arguments settable from ``--hyperparams``."""
        params = inspect.signature(self.load().__init__).parameters
        fixed = {"self", "policy", "env", "seed", "device", "verbose", "tensorboard_log"}
        return {p for p in params if p not in fixed and not p.startswith("_")}


ALGOS: dict[str, Algo] = {
    "ppo": Algo("ppo", "stable_baselines3", "PPO", "MlpPolicy", on_policy=True),
    "sac": Algo("sac", "stable_baselines3", "SAC", "MlpPolicy", on_policy=False),
    "tqc": Algo("tqc", "sb3_contrib", "TQC", "MlpPolicy", on_policy=False),
    "recurrentppo": Algo(
        "recurrentppo", "sb3_contrib", "RecurrentPPO", "MlpLstmPolicy", True, recurrent=True
    ),
}
#: keys of the (PPO-tuned) yml entry an off-policy algorithm takes over
OFF_POLICY_FROM_YML = ("gamma",)
#: constructor arguments that always go through the yml entry (parsed there)
YML_KEYS = ("gamma", "policy_kwargs")
#: policy classes a run record may name (nothing else is constructed from a record)
POLICIES = ("MlpPolicy", "MlpLstmPolicy")


def get_algo(name: str) -> Algo:
    """The registry entry of ``name`` (ValueError naming ``--algo`` and the choices)."""
    if name not in ALGOS:
        raise ValueError(f"--algo must be one of {', '.join(ALGOS)}, got {name!r}")
    return ALGOS[name]


def policy_name(algo: Algo, hp: dict[str, Any]) -> str:
    """The policy class name: the yml's for PPO, the algorithm's own otherwise."""
    name = hp.get("policy", "MlpPolicy") if algo.name == "ppo" else algo.policy
    if name not in POLICIES:
        raise ValueError(f"policy must be one of {POLICIES}, got {name!r}")
    return name


def algo_kwargs(
    algo: Algo, hp: dict[str, Any], extra: dict[str, Any] | None = None, own_file: bool = False
) -> dict:
    """Constructor arguments of ``algo`` from a hyperparameter entry ``hp`` plus ``extra``;
    ``own_file``: ``hp`` comes from the algorithm's own yml (all its keys are used), else from
    the PPO-tuned ``ppo.yml`` (module docstring)."""
    from . import hyperparams

    if own_file:
        kw = hyperparams.algo_kwargs(hp, algo.name)
        kw.update(extra or {})
        return kw
    kw = hyperparams.ppo_kwargs(hp)
    if not algo.on_policy:
        pk = kw.get("policy_kwargs", {})
        kept = {k: pk[k] for k in ("activation_fn",) if k in pk}
        if isinstance(pk.get("net_arch"), list):
            kept["net_arch"] = pk["net_arch"]
        kw = {k: kw[k] for k in OFF_POLICY_FROM_YML if k in kw}
        if kept:
            kw["policy_kwargs"] = kept
    elif algo.recurrent:
        kw = {k: v for k, v in kw.items() if k in algo.arguments()}
    kw.update(extra or {})
    return kw


def split_overrides(
    algo: Algo, items: list[str], own_file: bool = False
) -> tuple[list[str], dict[str, Any]]:
    """``--hyperparams`` items -> (items for the yml entry, constructor arguments of ``algo``).

    For PPO every item goes to the yml entry (as before the registry). For the other algorithms
    an item whose key is a constructor argument of the class (except :data:`YML_KEYS`) is a
    constructor argument; the rest (``n_envs``, ``normalize``, ...) go to the entry."""
    from .hyperparams import parse_value

    if algo.name == "ppo" or own_file:
        return list(items), {}
    args = algo.arguments()
    own, extra = [], {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if sep and key in args and key not in YML_KEYS:
            extra[key] = parse_value(value)
        else:
            own.append(item)
    return own, extra
