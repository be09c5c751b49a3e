"""experiments.rl.cells: the per-cell result (IQM over seeds, its bootstrap CI, the share meeting
the target), the seed-block checks, the shipping rule (validation only), the cell files and the
tables and curves generated from them; a short real multi-seed sweep (slow)."""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import numpy as np
import pytest

from experiments import readme_tables as rt
from experiments.rl import cells, rl_results

ENV = "WedgeClutch-v1"


# --------------------------------------------------------------------------- statistics
@pytest.mark.parametrize(
    ("values", "want"),
    [
        (list(range(1, 9)), np.mean([3, 4, 5, 6])),  # the middle 50 % of 8 values
        ([8, 1, 7, 2, 6, 3, 5, 4], 4.5),  # order does not matter
        ([1.0, 2.0, 3.0, 4.0, 100.0], np.mean([2.0, 3.0, 4.0])),  # 5 seeds: one cut each side
        ([1.0, 5.0], 3.0),  # fewer than 4 values: nothing is trimmed (scipy's trim_mean)
        ([2.5], 2.5),
    ],
)
def test_iqm_is_the_mean_of_the_middle_half(values, want):
    assert cells.iqm(values) == pytest.approx(want)


def test_iqm_refuses_nan_and_empty():
    for bad in ([], [1.0, float("nan")]):
        with pytest.raises(ValueError, match="finite"):
            cells.iqm(bad)


def test_ci_of_two_seeds_is_the_exact_percentile_interval():
    """Resamples of [1, 2]: {1,1} -> 1, {1,2} -> 1.5, {2,2} -> 2 (p = 1/4, 1/2, 1/4): the
    2.5 and 97.5 percentiles are 1 and 2."""
    assert cells.iqm_ci([1.0, 2.0], n_resamples=2000) == (1.0, 2.0)


def test_ci_matches_a_hand_made_percentile_bootstrap():
    x = np.array([0.9, 1.1, 1.3, 1.6, 4.0])
    rng = np.random.default_rng(0)
    boot = np.sort(x[rng.integers(0, x.size, (40_000, x.size))], axis=1)[:, 1:4].mean(axis=1)
    hand = np.percentile(boot, [2.5, 97.5])
    lo, hi = cells.iqm_ci(x)
    assert lo == pytest.approx(hand[0], abs=0.03) and hi == pytest.approx(hand[1], abs=0.05)
    assert lo <= cells.iqm(x) <= hi and hi < x.max()  # the outlier seed is trimmed mostly
    assert cells.iqm_ci(x) == (lo, hi)  # the bootstrap seed fixes it


def test_ci_of_one_seed_is_none_and_of_equal_seeds_a_point():
    assert cells.iqm_ci([1.2]) is None
    assert cells.iqm_ci([1.2, 1.2, 1.2]) == (1.2, 1.2)


def test_the_targets_are_issue_22s():
    assert rl_results.target_of("WedgeClutchRandom-v1") == (3.0, 8.0)
    for env_id in ("WedgeClutch-v1", "WedgeClutchNearCritical-v1", "WedgeClutchUnstable-v1"):
        assert rl_results.target_of(env_id) == (1.5, 4.0)


# --------------------------------------------------------------------------- synthetic cells
def _scores(mean, worst, terms=0, first=5_000_000, n=100):
    from agents.seeds import SEEDS

    seeds = list(range(first, first + n))
    return {
        "block": SEEDS.label(seeds),
        "seeds": [seeds[0], seeds[-1]],
        "rmse_pct_mean": mean,
        "rmse_pct_max": worst,
        "terminations": terms,
        "rmse_pct_per_episode": [mean] * n,
    }


def _row(seed, select, test):
    return {
        "seed": seed,
        "run": f"ppo-s{seed}-1401k",
        "select": _scores(*select),
        "test": _scores(*test, first=6_000_000),
        "wall_s": 300.0 + 10 * seed,
        "env_steps": 1_400_832,
        "plant_steps": 14_008_320,
    }


