"""experiments/reproduce_paper.py runs (quick mode) and writes every figure and the table."""

from __future__ import annotations

import json

from experiments import reproduce_paper

FIGURES = [
    "fig2_self_reinforcement.png",
    "fig4_stability_region.png",
    "fig6_step_3A.png",
    "fig9_stable_7p3deg.png",
    "fig10_angle_sweep.png",
    "fig11_self_lock.png",
    "fig12_knife_edge.png",
]


def test_reproduce_paper_quick(tmp_path):
    out = tmp_path / "paper"
    assert reproduce_paper.main(["--out", str(out), "--quick"]) == 0
    for name in FIGURES:
        path = out / name
        assert path.exists() and path.stat().st_size > 10_000, name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (out / "paper_comparison.md").read_text()
    numbers = json.loads((out / "numbers.json").read_text())
    # the paper's numbers and ours side by side
    for text in ("1,834 N", "about 20,000 N", "8,109 N", "22,036 N", "57,557 N", "6.8427734"):
        assert text in table, text
    assert "sign error" in table and "k_wp = 1.3e7" in table
    assert table.count("\n| ") >= 12  # header + one row per compared quantity
    assert abs(numbers["case_I_F_0p45"] - 22036) < 0.005 * 22036
    assert abs(numbers["fig12_F_1"] - 20924) < 0.005 * 20924
    assert numbers["fig4_grid_mismatch"] == 0
    assert numbers["crossing_max_error_deg"] < 1e-6
    assert numbers["a31_paper_10"] != numbers["a31_corrected_10"]
    assert numbers["fig12_kwp_1p3e6_hold_current"] > 0 > numbers["fig12_equilibrium_current_21617"]
