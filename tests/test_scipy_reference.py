"""The exact integrator against an independent tight-tolerance Radau solution with located
events (experiments/paper/radau_reference.py: written from docs/model.md, not from
wedge_env.modes).

The Radau runs (rtol 1e-10, about a minute of CPU) are stored in tests/data/radau_reference.npz
by ``python -m experiments.paper.radau_reference``; the fast tests compare ``simulate`` with them,
and the slow test recomputes them and checks that the stored arrays are still what the reference
solver gives.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from experiments.paper.radau_reference import (
    REFERENCE_CASES,
    case_params,
    load_reference_data,
    match_events,
    max_relative_error,
    reference_arrays,
    reference_simulate,
)
from wedge_env import WedgeClutchParams, simulate
from wedge_env.params import FRICTION_MODEL_FIELDS

DATA = Path(__file__).parent / "data" / "radau_reference.npz"
STORED = load_reference_data(str(DATA))
_NAMES = {"slip+": "slip", "slip-": "slip"}


def _ours(name: str, params: WedgeClutchParams | None = None):
    _, current, t_end, start = REFERENCE_CASES[name]
    return simulate(params or case_params(name), current, t_end, start=start)


@pytest.fixture(scope="module", params=list(REFERENCE_CASES))
def pair(request):
    name = request.param
    ref = STORED[name]
    p = case_params(name)
    # the paper's fields (the varying-friction ones of issue 24 are off here)
    assert not p.friction_varies
    values = [getattr(p, f) for f in p.field_names() if f not in FRICTION_MODEL_FIELDS]
    np.testing.assert_array_equal(ref["params"], values)
    ours = _ours(name)
    np.testing.assert_allclose(ours.t, ref["t"], rtol=0, atol=1e-12)
    return name, ours, ref


def _events(ref) -> list[tuple[float, str]]:
    return list(zip(ref["event_t"].tolist(), ref["event_kind"].tolist(), strict=True))


def test_normal_force_agrees_within_1e_4(pair):
    name, ours, ref = pair
    assert np.max(ref["force"]) > 1000.0, name  # the case does clamp
    assert max_relative_error(ours.normal_force, ref["force"]) < 1e-4, name


def test_states_and_modes_agree(pair):
    name, ours, ref = pair
    scale = np.max(np.abs(ref["state"]), axis=0) + 1e-30
    assert np.max(np.abs(ours.state - ref["state"]) / scale) < 1e-6, name
    ref_modes = np.array([_NAMES.get(m, m) for m in ref["mode"].tolist()])
    assert np.array_equal(ours.mode, ref_modes), name


def test_event_sequence_and_times_within_1e_5_s(pair):
    name, ours, ref = pair
    same, gap = match_events(ours.events, _events(ref))
    assert same, (name, ours.events[:5], _events(ref)[:5])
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


class _PaperDamping(WedgeClutchParams):
    """The paper's dimensionally wrong eq. (16): ``c_wg + c_wb + c_swb R tan`` (docs/model.md)."""

    @property
    def c_w(self) -> float:
        return self.c_wg + self.c_wb + self.c_swb * self.R_cp * self.tan_alpha


class _PaperInertia(WedgeClutchParams):
    """The paper's eq. (14): ``J_wg + (1 + tan^2) J_wb`` (docs/model.md: wrong)."""

    @property
    def J_w(self) -> float:
        return self.J_wg + (1 + self.tan_alpha**2) * self.J_wb


class _WrongContact(WedgeClutchParams):
    @property
    def theta_contact(self) -> float:
        return 1.01 * self.S_wb0 / (self.R_cp * self.tan_alpha)


@pytest.mark.parametrize("wrong", [_PaperDamping, _PaperInertia])
def test_a_wrong_derived_quantity_in_params_disagrees_with_the_reference(wrong):
    """The reference reads only the parameter fields: a wrong ``c_w`` or ``J_w`` in params
    changes ``simulate`` (built from params) but not the reference (it agreed to 2e-11 before,
    when the reference read them from params)."""
    ref = STORED["step_3A_10deg"]
    good = max_relative_error(_ours("step_3A_10deg").normal_force, ref["force"])
    bad = max_relative_error(_ours("step_3A_10deg", wrong()).normal_force, ref["force"])
    assert bad > 1e-6 and bad > 100 * good, (good, bad)
    # and the reference solver itself is blind to the wrong property
    a = reference_simulate(wrong(), [(0.0, 3.0)], 0.25, rtol=1e-6)
    b = reference_simulate(WedgeClutchParams(), [(0.0, 3.0)], 0.25, rtol=1e-6)
    assert a.events == b.events and len(a.events) == 2
    t = np.linspace(0.0, 0.25, 26)
    np.testing.assert_array_equal(a.state_at(t), b.state_at(t))


def test_the_reference_contact_start_uses_its_own_contact_angle():
    a = reference_simulate(_WrongContact(), [(0.0, 1.0)], 0.01, start="contact", rtol=1e-6)
    b = reference_simulate(WedgeClutchParams(), [(0.0, 1.0)], 0.01, start="contact", rtol=1e-6)
    np.testing.assert_array_equal(a.state_at([0.0, 0.01]), b.state_at([0.0, 0.01]))


@pytest.mark.slow
@pytest.mark.parametrize("name", list(REFERENCE_CASES))
def test_stored_reference_is_what_the_radau_solver_gives(name):
    """Regenerate with ``python -m experiments.paper.radau_reference`` if the cases change."""
    fresh, ref = reference_arrays(name), STORED[name]
    for key in ("t", "params", "mode", "event_kind"):
        np.testing.assert_array_equal(fresh[key], ref[key], err_msg=key)
    np.testing.assert_allclose(fresh["event_t"], ref["event_t"], rtol=0, atol=1e-9)
    scale = np.max(np.abs(ref["state"]), axis=0)
    np.testing.assert_allclose(fresh["state"] / scale, ref["state"] / scale, rtol=0, atol=1e-8)
    np.testing.assert_allclose(fresh["force"], ref["force"], rtol=0, atol=1e-8 * ref["force"].max())
