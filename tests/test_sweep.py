"""``wedge-env sweep``: grid, trials, summary and curves, argument errors; a real tiny sweep
(slow)."""

from __future__ import annotations

import csv
import importlib.util

import pytest

from experiments.rl import sweep


def test_grid_is_every_combination_and_bad_axes_name_the_flag():
    grid = sweep.parse_grid(["learning_rate=1e-4,3e-4", "n_epochs=5"])
    assert grid == [
        (("learning_rate", "1e-4"), ("n_epochs", "5")),
        (("learning_rate", "3e-4"), ("n_epochs", "5")),
    ]
    assert sweep.parse_grid([]) == [()]
    with pytest.raises(ValueError, match="--grid"):
        sweep.parse_grid(["learning_rate"])


def test_trials_cover_grid_times_seeds_in_their_own_folders(tmp_path):
    args = sweep.build_parser().parse_args(
        ["--grid", "gamma=0.98,0.99", "--seeds", "0,1,2", "--out", str(tmp_path)]
    )
    sweep._check(args)
    trials = sweep.make_trials(args)
    assert len(trials) == 6 and len({t.out for t in trials}) == 6
    assert {t.group for t in trials} == {"gamma=0.98", "gamma=0.99"}
    assert all(t.out.startswith(str(tmp_path)) for t in trials)


@pytest.mark.parametrize(
    ("extra", "want", "absent"),
    [
        (["--algo", "sac"], ["--algo", "sac", "--seed", "1"], ["--timesteps", "--eval-freq"]),
        (
            ["--algo", "tqc", "--timesteps", "4000"],
            ["--algo", "tqc", "--timesteps", "4000", "--eval-freq", "1000"],
            [],
        ),
        ([], ["--algo", "ppo"], ["--timesteps"]),
    ],
)
def test_a_trial_is_the_train_command_of_its_algorithm(tmp_path, monkeypatch, extra, want, absent):
    """Every algorithm; without --timesteps a trial is the yml recipe's own run (its budget and
    evaluation settings), one run folder per seed."""
    import agents.train

    args = sweep.build_parser().parse_args([*extra, "--seeds", "0,1", "--out", str(tmp_path)])
    sweep._check(args)
    trials = sweep.make_trials(args)
    assert [t.seed for t in trials] == [0, 1] and len({t.out for t in trials}) == 2
    seen = []

    def fake_run(argv):
        seen.append(list(argv))
        raise RuntimeError("stop")

    monkeypatch.setattr(agents.train, "run", fake_run)
    with pytest.raises(RuntimeError, match="stop"):
        sweep.run_trial(trials[1])
    argv = seen[0]
    pairs = list(zip(argv, argv[1:], strict=False))
    assert all((a, b) in pairs for a, b in zip(want[::2], want[1::2], strict=True)), argv
    assert not set(absent) & set(argv)
    assert ("--out", trials[1].out) in pairs


def _doc(group, seed, rmse, worst, terms=0):
    return {
        "group": group,
        "seed": seed,
        "timesteps": 1000,
        "heldout_rmse_pct_mean": rmse,
        "heldout_rmse_pct_max": worst,
        "heldout_terminations": terms,
        "curve": [
            {"timesteps": 500, "rmse_pct_mean": 2 * rmse},
            {"timesteps": 1000, "rmse_pct_mean": rmse},
        ],
    }


def test_summary_is_mean_and_spread_over_seeds_and_curves_per_group(tmp_path):
    docs = [_doc("a=1", 0, 2.0, 3.0), _doc("a=1", 1, 4.0, 9.0, 1), _doc("a=2", 0, 1.0, 1.5)]
    text = sweep.summary(docs)
    assert "| a=1 | 2 | 3.00 ± 1.00 | 4.00 | 9.00 | 1 | 1000 |" in text
    assert "| a=2 | 1 | 1.00 ± 0.00 | 1.00 | 1.50 | 0 | 1000 |" in text
    files = sweep.curves(docs, tmp_path)
    assert [f.name for f in files] == ["curve_a=1.png", "curve_a=2.png"]
    assert all(f.read_bytes()[:4] == b"\x89PNG" for f in files)


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (["--seeds", "-1"], "--seeds"),
        (["--seeds", "a"], "--seeds"),
        (["--timesteps", "0"], "--timesteps"),
        (["--grid", "lr"], "--grid"),
        (["--env", "CartPole-v1"], "--env"),
        (["--workers", "0"], "--workers"),
        (["--algo", "a2c"], "--algo"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(capsys, tmp_path, args, name):
    assert sweep.main([*args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0]


def test_non_empty_out_is_refused(capsys, tmp_path):
    (tmp_path / "x").write_text("")
    assert sweep.main(["--out", str(tmp_path)]) == 2
    assert "--overwrite" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None, reason="needs rl")
def test_tiny_sweep_trains_scores_and_resumes(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["--seeds", "0", "--grid", "n_epochs=1,2", "--timesteps", "2048", "--eval-episodes", "2"]
    argv += ["--executor", "serial", "--no-progress", "--out", str(out)]
    assert sweep.main(argv) == 0
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["group"] for r in rows] == ["n_epochs=1", "n_epochs=2"]
    assert all(float(r["heldout_rmse_pct_mean"]) > 0 for r in rows)
    assert len(list(out.glob("curve_*.png"))) == 2
    assert sweep.main([*argv, "--resume"]) == 0
    assert "0 run now" in capsys.readouterr().out