#: (seed, select (mean, worst, terminations), test (mean, worst, terminations)) of a cell
ROWS = [
    (3, (1.0, 2.0, 0), (1.6, 3.0, 0)),  # misses the mean target on test
    (0, (1.2, 2.0, 0), (1.0, 2.0, 0)),  # meets
    (4, (0.9, 1.5, 0), (1.4, 4.0, 0)),  # meets (worst exactly 4.0); best on validation
    (1, (1.1, 2.5, 0), (1.2, 4.1, 0)),  # misses the worst target
    (2, (0.8, 1.0, 1), (0.7, 1.0, 1)),  # a termination: misses (and is never the shipped one)
]


def _cell_doc(rows=ROWS, env_id=ENV, n_resamples=2000):
    rs = [_row(s, a, b) for s, a, b in rows]
    chosen = cells.ship_choice(rs)
    return cells.summarize_cell(env_id, "ppo", rs, chosen["seed"], n_resamples)


def test_summary_of_a_cell_by_hand():
    doc = _cell_doc()
    assert doc["seeds"] == [0, 1, 2, 3, 4]  # ordered by seed
    assert [r["seed"] for r in doc["runs"]] == [0, 1, 2, 3, 4]
    means = [1.0, 1.2, 0.7, 1.6, 1.4]
    assert doc["iqm_rmse_pct_mean"] == pytest.approx(np.mean(sorted(means)[1:4]), abs=1e-3)
    lo, hi = doc["iqm_ci95"]
    assert lo <= doc["iqm_rmse_pct_mean"] <= hi
    assert [r["test"]["target_met"] for r in doc["runs"]] == [True, False, False, False, True]
    assert doc["n_meeting_target"] == 2 and doc["share_meeting_target"] == 0.4
    assert doc["target"] == {
        "rmse_pct_mean": 1.5,
        "rmse_pct_max": 4.0,
        "terminations": 0,
        "iqm": 1.5,
    }
    assert doc["wall_s_per_run"] == {"median": 320.0, "min": 300.0, "max": 340.0}
    assert doc["shipped"]["seed"] == 4  # lowest select mean without a termination
    assert doc["shipped"]["test"]["rmse_pct_mean"] == 1.4
    assert doc["bootstrap"]["n_resamples"] == 2000 and doc["bootstrap"]["seed"] == 22
    assert doc["n_seeds"] == 5 and doc["n_seeds_wanted"] == 5
    assert doc["test_block"] == "test block 6000000-6000099"


def test_ship_choice_follows_validation_whatever_the_test_says():
    rows = [_row(s, a, b) for s, a, b in ROWS]
    assert cells.ship_choice(rows)["seed"] == 4
    flipped = [{**r, "test": _scores(100.0 if r["seed"] == 4 else 0.1, 1.0)} for r in rows]
    assert cells.ship_choice(flipped)["seed"] == 4
    bare = [{"seed": r["seed"], "select": r["select"]} for r in rows]  # no test numbers at all
    assert cells.ship_choice(bare)["seed"] == 4
    tie = [_row(7, (1.0, 2.0, 0), (1, 1, 0)), _row(5, (1.0, 3.0, 0), (9, 9, 0))]
    assert cells.ship_choice(tie)["seed"] == 5  # a tie goes to the lower seed


@pytest.mark.parametrize("fn", [cells.ship_choice, cells.cell_ship_decision, cells.ship_cell])
def test_the_shipping_code_names_no_test_block_result(fn):
    """Static: the shipping rule's code reads no test number (no ``test`` key, no test seeds)."""
    src = inspect.getsource(fn)
    assert "test" not in src.lower(), fn.__name__


@pytest.mark.parametrize(
    ("chosen", "incumbent", "ships"),
    [
        ((1.0, 2.0, 0), None, True),
        ((1.0, 2.0, 0), (1.2, 2.0, 0), True),
        ((1.2, 2.0, 0), (1.0, 2.0, 0), False),
        ((1.0, 2.0, 0), (1.0, 2.0, 0), False),  # a tie keeps the shipped policy
        ((1.0, 2.0, 0), (0.5, 1.0, 1), True),  # the incumbent terminates
    ],
)
def test_cell_ship_decision(chosen, incumbent, ships):
    inc = None if incumbent is None else _scores(*incumbent)
    assert cells.cell_ship_decision(_scores(*chosen), inc)[0] is ships


def test_cell_ship_decision_refuses_other_select_seeds():
    with pytest.raises(ValueError, match="other select seeds"):
        cells.cell_ship_decision(_scores(1.0, 2.0), _scores(2.0, 3.0, n=10))


