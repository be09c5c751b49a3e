"""The information contract every benchmark controller runs under, and what a factory gets.

A controller carries ``observes`` (``"sensors"``: the observation only; ``"state"``: also the
true state and mode) and ``knows`` (``"nominal"``: a fixed model, the env id's nominal
parameters; ``"true"``: the episode's parameters); ``wedge_env.rollout.run_episode`` is the one
place that hands a controller what it declared. A factory gets a :class:`Build` and raises
:class:`Unavailable` when its package or policy is missing.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym

from wedge_env.params import WedgeClutchParams

from ..benchmark.scenarios import Scenario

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
    def decision_steps(self) -> int:
        """Plant steps per env step of the env (its decision period over ``control_dt``)."""
        return int(getattr(getattr(self.env.unwrapped, "config", None), "decision_steps", 1))

    @property
    def limits(self) -> dict[str, float]:
        base = self.env.unwrapped
        return {
            "max_current": float(base.max_current),
            "control_dt": float(base.control_dt),
            "force_limit": float(base.force_limit),
        }
