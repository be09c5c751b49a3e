"""The one-episode fade plot (issue 24.5, ``experiments.paper.fade_episode``): the committed CSV
and JSON it is drawn from, a fresh tiny run through the benchmark's runner, the recording hook
of ``run_episode``, the EKF error measure and the generated block of docs/task.md."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from experiments.benchmark.runner import Task, run_task
from experiments.paper import fade_episode as fe
from wedge_env import stability

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"


def _check_table(d: dict[str, np.ndarray], meta: dict) -> None:
    """What every fade_episode.csv/json pair must satisfy."""
    names = meta["controllers"]
    want = [*fe.COLUMNS, *(f"F_n_{k}" for k in names), *(f"mu_c_{k}" for k in names)]
    assert list(d) == want
    t, mu, star, alpha = d["t_s"], d["mu_c"], d["alpha_star_deg"], float(meta["alpha_deg"])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    ok = np.isfinite(mu)
    np.testing.assert_allclose(star[ok], np.degrees(np.arctan(mu[ok])), rtol=1e-8)
    np.testing.assert_array_equal(d["mu_c"], d[f"mu_c_{meta['friction_of']}"])
    assert np.all(d["alpha_deg"] == alpha)
    # the crossing in the JSON is where alpha*(t) of the CSV rises through alpha
    cross = meta["crossing_s"]
    assert cross is not None
    assert cross == pytest.approx(stability.first_crossing(t[ok], star[ok], alpha), abs=1e-9)
    k = int(np.searchsorted(t, cross))  # first sample at or after the crossing
    assert np.all(star[:k] < alpha) and star[k] >= alpha
    # the slip model is stable at first contact and unstable before the end
    stable = d["slip_stable"]
    assert np.all(stable[:k] == 1) and stable[ok][-1] == 0
    assert meta["first_contact_s"] < cross
    for k in names:
        f = d[f"F_n_{k}"]
        assert np.isfinite(f[0]) and f[0] == 0.0
        assert meta["termination"][k] in ("none", "self_lock", "overload")


def test_the_committed_episode_is_consistent():
    d, meta = fe.read_episode(RESULTS)
    _check_table(d, meta)
    # every controller of the main table was run or is listed as skipped, with the reason
    assert set(meta["controllers"]) | set(meta["skipped"]) == set(fe.main_table())
    assert not set(meta["controllers"]) & set(meta["skipped"])
    assert all(meta["skipped"].values())
    assert meta["seed"] == fe.benchmark_seeds(1)[0] and meta["scenario"] == "fade"
    # the adaptive MPC's estimate is drawn: finite from first contact to the last decision
    assert meta["estimate_of"] == "mpc"
    after = d["t_s"] >= meta["first_contact_s"]
    assert np.isfinite(d["mu_hat"][after][:-1]).all()
    assert (RESULTS / "fade_episode.png").stat().st_size > 20_000


def test_a_fresh_run_writes_a_consistent_table(tmp_path):
    """Two fast controllers on the benchmark's first fade seed (about 2 s of episodes)."""
    assert fe.main(["--out", str(tmp_path), "--controllers", "pi,gs-pi", "--ekf-seeds", "0",
                    "--no-progress"]) == 0  # fmt: skip
    d, meta = fe.read_episode(tmp_path)
    assert meta["controllers"] == ["pi", "gs-pi"] and meta["friction_of"] == "pi"
    _check_table(d, meta)
    assert meta["estimate_of"] is None and np.isnan(d["mu_hat"]).all()
    assert (tmp_path / "fade_episode.png").stat().st_size > 20_000
    # the recorded episode is the benchmark's: the same row as its runner gives without a hook
    res = run_task(Task("main", "pi", fe.benchmark_scenario(), (meta["seed"],)))
    assert res.results[0].row["rmse_pct"] == meta["rmse_pct"]["pi"]
    # the plot is redrawn from the files alone
    (tmp_path / "fade_episode.png").unlink()
    assert fe.main(["--out", str(tmp_path), "--plot-only"]) == 0
    assert (tmp_path / "fade_episode.png").is_file()


def test_the_hook_sees_every_sample_and_changes_nothing():
    from experiments.controllers import build_controller
    from wedge_env.rollout import run_episode

    sc = fe.benchmark_scenario()
    env = sc.make_env(10)
    ctrl = build_controller("gs-pi", env, sc)
    seen: list[tuple[float, object]] = []
    rec = run_episode(env, ctrl, 7, lambda info, st: seen.append((info["t"], st)))
    plain = run_episode(env, ctrl, 7)
    env.close()
    assert [t for t, _ in seen] == [0.0, *rec.t.tolist()]
    assert seen[0][1] is None and all(isinstance(s, dict) for _, s in seen[1:])
    np.testing.assert_array_equal(rec.force, plain.force)
    np.testing.assert_array_equal(rec.plant_force, plain.plant_force)
    assert rec.metrics.rmse_pct == plain.metrics.rmse_pct and rec.termination == plain.termination


