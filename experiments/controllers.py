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

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from wedge_env.params import WedgeClutchParams
from wedge_env.rollout import Controller

from .extra_controllers import TUNED_AT, GainScheduledPI, PriorOnly, scheduled_gains
from .scenarios import RANDOM_POLICY, Scenario

__all__ = [
    "CONTROLLERS",
    "ControllerSpec",
    "GainScheduledPI",
    "PriorOnly",
    "TUNED_AT",
    "Unavailable",
    "make_controller",
    "scheduled_gains",
]

#: prefix of the notes of controllers that raised during an episode
ERROR = "error"
#: what a controller may observe / know (the information contract of wedge_env.rollout)
OBSERVES = ("sensors", "state")
KNOWS = ("nominal", "true")


class Unavailable(RuntimeError):
    """A controller cannot run here (missing package or policy); the message says why."""


@dataclass(frozen=True)
class Build:
    """What a factory gets: the env (for its limits and spaces), the scenario and the nominal
    model (``None`` for controllers that know the true parameters)."""

    env: gym.Env
    scenario: Scenario
    nominal: WedgeClutchParams | None

    @property
    def limits(self) -> dict[str, float]:
        base = self.env.unwrapped
        return {
            "max_current": float(base.max_current),
            "control_dt": float(base.control_dt),
            "force_limit": float(base.force_limit),
        }


def _information(b: Build) -> dict[str, str]:
    """``information=`` for the baselines where they take it (``"sensors"``: the observation
    only; ``"oracle"``: the true state and force), matching the registry entry's contract."""
    from wedge_env.baselines import FeedforwardController  # the PIs pass it on to it

    if "information" not in inspect.signature(FeedforwardController).parameters:
        return {}
    return {"information": "oracle" if b.nominal is None else "sensors"}


def _feedforward(b: Build) -> Controller:
    from wedge_env.baselines import FeedforwardController

    info = _information(b)
    return FeedforwardController(b.nominal, b.limits["max_current"], **info)


def _pi(b: Build) -> Controller:
    from wedge_env.baselines import PIController

    lim = b.limits
    info = _information(b)
    return PIController(b.nominal, lim["max_current"], dt=lim["control_dt"], **info)


def _gs_pi(b: Build) -> Controller:
    lim = b.limits
    info = _information(b)
    return GainScheduledPI(b.nominal, lim["max_current"], dt=lim["control_dt"], **info)


def _import_mpc():
    try:
        import mpc
    except ImportError as exc:  # casadi missing, or the package itself
        raise Unavailable(f"mpc package not importable ({exc})") from exc
    if not hasattr(mpc, "MPCController"):
        raise Unavailable("mpc.MPCController not found")
    return mpc


def _mpc_sensors(b: Build) -> Controller:
    """The adaptive MPC (:mod:`mpc.adaptive`: estimates angle and friction online from the
    sensors) where it exists, else the mode-aware MPC with a Kalman filter on the nominal
    model."""
    mpc = _import_mpc()
    try:
        from mpc.adaptive import AdaptiveMPC
    except ImportError:
        return mpc.MPCController.make(information="sensors", params=b.nominal, **b.limits)
    return AdaptiveMPC(config=mpc.MPCConfig(**b.limits), params=b.nominal)


def _mpc_oracle(b: Build) -> Controller:
    """The mode-aware MPC on the true state and the episode's true parameters."""
    return _import_mpc().MPCController.make(information="oracle", params=None, **b.limits)


#: the 1 ms from-scratch PPO policies of the -v0 design: agents/policies/ppo-1ms/<env-id>/
PPO_1MS_PREFIX = "ppo-1ms/"
#: the residual PPO policies on a physics prior: agents/policies/residual/<env-id>/
RESIDUAL_PREFIX = "residual/"


def _matches_id(sc: Scenario) -> bool:
    """Whether the plant has the geometry its env id was trained at."""
    return not sc.randomized and "alpha_deg" not in sc.env_kwargs


