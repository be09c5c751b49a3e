"""The benchmark's controller registry: every controller by name, with its information contract.

``make_controller(name, env_id)`` builds a controller for an env id; every controller carries
``observes`` (``"sensors"``: the observation only; ``"state"``: also the true state and mode)
and ``knows`` (``"nominal"``: a fixed model, the env id's nominal parameters; ``"true"``: the
episode's parameters), instance attributes set here. ``wedge_env.rollout.run_episode`` is the
one place that hands a controller what it declared.

The nominal model of a plant: the env's parameters as the env id and kwargs set them, with
randomised fields at the centre of their ranges (``WedgeClutchRandom-v0``: 8 deg, 0.12), and a
scenario's ``model`` overrides on top (friction mismatch). A controller whose package (casadi
for the MPC, ``agents`` for PPO) or shipped policy is missing raises :class:`Unavailable`; the
runner notes it as skipped, never silently.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any

import gymnasium as gym

from wedge_env.registration import registered_ids
from wedge_env.rollout import Controller

from ..benchmark.scenarios import Scenario
from .contract import KNOWS, OBSERVES, Build
from .learned import (
    fit_sensors,
    from_scratch_policy_for,
    plain_policy_for,
    residual_policy_for,
    rl_factory,
)
from .model_based import feedforward, gs_pi, mpc_oracle, mpc_sensors, pi

#: the plant step of every benchmark env [ms] (``control_dt``)
PLANT_STEP_MS = 1.0


@dataclass(frozen=True)
class ControllerSpec:
    """A registry entry: ``factory(Build) -> Controller`` (may raise :class:`Unavailable`) and
    the information contract it runs under."""

    name: str
    factory: Callable[[Build], Controller]
    observes: str
    knows: str
    description: str
    #: the decision period in plant steps of 1 ms: the benchmark runs the controller on an env
    #: of this ``decision_steps`` (one ``act`` per decision)
    decision_steps: int = 10

    def __post_init__(self) -> None:
        if self.observes not in OBSERVES:
            raise ValueError(f"observes must be one of {OBSERVES}, got {self.observes!r}")
        if self.knows not in KNOWS:
            raise ValueError(f"knows must be one of {KNOWS}, got {self.knows!r}")
        d = self.decision_steps
        if isinstance(d, bool) or not isinstance(d, int) or d < 1:
            raise ValueError(f"decision_steps must be an int >= 1, got {d!r}")

    @property
    def period_ms(self) -> float:
        """The decision period [ms] (plant steps of 1 ms)."""
        return float(self.decision_steps) * PLANT_STEP_MS

    @property
    def variant(self) -> str | None:
        """The policy variant of an RL controller (``agents.policy.VARIANTS``: what a bare env
        id of ``evaluate --policy`` means), else None (the controller takes no policy)."""
        return getattr(self.factory, "variant", None)

    @property
    def oracle(self) -> bool:
        """Reads more than the sensors and the nominal model (an upper bound, not a peer)."""
        return (self.observes, self.knows) != ("sensors", "nominal")


def _specs() -> dict[str, ControllerSpec]:
    s, n = "sensors", "nominal"
    at_1ms = " (the same at 1 ms decisions)"
    entries = [
        # ---- every controller at one decision period, 10 ms: the comparison
        ControllerSpec(
            "pi",
            pi,
            s,
            n,
            "force PI + static feedforward + motor-speed damping, anti-windup; fixed gains "
            "(sampled.GAINS_10MS at 10 ms, tuned on validation seeds)",
        ),
        ControllerSpec(
            "gs-pi",
            gs_pi,
            s,
            n,
            "the PI with kp, ki scheduled on the model's tan(alpha) and tan(alpha) - mu_c",
        ),
        ControllerSpec(
            "feedforward",
            feedforward,
            s,
            n,
            "open loop: braked fill to contact, then the static-balance current of F_ref",
        ),
        ControllerSpec(
            "mpc",
            mpc_sensors,
            s,
            n,
            "mode-aware linear MPC on the sensors with the nominal model: adaptive (online "
            "estimates of angle and friction, mpc.adaptive) where installed, else a Kalman "
            "filter; plans with the 10 ms hold, its estimator on the 1 ms readings",
        ),
        ControllerSpec(
            "ppo",
            rl_factory("plain", partial(from_scratch_policy_for, variant="plain")),
            s,
            n,
            "PPO from scratch (no prior, no feedforward, no plant-derived gain), trained on the "
            "-v1 design (10 ms decisions on tracking-error features of the sensors): the policy of "
            "the scenario's id where the geometry matches, else the WedgeClutchRandom-v1 one",
        ),
        ControllerSpec(
            "sac",
            rl_factory("sac", partial(from_scratch_policy_for, variant="sac")),
            s,
            n,
            "SAC from scratch on the -v1 design (as ppo; where a policy is shipped)",
        ),
        ControllerSpec(
            "tqc",
            rl_factory("tqc", partial(from_scratch_policy_for, variant="tqc")),
            s,
            n,
            "TQC from scratch on the -v1 design (as ppo; where a policy is shipped)",
        ),
        ControllerSpec(
            "recurrentppo",
            rl_factory("recurrentppo", partial(from_scratch_policy_for, variant="recurrentppo")),
            s,
            n,
            "RecurrentPPO (LSTM) from scratch on the -v1 design (as ppo; where shipped)",
        ),
        ControllerSpec(
            "prior",
            rl_factory("residual", residual_policy_for, prior_only=True),
            s,
            n,
            "the physics prior of the ppo-residual-1ms policy alone (its learned residual set "
            "to 0), held for the 10 ms decision",
        ),
        ControllerSpec(
            "ppo-residual",
            rl_factory("residual", partial(from_scratch_policy_for, variant="residual")),
            s,
            n,
            "residual PPO on a physics prior trained at 10 ms decisions (a residual/<-v1 id> "
            "policy, where shipped; the 1 ms one is ppo-residual-1ms)",
        ),
        # ---- 1 ms decisions
        ControllerSpec("pi-1ms", pi, s, n, "the PI at 1 ms decisions (gains tuned at 1 ms)", 1),
        ControllerSpec("mpc-1ms", mpc_sensors, s, n, "the MPC" + at_1ms, 1),
        ControllerSpec(
            "ppo-1ms",
            rl_factory("ppo-1ms", plain_policy_for),
            s,
            n,
            "PPO from scratch on the raw 1 ms observation and reward of the v0 env (the earlier "
            "design, agents/policies/ppo-1ms): the policy of the scenario's id where one is "
            "shipped, else the 10 deg one",
            1,
        ),
        ControllerSpec(
            "ppo-residual-1ms",
            rl_factory("residual", residual_policy_for),
            s,
            n,
            "residual PPO on a physics prior at 1 ms: the shipped policy of the scenario's id "
            "where the geometry matches (10 and 6.5 deg), else the randomised-scenario one",
            1,
        ),
        ControllerSpec(
            "prior-1ms",
            rl_factory("residual", residual_policy_for, prior_only=True),
            s,
            n,
            "the physics prior of the ppo-residual-1ms policy alone, at 1 ms",
            1,
        ),
        # ---- upper bounds
        ControllerSpec(
            "mpc-oracle",
            mpc_oracle,
            "state",
            "true",
            "the MPC (1 ms) on the true state and the episode's true parameters (upper bound)",
            1,
        ),
        ControllerSpec(
            "pi-oracle",
            pi,
            "state",
            "true",
            "the PI (1 ms) on the true state and the episode's true parameters (upper bound)",
            1,
        ),
    ]
    return {c.name: c for c in entries}


#: every controller, in report order
CONTROLLERS: dict[str, ControllerSpec] = _specs()
#: the default selection: every controller
DEFAULT_CONTROLLERS = tuple(CONTROLLERS)


def spec_of(name: str) -> ControllerSpec:
    """The registry entry ``name`` (ValueError naming the known ones)."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose from {list(CONTROLLERS)}") from None


