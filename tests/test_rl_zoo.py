"""The shipped hyperparameter files work in rl-zoo3 as they are, and in agents.train."""

from __future__ import annotations

import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

yaml = pytest.importorskip("yaml")

import wedge_env  # noqa: E402, F401
from agents.hyperparams import (  # noqa: E402
    DEFAULT_FILE,
    HYPERPARAMS_DIR,
    PROJECT_KEYS,
    load_hyperparams,
    project_settings,
)

ROOT = Path(__file__).resolve().parents[1]
#: keys rl-zoo3's ExperimentManager consumes itself (the rest go to the algorithm)
ZOO_KEYS = {"n_envs", "n_timesteps", "normalize", "frame_stack", "env_kwargs", "policy"}
ALGO_FILES = sorted(p for p in HYPERPARAMS_DIR.glob("*.yml") if p.name != "project.yml")


def _table(path: Path) -> dict:
    with open(path) as fh:
        return yaml.safe_load(fh)


def test_algo_files_are_rl_zoo_entries_of_registered_ids():
    """Each entry: a registered id, numbers as numbers, mappings as mappings, no project keys."""
    assert DEFAULT_FILE in ALGO_FILES
    registered = set(gym.registry)
    for path in ALGO_FILES:
        for env_id, entry in _table(path).items():
            assert env_id in registered, f"{path.name}: {env_id!r} is not a registered id"
            assert isinstance(entry["n_timesteps"], int | float), (path.name, env_id)
            assert not set(entry) & set(PROJECT_KEYS), (path.name, env_id)
            for key in ("env_kwargs", "normalize"):
                assert isinstance(entry.get(key, {}), dict | bool), (path.name, env_id, key)
            for key in ("learning_rate", "clip_range"):
                value = entry.get(key, 0.1)
                assert isinstance(value, int | float) or re.fullmatch(r"lin_[0-9.e+-]+", value)
            gym.make(env_id, **entry.get("env_kwargs", {})).close()


def test_ppo_entries_are_ppo_constructor_arguments():
    """What rl-zoo3 passes on to ``PPO(...)`` is accepted by its signature."""
    ppo = pytest.importorskip("stable_baselines3").PPO
    accepted = set(inspect.signature(ppo.__init__).parameters)
    for env_id, entry in _table(DEFAULT_FILE).items():
        rest = set(entry) - ZOO_KEYS
        assert rest <= accepted, (env_id, sorted(rest - accepted))


def test_project_variants_and_default():
    """The bare id is project.yml's default variant, plain (PPO from scratch: ppo.yml's entry
    itself) on every id; the residual is ``-residual``."""
    section = project_settings()
    assert section["default_variant"] == "plain"
    table = _table(DEFAULT_FILE)
    for env_id in table:
        plain = load_hyperparams(f"{env_id}-plain")
        assert plain["residual"] is False
        assert plain["gamma"] == table[env_id]["gamma"]
        assert plain["n_timesteps"] == float(table[env_id]["n_timesteps"])
        default = load_hyperparams(env_id)
        assert default == plain and default["residual"] is False
        if env_id in section["variants"]["residual"]:  # the -v0 ids
            assert load_hyperparams(f"{env_id}-residual")["residual"] is True
        else:  # the -v1 ids have no residual variant
            assert env_id.endswith("-v1")
    assert load_hyperparams("WedgeClutchRandom-v0-residual")["prior"]["creep_speed"] == 60.0
    with pytest.raises(ValueError, match="no hyperparameters"):
        load_hyperparams("WedgeClutch-v0-nosuch")


def test_loader_errors_name_the_culprit(tmp_path):
    bad = tmp_path / "ppo.yml"
    (tmp_path / "project.yml").write_text("ppo:\n  default_variant: plain\n")
    bad.write_text("WedgeClutch-v0:\n  n_timesteps: 1e6\n  residual: true\n")
    with pytest.raises(ValueError, match="project-only key.*residual"):
        load_hyperparams("WedgeClutch-v0", path=bad)
    bad.write_text("WedgeClutch-v0:\n  n_timesteps: 1e6\n")  # YAML 1.1: the string '1e6'
    assert load_hyperparams("WedgeClutch-v0", path=bad)["n_timesteps"] == 1e6
    bad.write_text("WedgeClutch-v0:\n  n_timesteps: lots\n")
    with pytest.raises(ValueError, match="n_timesteps must be a number"):
        load_hyperparams("WedgeClutch-v0", path=bad)
    bad.write_text("WedgeClutch-v0:\n  env_kwargs: [1, 2]\n")
    with pytest.raises(ValueError, match="env_kwargs must be a mapping"):
        load_hyperparams("WedgeClutch-v0", path=bad)
    with pytest.raises(ValueError, match="not found"):
        load_hyperparams("WedgeClutch-v0", path=tmp_path / "missing.yml")
    # an id with no entry of the default variant trains the algorithm file's entry
    (tmp_path / "project.yml").write_text(
        "ppo:\n  default_variant: residual\n  variants:\n    residual:\n"
        "      WedgeClutch-v0: {gamma: 0.9, residual: true}\n"
    )
    bad.write_text("WedgeClutch-v0: {gamma: 0.99}\nWedgeClutch-v1: {gamma: 0.98}\n")
    assert load_hyperparams("WedgeClutch-v0", path=bad)["residual"] is True
    assert load_hyperparams("WedgeClutch-v0-plain", path=bad)["gamma"] == 0.99
    assert load_hyperparams("WedgeClutch-v1", path=bad)["gamma"] == 0.98
    with pytest.raises(ValueError, match="no hyperparameters for 'WedgeClutch-v1-residual'"):
        load_hyperparams("WedgeClutch-v1-residual", path=bad)
    own = tmp_path / "own" / "mine.yml"  # a file of one's own, no project.yml beside it
    own.parent.mkdir()
    own.write_text("WedgeClutch-v0-x:\n  gamma: 0.9\n  residual: true\n")
    assert load_hyperparams("WedgeClutch-v0-x", path=own)["residual"] is True