def residual_policy_for(sc: Scenario) -> str:
    """The residual policy ``ppo-residual`` runs on ``sc``: ``sc.ppo_policy`` if set; else the
    shipped policy of the scenario's env id where the plant has that id's geometry
    (``WedgeClutch-v0`` at 10 deg, ``WedgeClutchUnstable-v0`` at 6.5 deg); else the
    randomised-scenario policy, the one trained over the whole angle range."""
    from agents import shipped_policies

    if sc.ppo_policy is not None:
        return RESIDUAL_PREFIX + sc.ppo_policy
    own = _matches_id(sc) and sc.env_id in shipped_policies("residual")
    return RESIDUAL_PREFIX + (sc.env_id if own else RANDOM_POLICY)


def plain_policy_for(sc: Scenario) -> str:
    """The plain policy ``ppo`` runs on ``sc``: the one of the scenario's env id when the plant
    has that id's geometry and such a policy is shipped, else the 10 deg one."""
    from agents.policy import resolve_policy_dir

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
    ``recurrentppo``) for ``sc``: the one trained on the -v1 twin of the scenario's id when the
    plant has that id's geometry and such a policy is shipped, else the ``WedgeClutchRandom-v1``
    one (trained over 6-10 deg and mu_c 0.10-0.14). ValueError if neither is shipped."""
    from agents import shipped_policies

    have = shipped_policies(variant)
    own = v1_twin(sc.env_id)
    if _matches_id(sc) and own in have:
        return f"{variant}/{own}"
    if v1_twin(RANDOM_POLICY) in have:
        return f"{variant}/{v1_twin(RANDOM_POLICY)}"
    raise ValueError(f"no shipped {variant} policy for {sc.name} ({own} or the Random one)")


def _from_scratch(variant: str):
    """A from-scratch policy of a -v1 id (10 ms decisions on the feature observation) on the
    scenario's 1 ms sensors env, through :class:`wedge_env.decision.DecisionAdapter` (the task
    core's own features, so it sees exactly what it saw in training)."""

    def factory(b: Build) -> Controller:
        try:
            import agents
        except ImportError as exc:
            raise Unavailable(f"agents package not importable ({exc})") from exc
        from wedge_env.decision import DecisionAdapter

        try:
            name = from_scratch_policy_for(b.scenario, variant)
            ctrl = agents.load_policy(name)
        except (FileNotFoundError, KeyError, ValueError, OSError) as exc:
            raise Unavailable(f"no usable shipped {variant} policy ({exc})") from exc
        return DecisionAdapter.for_env(ctrl, ctrl.env_id)

    return factory


def _policy(policy_of: Callable[[Scenario], str], prior_only: bool = False):
    def factory(b: Build) -> Controller:
        try:
            import agents
        except ImportError as exc:
            raise Unavailable(f"agents package not importable ({exc})") from exc
        name = policy_of(b.scenario)
        try:
            ctrl = agents.load_policy(name)
        except (FileNotFoundError, KeyError, ValueError, OSError) as exc:
            raise Unavailable(f"no usable shipped PPO policy {name} ({exc})") from exc
        need = getattr(getattr(ctrl, "spec", None), "obs_dim", None)
        have = b.env.observation_space.shape[0]
        if need is not None and need != have:
            raise Unavailable(
                f"PPO policy {name} expects {need} observations, the env gives {have}"
            )
        if prior_only:
            try:
                return PriorOnly(ctrl)
            except ValueError as exc:
                raise Unavailable(str(exc)) from exc
        return ctrl

    return factory


@dataclass(frozen=True)
class ControllerSpec:
    """A registry entry: ``factory(Build) -> Controller`` (may raise :class:`Unavailable`) and
    the information contract it runs under."""

    name: str
    factory: Callable[[Build], Controller]
    observes: str
    knows: str
    description: str

    def __post_init__(self) -> None:
        if self.observes not in OBSERVES:
            raise ValueError(f"observes must be one of {OBSERVES}, got {self.observes!r}")
        if self.knows not in KNOWS:
            raise ValueError(f"knows must be one of {KNOWS}, got {self.knows!r}")

    @property
    def oracle(self) -> bool:
        """Reads more than the sensors and the nominal model (an upper bound, not a peer)."""
        return (self.observes, self.knows) != ("sensors", "nominal")