# --------------------------------------------------------------------------- seed blocks
def _record(seed, n_envs=32, **over):
    rec = {
        "seed": seed,
        "train_seeds": [1000 * seed, 1000 * seed + n_envs - 1],
        "eval_callback_seeds": [1_000_000 + 1000 * seed, 1_000_000 + 1000 * seed + 3],
        "tracking_seeds": [2_000_000 + 1000 * seed, 2_000_000 + 1000 * seed + 9],
        "curve_seeds": [3_000_000, 3_000_019],
    }
    return rec | over


#: (records, error match or None)
BLOCK_CASES = [
    ([_record(0), _record(1), _record(999)], None),
    ([_record(0, curve_seeds=None)], None),  # no curve: nothing to check
    ([_record(0, train_seeds=[0, 31]), _record(1, train_seeds=[1, 32])], "seed blocks overlap"),
    ([_record(0), _record(0)], "training seed 0 again"),
    ([_record(0, tracking_seeds=[6_000_000, 6_000_009])], "outside the tracking block"),
    ([_record(0, curve_seeds=[5_000_000, 5_000_019])], "outside the curve block"),
    ([_record(0, eval_callback_seeds=[999_999, 1_000_003])], "outside the eval_cb block"),
    ([_record(0, train_seeds=None)], "no train_seeds"),
    ([_record(0, tracking_seeds=[5, "x"])], "must be \\[first, last\\] integers"),
    (
        [_record(0), _record(1, tracking_seeds=[2_000_005, 2_001_009])],
        "overlap: r0 tracking_seeds",
    ),
]


@pytest.mark.parametrize(("records", "match"), BLOCK_CASES)
def test_the_cell_refuses_overlapping_seed_blocks(records, match):
    names = [f"r{i}" for i in range(len(records))]
    if match is None:
        cells.check_seed_blocks(records, names)
    else:
        with pytest.raises(ValueError, match=match):
            cells.check_seed_blocks(records, names)


# --------------------------------------------------------------------------- the command
def _fake_run(root: Path, results: Path, seed: int, select: tuple, env_id=ENV, **over) -> Path:
    """A complete run folder (run.json only) and its collected result file + curve."""
    run = root / f"s{seed}"
    run.mkdir(parents=True)
    rec = {
        "status": "complete",
        "env_id": env_id,
        "algo": "ppo",
        "seed": seed,
        "timesteps": 1_400_832,
        "wall_s": 300.0 + 10 * seed,
        "frame_stack": 1,
        "hyperparams": {},
        "env_kwargs": {},
        **_record(seed),
        **over,
    }
    (run / "run.json").write_text(json.dumps(rec))
    out = results / env_id
    out.mkdir(parents=True, exist_ok=True)
    summary = {
        "env_id": env_id,
        "algo": "ppo",
        "seed": seed,
        "wall_s": rec["wall_s"],
        "env_steps": rec["timesteps"],
        "plant_steps": 10 * rec["timesteps"],
        "select": _scores(*select),
        "shipped": None,
    }
    (out / f"ppo-s{seed}-1401k.json").write_text(json.dumps(summary))
    lines = ["plant_steps,wall_s,heldout_rmse_pct_mean,heldout_rmse_pct_max"]
    lines += [f"{k * 250_000},{k * 10.0 + seed},{20.0 / k + seed},{40.0 / k}" for k in (1, 2, 3)]
    (out / f"ppo-s{seed}-1401k.csv").write_text("\n".join(lines) + "\n")
    return run


@pytest.fixture
def fake_cell(tmp_path, monkeypatch):
    """Five synthetic runs of ROWS; scoring on the test block returns ROWS' test numbers and
    records whether the shipping rule ran while the test block was closed."""
    from agents.seeds import SEEDS

    results, root = tmp_path / "results", tmp_path / "runs"
    dirs = [_fake_run(root, results, s, sel) for s, sel, _ in ROWS]
    test_of = {root / f"s{s}": t for s, _, t in ROWS}
    events: list[tuple] = []

    def score_on(run_dir, seeds):
        assert SEEDS._open and seeds[0] == 6_000_000  # only inside the opened test block
        events.append(("test", Path(run_dir).name))
        mean, worst, terms = test_of[Path(run_dir)]
        return _scores(mean, worst, terms, first=seeds[0], n=len(seeds))

    def ship_cell(run_dir, select, policy_root=None):
        events.append(("ship", Path(run_dir).name, bool(SEEDS._open), len(SEEDS.test_reads)))
        return True, "nothing shipped there", f"plain/{ENV}"

    monkeypatch.setattr(cells, "score_on", score_on)
    monkeypatch.setattr(cells, "ship_cell", ship_cell)
    return dirs, results, events


