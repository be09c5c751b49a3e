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
from functools import partial
from pathlib import Path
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
        raise Unavailable(
            f'mpc package not importable ({exc}): pip install "wedge-env[mpc]"'
        ) from exc
    if not hasattr(mpc, "MPCController"):
        raise Unavailable("mpc.MPCController not found")
    return mpc


def _mpc_sensors(b: Build) -> Controller:
    """The adaptive MPC (:mod:`mpc.adaptive`: estimates angle and friction online from the
    sensors) where it exists, else the mode-aware MPC with a Kalman filter on the nominal
    model."""
    mpc = _import_mpc()
    try:
        from mpc.adaptive import SENSOR_NOISE, AdaptiveMPC
    except ImportError:
        return mpc.MPCController.make(information="sensors", params=b.nominal, **b.limits)
    noise = float(getattr(getattr(b.env.unwrapped, "config", None), "sensor_noise", 0.0))
    noise = max(noise, SENSOR_NOISE)  # the env's force-noise spec, at least the tuned 20 N
    return AdaptiveMPC(config=mpc.MPCConfig(**b.limits), params=b.nominal, sensor_noise=noise)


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
    trained on the -v1 twin of the scenario's id when the plant has that id's geometry and such
    a policy is shipped, else the ``WedgeClutchRandom-v1`` one (trained over 6-10 deg and mu_c
    0.10-0.14). ValueError if neither is shipped."""
    from agents import shipped_policies

    if sc.ppo_policy is not None:
        return policy_name(variant, sc.ppo_policy)
    have = shipped_policies(variant)
    own = v1_twin(sc.env_id)
    if _matches_id(sc) and own in have:
        return f"{variant}/{own}"
    if v1_twin(RANDOM_POLICY) in have:
        return f"{variant}/{v1_twin(RANDOM_POLICY)}"
    raise ValueError(f"no shipped {variant} policy for {sc.name} ({own} or the Random one)")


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


def fit_policy(ctrl: Any, env: gym.Env) -> Controller:
    """A loaded policy as a controller of ``env``: a decision-level policy (trained on the
    feature observation of a -v1 id) through :class:`wedge_env.decision.DecisionAdapter` at its
    own decision period on a 1 ms sensors env; any other as it is. ``ValueError`` naming the
    policy and the env if they do not fit (:func:`wedge_env.rollout.check_fits`)."""
    from wedge_env.decision import DecisionAdapter
    from wedge_env.rollout import check_fits

    cfg = ctrl.spec.training_config()
    out = ctrl
    if cfg is not None and cfg.observation == "features":
        out = DecisionAdapter(ctrl, cfg.decision_steps, cfg.control_dt, cfg.episode_seconds)
    try:
        check_fits(env, out)
    except ValueError as exc:
        trained = "" if cfg is None else f" ({cfg.observation} observation)"
        raise ValueError(f"policy {exc} (trained on {ctrl.env_id}{trained})") from None
    return out


def _rl(variant: str, policy_of: Callable[[Scenario], str], prior_only: bool = False):
    """The factory of an RL controller: the policy ``policy_of(scenario)`` (the scenario's
    ``ppo_policy`` if set, else the automatic choice), fitted to the env (:func:`fit_policy`);
    with ``prior_only`` its physics prior alone. The controller's ``policy_name`` names the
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
            out = fit_policy(ctrl, b.env)
            if prior_only:
                out = PriorOnly(ctrl)
        except ValueError as exc:
            raise Unavailable(str(exc)) from exc
        out.policy_name = ctrl.name
        return out

    factory.variant = variant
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
            _rl("plain", partial(from_scratch_policy_for, variant="plain")),
            s,
            n,
            "PPO from scratch (no prior, no feedforward, no plant-derived gain), trained on the "
            "-v1 design (10 ms decisions on tracking-error features of the sensors): the policy of "
            "the scenario's id where the geometry matches, else the WedgeClutchRandom-v1 one",
        ),
        ControllerSpec(
            "sac",
            _rl("sac", partial(from_scratch_policy_for, variant="sac")),
            s,
            n,
            "SAC from scratch on the -v1 design (as ppo; where a policy is shipped)",
        ),
        ControllerSpec(
            "tqc",
            _rl("tqc", partial(from_scratch_policy_for, variant="tqc")),
            s,
            n,
            "TQC from scratch on the -v1 design (as ppo; where a policy is shipped)",
        ),
        ControllerSpec(
            "recurrentppo",
            _rl("recurrentppo", partial(from_scratch_policy_for, variant="recurrentppo")),
            s,
            n,
            "RecurrentPPO (LSTM) from scratch on the -v1 design (as ppo; where shipped)",
        ),
        ControllerSpec(
            "ppo-1ms",
            _rl("ppo-1ms", plain_policy_for),
            s,
            n,
            "PPO from scratch on the raw 1 ms observation and reward of the v0 env (the earlier "
            "design, agents/policies/ppo-1ms): the policy of the scenario's id where one is "
            "shipped, else the 10 deg one",
        ),
        ControllerSpec(
            "ppo-residual",
            _rl("residual", residual_policy_for),
            s,
            n,
            "residual PPO on a physics prior: the shipped policy of the scenario's id where the "
            "geometry matches (10 and 6.5 deg), else the randomised-scenario one",
        ),
        ControllerSpec(
            "prior",
            _rl("residual", residual_policy_for, prior_only=True),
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
    ``policy``: the policy of an RL controller (:func:`policy_name`: a shipped
    ``"<variant>/<env-id>"``, a bare env id of the controller's variant, or a policy folder).
    Raises :class:`Unavailable` when the controller cannot run here, ``ValueError``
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
