"""experiments/paper/reproduce_paper.py (quick mode): every figure, numbers that meet
docs/model.md's acceptance values, and a table rendered from those numbers (nothing hard-coded)."""

from __future__ import annotations

import json

import pytest

from experiments.paper import reproduce_paper
from experiments.paper.reproduce_paper import _fmt, table

FIGURES = [
    "fig2_self_reinforcement.png",
    "fig4_stability_region.png",
    "fig6_step_3A.png",
    "fig9_stable_7p3deg.png",
    "fig10_angle_sweep.png",
    "fig11_self_lock.png",
    "fig12_knife_edge.png",
]

#: docs/model.md "Public acceptance values": key -> (value, absolute tolerance)
ACCEPTANCE = {
    "alpha_star_numeric": (6.8427734, 1e-7),
    "alpha_star_closed": (6.8427734, 1e-7),
    "ratio_10p0": (2.1304, 1e-4),
    "ratio_7p3": (14.809, 1e-3),
    "ratio_6p5": (-19.788, 1e-3),
    "case_I_static": (8108.6, 5.0),
    "sweep_static_7p3": (57557.0, 0.005 * 57557),
    "lam10_fast_re": (-801.71, 0.01),
    "lam10_fast_im": (6609.39, 0.01),
    "lam10_slow_re": (-1.00284, 1e-5),
    "lam10_slow_im": (11.4377, 1e-4),
    "lam6p5": (2.18895, 1e-5),
    "case_I_release_s": (1.70e-3, 5e-6),
    "case_I_contact_s": (0.23779, 5e-6),
    "case_I_F_0p3": (12740.0, 0.005 * 12740),
    "case_I_F_0p45": (22036.0, 0.005 * 22036),
    "case_I_separate_s": (0.6107, 5e-5),
    "case_I_recontact_s": (0.7991, 5e-5),
    "fig12_F_0p3": (8496.0, 0.005 * 8496),
    "fig12_F_1": (20924.0, 0.005 * 20924),
    "fig12_equilibrium_current_21617": (-0.660419, 5e-5),  # I* holds 21,617 N (docs/model.md)
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert reproduce_paper.main(["--out", str(out), "--quick"]) == 0
    numbers = json.loads((out / "numbers.json").read_text())
    return out, (out / "paper_comparison.md").read_text(), numbers


def test_every_figure_is_a_png(run):
    out, _, _ = run
    for name in FIGURES:
        path = out / name
        assert path.exists() and path.stat().st_size > 10_000, name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("key", list(ACCEPTANCE))
def test_numbers_meet_the_model_md_acceptance_values(run, key):
    value, tol = ACCEPTANCE[key]
    assert run[2][key] == pytest.approx(value, abs=tol)


def test_numbers_show_the_paper_errors(run):
    n = run[2]
    assert n["fig4_grid_mismatch"] == 0
    assert n["crossing_max_error_deg"] < 1e-6
    assert n["a31_paper_10"] != n["a31_corrected_10"]
    assert n["fig12_kwp_1p3e6_hold_current"] > 0 > n["fig12_equilibrium_current_21617"]
    # the published Case I and Fig. 9 forces contradict the static balance
    assert n["case_I_static"] / reproduce_paper.PAPER["case_I_force"] > 4
    assert n["sweep_static_7p3"] / reproduce_paper.PAPER["fig9_force"] > 2.5
    assert n["J_ours"] != n["J_paper"] and n["c_ours"] != n["c_paper"]


def test_table_is_rendered_from_the_computed_numbers(run):
    _, text, n = run
    assert text == table(n, quick=True)
    assert text.count("\n| ") >= 12  # header + one row per compared quantity
    keys = ("case_I_F_0p45", "case_I_static", "sweep_static_7p3", "fig12_F_1", "sweep_F_3p4_7p3")
    for key in keys:
        assert _fmt(n[key]) in text, key
    assert f"{n['alpha_star_numeric']:.7f} deg" in text
    # change the numbers: the table follows (no figure of ours is typed into the prose)
    moved = {k: (v * 1.01 + 3.0 if isinstance(v, float) else v) for k, v in n.items()}
    other = table(moved, quick=True)
    for key in keys:
        assert _fmt(moved[key]) in other and _fmt(n[key]) not in other, key
    # the paper's published numbers stay
    for text_ in (text, other):
        assert "1,834 N" in text_ and "about 20,000 N" in text_