def test_cell_ships_on_validation_before_the_test_block_opens(fake_cell):
    from agents.seeds import SEEDS

    dirs, results, events = fake_cell
    before = len(SEEDS.test_reads)
    doc = cells.cell(dirs, results=results, n_test=100, ship=True, n_resamples=1000)
    assert events[0] == ("ship", "s4", False, before)  # before any test-block read
    assert sorted(e[1] for e in events[1:]) == ["s0", "s1", "s2", "s3", "s4"]
    assert SEEDS.test_reads[before:] == [("rl_results cell", 100)]
    assert doc["shipped"]["seed"] == 4 and doc["shipped"]["exported"] is True
    assert doc == _cell_doc(n_resamples=1000) | {"shipped": doc["shipped"]}
    on_disk = cells.read_cell(results / ENV / "ppo-cell.json")
    assert on_disk == doc
    csv_rows = (results / ENV / "ppo-cell.csv").read_text().splitlines()
    assert csv_rows[0].split(",") == list(cells.CSV_COLUMNS)
    assert [r.split(",")[0] for r in csv_rows[1:]] == ["0", "1", "2", "3", "4"]
    assert csv_rows[5].endswith(",True") and csv_rows[1].endswith(",False")  # seed 4 shipped
    # the run result that is shipped says so; the old claim elsewhere is dropped
    shipped = json.loads((results / ENV / "ppo-s4-1401k.json").read_text())["shipped"]
    assert shipped == f"plain/{ENV}"


def test_cell_with_fewer_seeds_says_so_in_the_tables(fake_cell):
    dirs, results, _ = fake_cell
    cells.cell(dirs[:2], results=results, n_test=100, n_resamples=1000)  # seeds 3 and 0
    table = rt.rl_cells_block(results).splitlines()
    assert len(table) == 2 + 4 * len(cells.CELL_ENVS)  # every algorithm x cell id
    row = next(r for r in table if r.startswith(f"| ppo | {ENV} |"))
    assert "| 2 of 5 seeds |" in row and "| 1 of 2 |" in row
    assert "| 1.30 [1.00, 1.60] |" in row  # IQM of 1.6 and 1.0 (mean), CI by hand
    assert "| seed 3: 1.60 / 3.00; not exported (cell without --ship) |" in row  # validation
    assert "| 1.5 / 4 % |" in row
    assert (
        "| sac | WedgeClutch-v1 | 0 of 3 seeds (no cell file) |" in table[2 + len(cells.CELL_ENVS)]
    )
    order = [r.split("|")[1:3] for r in table[2:]]
    n_ids = len(cells.CELL_ENVS)
    assert [a.strip() for a, _ in order[::n_ids]] == ["ppo", "sac", "tqc", "recurrentppo"]
    assert [e.strip() for _, e in order[:n_ids]] == list(cells.CELL_ENVS)
    short = rt.rl_cells_block(results, short=True).splitlines()
    assert short[2].startswith(f"| ppo | {ENV} | 2 of 5 seeds |") and short[3] == ""
    assert short[4] == (
        "No runs yet (no cell file): ppo on WedgeClutchNearCritical-v1, WedgeClutchUnstable-v1, "
        "WedgeClutchRandom-v1, WedgeClutchFade-v1, WedgeClutchFadeRandom-v1; sac on every -v1 "
        "id; tqc on every -v1 id; recurrentppo on every -v1 id."
    )
    seeds = rt.rl_seeds_block(results).splitlines()
    assert [r.split("|")[3].strip() for r in seeds[2:]] == ["0", "3"]
    assert seeds[3].endswith("| yes |") and seeds[2].endswith("| - |")


