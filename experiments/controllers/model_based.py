"""Factories of the model-based controllers: the classical baselines of :mod:`wedge_env.baselines`
(feedforward, PI; on the sensors with the nominal model, or as oracles on the true state and
parameters), the gain-scheduled PI and the MPC (adaptive on the sensors where installed, the
mode-aware MPC on the true state as the oracle)."""

from __future__ import annotations

import inspect

from wedge_env.rollout import Controller

from .contract import Build, Unavailable
from .gain_scheduled import GainScheduledPI


def _information(b: Build) -> dict[str, str]:
    """``information=`` for the baselines where they take it (``"sensors"``: the observation
    only; ``"oracle"``: the true state and force), matching the registry entry's contract."""
    from wedge_env.baselines import FeedforwardController  # the PIs pass it on to it

    if "information" not in inspect.signature(FeedforwardController).parameters:
        return {}
    return {"information": "oracle" if b.nominal is None else "sensors"}


def feedforward(b: Build) -> Controller:
    from wedge_env.baselines import FeedforwardController

    info = _information(b)
    return FeedforwardController(b.nominal, b.limits["max_current"], **info)


def pi(b: Build) -> Controller:
    from wedge_env.baselines import PIController

    lim = b.limits
    info = _information(b)
    return PIController(b.nominal, lim["max_current"], dt=lim["control_dt"], **info)


def gs_pi(b: Build) -> Controller:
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


def mpc_sensors(b: Build) -> Controller:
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


def mpc_oracle(b: Build) -> Controller:
    """The mode-aware MPC on the true state and the episode's true parameters."""
    return _import_mpc().MPCController.make(information="oracle", params=None, **b.limits)
