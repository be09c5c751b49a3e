"""Stability along the trajectory (issue 24.4): ``wedge_env.stability`` at a state of a plant
whose friction varies, ``wedge-env stability --env/--slip-speed/--temperature/--episode``, and
the committed plot of alpha*(t) against alpha."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from experiments.cli import main
from wedge_env import stability
from wedge_env.registration import nominal_params

ROOT = Path(__file__).resolve().parents[1]
P, _ = nominal_params("WedgeClutchFade-v1")

#: (slip speed [rad/s], temperature [K], stable): the fade plant starts stable and self-locks
#: as the driveline slows (the crossing near 60 rad/s), a hot pack fades back to stable
STATES = [
    (100.0, P.T_amb, True),
    (70.0, P.T_amb, True),
    (50.0, P.T_amb, False),
    (0.0, P.T_amb, False),
    (50.0, P.T_amb + 30.0, True),
]


@pytest.mark.parametrize(("w", "T", "ok"), STATES)
def test_state_stability_follows_mu_of_the_state(w, T, ok):
    st = stability.state_stability(P, w, T)
    assert st.mu == pytest.approx(P.friction(w, T), rel=1e-15)
    assert st.critical_angle_deg == pytest.approx(math.degrees(math.atan(st.mu)), rel=1e-12)
    assert st.stable is ok and (st.margin_deg > 0) is ok
    # the eigenvalues of the slip model with that friction held agree with the angle test
    assert bool(np.max(st.eigenvalues.real) < 0) == ok


def test_a_constant_friction_plant_ignores_the_state():
    from wedge_env import WedgeClutchParams

    p = WedgeClutchParams()
    a, b = stability.state_stability(p), stability.state_stability(p, 0.0, 500.0)
    assert a.mu == b.mu == p.mu_c and a.stable and b.stable


def test_along_trajectory_and_first_crossing():
    w = np.array([100.0, 80.0, 60.0, 40.0])
    crit, ok = stability.along_trajectory(P, w, np.full(4, P.T_amb))
    assert np.all(np.diff(crit) > 0) and ok.tolist() == [True, True, False, False]
    t = np.array([0.0, 1.0, 2.0, 3.0])
    cross = stability.first_crossing(t, crit, P.alpha_deg)
    assert 1.0 < cross < 2.0
    f = (7.0 - crit[1]) / (crit[2] - crit[1])
    assert cross == pytest.approx(1.0 + f)
    assert stability.first_crossing(t, crit, 10.0) is None
    with pytest.raises(ValueError, match="shape"):
        stability.along_trajectory(P, w, [1.0])


def test_cli_stability_at_a_state(capsys):
    assert main(["stability", "--env", "WedgeClutchFade-v1", "--slip-speed", "40"]) == 0
    out = capsys.readouterr().out
    assert "mu = 0.12" in out and "self-locking" in out and "UNSTABLE" in out
    assert main(["stability", "--env", "WedgeClutchFade-v1"]) == 0
    out = capsys.readouterr().out
    assert "margin +0.26" in out and "verdict: slip model STABLE" in out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--env", "Nope-v0"], "--env"),
        (["--env", "WedgeClutchFade-v1", "--temperature", "-3"], "--temperature"),
        (["--env", "WedgeClutchFade-v1", "--slip-speed", "inf"], "--slip-speed"),
        (["--episode", "x.png"], "--episode needs --env"),
    ],
)
def test_cli_stability_bad_input_exits_2_with_one_line(capsys, argv, needle):
    try:
        code = main(["stability", *argv])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


@pytest.mark.slow
def test_cli_episode_plot_marks_the_crossing(capsys, tmp_path):
    png = tmp_path / "x.png"
    assert main(["stability", "--env", "WedgeClutchFade-v1", "--episode", str(png)]) == 0
    out = capsys.readouterr().out
    assert "crosses alpha at t = 1.09" in out and png.stat().st_size > 10_000


def test_the_committed_plot_and_its_command_are_documented():
    assert (ROOT / "docs" / "results" / "fade_crossing.png").stat().st_size > 10_000
    text = (ROOT / "docs" / "task.md").read_text()
    assert "python -m experiments.paper.fade_crossing --out docs/results/fade_crossing.png" in text
