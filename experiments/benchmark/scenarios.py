"""Benchmark scenarios: a registered env id with kwargs (the plant) and what the controllers'
model is told, and the success-map cells over (alpha, mu_c)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym

import wedge_env
from wedge_env.params import WedgeClutchParams
from wedge_env.registration import nominal_params

#: the shipped policy trained over the whole (alpha, mu_c) range of the randomised scenario
RANDOM_POLICY = "WedgeClutchRandom-v0"


@dataclass(frozen=True)
class Scenario:
    """One benchmark scenario: a registered env id with kwargs (the plant), and the
    controllers' nominal model.

    ``model``: ``None`` = the nominal model is the plant as ``env_id`` and ``env_kwargs`` set it
    (known geometry and friction), with randomised fields at the centre of their ranges; a dict
    = that model with these fields replaced (model mismatch; ``mu_s`` is raised to ``mu_c`` if
    needed). Controllers that know the true parameters ignore it. ``ppo_policy``: the policy of
    every RL controller (``evaluate --policy``: a shipped ``"<variant>/<env-id>"``, a bare env
    id of the controller's own variant, or a policy folder;
    :func:`experiments.controllers.policy_name`); ``None`` = each controller's automatic choice
    (:func:`experiments.controllers.residual_policy_for` and its siblings).
    """

    name: str
    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    model: dict[str, float] | None = None
    ppo_policy: str | None = None
    description: str = ""

    @property
    def randomized(self) -> bool:
        """Whether the plant is drawn per episode."""
        reg = _registered_kwargs(self.env_id)
        return bool(self.env_kwargs.get("randomize", reg.get("randomize")))

    @property
    def alpha_deg(self) -> float | None:
        """Plant wedge angle [deg] if fixed."""
        if self.randomized:
            return None
        return float(self.env_kwargs.get("alpha_deg", _registered_kwargs(self.env_id)["alpha_deg"]))

    @property
    def nominal_friction(self) -> bool:
        return self.model is None and "mu_c" not in self.env_kwargs and self.alpha_deg is not None

    @property
    def ranges(self) -> dict[str, tuple[float, float]]:
        """The randomised fields and their ranges (empty for a fixed plant)."""
        reg = _registered_kwargs(self.env_id)
        spec = self.env_kwargs.get("randomize", reg.get("randomize")) or {}
        return {k: (float(lo), float(hi)) for k, (lo, hi) in dict(spec).items()}

    def nominal_params(self) -> WedgeClutchParams:
        """The controllers' nominal model (class docstring)."""
        plant, _ = nominal_params(self.env_id, self.env_kwargs)
        return plant.with_changes(**(self.model or {}))

    def make_env(self, decision_steps: int | None = None) -> gym.Env:
        """The plant's env; with ``decision_steps`` (a controller's decision period in plant
        steps) made with it unless the scenario's kwargs set one (the same physics, sensors
        and episodes; one env step per decision, the episode's length in env steps)."""
        kwargs = dict(self.env_kwargs)
        if decision_steps is None or "decision_steps" in kwargs:
            return gym.make(self.env_id, **kwargs)
        from wedge_env.task import make_config

        spec = gym.spec(self.env_id)
        if int(spec.kwargs.get("decision_steps", 1)) == decision_steps:
            return gym.make(self.env_id, **kwargs)
        kwargs["decision_steps"] = int(decision_steps)
        n = make_config(**{**spec.kwargs, **kwargs}).n_steps
        return gym.make(self.env_id, max_episode_steps=-(-n // int(decision_steps)), **kwargs)


def _registered_kwargs(env_id: str) -> dict[str, Any]:
    """The kwargs ``wedge_env`` registers ``env_id`` with (the -v0 ids' and the fade ids'),
    ``{}`` for another id."""
    return dict({**wedge_env.SCENARIOS, **wedge_env.SCENARIOS_FADE}.get(env_id, {}))


def override(p: WedgeClutchParams, changes: dict[str, float]) -> WedgeClutchParams:
    """``p`` with ``changes``; ``mu_s`` raised to a new ``mu_c`` unless given
    (:meth:`~wedge_env.params.WedgeClutchParams.with_changes`)."""
    return p.with_changes(**changes)


def _angle(alpha: float) -> Scenario:
    env_id = "WedgeClutchUnstable-v0" if alpha == 6.5 else "WedgeClutch-v0"
    kwargs = {} if alpha in (10.0, 6.5) else {"alpha_deg": alpha}
    crit = WedgeClutchParams().critical_angle_deg
    side = "stable" if alpha > crit else "unstable"
    return Scenario(
        f"alpha={alpha:g}",
        env_id,
        kwargs,
        None,
        None,
        f"alpha {alpha:g} deg, mu_c 0.12 (slip model {side}; critical angle {crit:.2f} deg)",
    )


#: the sensors of every benchmark episode, env kwargs added to each scenario's: the force
#: sensor's noise std [N] (a load cell with its amplifier at 1 kHz) and the motor angle from an
#: incremental encoder [counts per motor revolution]. Data, switched in one place; a kwarg the
#: installed env does not accept is left out with a note in benchmark_meta.json.
SENSORS: dict[str, Any] = {"sensor_noise": 20.0, "encoder_counts": 4096}


def supported_sensors(sensors: dict[str, Any]) -> tuple[dict[str, Any], dict[str, str]]:
    """``(accepted, notes)``: the entries of ``sensors`` the installed env accepts, and a note
    per entry it refuses."""
    ok: dict[str, Any] = {}
    notes: dict[str, str] = {}
    for key, value in sensors.items():
        try:
            gym.make("WedgeClutch-v0", **{key: value}).close()
        except (TypeError, ValueError) as exc:
            notes[key] = f"not applied: {exc}"
        else:
            ok[key] = value
    return ok, notes


def with_sensors(sc: Scenario, sensors: dict[str, Any]) -> Scenario:
    """``sc`` with ``sensors`` added to its env kwargs (the scenario's own entries win)."""
    if not sensors:
        return sc
    return replace(sc, env_kwargs={**sensors, **sc.env_kwargs})


#: every scenario, in report order
SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in [
        _angle(10.0),
        _angle(7.3),
        _angle(6.84),
        _angle(6.5),
        _angle(6.0),
        Scenario(
            "mu0.14/model0.12@7",
            "WedgeClutchNearCritical-v0",
            {"mu_c": 0.14},
            {"mu_c": 0.12},
            None,
            "plant mu_c 0.14 at 7 deg (unstable), controllers' model mu_c 0.12 (stable)",
        ),
        Scenario(
            "mu0.10/model0.12@6.5",
            "WedgeClutchUnstable-v0",
            {"mu_c": 0.10},
            {"mu_c": 0.12},
            None,
            "plant mu_c 0.10 at 6.5 deg (stable), controllers' model mu_c 0.12 (unstable)",
        ),
        Scenario(
            "random",
            "WedgeClutchRandom-v0",
            {},
            {"alpha_deg": 8.0, "mu_c": 0.12},
            None,
            "alpha U[6,10] deg, mu_c U[0.10,0.14] per episode, unknown to the controllers "
            "(their nominal model is the centre: 8 deg, 0.12)",
        ),
        # issue 24: friction that changes inside the engagement (docs/model.md)
        Scenario(
            "fade",
            "WedgeClutchFade-v0",
            {},
            None,
            None,
            "alpha 7 deg, mu rises from 0.118 (stable) through tan(7 deg) as the driveline slows "
            "(self-locking before the end); the controllers' model has the mu-v curve's base "
            "mu_c 0.1137 (the friction at high slip speed)",
        ),
        Scenario(
            "fade-random",
            "WedgeClutchFadeRandom-v0",
            {},
            None,
            None,
            "the fade plant with mu_c, dmu_v, J_d and slip_speed drawn per episode, unknown to "
            "the controllers (their model: the centre of the ranges)",
        ),
    ]
}


#: scenarios of ``tracking_highlights.png`` (the README figure)
HIGHLIGHTS = ("alpha=10", "alpha=6.84", "alpha=6.5", "mu0.14/model0.12@7")


def _grid_kwargs(alpha_deg: float, mu_c: float) -> dict[str, float]:
    mu_s = WedgeClutchParams().with_changes(mu_c=mu_c).mu_s
    return {"alpha_deg": float(alpha_deg), "mu_c": float(mu_c), "mu_s": mu_s}


def grid_params(alpha_deg: float, mu_c: float) -> WedgeClutchParams:
    """The plant of the success-map cell ``(alpha_deg, mu_c)``."""
    return WedgeClutchParams().replace(**_grid_kwargs(alpha_deg, mu_c))


def grid_scenario(alpha_deg: float, mu_c: float) -> Scenario:
    """A success-map cell: the plant at ``(alpha_deg, mu_c)``, known to model-based controllers;
    the RL controllers use their randomised-scenario policies (the ones trained over the angle
    range: the automatic choice for a plant whose angle is set)."""
    kwargs = _grid_kwargs(alpha_deg, mu_c)
    return Scenario(f"map:{alpha_deg:g},{mu_c:g}", "WedgeClutch-v0", kwargs, None, None)
