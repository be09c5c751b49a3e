"""Every benchmark controller in one package: the registry and the composite controllers.

* :mod:`.registry`: the table of controllers by name with their information contract,
  :func:`make_controller` (a controller for an env id) and :func:`build_controller` (for a
  benchmark scenario);
* :mod:`.contract`: what a controller may observe and know, what a factory gets
  (:class:`~.contract.Build`) and :class:`Unavailable`;
* :mod:`.model_based`: the factories of the feedforward, the PIs (also as oracles), the
  gain-scheduled PI and the MPCs;
* :mod:`.gain_scheduled`: :class:`GainScheduledPI`, the PI with gains scheduled on the model;
* :mod:`.learned`: the RL controllers (which shipped policy runs on a scenario, fitted to its env);
* :mod:`.prior_only`: :class:`PriorOnly`, a residual policy's physics prior alone.

The classical baselines themselves (:class:`wedge_env.baselines.FeedforwardController`,
:class:`~wedge_env.baselines.PIController`, the braked fill law) live in
:mod:`wedge_env.baselines`, not here: ``agents.prior`` (the physics prior of the residual
policies) and ``mpc`` build on them, and the dependency rule (``wedge_env`` <- ``mpc``,
``agents`` <- ``experiments``) lets them import ``wedge_env`` only. This package composes them.
"""

from __future__ import annotations

from .contract import ERROR, KNOWS, OBSERVES, Build, Unavailable
from .gain_scheduled import TUNED_AT, GainScheduledPI, scheduled_gains
from .learned import (
    PPO_1MS_PREFIX,
    RESIDUAL_PREFIX,
    fit_policy,
    from_scratch_policy_for,
    plain_policy_for,
    policy_name,
    residual_policy_for,
    v1_twin,
)
from .prior_only import PriorOnly
from .registry import (
    CONTROLLERS,
    DEFAULT_CONTROLLERS,
    ControllerSpec,
    build_controller,
    make_controller,
    spec_of,
)

__all__ = [
    "CONTROLLERS",
    "DEFAULT_CONTROLLERS",
    "ERROR",
    "KNOWS",
    "OBSERVES",
    "PPO_1MS_PREFIX",
    "RESIDUAL_PREFIX",
    "TUNED_AT",
    "Build",
    "ControllerSpec",
    "GainScheduledPI",
    "PriorOnly",
    "Unavailable",
    "build_controller",
    "fit_policy",
    "from_scratch_policy_for",
    "make_controller",
    "plain_policy_for",
    "policy_name",
    "residual_policy_for",
    "scheduled_gains",
    "spec_of",
    "v1_twin",
]