def _samples(mode, mu, hat, seed=1):
    s = fe.Samples("mpc", seed)
    s.alpha_deg = 7.0  # tan(7 deg) = 0.1228
    n = len(mode)
    s.t = [0.01 * k for k in range(n)]
    s.mode, s.mu_c, s.mu_hat = list(mode), list(mu), list(hat)
    s.F_n = s.reference = s.slip_speed = [0.0] * n
    s.row = {"rmse_pct": 0.5, "termination": "none"}
    return s


#: (modes, true mu, estimates (one fewer: none at the last sample), first contact [s], RMS,
#: max |e|, mean, max |e| before / after the crossing of alpha* through 7 deg)
EKF_CASES = [
    # before contact the error does not count; after it, e = (0.001, -0.002); no crossing
    (["home", "open", "slip+", "slip+", "stick"], [0.1] * 5, [0.5, 0.5, 0.101, 0.098], 0.02,
     math.sqrt((1e-6 + 4e-6) / 2), 0.002, -0.0005, 0.002, None),
    # an estimator that reports nothing at one decision: that sample is left out; mu crosses
    # tan(7 deg) between 0.01 and 0.02 s, so e = 0 before and -0.003 after
    (["slip+"] * 4, [0.12, 0.12, 0.13, 0.13], [0.12, math.nan, 0.127], 0.0,
     0.003 / math.sqrt(2), 0.003, -0.0015, 0.0, 0.003),
]  # fmt: skip


@pytest.mark.parametrize(("mode", "mu", "hat", "t0", "rms", "mx", "mean", "mb", "ma"), EKF_CASES)
def test_ekf_errors_after_first_contact(mode, mu, hat, t0, rms, mx, mean, mb, ma):
    e = fe.ekf_errors(_samples(mode, mu, hat))
    assert e["rms"] == pytest.approx(rms) and e["max_abs"] == pytest.approx(mx)
    assert e["mean"] == pytest.approx(mean) and e["first_contact_s"] == pytest.approx(t0)
    assert e["max_abs_before_crossing"] == pytest.approx(mb)
    assert e["max_abs_after_crossing"] == (None if ma is None else pytest.approx(ma))
    assert (e["crossing_s"] is None) is (ma is None)


@pytest.mark.parametrize(
    ("mode", "hat", "match"),
    [(["home", "open"], [0.1], "never reached contact"), (["slip+"] * 2, [math.nan], "mu_hat")],
)
def test_ekf_errors_refuses_an_episode_it_cannot_score(mode, hat, match):
    with pytest.raises(ValueError, match=match):
        fe.ekf_errors(_samples(mode, [0.1] * len(mode), hat))


def test_the_task_page_block_is_generated_from_the_committed_numbers():
    from experiments import readme_tables as rt

    text = (ROOT / "docs" / "task.md").read_text()
    assert rt.render(text) == (text, [])
    assert fe.ekf_block() in text
    m = json.loads((RESULTS / "fade_episode_ekf.json").read_text())
    assert len(m["seeds"]) == len(m["per_seed"]) >= 5
    assert m["seeds"] == fe.benchmark_seeds(len(m["seeds"]))
    assert m["rms_mean"] == pytest.approx(np.mean([p["rms"] for p in m["per_seed"]]))
    assert m["max_abs"] == max(p["max_abs"] for p in m["per_seed"])


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--controllers", "nope"], "'nope' is not a controller of the main (10 ms) table"),
        (["--controllers", "pi-1ms"], "'pi-1ms' is not a controller"),
        (["--seed", "-1"], "--seed must be >= 0"),
        (["--ekf-seeds", "1000"], "--ekf-seeds must lie in 0..100"),
        (["--out", "/nonexistent/x"], "is not a folder"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(args, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        fe.main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


@pytest.mark.slow
def test_the_adaptive_mpc_reports_its_estimate(tmp_path):
    """pi and the adaptive MPC (about 15-30 s: the MPC's construction)."""
    runs, notes = fe.run_episodes(("pi", "mpc"), fe.benchmark_seeds(1), progress=False)
    assert not notes
    fe.write_episode(tmp_path, {k: v[0] for k, v in runs.items()}, notes)
    d, meta = fe.read_episode(tmp_path)
    _check_table(d, meta)
    assert meta["friction_of"] == meta["estimate_of"] == "mpc"
    e = fe.ekf_errors(runs["mpc"][0])
    # the estimate leaves its start (the nominal model's mu_c) and follows the friction
    assert e["rms"] < 0.01 and e["max_abs"] < 0.03
