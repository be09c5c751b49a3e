"""Factories of the model-based controllers: the classical baselines of :mod:`wedge_env.baselines`
(feedforward, PI; on the sensors with the nominal model, or as oracles on the true state and
parameters), the gain-scheduled PI and the MPC (adaptive on the sensors where installed, the
mode-aware MPC on the true state as the oracle)."""

from __future__ import annotations

import inspect
from typing import Any

from wedge_env.rollout import Controller

from .contract import Build, Unavailable
from .gain_scheduled import GainScheduledPI
from .sampled import (
    FILL_KEYS,
    GAINS_10MS,
    SampledFeedforward,
    SampledGainScheduledPI,
    SampledPI,
)


def _information(b: Build) -> dict[str, str]:
    """``information=`` for the baselines where they take it (``"sensors"``: the observation
    only; ``"oracle"``: the true state and force), matching the registry entry's contract."""
    from wedge_env.baselines import FeedforwardController  # the PIs pass it on to it

    if "information" not in inspect.signature(FeedforwardController).parameters:
        return {}
    return {"information": "oracle" if b.nominal is None else "sensors"}


def _period(b: Build) -> tuple[int, float]:
    """``(decision_steps, decision period [s])`` of the env the controller is built for."""
    d = b.decision_steps
    return d, d * b.limits["control_dt"]


def _sampled(d: int) -> dict[str, Any]:
    """The gains and ``lead`` of a baseline at ``d`` plant steps per decision (the 10 ms ones,
    :data:`~.sampled.GAINS_10MS`, for every ``d`` > 1; ``lead`` at most ``d``)."""
    g = dict(GAINS_10MS)
    g["lead"] = min(int(g["lead"]), d)
    return g


def feedforward(b: Build) -> Controller:
    from wedge_env.baselines import FeedforwardController

    info = _information(b)
    d, _ = _period(b)
    if d == 1:
        return FeedforwardController(b.nominal, b.limits["max_current"], **info)
    g = _sampled(d)
    fill = {k: g[k] for k in FILL_KEYS}
    return SampledFeedforward(
        b.nominal, b.limits["max_current"], steps=d, lead=g["lead"], **fill, **info
    )


def pi(b: Build) -> Controller:
    from wedge_env.baselines import PIController

    lim = b.limits
    info = _information(b)
    d, period = _period(b)
    if d == 1:
        return PIController(b.nominal, lim["max_current"], dt=lim["control_dt"], **info)
    g = _sampled(d)
    lead = g.pop("lead")
    return SampledPI(b.nominal, lim["max_current"], dt=period, steps=d, lead=lead, **g, **info)


def gs_pi(b: Build) -> Controller:
    lim = b.limits
    info = _information(b)
    d, period = _period(b)
    if d == 1:
        return GainScheduledPI(b.nominal, lim["max_current"], dt=lim["control_dt"], **info)
    g = _sampled(d)
    lead = g.pop("lead")
    return SampledGainScheduledPI(
        b.nominal, lim["max_current"], dt=period, steps=d, lead=lead, **g, **info
    )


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


def _mpc_config(mpc, b: Build):
    """The MPC's configuration for the env's decision period: ``decision_steps`` plant steps
    held per decision (the MPC plans with the hold, its estimator runs on the 1 ms readings
    ``info["plant_sensors"]``); :class:`Unavailable` if the installed ``mpc.MPCConfig`` has no
    ``decision_steps`` (it decides every plant step only)."""
    import dataclasses

    d = b.decision_steps
    fields = {f.name for f in dataclasses.fields(mpc.MPCConfig)}
    if "decision_steps" not in fields:
        if d == 1:
            return {}
        raise Unavailable(
            f"the installed mpc.MPCConfig has no decision_steps: the MPC decides every 1 ms "
            f"plant step only, not every {d} (issue 21 item 1)"
        )
    return {"decision_steps": d}


def mpc_sensors(b: Build) -> Controller:
    """The adaptive MPC (:mod:`mpc.adaptive`: estimates angle and friction online from the
    sensors) where it exists, else the mode-aware MPC with a Kalman filter on the nominal
    model; at the env's decision period (:func:`_mpc_config`)."""
    mpc = _import_mpc()
    period = _mpc_config(mpc, b)
    try:
        from mpc.adaptive import SENSOR_NOISE, AdaptiveMPC
    except ImportError:
        return mpc.MPCController.make(information="sensors", params=b.nominal, **b.limits, **period)
    noise = float(getattr(getattr(b.env.unwrapped, "config", None), "sensor_noise", 0.0))
    noise = max(noise, SENSOR_NOISE)  # the env's force-noise spec, at least the tuned 20 N
    config = mpc.MPCConfig(**b.limits, information="sensors", **period)
    return AdaptiveMPC(config=config, params=b.nominal, sensor_noise=noise)


def mpc_oracle(b: Build) -> Controller:
    """The mode-aware MPC on the true state and the episode's true parameters."""
    mpc = _import_mpc()
    # at decision_steps > 1 it plans with the hold; its disturbance observer compares each
    # decision's true state with the d-step prediction (mpc.MPCConfig)
    return mpc.MPCController.make(
        information="oracle", params=None, **b.limits, **_mpc_config(mpc, b)
    )
