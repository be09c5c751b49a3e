"""The ``wedge-env`` console script: every subcommand runs, bad arguments exit 2 with a message."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from experiments.cli import build_parser, main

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
            "pi-1ms",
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
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # as any new file (was 0600)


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
    for cmd, module in (
        ("train", "agents.train"),
        ("reproduce", "experiments.paper.reproduce_paper"),
    ):
        res = run_cli(cmd, "--help")
        if importlib.util.find_spec(module) is None:
            assert res.returncode == 1 and "not available" in res.stderr
        else:
            assert res.returncode == 0 and "usage" in res.stdout.lower(), res.stderr


HAS_RL = all(importlib.util.find_spec(m) for m in ("yaml", "torch", "stable_baselines3"))
needs_rl = pytest.mark.skipif(not HAS_RL, reason="rl extra missing")
TRAIN = ["train", "--env", "WedgeClutch-v0", "--out", "{tmp}/run"]

#: (argv, text the one stderr line must contain); ``{tmp}`` is a fresh temporary directory
BAD_ARGUMENTS = [
    (["frobnicate"], "invalid choice"),
    (["simulate", "--alpha"], "expected one argument"),
    (["simulate", "--alpha", "100"], "alpha_deg"),
    (["simulate", "--alpha", "abc"], "--alpha"),
    (["simulate", "--param", "k_wp=-1"], "k_wp"),
    (["simulate", "--param", "nonsense=1"], "nonsense"),
    (["simulate", "--param", "k_wp=abc"], "k_wp"),
    (["simulate", "--param", "k_wp"], "NAME=VALUE"),
    (["simulate", "--param", "n=1e300"], "WedgeClutchParams.n must lie in"),
    (["simulate", "--t-end", "-1"], "t_end"),
    (["simulate", "--dt", "0"], "dt"),
    (["simulate", "--current", "nan"], "current"),
    (["simulate", "--current", "0:1,x"], "--current"),
    (["simulate", "--start", "middle"], "--start"),
    (["simulate", "--plot", "{tmp}/missing/sim.png"], "--plot"),
    (["simulate", "--plot", "{tmp}"], "--plot"),
    (["simulate", "--plot", "{tmp}/sim"], "--plot"),
    # issue 19 items 10-11: currents bounded as the envs do, work bounded before allocating
    (["simulate", "--current", "1e250"], "beyond max_current = 1000 A"),
    (["simulate", "--current=-1e250"], "beyond max_current = 1000 A"),
    (["simulate", "--current", "0:1,0.5:2000"], "at t_start=0.5 is 2000 A"),
    (["simulate", "--current", "6", "--max-current", "5"], "beyond max_current = 5 A"),
    (["simulate", "--max-current", "0"], "max_current"),
    (["simulate", "--max-current", "2000"], "max_current must lie in (0, 1000]"),
    (["simulate", "--max-current", "inf"], "max_current"),
    (["simulate", "--t-end", "50000"], "at most 1000000"),
    (["simulate", "--t-end", "10", "--dt", "1e-6"], "t_end/dt"),
    (["evaluate", "--controller", "pi", "--seeds", "1000000000"], "--seeds = 1000000000 episodes"),
    (
        ["evaluate", "--controller", "pi", "--env-kwarg", "control_dt=1e-5"]
        + ["--env-kwarg", "episode_seconds=3600"],
        "episode_seconds / control_dt",
    ),
    (["benchmark", "--seeds", "1000000000"], "--seeds = 1000000000 episodes, more than 50000"),
    (["benchmark", "--seeds", "5000"], "more than 50000"),
    (["stability", "--mu-c", "-0.1"], "mu_c"),
    (["stability", "--sign", "2"], "--sign"),
    (["stability", "--param", "n=1e300"], "WedgeClutchParams.n must lie in"),
    (["stability", "--param", "R_cp=1e300"], "R_cp"),
    (["evaluate"], "--controller"),
    (["evaluate", "--controller", "nope"], "nope"),
    (["evaluate", "--controller", "pi", "--env", "CartPole-v9"], "CartPole-v9"),
    (["evaluate", "--controller", "pi", "--env", "CartPole-v1"], "CartPole-v1"),
    (["evaluate", "--controller", "pi", "--model", "alpha_deg=95"], "alpha_deg"),
    (["evaluate", "--controller", "pi", "--model", "mu_c=abc"], "mu_c"),
    (["evaluate", "--controller", "pi", "--seeds", "0"], "--seeds"),
    (["evaluate", "--controller", "pi", "--seed0", "-5"], "--seed0"),
    (["evaluate", "--controller", "pi", "--env-kwarg", "foo=1"], "foo"),
    (["evaluate", "--controller", "pi", "--csv", "{tmp}/missing/x.csv"], "--csv"),
    (["evaluate", "--controller", "pi", "--csv", "{tmp}"], "--csv"),
    (["evaluate", "--controller", "ppo", "--policy", "{tmp}/nowhere"], "--policy"),
    (["benchmark", "--seeds", "0"], "seeds"),
    (["benchmark", "--controllers", "nope"], "nope"),
    (["benchmark", "--seed0", "-5"], "seed0"),
    (["benchmark", "--out", "{tmp}/file.txt"], "--out {tmp}/file.txt"),
    (["benchmark", "--out", "{tmp}/file.txt/sub"], "--out {tmp}/file.txt/sub"),
    (["benchmark", "--out", "/proc/wedge-env-probe/out"], "--out /proc/wedge-env-probe"),
    (["benchmark", "--controllers", ""], "--controllers"),
    (["benchmark", "--scenarios", ""], "--scenarios"),
    (["benchmark", "--resume", "--out", "{tmp}/missing"], "--resume"),
    (["reproduce", "--out", "{tmp}/file.txt"], "--out {tmp}/file.txt"),
    (["reproduce", "--out", "{tmp}/file.txt/x"], "--out {tmp}/file.txt/x"),
    (["reproduce", "--out", "/proc/wedge-env-probe"], "--out /proc/wedge-env-probe"),
    (["train"], "--env"),
    (["train", "--env", "WedgeClutch-v0", "--out", "{tmp}/r", "--algo", "nope"], "--algo"),
    (["train", "--env", "WedgeClutch-v0", "--out", "{tmp}/r", "--seed", "x"], "--seed"),
    # issue 23: --policy for every RL controller, any id, a policy that does not fit is refused
    (["evaluate", "--controller", "pi", "--policy", "WedgeClutch-v1"], "pi takes no policy"),
    (
        ["evaluate", "--controller", "ppo-residual-1ms", "--policy", "NoSuch-v0"],
        "residual/NoSuch-v0",
    ),
    (["evaluate", "--controller", "sac", "--policy", "sac/NoSuch-v1"], "sac/NoSuch-v1"),
    (["evaluate", "--controller", "ppo-1ms", "--policy", "{tmp}/v1sensors"], "v1sensors"),
    (
        [
            "evaluate",
            "--controller",
            "ppo",
            "--env",
            "WedgeClutch-v1",
            "--env-kwarg",
            "observation=sensors",
        ],
        "--env-kwarg observation",
    ),
    (
        [
            "evaluate",
            "--controller",
            "pi",
            "--env",
            "WedgeClutch-v1",
            "--env-kwarg",
            "decision_steps=5",
        ],
        "--env-kwarg decision_steps",
    ),
    (
        ["evaluate", "--controller", "recurrentppo", "--env", "WedgeClutchRandom-v1"],
        "no usable recurrentppo policy",
    ),
    (["sweep", "--env", "CartPole-v1", "--out", "{tmp}/s"], "WedgeClutchRandom-v1"),
]
#: train arguments that are checked once the rl extra is importable
BAD_TRAIN_ARGUMENTS = [
    (["--env", "NoSuchEnv-v0"], "NoSuchEnv-v0"),
    (["--env", "CartPole-v1"], "CartPole-v1"),
    (["--seed", "-1"], "--seed"),
    (["--timesteps", "-5"], "--timesteps"),
    (["--timesteps", "0"], "--timesteps"),
    (["--eval-freq", "0"], "--eval-freq"),
    (["--eval-episodes", "0"], "--eval-episodes"),
    (["--track-episodes", "-1"], "--track-episodes"),
    (["--hyperparams", "no_such_key=1"], "no_such_key"),
    (["--hyperparams", "gamma"], "key=value"),
    (["--hyperparams", "n_envs=0"], "n_envs"),
    (["--hyperparams", "n_envs=1.5"], "n_envs"),
    (["--hyperparams", "n_envs=abc"], "n_envs"),
    (["--hyperparams", "gamma=abc"], "gamma"),
    (["--hyperparams", "n_steps=1.5"], "n_steps"),
    (["--hyperparams", "learning_rate=lin_x"], "learning_rate"),
    (["--hyperparams-file", "{tmp}/missing.yml"], "--hyperparams-file"),
    (["--variant", "no-such-variant"], "no-such-variant"),
    (["--init-from", "{tmp}/no_run"], "--init-from"),
    (["--init-from", "{tmp}/no_run:worst"], "--init-from"),
    (["--out", "{tmp}/file.txt/run"], "--out"),
    (["--export", "{tmp}/file.txt/policy"], "--export"),
    (["--out", "{tmp}/full"], "--overwrite"),
    (["--out", "{tmp}/full", "--overwrite"], "not a training run"),
    (["--out", "/proc/wedge-env-probe"], "--out /proc/wedge-env-probe"),
    (["--hyperparams", "gamma=2"], "gamma"),
    (["--hyperparams", "gamma=0"], "gamma"),
    (["--hyperparams", "gae_lambda=1.5"], "gae_lambda"),
    (["--hyperparams", "learning_rate=-0.001"], "learning_rate"),
    (["--hyperparams", "learning_rate=lin_0"], "learning_rate"),
    (["--hyperparams", "clip_range=0"], "clip_range"),
    (["--hyperparams", "ent_coef=-0.1"], "ent_coef"),
    (["--hyperparams", "n_epochs=0"], "n_epochs"),
    (["--hyperparams", "batch_size=0"], "batch_size"),
]
SWEEP = ["sweep", "--out", "{tmp}/s", "--timesteps", "64", "--no-progress"]
#: sweep arguments (the rl extra checks the grid): refused before any trial starts
BAD_SWEEP_ARGUMENTS = [
    (["--out", "{tmp}/file.txt"], "--out {tmp}/file.txt"),
    (["--out", "{tmp}/file.txt/sub"], "--out {tmp}/file.txt/sub"),
    (["--out", "/proc/wedge-env-probe"], "--out /proc/wedge-env-probe"),
    (["--grid", "nokey=1,2"], "--grid nokey=1"),
    (["--grid", "gamma=abc,1"], "--grid gamma=abc"),
    (["--grid", "gamma=0.99,2"], "--grid gamma=2"),
    (["--seeds", "1,1"], "--seeds"),
    (["--resume"], "--resume"),
]
HAS_RAY = importlib.util.find_spec("ray") is not None
#: an unreachable Ray cluster: a clear message within seconds, not a hang
BAD_RAY_ARGUMENTS = [
    (["benchmark", "--tiny", "--ray-address", "127.0.0.1:1"], "--ray-address 127.0.0.1:1"),
    (["benchmark", "--tiny", "--ray-address", "nowhere"], "--ray-address 'nowhere'"),
    ([*SWEEP, "--ray-address", "127.0.0.1:1"], "--ray-address 127.0.0.1:1"),
]


def _one_line_error(argv, tmp_path, capsys):
    """Run ``main(argv)`` in-process; return (rc, stderr lines)."""
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("mine")
    _v1_sensors_policy(tmp_path / "v1sensors")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.err.strip().splitlines(), captured.out


@pytest.mark.parametrize(("args", "message"), BAD_ARGUMENTS)
def test_bad_arguments_exit_2_with_one_line(args, message, tmp_path, capsys):
    code, err, out = _one_line_error(args, tmp_path, capsys)
    assert code == 2, (err, out)
    assert len(err) == 1, err
    assert message.replace("{tmp}", str(tmp_path)) in err[0] and "Traceback" not in err[0]
    assert "| seed |" not in out  # failed before any episode ran
    assert not (tmp_path / "missing").exists()


@needs_rl
@pytest.mark.parametrize(("args", "message"), BAD_TRAIN_ARGUMENTS)
def test_bad_train_arguments_exit_2_with_one_line(args, message, tmp_path, capsys):
    argv = [*TRAIN, "--timesteps", "64", *args]
    code, err, out = _one_line_error(argv, tmp_path, capsys)
    assert code == 2, (err, out)
    assert len(err) == 1 and err[0].startswith("wedge-env train: error:"), err
    assert message.replace("{tmp}", str(tmp_path)) in err[0]
    assert not (tmp_path / "run").exists()  # nothing written
    assert (tmp_path / "full" / "notes.txt").read_text() == "mine"


@needs_rl
@pytest.mark.parametrize(("args", "message"), BAD_SWEEP_ARGUMENTS)
def test_bad_sweep_arguments_exit_2_before_any_trial(args, message, tmp_path, capsys):
    code, err, out = _one_line_error([*SWEEP, *args], tmp_path, capsys)
    assert code == 2, (err, out)
    assert len(err) == 1 and err[0].startswith("wedge-env sweep: error:"), err
    assert message.replace("{tmp}", str(tmp_path)) in err[0]
    assert not (tmp_path / "s").exists()  # no trial started, nothing written


@pytest.mark.skipif(not (HAS_RAY and HAS_RL), reason="ray or the rl extra missing")
@pytest.mark.parametrize(("args", "message"), BAD_RAY_ARGUMENTS)
def test_an_unreachable_ray_cluster_exits_2_naming_the_address(args, message, tmp_path, capsys):
    code, err, out = _one_line_error([*args, "--out", "{tmp}/r"], tmp_path, capsys)
    assert code == 2, (err, out)
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "r").exists()


@needs_rl
def test_bad_arguments_in_a_subprocess_print_one_line(tmp_path):
    for args, name in (
        (
            ["train", "--env", "WedgeClutch-v0", "--out", str(tmp_path / "r"), "--timesteps", "-5"],
            "--timesteps",
        ),
        (["simulate", "--plot", str(tmp_path / "no" / "x.png")], "--plot"),
        (["stability", "--param", "n=1e300"], "WedgeClutchParams.n must lie in"),
    ):
        res = run_cli(*args)
        assert res.returncode == 2, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and name in lines[0], lines
    assert not (tmp_path / "r").exists() and not (tmp_path / "no").exists()


def test_train_without_the_rl_extra_names_the_install_command(tmp_path):
    """With yaml, torch and SB3 unimportable, ``wedge-env train`` names the extra to install."""
    probe = (
        "import sys\n"
        "for name in ('yaml', 'torch', 'stable_baselines3'):\n"
        "    sys.modules[name] = None  # import fails, importlib.util.find_spec gives None\n"
        "from experiments.cli import main\n"
        f"sys.exit(main(['train', '--env', 'WedgeClutch-v0', '--out', {str(tmp_path / 'r')!r}]))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pip install "wedge-env[rl]"' in lines[0], lines
    assert "yaml" in lines[0]


def test_simulate_plot_writes_the_file_it_reports(tmp_path, capsys):
    png = tmp_path / "f.svg"
    assert main(["simulate", "--t-end", "0.1", "--plot", str(png)]) == 0
    assert f"plot written to {png}" in capsys.readouterr().out
    assert png.read_text().lstrip().startswith("<?xml")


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
    importlib.util.find_spec("experiments.paper.reproduce_paper") is None,
    reason="no reproduce_paper",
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
    assert (tmp_path / "final" / "policy.pt").exists()
    assert json.loads((tmp_path / "run.json").read_text())["status"] == "complete"


# --------------------------------------------------------------------------- issue 23
def _v1_sensors_policy(folder: Path) -> Path:
    """A policy that fits no 1 ms env: the 9-entry sensor observation at 10 ms decisions (the
    1 ms ppo-1ms policy, relabelled as trained on WedgeClutch-v1 with observation="sensors")."""
    from agents.policy import POLICY_ROOT

    shutil.copytree(POLICY_ROOT / "ppo-1ms" / "WedgeClutch-v0", folder)
    meta = json.loads((folder / "policy.json").read_text())
    meta.update(env_id="WedgeClutch-v1", env_kwargs={"observation": "sensors"})
    (folder / "policy.json").write_text(json.dumps(meta))
    return folder


def _expected_rmse(policy: str, env_id: str, seed: int) -> float:
    """The policy's RMSE on ``env_id`` run by hand: a -v1 design policy on a -v1 id as it is,
    on a 1 ms id through the DecisionAdapter; a 1 ms policy as it is."""
    import gymnasium as gym

    from agents import load_policy
    from wedge_env.decision import DecisionAdapter
    from wedge_env.rollout import run_episode

    ctrl = load_policy(policy)
    v1_policy = ctrl.spec.obs_dim == 13
    if v1_policy and env_id.endswith("-v0"):
        ctrl = DecisionAdapter.for_env(ctrl, ctrl.env_id)
    env = gym.make(env_id)
    try:
        return run_episode(env, ctrl, seed).metrics.rmse_pct
    finally:
        env.close()


#: (controller, --env, --policy or None, the policy that must run)
POLICY_CASES = [
    ("ppo", "WedgeClutch-v0", "plain/WedgeClutchRandom-v1", "plain/WedgeClutchRandom-v1"),
    ("ppo", "WedgeClutch-v0", "WedgeClutchUnstable-v1", "plain/WedgeClutchUnstable-v1"),
    ("ppo", "WedgeClutch-v1", "sac/WedgeClutch-v1", "sac/WedgeClutch-v1"),
    ("ppo", "WedgeClutchUnstable-v1", None, "plain/WedgeClutchUnstable-v1"),
    ("sac", "WedgeClutch-v1", "WedgeClutch-v1", "sac/WedgeClutch-v1"),
    ("recurrentppo", "WedgeClutch-v1", None, "recurrentppo/WedgeClutch-v1"),
    (
        "ppo-1ms",
        "WedgeClutch-v0",
        "ppo-1ms/WedgeClutchUnstable-v0",
        "ppo-1ms/WedgeClutchUnstable-v0",
    ),
    (
        "ppo-residual-1ms",
        "WedgeClutch-v0",
        "WedgeClutchUnstable-v0",
        "residual/WedgeClutchUnstable-v0",
    ),
    (
        "ppo-residual-1ms",
        "WedgeClutch-v0",
        "residual/WedgeClutchUnstable-v0",
        "residual/WedgeClutchUnstable-v0",
    ),
    (
        "ppo-residual-1ms",
        "WedgeClutch-v0",
        "{root}/residual/WedgeClutchUnstable-v0",
        "residual/WedgeClutchUnstable-v0",
    ),
]


@pytest.mark.parametrize(("controller", "env_id", "policy", "used"), POLICY_CASES)
def test_evaluate_runs_the_policy_it_is_given_and_names_it(
    controller, env_id, policy, used, tmp_path, capsys
):
    from agents.policy import POLICY_ROOT

    path = tmp_path / "ev.csv"
    argv = ["evaluate", "--controller", controller, "--env", env_id, "--seeds", "1"]
    if policy is not None:
        argv += ["--policy", policy.replace("{root}", str(POLICY_ROOT))]
    assert main([*argv, "--csv", str(path)]) == 0
    header = capsys.readouterr().out.splitlines()[0]
    assert header.startswith(f"{controller} (policy {used}) on {env_id}"), header
    (row,) = list(csv.DictReader(path.open()))
    assert float(row["rmse_pct"]) == pytest.approx(_expected_rmse(used, env_id, 4_000_000))


#: every registered id with a model-based and an RL controller, and every controller on a -v1 id
ANY_ON_ANY = [
    (c, e) for e in ("WedgeClutchNearCritical-v1", "WedgeClutchRandom-v1") for c in ("pi", "ppo")
] + [
    (c, "WedgeClutch-v1")
    for c in (
        "feedforward",
        "pi",
        "pi-1ms",
        "gs-pi",
        "mpc-1ms",
        "ppo",
        "sac",
        "recurrentppo",
        "ppo-1ms",
        "ppo-residual-1ms",
        "prior",
        "prior-1ms",
        "mpc-oracle",
        "pi-oracle",
    )
]


@pytest.mark.parametrize(("controller", "env_id"), ANY_ON_ANY)
def test_evaluate_runs_any_controller_on_a_v1_id(controller, env_id, tmp_path, capsys):
    if controller.startswith("mpc"):
        pytest.importorskip("casadi")
    path = tmp_path / "ev.csv"
    argv = ["evaluate", "--controller", controller, "--env", env_id, "--seeds", "1"]
    assert main([*argv, "--csv", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"on {env_id} (its 1 ms sensors plant: {env_id.replace('-v1', '-v0')}" in out
    (row,) = list(csv.DictReader(path.open()))
    assert math.isfinite(float(row["rmse_pct"]))
    used = out.split("(policy ", 1)[1].split(")")[0] if "(policy " in out else None
    if used is not None and "-v1" in used:  # a -v1 policy: exactly its episode on the id itself
        import gymnasium as gym

        from agents import load_policy
        from wedge_env.rollout import run_episode

        with gym.make(env_id) as env:
            want = run_episode(env, load_policy(used), 4_000_000).metrics.rmse_pct
        assert float(row["rmse_pct"]) == pytest.approx(want)


def test_evaluate_refuses_a_policy_that_does_not_fit_naming_both(tmp_path, capsys):
    folder = tmp_path / "v1sensors"  # made by _one_line_error
    code, err, out = _one_line_error(
        ["evaluate", "--controller", "ppo-1ms", "--policy", "{tmp}/v1sensors"], tmp_path, capsys
    )
    assert code == 2 and len(err) == 1, err
    assert str(folder) in err[0] and "WedgeClutch-v1" in err[0] and "WedgeClutch-v0" in err[0]
    assert "10 plant step(s)" in err[0] and "| seed |" not in out


def test_run_episode_refuses_a_v1_policy_on_a_v0_env_naming_both():
    import gymnasium as gym

    from agents import load_policy
    from wedge_env.rollout import run_episode

    env = gym.make("WedgeClutch-v0")
    with pytest.raises(ValueError, match=r"plain/WedgeClutch-v1 needs observation \(13,\)") as e:
        run_episode(env, load_policy("plain/WedgeClutch-v1"), seed=0)
    assert "env WedgeClutch-v0 gives observation (9,)" in str(e.value)
    assert env.unwrapped.episode is None  # refused before the reset, let alone a step
    env.close()


def test_evaluate_help_lists_every_controller_of_the_registry():
    from experiments.controllers import CONTROLLERS

    sub = next(a for a in build_parser()._subparsers._group_actions if a.dest == "command")
    action = next(a for a in sub.choices["evaluate"]._actions if "--controller" in a.option_strings)
    assert all(name in action.help.split(": ", 1)[1] for name in CONTROLLERS), action.help
    assert len(CONTROLLERS) >= 13


def _without(modules: tuple[str, ...], argv: list[str]) -> subprocess.CompletedProcess:
    """``main(argv)`` in a subprocess where ``modules`` cannot be imported."""
    probe = (
        "import sys\n"
        f"for name in {modules!r}:\n"
        "    sys.modules[name] = None\n"
        "from experiments.cli import main\n"
        f"sys.exit(main({argv!r}))\n"
    )
    return subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


def test_evaluate_mpc_without_casadi_names_the_install_command():
    res = _without(("casadi",), ["evaluate", "--controller", "mpc", "--seeds", "1"])
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pip install "wedge-env[mpc]"' in lines[0], lines


def test_sweep_without_the_rl_extra_fails_like_train(tmp_path):
    out = tmp_path / "sweep"
    argv = ["sweep", "--env", "WedgeClutch-v1", "--out", str(out), "--executor", "serial"]
    res = _without(("yaml", "torch", "stable_baselines3"), argv)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pip install "wedge-env[rl]"' in lines[0], lines
    assert lines[0].startswith("wedge-env sweep: error:") and not out.exists()


@pytest.mark.parametrize("env_id", sorted(__import__("wedge_env").SCENARIOS_V1))
def test_sweep_accepts_every_registered_id(env_id, tmp_path):
    from experiments.rl import sweep

    args = sweep.build_parser().parse_args(["--env", env_id, "--out", str(tmp_path / "s")])
    sweep._check(args)  # raised "choose from [...-v0]" for the -v1 ids
    assert {t.env_id for t in sweep.make_trials(args)} == {env_id}
