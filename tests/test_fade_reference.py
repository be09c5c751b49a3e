"""The varying-friction plant of the env (friction held over each 1 ms step, wedge_env.drive)
against the continuous model solved by an independent tight-tolerance scipy solver with located
events (experiments/paper/fade_reference.py, written from docs/model.md): at most 0.5 % of the
final clamp force where the hold is involved, at most 1e-6 N where it is not (mu constant)."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.paper.fade_reference import (
    FADE,
    FADE_CASES,
    FadeCase,
    currents_of,
    fade_reference,
)
from wedge_env import WedgeClutchParams
from wedge_env.env import WedgeClutchEnv
from wedge_env.registration import FADE_PLANT

#: the tolerance of issue 24 where the hold is involved: 0.5 % of the final clamp force
HOLD_SHARE = 5e-3
#: ... and where it is not [N]
EXACT_N = 1e-6


def env_run(case: FadeCase) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[bool]]:
    """The env on the case's current profile: clamp force [N], slip speed, temperature and
    slip stability after every plant step (and at reset), until it terminates."""
    currents = currents_of(case.profile, case.seconds)
    env = WedgeClutchEnv(
        **case.params,
        start=case.start,
        episode_seconds=case.seconds,
        force_limit=case.force_limit,
    )
    _, info = env.reset(seed=0)
    rows = [(info["F_n"], info["slip_speed"], info["temperature"], info["slip_stable"])]
    for amps in currents:
        _, _, term, _, info = env.step(np.array([amps / env.max_current]))
        rows.append((info["F_n"], info["slip_speed"], info["temperature"], info["slip_stable"]))
        if term:
            break
    F, W, T, stable = zip(*rows, strict=True)
    return np.array(F), np.array(W), np.array(T), list(stable)


def _cases(slow: bool) -> list:
    return [
        pytest.param(name, marks=[pytest.mark.slow] if c.slow else [])
        for name, c in FADE_CASES.items()
        if c.slow == slow or slow is None
    ]


@pytest.mark.parametrize("name", _cases(None))
def test_env_agrees_with_the_continuous_reference(name):
    case = FADE_CASES[name]
    F, W, T, stable = env_run(case)
    p = WedgeClutchParams(**case.params)
    currents = currents_of(case.profile, case.seconds)[: len(F) - 1]
    run = fade_reference(p, currents, start=case.start, force_limit=case.force_limit)
    t = np.arange(len(F)) * 1e-3
    ref = run.force_at(t)
    y = run.state_at(t)
    assert ref.max() > 2000.0, name  # the case clamps
    err = np.abs(F - ref)
    if case.hold:
        assert err.max() <= HOLD_SHARE * ref[-1], (name, err.max(), ref[-1])
    else:
        assert err.max() <= EXACT_N, (name, err.max())
    # the slip speed (within 0.5 % of its start) and the temperature follow the reference too
    assert np.max(np.abs(W - y[:, 6])) <= 5e-3 * abs(p.slip_speed), name
    assert np.max(np.abs(T - y[:, 7])) <= 0.01 + 0.01 * np.max(y[:, 7] - p.T_amb), name
    kinds = [k for _, k in run.events]
    if name == "fade_crossing":
        assert stable[0] and not stable[-1] and F[-1] > case.force_limit
    if name == "fade_lockup":
        assert "lockup" in kinds and W[-1] == 0.0 and y[-1, 6] == 0.0
    if name == "thermal_only":
        assert T[-1] - p.T_amb > 10.0 and np.all(W == p.slip_speed)
        assert stable[0] and not stable[-1]


def test_the_reference_plant_is_the_registered_one():
    """The reference writes the fade plant again: the same numbers as the registered ids'."""
    assert FADE == {k: v for k, v in FADE_PLANT.items() if k != "n_faces"}
    assert FADE_PLANT["n_faces"] == 1.0