def test_off_policy_and_recurrent_entries_are_constructor_arguments():
    """What rl-zoo3 passes on to ``SAC`` / ``TQC`` / ``RecurrentPPO`` is in their signatures."""
    from agents.algos import get_algo

    pytest.importorskip("sb3_contrib")
    for name in ("sac", "tqc", "recurrentppo"):
        accepted = set(inspect.signature(get_algo(name).load().__init__).parameters)
        table = _table(HYPERPARAMS_DIR / f"{name}.yml")
        assert {"WedgeClutch-v1", "WedgeClutchRandom-v1"} <= set(table)
        for env_id, entry in table.items():
            rest = set(entry) - ZOO_KEYS
            assert rest <= accepted, (name, env_id, sorted(rest - accepted))


def _zoo(
    module: str,
    *args: str,
    cwd: Path,
    env_id: str = "WedgeClutchUnstable-v0",
    algo: str = "ppo",
) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", module, "--algo", algo, "--env", env_id]
    cmd += ["--gym-packages", "wedge_env", "--num-threads", "1", "--device", "cpu", *args]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)


@pytest.mark.slow
def test_rl_zoo3_trains_and_enjoys_with_the_shipped_file(tmp_path):
    """``rl_zoo3.train`` with ``-conf agents/hyperparams/ppo.yml`` as shipped, then ``enjoy``."""
    pytest.importorskip("rl_zoo3")
    conf = str(DEFAULT_FILE)
    run = _zoo(
        "rl_zoo3.train", "-conf", conf, "-n", "4096", "-f", "logs", "--seed", "0", cwd=tmp_path
    )
    assert run.returncode == 0, run.stderr[-3000:]
    exp = tmp_path / "logs" / "ppo" / "WedgeClutchUnstable-v0_1"
    assert (exp / "WedgeClutchUnstable-v0.zip").is_file()
    config = (exp / "WedgeClutchUnstable-v0" / "config.yml").read_text()
    assert "use_sde" in config and "on_zeno" in config  # the shipped entry, env_kwargs included
    assert (exp / "WedgeClutchUnstable-v0" / "vecnormalize.pkl").is_file()
    enjoy = _zoo(
        "rl_zoo3.enjoy", "-f", "logs", "--exp-id", "1", "-n", "1600", "--no-render", cwd=tmp_path
    )
    assert enjoy.returncode == 0, enjoy.stderr[-3000:]
    lengths = [int(n) for n in re.findall(r"Episode Length (\d+)", enjoy.stdout)]
    assert lengths and all(0 < n <= 1500 for n in lengths), enjoy.stdout[-2000:]
    assert "Loading running average" in enjoy.stdout  # VecNormalize statistics were used


@pytest.mark.slow
def test_rl_zoo3_trains_and_enjoys_a_v1_id(tmp_path):
    """The -v1 design through rl-zoo3: ``ppo.yml``'s WedgeClutch-v1 entry (10 ms decisions, 150
    env steps per episode), then ``enjoy`` of the result."""
    pytest.importorskip("rl_zoo3")
    kw = {"cwd": tmp_path, "env_id": "WedgeClutch-v1"}
    run = _zoo("rl_zoo3.train", "-conf", str(DEFAULT_FILE), "-n", "4096", "-f", "logs", **kw)
    assert run.returncode == 0, run.stderr[-3000:]
    exp = tmp_path / "logs" / "ppo" / "WedgeClutch-v1_1"
    config = (exp / "WedgeClutch-v1" / "config.yml").read_text()
    assert "contact_start_prob" in config and "n_steps" in config
    enjoy = _zoo("rl_zoo3.enjoy", "-f", "logs", "--exp-id", "1", "-n", "300", "--no-render", **kw)
    assert enjoy.returncode == 0, enjoy.stderr[-3000:]
    lengths = [int(n) for n in re.findall(r"Episode Length (\d+)", enjoy.stdout)]
    assert lengths and all(0 < n <= 150 for n in lengths), enjoy.stdout[-2000:]


def test_the_algorithm_file_decides_the_valid_keys(tmp_path):
    """``<algo>.yml`` takes that algorithm's constructor keys (rl-zoo3 passes them on)."""
    from agents.hyperparams import algo_kwargs

    sac = tmp_path / "sac.yml"
    sac.write_text(
        "WedgeClutch-v0:\n  n_timesteps: !!float 1e5\n  learning_starts: 1000\n"
        "  train_freq: [1, step]\n  learning_rate: lin_7e-4\n"
    )
    hp = load_hyperparams("WedgeClutch-v0", path=sac)
    kw = algo_kwargs(hp, "sac")
    assert kw["learning_starts"] == 1000 and kw["train_freq"] == (1, "step")
    assert kw["learning_rate"](0.5) == pytest.approx(3.5e-4)
    sac.write_text("WedgeClutch-v0:\n  n_epochs: 10\n")  # a PPO key
    with pytest.raises(ValueError, match="unknown hyperparameter.*n_epochs"):
        load_hyperparams("WedgeClutch-v0", path=sac)
    assert load_hyperparams("WedgeClutch-v0", path=sac, algo="ppo")["n_epochs"] == 10
    with pytest.raises(ValueError, match="algo must be one of"):
        load_hyperparams("WedgeClutch-v0", path=sac, algo="dqn")