@pytest.mark.parametrize(
    ("exported", "why", "says"),
    [
        (True, "nothing shipped there", "| seed 4: 1.40 / 4.00 |"),
        (
            False,
            "already shipped: the policy there has this run's weights",
            "| seed 4: 1.40 / 4.00 |",
        ),
        (False, "select mean 0.900 >= shipped mean 0.800: kept", "; not exported: the policy"),
        (None, None, "; not exported (cell without --ship) |"),
    ],
)
def test_the_row_says_whether_the_shipped_seed_is_in_agents_policies(tmp_path, exported, why, says):
    doc = _cell_doc()
    doc["shipped"] |= {"exported": exported, "ship_decision": why}
    cells.write_cell(doc, tmp_path)
    row = next(r for r in rt.rl_cells_block(tmp_path).splitlines() if r.startswith("| ppo | W"))
    assert says in row


def test_same_weights_compares_the_exported_arrays(tmp_path):
    for name, w in (("a", 1.0), ("b", 1.0), ("c", 2.0)):
        (tmp_path / name).mkdir()
        np.savez(tmp_path / name / "policy.npz", w0=np.full((2, 2), w), b0=np.zeros(2))
    assert cells.same_weights(tmp_path / "a", tmp_path / "b")
    assert not cells.same_weights(tmp_path / "a", tmp_path / "c")
    assert not cells.same_weights(tmp_path / "a", tmp_path / "missing")


def test_plot_draws_median_and_band_per_cell(fake_cell):
    dirs, results, _ = fake_cell
    doc = cells.cell(dirs, results=results, n_test=100, n_resamples=1000)
    cv = rl_results.cell_curves(results / ENV, doc)
    # seed s has curve 20 / k + s at k = 1, 2, 3: median over seeds 0-4 is 20 / k + 2
    np.testing.assert_allclose(cv["median"], [22.0, 12.0, 20 / 3 + 2])
    np.testing.assert_allclose(cv["q75"] - cv["q25"], [2.0, 2.0, 2.0])
    np.testing.assert_allclose(cv["wall_s"], [12.0, 22.0, 32.0])
    assert [p.name for p in rl_results.plot(results)] == [f"{ENV}.png"]
    assert (results / f"{ENV}.png").read_bytes()[:4] == b"\x89PNG"


#: (change to the synthetic runs, error match)
REFUSED = [
    ({"status": "running"}, "not 'complete'"),
    ({"train_seeds": [1, 32]}, "seed blocks overlap"),  # run 1 on the old layout: 1 .. 32
    ({"env_id": "WedgeClutchUnstable-v1"}, "mix env ids"),
]


@pytest.mark.parametrize(("change", "match"), REFUSED)
def test_cell_refuses_runs_it_cannot_combine(tmp_path, change, match):
    results = tmp_path / "results"
    a = _fake_run(tmp_path / "runs", results, 0, (1.0, 2.0))
    b = _fake_run(tmp_path / "runs", results, 1, (1.0, 2.0))
    rec = json.loads((b / "run.json").read_text())
    rec.update(change)
    (b / "run.json").write_text(json.dumps(rec))
    with pytest.raises(ValueError, match=match):
        cells.cell([a, b], results=results, n_test=2)


