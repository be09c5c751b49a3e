"""CasADi model-predictive control of the wedge clutch (mode-aware linear MPC, see
:mod:`mpc.controller`). Builds on :mod:`wedge_env` only."""

from .controller import MPCConfig, MPCController

__all__ = ["MPCConfig", "MPCController"]
