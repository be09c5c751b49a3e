"""wedge-env: exact hybrid simulation and Gymnasium envs of a self-reinforcing wedge clutch."""

from .modes import MODE_KEYS, MODE_NAMES, STATE_NAMES, build_modes, initial_state
from .params import WedgeClutchParams
from .registration import DESIGN_V1, SCENARIOS, SCENARIOS_FADE, SCENARIOS_V1, register_envs
from .simulate import Trajectory, simulate
from .stepping import Discretisation, advance

register_envs()

__all__ = [
    "DESIGN_V1",
    "MODE_KEYS",
    "MODE_NAMES",
    "SCENARIOS",
    "SCENARIOS_FADE",
    "SCENARIOS_V1",
    "STATE_NAMES",
    "Discretisation",
    "Trajectory",
    "WedgeClutchParams",
    "advance",
    "build_modes",
    "initial_state",
    "register_envs",
    "simulate",
]
__version__ = "0.1.0"