def _specs() -> dict[str, ControllerSpec]:
    s, n = "sensors", "nominal"
    entries = [
        ControllerSpec(
            "feedforward",
            _feedforward,
            s,
            n,
            "open loop: braked fill to contact, then the static-balance current of F_ref",
        ),
        ControllerSpec(
            "pi",
            _pi,
            s,
            n,
            "force PI + static feedforward + motor-speed damping, anti-windup; fixed gains "
            "tuned once at 10 deg",
        ),
        ControllerSpec(
            "gs-pi",
            _gs_pi,
            s,
            n,
            "the PI with kp, ki scheduled on the model's tan(alpha) and tan(alpha) - mu_c",
        ),
        ControllerSpec(
            "mpc",
            _mpc_sensors,
            s,
            n,
            "mode-aware linear MPC on the sensors with the nominal model: adaptive (online "
            "estimates of angle and friction, mpc.adaptive) where installed, else a Kalman filter",
        ),
        ControllerSpec(
            "ppo",
            _from_scratch("plain"),
            s,
            n,
            "PPO from scratch (no prior, no feedforward, no plant-derived gain), trained on the "
            "-v1 design (10 ms decisions on tracking-error features of the sensors): the policy of "
            "the scenario's id where the geometry matches, else the WedgeClutchRandom-v1 one",
        ),
        ControllerSpec(
            "sac",
            _from_scratch("sac"),
            s,
            n,
            "SAC from scratch on the -v1 design (as ppo; where a policy is shipped)",
        ),
        ControllerSpec(
            "tqc",
            _from_scratch("tqc"),
            s,
            n,
            "TQC from scratch on the -v1 design (as ppo; where a policy is shipped)",
        ),
        ControllerSpec(
            "recurrentppo",
            _from_scratch("recurrentppo"),
            s,
            n,
            "RecurrentPPO (LSTM) from scratch on the -v1 design (as ppo; where shipped)",
        ),
        ControllerSpec(
            "ppo-1ms",
            _policy(plain_policy_for),
            s,
            n,
            "PPO from scratch on the raw 1 ms observation and reward of the v0 env (the earlier "
            "design, agents/policies/ppo-1ms): the policy of the scenario's id where one is "
            "shipped, else the 10 deg one",
        ),
        ControllerSpec(
            "ppo-residual",
            _policy(residual_policy_for),
            s,
            n,
            "residual PPO on a physics prior: the shipped policy of the scenario's id where the "
            "geometry matches (10 and 6.5 deg), else the randomised-scenario one",
        ),
        ControllerSpec(
            "prior",
            _policy(residual_policy_for, prior_only=True),
            s,
            n,
            "the physics prior of the ppo-residual policy alone (its learned residual set to 0)",
        ),
        ControllerSpec(
            "mpc-oracle",
            _mpc_oracle,
            "state",
            "true",
            "the same MPC on the true state and the episode's true parameters (upper bound)",
        ),
        ControllerSpec(
            "pi-oracle",
            _pi,
            "state",
            "true",
            "the PI on the true state and the episode's true parameters (upper bound)",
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
    information contract (``observes``, ``knows``).

    ``model``: fields of the nominal model that differ from the plant's (friction mismatch);
    ``policy``: the residual policy of ``ppo-residual``/``prior`` (a shipped env id or a policy
    folder). Raises :class:`Unavailable` when the controller cannot run here, ``ValueError``
    for an unknown name.
    """
    spec_of(name)
    sc = Scenario(name, env_id, dict(env_kwargs or {}), None if model is None else dict(model))
    if policy is not None:
        sc = Scenario(sc.name, env_id, sc.env_kwargs, sc.model, policy)
    env = sc.make_env()
    try:
        return build_controller(name, env, sc)
    finally:
        env.close()
