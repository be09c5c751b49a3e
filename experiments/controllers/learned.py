"""Factories of the learned controllers: which shipped policy runs on a scenario (from scratch,
1 ms, residual on a physics prior), how a loaded policy is fitted to the env, and the prior of a
residual policy alone (:class:`~experiments.controllers.prior_only.PriorOnly`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym

from wedge_env.rollout import Controller

from ..benchmark.scenarios import RANDOM_POLICY, Scenario
from .contract import Build, Unavailable
from .prior_only import PriorOnly

#: the 1 ms from-scratch PPO policies of the -v0 design: agents/policies/ppo-1ms/<env-id>/
PPO_1MS_PREFIX = "ppo-1ms/"
#: the residual PPO policies on a physics prior: agents/policies/residual/<env-id>/
RESIDUAL_PREFIX = "residual/"


def _matches_id(sc: Scenario) -> bool:
    """Whether the plant has the geometry its env id was trained at."""
    return not sc.randomized and "alpha_deg" not in sc.env_kwargs


def _own_family(sc: Scenario) -> bool:
    """Whether the plant is its env id's own: a fixed plant of the id's geometry
    (:func:`_matches_id`) or the id's own randomised family (no ``randomize`` or parameter
    override in the scenario's kwargs)."""
    if not sc.randomized:
        return _matches_id(sc)
    return not {"randomize", "alpha_deg", "mu_c"} & set(sc.env_kwargs)


def residual_policy_for(sc: Scenario) -> str:
    """The residual policy ``ppo-residual`` runs on ``sc``: ``sc.ppo_policy`` if set
    (:func:`policy_name`); else the shipped policy of the scenario's env id where the plant has
    that id's geometry (``WedgeClutch-v0`` at 10 deg, ``WedgeClutchUnstable-v0`` at 6.5 deg);
    else the randomised-scenario policy, the one trained over the whole angle range."""
    from agents import shipped_policies

    if sc.ppo_policy is not None:
        return policy_name("residual", sc.ppo_policy)
    own = _matches_id(sc) and sc.env_id in shipped_policies("residual")
    return RESIDUAL_PREFIX + (sc.env_id if own else RANDOM_POLICY)


def plain_policy_for(sc: Scenario) -> str:
    """The 1 ms policy ``ppo-1ms`` runs on ``sc``: ``sc.ppo_policy`` if set
    (:func:`policy_name`); else the one of the scenario's env id when the plant has that id's
    geometry and such a policy is shipped, else the 10 deg one."""
    from agents.policy import resolve_policy_dir

    if sc.ppo_policy is not None:
        return policy_name("ppo-1ms", sc.ppo_policy)
    if _matches_id(sc):
        try:
            resolve_policy_dir(PPO_1MS_PREFIX + sc.env_id)
            return PPO_1MS_PREFIX + sc.env_id
        except (FileNotFoundError, ValueError):
            pass
    return PPO_1MS_PREFIX + "WedgeClutch-v0"


def v1_twin(env_id: str) -> str:
    """The -v1 id (the learnable design) of a -v0 id's physics."""
    return env_id[: -len("-v0")] + "-v1" if env_id.endswith("-v0") else env_id


def from_scratch_policy_for(sc: Scenario, variant: str = "plain") -> str:
    """The from-scratch policy of ``variant`` (``plain`` = PPO, ``sac``, ``tqc``,
    ``recurrentppo``) for ``sc``: ``sc.ppo_policy`` if set (:func:`policy_name`); else the one
    trained on the -v1 twin of the scenario's id when the plant is that id's own (its geometry,
    or its own randomised family: ``WedgeClutchFadeRandom-v1`` on the fade-random scenario) and
    such a policy is shipped, else the ``WedgeClutchRandom-v1`` one (trained over 6-10 deg and
    mu_c 0.10-0.14). ValueError if neither is shipped."""
    from agents import shipped_policies

    if sc.ppo_policy is not None:
        return policy_name(variant, sc.ppo_policy)
    have = shipped_policies(variant)
    own = v1_twin(sc.env_id)
    if _own_family(sc) and own in have:
        return f"{variant}/{own}"
    if v1_twin(RANDOM_POLICY) in have:
        return f"{variant}/{v1_twin(RANDOM_POLICY)}"
    random = f"{variant}/{v1_twin(RANDOM_POLICY)}"
    mine = f"{variant}/{own} or " if _own_family(sc) and own != v1_twin(RANDOM_POLICY) else ""
    raise ValueError(
        f"no {variant} policy shipped for this plant ({mine}{random}, trained over it)"
    )