def test_cell_needs_collected_runs_and_the_cli_says_so_in_one_line(tmp_path, capsys):
    run = _fake_run(tmp_path / "runs", tmp_path / "results", 0, (1.0, 2.0))
    (tmp_path / "results" / ENV / "ppo-s0-1401k.json").unlink()
    with pytest.raises(FileNotFoundError, match="collect first"):
        cells.cell([run], results=tmp_path / "results", n_test=2)
    assert rl_results.main(["cell", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing" in err[0]
    assert rl_results.main(["cell", str(run), "--episodes", "0"]) == 2


def _write_cell(tmp_path, change):
    doc = _cell_doc()
    path = cells.write_cell(doc, tmp_path)
    text = json.loads(path.read_text())
    change(text)
    path.write_text(json.dumps(text))
    return path


#: (change to a written cell file, error match)
BAD_CELLS = [
    (lambda d: d.update(env_id="this:WedgeClutch-v1"), "env_id"),
    (lambda d: d.update(algo="a2c"), "known algorithm"),
    (lambda d: d.update(kind="x"), "not a cell file"),
    (lambda d: d["runs"][0].update(run="../../etc/x"), "not a result file name"),
    (lambda d: d.update(iqm_rmse_pct_mean="1.0"), "iqm_rmse_pct_mean"),
    (lambda d: d.update(iqm_ci95=[1.0, None]), "iqm_ci95"),
    (lambda d: d["runs"][2]["test"].update(rmse_pct_max=float("inf")), "runs\\[2\\].test"),
    (lambda d: d["runs"].pop(), "n_seeds runs"),
    (lambda d: d["shipped"].update(seed=17), "shipped"),
    (lambda d: d.update(env_id="WedgeClutchUnstable-v1"), "do not match its path"),
    (lambda d: d["shipped"].update(exported="yes"), "shipped.exported"),
]


@pytest.mark.parametrize(("change", "match"), BAD_CELLS)
def test_read_cell_refuses_what_is_not_a_cell_of_numbers(tmp_path, change, match):
    with pytest.raises(ValueError, match=match):
        cells.read_cell(_write_cell(tmp_path, change))


def test_committed_cells_read_and_their_numbers_recompute():
    """Every committed cell file is a valid cell whose IQM and share follow from its per-seed
    numbers (and its CI from them and its bootstrap settings)."""
    docs = cells.cells(rl_results.RL_RESULTS)
    for doc in docs:
        means = [r["test"]["rmse_pct_mean"] for r in doc["runs"]]
        assert doc["iqm_rmse_pct_mean"] == pytest.approx(cells.iqm(means), abs=1e-3)
        b = doc["bootstrap"]
        ci = cells.iqm_ci(means, b["n_resamples"], b["seed"])
        assert doc["iqm_ci95"] == (None if ci is None else pytest.approx(list(ci), abs=1e-3))
        met = [rl_results.meets(r["test"], doc["env_id"]) for r in doc["runs"]]
        assert doc["n_meeting_target"] == sum(met)
        ship = min(doc["runs"], key=lambda r: (cells._validation_score(r["select"]), r["seed"]))
        assert doc["shipped"]["seed"] == ship["seed"]
        assert doc["test_block"].startswith("test block 6000000-")


# --------------------------------------------------------------------------- slow: real sweep
@pytest.mark.slow
@pytest.mark.parametrize("executor", ["process", "ray"])
def test_short_multi_seed_sweep_writes_the_iqm_table(tmp_path, executor):
    """``wedge-env sweep`` trains 2 seeds on the executor (one run folder each), they are
    collected on validation, the cell on the test block, and the table says 2 of 5."""
    pytest.importorskip("stable_baselines3")
    if executor == "ray":
        pytest.importorskip("ray")
    from experiments.rl import sweep

    out = tmp_path / "sweep"
    argv = ["--env", ENV, "--algo", "ppo", "--seeds", "0,1", "--timesteps", "2048"]
    argv += ["--eval-episodes", "2", "--executor", executor, "--workers", "2"]
    argv += ["--no-progress", "--out", str(out)]
    argv += ["--grid", "n_envs=4", "--grid", "n_steps=128", "--grid", "batch_size=128"]
    assert sweep.main(argv) == 0
    runs = sorted((out / "trials").iterdir())
    assert [json.loads((r / "run.json").read_text())["seed"] for r in runs] == [0, 1]
    results = tmp_path / "results"
    for r in runs:
        rl_results.collect(r, results=results, n_select=3)
    policies = tmp_path / "policies"
    doc = cells.cell(
        runs, results=results, n_test=3, n_resamples=500, ship=True, policy_root=policies
    )
    assert doc["seeds"] == [0, 1] and len(doc["iqm_ci95"]) == 2
    assert doc["shipped"]["exported"] is True  # nothing was shipped there
    meta = json.loads((policies / "plain" / ENV / "policy.json").read_text())
    assert meta["seed"] == doc["shipped"]["seed"] and meta["evaluation"]["seeds"][0] == 5_000_000
    again = cells.cell(
        runs, results=results, n_test=3, n_resamples=500, ship=True, policy_root=policies
    )
    assert again["shipped"]["exported"] is False
    assert again["shipped"]["ship_decision"].startswith("already shipped")
    assert doc["test_block"] == "test block 6000000-6000002"
    row = next(r for r in rt.rl_cells_block(results).splitlines() if r.startswith("| ppo | W"))
    assert "| 2 of 5 seeds |" in row and f"[{doc['iqm_ci95'][0]:.2f}, " in row
    assert [p.name for p in rl_results.plot(results)] == [f"{ENV}.png"]
