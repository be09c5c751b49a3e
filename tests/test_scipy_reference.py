"""The exact integrator against an independent tight-tolerance Radau solution with located
events (experiments/radau_reference.py: written from MODEL.md, not from wedge_env.modes)."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.radau_reference import match_events, max_relative_error, reference_simulate
from wedge_env import WedgeClutchParams, simulate

P = WedgeClutchParams()
RTOL = 1e-10
CASES = {
    # the 3 A step at 10 deg: release, contact, separation and re-contact
    "step_3A_10deg": (P, [(0.0, 3.0)], 0.85, "home"),
    # bench, no plate rotation: stick-slip chatter (about 140 switches), then a step down
    "bench_stick_slip": (
        P.replace(slip_speed=0.0),
        [(0.0, 3.0), (0.35, 1.5), (0.5, 3.5), (0.65, 0.8), (0.8, 2.5)],
        0.42,
        "home",
    ),
    # unstable slip at 6.5 deg near the knife-edge current of Fig. 12
    "unstable_6p5deg": (P.replace(alpha_deg=6.5), [(0.0, 1.0), (0.3, -0.660419)], 0.6, "contact"),
}


@pytest.fixture(scope="module", params=list(CASES))
def pair(request):
    params, current, t_end, start = CASES[request.param]
    ours = simulate(params, current, t_end, start=start)
    ref = reference_simulate(params, current, t_end, start=start, rtol=RTOL)
    return request.param, ours, ref


def test_normal_force_agrees_within_1e_4(pair):
    name, ours, ref = pair
    f_ref = ref.force_at(ours.t)
    assert np.max(f_ref) > 1000.0, name  # the case does clamp
    assert max_relative_error(ours.normal_force, f_ref) < 1e-4, name


def test_states_and_modes_agree(pair):
    name, ours, ref = pair
    scale = np.max(np.abs(ref.state_at(ours.t)), axis=0) + 1e-30
    err = np.max(np.abs(ours.state - ref.state_at(ours.t)) / scale)
    assert err < 1e-6, name
    key = {"slip+": "slip", "slip-": "slip"}
    ref_modes = np.array([key.get(m, m) for m in ref.mode_at(ours.t)])
    assert np.array_equal(ours.mode, ref_modes), name


def test_event_sequence_and_times_within_1e_5_s(pair):
    name, ours, ref = pair
    same, gap = match_events(ours.events, ref.events)
    assert same, (name, ours.events[:5], ref.events[:5])
    assert gap < 1e-5, name
    assert len(ours.events) >= 2


def test_the_cases_cover_the_hybrid_behaviour(pair):
    name, ours, _ = pair
    kinds = [k for _, k in ours.events]
    if name == "step_3A_10deg":
        assert kinds == ["release", "contact", "separate", "contact"]
        assert ours.force_at(0.3) == pytest.approx(12740, rel=5e-3)
    elif name == "bench_stick_slip":
        assert kinds.count("stick") >= 50 and kinds.count("slip") >= 50
    else:
        assert not WedgeClutchParams(alpha_deg=6.5).slip_stable
        assert ours.force_at(0.3) == pytest.approx(8496, rel=5e-3)
