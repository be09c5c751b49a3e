"""wedge-env: exact hybrid simulation and Gymnasium envs of a self-reinforcing wedge clutch."""

from .integrator import Discretisation, advance, initial_state
from .modes import MODE_KEYS, MODE_NAMES, STATE_NAMES, build_modes
from .params import WedgeClutchParams
from .simulate import Trajectory, simulate

__all__ = [
    "MODE_KEYS",
    "MODE_NAMES",
    "STATE_NAMES",
    "Discretisation",
    "Trajectory",
    "WedgeClutchParams",
    "advance",
    "build_modes",
    "initial_state",
    "simulate",
]
__version__ = "0.1.0"