def build_controller(name: str, env: gym.Env, scenario: Scenario) -> Controller:
    """Controller ``name`` for ``scenario``, built against ``env`` (an env of the scenario),
    with ``observes`` and ``knows``: set on the instance unless the controller declares them
    itself (then they must agree with the registry)."""
    spec = spec_of(name)
    nominal = scenario.nominal_params() if spec.knows == "nominal" else None
    ctrl = spec.factory(Build(env, scenario, nominal))
    if spec.variant is None:  # (the RL factories fit their policies to the env themselves)
        ctrl = fit_sensors(ctrl, env)
    for attr, want in (("observes", spec.observes), ("knows", spec.knows)):
        have = getattr(ctrl, attr, None)
        if have is None:
            setattr(ctrl, attr, want)  # an instance attribute: no class-level state
        elif have != want:
            raise ValueError(
                f"{name}: the controller declares {attr}={have!r}, the registry {want!r}"
            )
    return ctrl


def make_controller(
    name: str,
    env_id: str,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    model: Mapping[str, float] | None = None,
    policy: str | None = None,
) -> Controller:
    """The benchmark controller ``name`` for ``env_id`` (with ``env_kwargs``), carrying its
    information contract (``observes``, ``knows``); it runs on ``gym.make(env_id,
    **env_kwargs)`` at that env's decision period (a -v1 id: 10 ms, the sensor observation
    rebuilt from the features where the controller reads it), whatever period the registry
    declares for the benchmark (:attr:`ControllerSpec.decision_steps`).

    ``model``: fields of the nominal model that differ from the plant's (friction mismatch);
    ``policy``: the policy of an RL controller (:func:`policy_name`: a shipped
    ``"<variant>/<env-id>"``, a bare env id of the controller's variant, or a policy folder).
    Raises :class:`Unavailable` when the controller cannot run here, ``ValueError``
    for an unknown name.
    """
    spec_of(name)
    if env_id not in registered_ids():
        raise ValueError(f"unknown env id {env_id!r}; choose from {list(registered_ids())}")
    sc = Scenario(name, env_id, dict(env_kwargs or {}), None if model is None else dict(model))
    if policy is not None:
        sc = Scenario(sc.name, env_id, sc.env_kwargs, sc.model, policy)
    env = sc.make_env()
    try:
        return build_controller(name, env, sc)
    finally:
        env.close()