def policy_name(variant: str, given: str) -> str:
    """The policy ``given`` (``evaluate --policy``) names for a controller of ``variant``: a
    shipped ``"<variant>/<env-id>"`` (any variant: ``sac/WedgeClutch-v1``,
    ``residual/WedgeClutch-v0``) or a policy folder / ``policy.json`` path as it is; a bare env
    id is the controller's own variant's (``WedgeClutch-v0`` for ``ppo-residual``:
    ``residual/WedgeClutch-v0``)."""
    given = str(given)
    if "/" in given or Path(given).exists():
        return given
    return f"{variant}/{given}"


def fit_sensors(ctrl: Any, env: gym.Env) -> Controller:
    """A controller that reads the sensor observation, fitted to ``env``: as it is on a sensors
    env; on an env of the feature observation (the -v1 ids) through
    :class:`wedge_env.decision.SensorsFromFeatures` (the sensor observation rebuilt, bit for
    bit, from the features and the info)."""
    from wedge_env.decision import SensorsFromFeatures

    config = getattr(env.unwrapped, "config", None)
    if config is not None and config.observation == "features":
        return SensorsFromFeatures(ctrl, config)
    return ctrl


def fit_policy(ctrl: Any, env: gym.Env) -> Controller:
    """A loaded policy as a controller of ``env``. A decision-level policy (trained on the
    feature observation of a -v1 id): as it is on an env of its own design (features at its
    decision period), else through :class:`wedge_env.decision.DecisionAdapter` (its features
    built from the sensors, ``info["plant_sensors"]``: one call per decision on a sensors env of
    its period, as the benchmark runs it), on a features env of another period inside
    :func:`fit_sensors`. A policy of the sensor observation: :func:`fit_sensors` (on an env of
    longer steps it acts once per env step, the action held). ``ValueError`` naming the policy
    and the env if they do not fit (:func:`wedge_env.rollout.check_fits`)."""
    from wedge_env.decision import DecisionAdapter
    from wedge_env.rollout import check_fits

    cfg = ctrl.spec.training_config()
    config = getattr(env.unwrapped, "config", None)
    out = ctrl
    if cfg is not None and cfg.observation == "features":
        own = config is not None and (config.observation, config.decision_steps) == (
            "features",
            cfg.decision_steps,
        )
        if not own:
            adapter = DecisionAdapter(ctrl, cfg.decision_steps, cfg.control_dt, cfg.episode_seconds)
            out = fit_sensors(adapter, env)
    elif config is not None and config.observation == "features":
        out = fit_sensors(_AnyPeriod(ctrl), env)
    try:
        check_fits(env, out)
    except ValueError as exc:
        trained = "" if cfg is None else f" ({cfg.observation} observation)"
        raise ValueError(f"policy {exc} (trained on {ctrl.env_id}{trained})") from None
    return out


class _AnyPeriod:
    """A policy of the sensor observation acting once per env step of any length (its
    ``env_decision_steps`` left out of :func:`wedge_env.rollout.check_fits`)."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.env_observation_shape = policy.env_observation_shape
        self.env_decision_steps = None

    def __getattr__(self, name: str) -> Any:
        if name == "policy":
            raise AttributeError(name)
        return getattr(self.policy, name)

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset(seed)

    def act(self, observation, info):
        return self.policy.act(observation, info)


def rl_factory(variant: str, policy_of: Callable[[Scenario], str], prior_only: bool = False):
    """The factory of an RL controller: the policy ``policy_of(scenario)`` (the scenario's
    ``ppo_policy`` if set, else the automatic choice), fitted to the env (:func:`fit_policy`);
    with ``prior_only`` its physics prior alone (:func:`fit_sensors`: a static map of the
    sensor observation, at the env's period). The controller's ``policy_name`` names the
    policy."""

    def factory(b: Build) -> Controller:
        try:
            import agents
        except ImportError as exc:
            raise Unavailable(f"agents package not importable ({exc})") from exc
        try:
            name = policy_of(b.scenario)
            ctrl = agents.load_policy(name)
        except (FileNotFoundError, KeyError, ValueError, OSError) as exc:
            raise Unavailable(f"no usable {variant} policy ({exc})") from exc
        try:
            out = fit_sensors(PriorOnly(ctrl), b.env) if prior_only else fit_policy(ctrl, b.env)
        except ValueError as exc:
            raise Unavailable(str(exc)) from exc
        out.policy_name = ctrl.name
        return out

    factory.variant = variant
    return factory
