"""The benchmark end to end on its tiny configuration, and its pieces."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import _shipped as shipped  # tests/_shipped.py
import numpy as np
import pytest

from experiments.benchmark import main as bm

#: the tiny run takes about 30 s of CPU; on a loaded shared machine its wall time is longer
pytestmark = pytest.mark.timeout(1800)

PNGS = (
    "tracking_alpha_10.png",
    "tracking_alpha_6.5.png",
    "tracking_overview.png",
    "metric_by_angle.png",
    "success_map.png",
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    cfg = replace(bm.PRESETS["tiny"], progress=False)
    res = bm.run_benchmark(cfg, out, executor="process", workers=2)
    with (out / "benchmark.csv").open() as f:
        rows = list(csv.DictReader(f))
    return cfg, res, rows


def test_tiny_writes_every_output(tiny):
    cfg, res, _ = tiny
    out = res.out_dir
    for name in ("benchmark.csv", "benchmark.md", "benchmark_meta.json", "success_map.csv"):
        assert (out / name).stat().st_size > 0, name
    for name in PNGS:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name
    md = (out / "benchmark.md").read_text()
    assert "| controller | period ms | alpha=10 | alpha=6.5 |" in md
    assert "| pi |" in md and "Aggregates over seeds" in md
    meta = json.loads((out / "benchmark_meta.json").read_text())
    assert meta["seeds"] == cfg.seeds
    assert meta["versions"]["numpy"] == np.__version__
    assert "commit" in meta["git"]
    assert meta["config"]["name"] == "tiny"
    assert meta["complete"] is True


def _skipped_scenarios(skipped: dict[str, str], controller: str) -> set[str]:
    """Scenarios where ``controller`` was skipped: ``<ctrl>@<scenario>`` keys, or one ``<ctrl>``
    key whose reason ends with the scenario list ``[a, b, N success-map cells]``."""
    out = set()
    for key, reason in skipped.items():
        if key.startswith(controller + "@"):
            out.add(key.split("@", 1)[1])
        elif key == controller:
            names = reason.rsplit("[", 1)[1].rstrip("]").split(", ")
            out |= {n for n in names if not n.endswith("success-map cells")}
    return out


def test_csv_has_one_finite_row_per_controller_scenario_seed(tiny):
    cfg, res, rows = tiny
    skipped = res.meta["skipped"]
    ran = {r["controller"] for r in rows}
    # every configured controller either ran or is listed as skipped, with a reason
    for c in cfg.controllers:
        assert c in ran or any(k == c or k.startswith(c + "@") for k in skipped), c
    keys = [(r["controller"], r["scenario"], int(r["seed"])) for r in rows]
    assert len(keys) == len(set(keys))
    for c in ran:
        expect = {(c, s, seed) for s in cfg.scenarios for seed in cfg.seeds}
        expect -= {(c, scen, seed) for scen in _skipped_scenarios(skipped, c) for seed in cfg.seeds}
        assert {k for k in keys if k[0] == c} == expect
    for r in rows:
        for k in (
            "rmse_n",
            "rmse_pct",
            "overshoot_pct",
            "effort",
            "compute_us_median",
            "compute_us_p99",
            "F_final",
        ):
            assert math.isfinite(float(r[k])), (k, r)
        settle = float(r["settle_s"])  # "inf" when never settled: still a valid float
        assert settle >= 0.0
        ok = r["termination"] == "none" and float(r["rmse_pct"]) <= 5.0
        assert int(r["success"]) == int(ok)
        assert int(r["self_lock"]) == (r["termination"] == "self_lock")


def test_identical_episodes_for_every_controller(tiny):
    _, _, rows = tiny
    by_episode: dict[tuple[str, str], set[str]] = {}
    for r in rows:
        by_episode.setdefault((r["scenario"], r["seed"]), set()).add(r["F_final"])
    assert all(len(v) == 1 for v in by_episode.values())


def test_pi_succeeds_at_10_deg_and_failures_are_recorded(tiny):
    _, res, rows = tiny
    pi10 = [r for r in rows if r["controller"] == "pi" and r["scenario"] == "alpha=10"]
    assert pi10 and all(r["success"] == "1" and float(r["rmse_pct"]) < 2.0 for r in pi10)
    # open loop cannot hold the unstable slip at 6.5 deg: recorded as a failure
    ff = [r for r in rows if r["controller"] == "feedforward" and r["scenario"] == "alpha=6.5"]
    assert ff and all(r["success"] == "0" and float(r["rmse_pct"]) > 20.0 for r in ff)
    # the fixed-gain PI degrades at small angles (measured about 11 % RMSE at 3 deg)
    cell = [c for c in res.success_map if c["controller"] == "pi" and c["alpha_deg"] == 3.0]
    assert cell and cell[0]["success_rate"] == 0.0 and cell[0]["rmse_pct_mean"] > 5.0
    assert not cell[0]["slip_stable"]  # tan(3 deg) < 0.12: unstable slip model


def test_every_controller_runs_where_its_package_and_policy_are(tiny):
    """Each (controller, scenario) cell runs exactly when casadi (MPC) or the policy files
    (tests/_shipped.py) are here; only the others are skipped."""
    cfg, res, rows = tiny
    ran = {(r["controller"], r["scenario"]) for r in rows}
    for s in cfg.scenarios:
        sc = bm.SCENARIOS[s]
        assert not sc.randomized and "alpha_deg" not in sc.env_kwargs  # the id's own geometry
        for c in cfg.controllers:
            assert ((c, s) in ran) == shipped.must_run(c, sc.env_id), (c, s, res.meta["skipped"])
    assert {("ppo", "alpha=6.5"), ("ppo-residual-1ms", "alpha=10"), ("pi", "alpha=10")} <= ran


def test_rows_carry_the_information_contract(tiny):
    _, res, rows = tiny
    for r in rows:
        spec = bm.CONTROLLERS[r["controller"]]
        assert (r["observes"], r["knows"]) == (spec.observes, spec.knows)
    oracle = {
        r["controller"] for r in rows if (r["observes"], r["knows"]) != ("sensors", "nominal")
    }
    assert oracle == {"mpc-oracle", "pi-oracle"} & {r["controller"] for r in rows}
    # main table and upper-bound table are separate, the oracle rows only in the second
    main, upper = res.summary.split("Upper bound")[:2]
    assert "| mpc-oracle |" not in main and "| mpc-oracle |" in upper.split("Per controller")[0]
    assert "| pi |" in main
    # the scenario-level sensor settings are recorded with the run
    assert res.meta["sensors"]["sensor_noise"] == 20.0


def test_unavailable_controller_is_noted(monkeypatch, capsys, tmp_path):
    def missing(build):
        raise bm.Unavailable("package xyz not installed")

    ghost = bm.ControllerSpec("ghost", missing, "sensors", "nominal", "test")
    monkeypatch.setitem(bm.CONTROLLERS, "ghost", ghost)
    code = bm.main(
        [
            "--tiny",
            "--executor",
            "serial",
            "--controllers",
            "ghost,feedforward",
            "--scenarios",
            "alpha=10",
            "--map-seeds",
            "0",
            "--no-plots",
            "--no-progress",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "NOTE: skipped 1 controller-scenario cell (ghost 1): package xyz not installed" in out
    rows = list(csv.DictReader((tmp_path / "benchmark.csv").open()))
    assert {r["controller"] for r in rows} == {"feedforward"}
    assert "ghost" in (tmp_path / "benchmark.md").read_text()


def test_skipped_cells_are_one_line_however_many(monkeypatch, capsys, tmp_path):
    """Issue 23: one NOTE line, not one per (controller, scenario) cell without a policy."""

    def missing(build):
        raise bm.Unavailable(f"no policy for {build.scenario.name}")  # a reason per cell

    for name in ("ghost", "wraith"):
        spec = bm.ControllerSpec(name, missing, "sensors", "nominal", "test")
        monkeypatch.setitem(bm.CONTROLLERS, name, spec)
    argv = ["--tiny", "--executor", "serial", "--controllers", "ghost,wraith,feedforward"]
    argv += ["--scenarios", "alpha=10,alpha=6.5", "--map-seeds", "0", "--no-plots"]
    assert bm.main([*argv, "--no-progress", "--out", str(tmp_path)]) == 0
    notes = [line for line in capsys.readouterr().out.splitlines() if line.startswith("NOTE")]
    assert notes == [
        "NOTE: skipped 4 controller-scenario cells (ghost 2, wraith 2): the reasons per cell "
        f"are in {tmp_path / 'benchmark.md'}"
    ]
    md = (tmp_path / "benchmark.md").read_text()
    assert "no policy for alpha=6.5" in md and "no policy for alpha=10" in md


def test_aggregate_mean_and_spread():
    def result(seed, rmse, settle, term=""):
        row = {
            "rmse_n": 10 * rmse,
            "rmse_pct": rmse,
            "overshoot_pct": 1.0,
            "settle_s": settle,
            "effort": 2.0,
            "self_lock": int(term == "self_lock"),
            "overload": 0,
            "success": int(rmse <= 5 and not term),
        }
        return bm.Result("c", "s", seed, row, np.array([1e-6, 3e-6]))

    agg = bm.aggregate([result(0, 1.0, 0.1), result(1, 3.0, math.inf, "self_lock")])
    a = agg[0]
    assert a["n"] == 2 and a["rmse_pct_mean"] == 2.0 and a["rmse_pct_std"] == 1.0
    assert (a["rmse_pct_min"], a["rmse_pct_max"]) == (1.0, 3.0)
    assert a["success_rate"] == 0.5 and a["self_lock_rate"] == 0.5
    assert a["settle_s_mean"] == 0.1 and a["settled"] == 1
    assert a["compute_us_median"] == pytest.approx(2.0)


def test_bad_config_names_the_culprit():
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        bm.BenchmarkConfig(controllers=("nope",))
    with pytest.raises(ValueError, match="unknown scenario"):
        bm.BenchmarkConfig(scenarios=("alpha=11",))
    with pytest.raises(ValueError, match="n_seeds"):
        bm.BenchmarkConfig(n_seeds=0)


def test_gain_schedule_is_identity_at_10_deg_and_compensates_below():
    from experiments.controllers import TUNED_AT, scheduled_gains
    from wedge_env.params import WedgeClutchParams

    assert scheduled_gains(TUNED_AT, 7.5e-3, 0.1) == pytest.approx((7.5e-3, 0.1))
    p = WedgeClutchParams(alpha_deg=6.5)
    kp, ki = scheduled_gains(p, 7.5e-3, 0.1)
    extra = (TUNED_AT.e(1) - p.e(1)) * p.R_cp / (p.n * p.K_t)
    assert kp == pytest.approx(7.5e-3 * TUNED_AT.tan_alpha / p.tan_alpha + extra)
    assert ki / kp == pytest.approx(0.1 / 7.5e-3)
    assert kp > 7.5e-3


def test_every_registry_controller_has_its_own_plot_colour():
    """No controller is drawn in the fallback black; a 1 ms row is dotted (in its sibling's
    colour unless it has its own: ``ppo-1ms`` is another policy), so the plots tell the two
    periods apart."""
    from experiments.benchmark import plots
    from experiments.controllers.registry import CONTROLLERS

    for name in CONTROLLERS:
        assert plots._colour(name) != "#000000", name
        base = name.removesuffix("-1ms")
        if base != name:
            assert name in plots.COLOURS or plots._colour(name) == plots._colour(base)
            assert plots._linestyle(name) == ":" and plots._linestyle(base) == "-"
