"""The ``wedge-env`` console script: every subcommand runs, bad arguments exit 2 with a message."""

from __future__ import annotations

import csv
import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import pytest

from experiments.cli import main

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "experiments.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_simulate_prints_events_and_final_force(capsys, tmp_path):
    png = tmp_path / "sim.png"
    assert (
        main(["simulate", "--alpha", "10", "--current", "3", "--t-end", "1", "--plot", str(png)])
        == 0
    )
    out = capsys.readouterr().out
    assert "release" in out and "contact" in out
    final = next(line for line in out.splitlines() if line.startswith("final:"))
    force = float(final.split("F_n =")[1].split()[0])
    assert force > 1000.0
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_simulate_static_force_matches_closed_form(capsys):
    # 2 A for 10 s at 10 deg (slow mode: 1 s time constant) settles to the static balance
    from wedge_env.params import WedgeClutchParams

    assert main(["simulate", "--current", "2", "--t-end", "10"]) == 0
    final = next(l for l in capsys.readouterr().out.splitlines() if l.startswith("final:"))
    force = float(final.split("F_n =")[1].split()[0])
    assert force == pytest.approx(WedgeClutchParams().static_force(2.0), rel=1e-3)


def test_stability_verdicts_and_critical_angle(capsys):
    assert main(["stability", "--alpha", "10"]) == 0
    out = capsys.readouterr().out
    assert "verdict: slip model STABLE" in out
    assert main(["stability", "--alpha", "6.5", "--modes"]) == 0
    out = capsys.readouterr().out
    assert "UNSTABLE" in out and "1 RHP root(s)" in out
    crit = math.degrees(math.atan(0.12))
    assert f"arctan(mu_c) = {crit:.6f} deg, from the eigenvalues {crit:.6f} deg" in out
    assert main(["stability", "--alpha", "8", "--mu-c", "0.15"]) == 0
    assert "UNSTABLE" in capsys.readouterr().out  # tan(8 deg) = 0.1405 < 0.15


def test_evaluate_prints_a_metrics_table(capsys, tmp_path):
    path = tmp_path / "ev.csv"
    code = main(
        [
            "evaluate",
            "--controller",
            "pi",
            "--env",
            "WedgeClutch-v0",
            "--seeds",
            "2",
            "--csv",
            str(path),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "| seed |" in out and "mean RMSE" in out and "success 100%" in out
    rows = list(csv.DictReader(path.open()))
    assert [int(r["seed"]) for r in rows] == [4_000_000, 4_000_001]


def test_benchmark_subcommand_delegates(tmp_path, capsys):
    code = main(
        [
            "benchmark",
            "--tiny",
            "--controllers",
            "pi",
            "--scenarios",
            "alpha=10",
            "--map-seeds",
            "0",
            "--no-plots",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    assert "| pi |" in capsys.readouterr().out
    assert (tmp_path / "benchmark.csv").exists()


@pytest.mark.parametrize("cmd", ["simulate", "stability", "evaluate", "benchmark"])
def test_help_of_each_subcommand(cmd):
    res = run_cli(cmd, "--help")
    assert res.returncode == 0
    assert f"wedge-env {cmd}" in res.stdout


def test_help_of_delegated_train_and_reproduce():
    for cmd, module in (("train", "agents.train"), ("reproduce", "experiments.reproduce_paper")):
        res = run_cli(cmd, "--help")
        if importlib.util.find_spec(module) is None:
            assert res.returncode == 1 and "not available" in res.stderr
        else:
            assert res.returncode == 0 and "usage" in res.stdout.lower(), res.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "--alpha", "100"], "alpha_deg"),
        (["simulate", "--param", "k_wp=-1"], "k_wp"),
        (["simulate", "--param", "nonsense=1"], "nonsense"),
        (["simulate", "--param", "k_wp=abc"], "k_wp"),
        (["simulate", "--t-end", "-1"], "t_end"),
        (["simulate", "--current", "nan"], "current"),
        (["stability", "--mu-c", "-0.1"], "mu_c"),
        (["evaluate", "--controller", "nope"], "nope"),
        (["evaluate", "--controller", "pi", "--env", "CartPole-v9"], "CartPole-v9"),
        (["evaluate", "--controller", "pi", "--model", "alpha_deg=95"], "alpha_deg"),
        (["benchmark", "--seeds", "0"], "--seeds"),
        (["benchmark", "--controllers", "nope"], "nope"),
        (["frobnicate"], "invalid choice"),
        (["simulate", "--alpha"], "expected one argument"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(args, message, capsys):
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_console_script_is_lazy_and_exits_2():
    probe = (
        "import sys; import experiments.cli as c; "
        "print(sorted(m for m in ('torch', 'casadi', 'stable_baselines3', 'matplotlib') "
        "if m in sys.modules))"
    )
    res = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True)
    assert res.stdout.strip() == "[]", res.stderr
    res = run_cli("stability", "--alpha", "0")
    assert res.returncode == 2 and "alpha_deg" in res.stderr


@pytest.mark.skipif(
    importlib.util.find_spec("experiments.reproduce_paper") is None, reason="no reproduce_paper"
)
def test_reproduce_subcommand_writes_the_comparison(tmp_path):
    assert main(["reproduce", "--quick", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "paper_comparison.md").stat().st_size > 0
    assert list(tmp_path.glob("*.png"))


@pytest.mark.skipif(
    importlib.util.find_spec("stable_baselines3") is None, reason="stable-baselines3 missing"
)
def test_train_subcommand_runs_a_tiny_training(tmp_path):
    res = run_cli(
        "train",
        "--env",
        "WedgeClutch-v0",
        "--timesteps",
        "512",
        "--out",
        str(tmp_path),
        "--hyperparams",
        "n_envs=2",
        "n_steps=256",
        "batch_size=128",
        "n_epochs=1",
        "--no-progress",
        "--eval-freq",
        "100000",
        "--eval-episodes",
        "1",
        "--track-episodes",
        "1",
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert "trained WedgeClutch-v0" in res.stdout
    assert (tmp_path / "final_model.zip").exists()
    res = run_cli("train", "--env", "NoSuchEnv-v0", "--out", str(tmp_path / "x"))
    assert res.returncode != 0
