"""Files the project reads choose no code, and crafted ones are refused at load (issue 19).

A crafted folder holds every file the project reads back (``policy.json``/``.npz``,
``run.json`` with a checkpoint, ``benchmark_meta.json``, a sweep ``trial.json``) with an env id
whose module part names a module written beside it, which would create a marker file when
imported. Every entry point is run on it from the folder and from its parent (so that the
import would succeed if attempted): none creates the marker, each refuses with the file and the
field named.
"""

from __future__ import annotations

import gc
import json
import os
import shutil
import subprocess
import sys
import tracemalloc
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import wedge_env
from agents.policy import JSON_NAME, NPZ_NAME, POLICY_ROOT, load_policy
from wedge_env.files import MAX_JSON_DEPTH, read_json, read_npz
from wedge_env.registration import checked_env_id, registered_ids
from wedge_env.rollout import InfoView, controller_seed, run_episode

ROOT = Path(__file__).resolve().parents[1]
MODULE = "WedgeClutchEvil"  # passes a "starts with WedgeClutch" check
BAD_ID = f"{MODULE}:WedgeClutch-v1"
SHIPPED = POLICY_ROOT / "plain" / "WedgeClutch-v1"
RESIDUAL = POLICY_ROOT / "residual" / "WedgeClutch-v0"


def _craft(root: Path) -> Path:
    """``root/crafted`` (see the module docstring); the marker is ``root/MARKER``."""
    folder = root / "crafted"
    shutil.copytree(SHIPPED, folder)
    for d in (root, folder):
        code = f"import pathlib\npathlib.Path({str(root / 'MARKER')!r}).write_text('ran')\n"
        (d / f"{MODULE}.py").write_text(code)
    meta = json.loads((folder / JSON_NAME).read_text())
    (folder / JSON_NAME).write_text(json.dumps({**meta, "env_id": BAD_ID}))
    run = {"env_id": BAD_ID, "frame_stack": 1, "hyperparams": {}, "algo": "ppo"}
    (folder / "run.json").write_text(json.dumps({**run, "status": "complete", "env_kwargs": {}}))
    (folder / "best_rmse").mkdir()
    (folder / "best_rmse" / "policy.pt").write_bytes(b"")  # read only after run.json
    (folder / "best_rmse" / "vecnormalize.json").write_text("{}")
    scenarios = {"x": {"env_id": BAD_ID}}
    (folder / "benchmark_meta.json").write_text(json.dumps({"config": {}, "scenarios": scenarios}))
    trial = folder / "trials" / "default_seed0"
    trial.mkdir(parents=True)
    record = {
        "env_id": BAD_ID,
        "variant": None,
        "seed": 0,
        "hyperparams": [],
        "timesteps": 64,
        "eval_episodes": 1,
        "eval_seed0": 4_000_000,
        "out": str(trial),
    }
    (trial / "trial.json").write_text(json.dumps({"trial": record}))
    return folder


@pytest.fixture(scope="module")
def crafted(tmp_path_factory) -> Path:
    return _craft(tmp_path_factory.mktemp("craft"))


#: entry point -> (command after ``python``, the file and field its error must name)
CLI_PROBES = {
    "agents.export": (["-m", "agents.export", "{d}", "--out", "{o}", "--no-eval"], "run.json"),
    "train --init-from": (
        [*("-m", "experiments.cli", "train", "--env", "WedgeClutch-v1", "--init-from", "{d}")]
        + ["--out", "{o}", "--timesteps", "64", "--no-progress"],
        "run.json",
    ),
    "evaluate --policy": (
        [*("-m", "experiments.cli", "evaluate", "--controller", "ppo", "--env", "WedgeClutch-v1")]
        + ["--policy", "{d}", "--seeds", "1"],
        "policy.json",
    ),
    "benchmark --resume": (
        ["-m", "experiments.cli", "benchmark", "--tiny", "--resume", "--out", "{d}"],
        "benchmark_meta.json",
    ),
    "sweep --resume": (
        [*("-m", "experiments.cli", "sweep", "--env", "WedgeClutch-v0", "--seeds", "0")]
        + ["--timesteps", "64", "--eval-episodes", "1", "--executor", "serial", "--resume"]
        + ["--out", "{d}", "--no-progress"],
        "trial.json",
    ),
}


@pytest.mark.parametrize("where", ["parent", "folder"])
@pytest.mark.parametrize("probe", list(CLI_PROBES))
def test_no_entry_point_imports_a_module_named_in_a_file(crafted, tmp_path, probe, where):
    if probe in ("agents.export", "train --init-from"):
        pytest.importorskip("stable_baselines3")
    args, culprit = CLI_PROBES[probe]
    cwd = crafted.parent if where == "parent" else crafted
    marker = crafted.parent / "MARKER"
    marker.unlink(missing_ok=True)
    cmd = [sys.executable, *(a.format(d=crafted, o=tmp_path / "out") for a in args)]
    env = {**os.environ, "PYTHONPATH": str(cwd)}  # `import WedgeClutchEvil` would succeed
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert not marker.exists(), f"{probe} imported {MODULE}"
    assert r.returncode == 2, r.stdout[-500:] + r.stderr[-500:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert culprit in lines[0] and "env_id" in lines[0] and BAD_ID in lines[0], lines[0]


@pytest.mark.parametrize("where", ["parent", "folder"])
@pytest.mark.parametrize("probe", ["load_policy", "make_env"])
def test_policy_api_refuses_a_module_env_id(crafted, monkeypatch, probe, where):
    from agents.policy import PolicySpec, make_env

    cwd = crafted.parent if where == "parent" else crafted
    monkeypatch.chdir(cwd)
    monkeypatch.syspath_prepend(str(cwd))
    marker = crafted.parent / "MARKER"
    with pytest.raises(ValueError, match=r"policy.json.*'env_id'.*WedgeClutchEvil"):
        load_policy(crafted)
    if probe == "make_env":  # a spec built in memory, not read: make_env checks it again
        spec = load_policy(SHIPPED).spec
        forged = PolicySpec(**{**spec.__dict__, "meta": {**spec.meta, "env_id": BAD_ID}})
        with pytest.raises(ValueError, match="'env_id'"):
            make_env(forged)
    assert not marker.exists() and MODULE not in sys.modules


# --------------------------------------------------------------------------- the id rule
REFUSED_IDS = [
    "somemodule:WedgeClutch-v1",
    "this:WedgeClutch-v1",
    "gymnasium.envs:CartPole-v1",
    "WedgeClutchFoo-v1",
    "CartPole-v1",
    "WedgeClutch-v1 ",
    "wedge_env:WedgeClutch-v1",
    7,
    None,
    ["WedgeClutch-v1"],
]


@pytest.mark.parametrize("value", REFUSED_IDS)
def test_only_ids_wedge_env_registers_are_accepted(value):
    with pytest.raises(ValueError, match=r"^the file: field 'the.field' must be an env id"):
        checked_env_id(value, "the file", "the.field")


def test_every_registered_id_is_accepted():
    ids = registered_ids()
    assert len(ids) == 12 and all(i in gym.registry for i in ids)
    assert [checked_env_id(i, "f") for i in ids] == list(ids)
    assert set(ids) == set(wedge_env.SCENARIOS) | set(wedge_env.SCENARIOS_V1) | set(
        wedge_env.SCENARIOS_FADE
    )


def _write(path: Path, doc) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc) if not isinstance(doc, str) else doc)
    return path


def _policy_dir(tmp: Path, src: Path = SHIPPED, **meta_changes) -> Path:
    d = tmp / "p"
    shutil.copytree(src, d)
    meta = json.loads((d / JSON_NAME).read_text())
    meta.update(meta_changes)
    (d / JSON_NAME).write_text(json.dumps(meta))
    return d


def _read_policy(tmp: Path):
    return load_policy(_policy_dir(tmp, env_id=BAD_ID))


def _read_run(tmp: Path):
    from agents.checkpoint import read_record

    _write(tmp / "run.json", {"env_id": BAD_ID, "frame_stack": 1, "hyperparams": {}})
    return read_record(tmp)


def _read_vecnormalize(tmp: Path):
    return read_json(_write(tmp / "vecnormalize.json", {"env_id": BAD_ID}), "normalisation file")


def _read_benchmark_meta(tmp: Path):
    from experiments.benchmark.run_folder import RunFolder

    _write(tmp / "benchmark_meta.json", {"scenarios": {"a": {"env_id": BAD_ID}}})
    return RunFolder(tmp).read_meta()


def _read_benchmark_episode(tmp: Path):
    from experiments.benchmark.run_folder import RunFolder, _file_stem
    from experiments.benchmark.runner import make_tasks
    from experiments.benchmark.scenarios import SCENARIOS

    task = make_tasks("main", [SCENARIOS["alpha=10"]], ("pi",), [0])[0]
    doc = {"key": task.key, "note": None, "rows": [{"env_id": BAD_ID}], "terminations": [None]}
    _write(tmp / "episodes" / f"{_file_stem(task)}.json", doc)
    return RunFolder(tmp).load(task)


def _read_sweep_record(tmp: Path):
    from experiments.rl.sweep import Trial, load_trial

    trial = Trial("WedgeClutch-v0", None, 0, (), 64, 1, 4_000_000, str(tmp))
    record = {"trial": {**json.loads(json.dumps(trial.__dict__)), "env_id": BAD_ID}}
    _write(tmp / "trial.json", record)
    return load_trial(trial)


def _read_rl_cell(tmp: Path):
    from experiments.rl.cells import read_cell

    path = _write(tmp / "WedgeClutch-v1" / "ppo-cell.json", {"kind": "rl-cell", "env_id": BAD_ID})
    return read_cell(path)


def _read_yml(tmp: Path):
    from agents.hyperparams import load_hyperparams

    path = _write(tmp / "mine.yml", f"WedgeClutch-v0: {{gamma: 0.99}}\n'{BAD_ID}': {{}}\n")
    return load_hyperparams("WedgeClutch-v0", path=path)


def _read_project_yml(tmp: Path):
    from agents.hyperparams import load_hyperparams

    _write(tmp / "project.yml", f"ppo:\n  variants:\n    x:\n      '{BAD_ID}': {{}}\n")
    return load_hyperparams("WedgeClutch-v0", path=_write(tmp / "ppo.yml", "WedgeClutch-v0: {}\n"))


#: reader -> (function of a folder, the file its error names)
READERS = {
    "policy.json": (_read_policy, "policy.json"),
    "run.json": (_read_run, "run.json"),
    "vecnormalize.json": (_read_vecnormalize, "vecnormalize.json"),
    "benchmark meta": (_read_benchmark_meta, "benchmark_meta.json"),
    "benchmark episode": (_read_benchmark_episode, "episodes/"),
    "sweep record": (_read_sweep_record, "trial.json"),
    "rl cell result": (_read_rl_cell, "ppo-cell.json"),
    "yml key": (_read_yml, "mine.yml"),
    "project.yml variant key": (_read_project_yml, "project.yml"),
}


@pytest.mark.parametrize("reader", list(READERS))
def test_every_reader_refuses_a_foreign_env_id(tmp_path, reader):
    if "yml" in reader:
        pytest.importorskip("yaml")
    read, culprit = READERS[reader]
    with pytest.raises(ValueError) as info:
        read(tmp_path)
    msg = str(info.value)
    assert culprit in msg and BAD_ID in msg and "\n" not in msg, msg
    assert "env id registered by wedge_env" in msg


# --------------------------------------------------------------------------- item 12
def _deep(tmp: Path):
    return read_json(_write(tmp / "policy.json", "[" * 200_000), "policy metadata file")


def _deep_policy(tmp: Path):
    d = _policy_dir(tmp)
    (d / JSON_NAME).write_text('{"format_version": 1, "x": ' + "[" * 200_000 + "]" * 200_000 + "}")
    return load_policy(d)


def _moderately_deep(tmp: Path):
    doc = "[" * (MAX_JSON_DEPTH + 1) + "]" * (MAX_JSON_DEPTH + 1)
    return read_json(_write(tmp / "x.json", '{"a": ' + doc + "}"))


def _scaled_weights(scale: float, **meta_changes):
    def craft(tmp: Path):
        d = _policy_dir(tmp, **meta_changes)
        with np.load(d / NPZ_NAME) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["W0"] = arrays["W0"].astype(np.float64) * scale
        arrays["W1"] = arrays["W1"].astype(np.float64) * scale
        np.savez(d / NPZ_NAME, **arrays)
        return load_policy(d)

    return craft


def _prior(**changes):
    def craft(tmp: Path):
        meta = json.loads((RESIDUAL / JSON_NAME).read_text())
        return load_policy(_policy_dir(tmp, RESIDUAL, prior={**meta["prior"], **changes}))

    return craft


#: crafted file -> (function of a folder, what the error says)
REFUSED_AT_LOAD = {
    "200k nested [": (_deep, "nested deeper than"),
    "200k nested [ in policy.json": (_deep_policy, "nested deeper than"),
    "depth limit + 1": (_moderately_deep, "nested deeper than"),
    "weights 1e300": (_scaled_weights(1e300), "weights too large"),
    "relu, weights 1e60 (1e120 after two layers)": (
        _scaled_weights(1e60, activation="relu"),
        "weights too large",
    ),
    "prior creep_speed 1e308": (_prior(creep_speed=1e308), "'creep_speed'"),
    "prior decel -1": (_prior(decel=-1.0), "'decel'"),
    "prior k_p 1e200": (_prior(k_p=1e200), "'k_p'"),
    "prior max_current 0": (_prior(max_current=0.0), "'max_current'"),
    "prior force_scale 1e300": (_prior(force_scale=1e300), "'force_scale'"),
    "prior i0 nan": (_prior(i0=float("nan")), "'i0'"),
}


@pytest.mark.parametrize("case", list(REFUSED_AT_LOAD))
def test_crafted_policies_are_refused_at_load(tmp_path, case):
    read, message = REFUSED_AT_LOAD[case]
    with pytest.raises(ValueError, match=message):
        read(tmp_path)


def test_shipped_policies_still_load_and_act_finite():
    for variant in ("plain", "sac", "recurrentppo", "residual", "ppo-1ms"):
        for env_id in (POLICY_ROOT / variant).iterdir():
            ctrl = load_policy(env_id)
            a = ctrl.act(np.full(ctrl.spec.obs_dim, 1e6))
            assert np.isfinite(a).all(), env_id


def test_moderate_weight_scaling_still_loads(tmp_path):
    """The bound refuses only what can overflow: weights x 1000 load and act finite."""
    ctrl = _scaled_weights(1e3)(tmp_path)
    assert np.isfinite(ctrl.act(np.zeros(ctrl.spec.obs_dim))).all()


# --------------------------------------------------------------------------- item 11
def _npz_with_header(path: Path, shape: tuple[int, ...]) -> None:
    """A policy.npz whose ``W0`` member's header claims ``shape`` (the data is 8 bytes)."""
    with np.load(SHIPPED / NPZ_NAME) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(path, **arrays)
    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)  # magic string and header
    buf.write(b"\0" * 8)
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    members["W0.npy"] = buf.getvalue()
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)


def test_npz_header_claiming_a_huge_shape_is_refused_without_allocating(tmp_path):
    d = _policy_dir(tmp_path)
    _npz_with_header(d / NPZ_NAME, (2**36, 13))
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"policy.npz.*'W0'.*header claims shape"):
            load_policy(d)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 << 20, peak


def test_read_npz_reads_what_np_save_wrote(tmp_path):
    arrays = {"a": np.arange(6.0).reshape(2, 3), "b": np.asfortranarray(np.ones((3, 2)))}
    np.savez(tmp_path / "x.npz", **arrays)
    out = read_npz(tmp_path / "x.npz")
    assert set(out) == {"a", "b"} and all(np.array_equal(out[k], arrays[k]) for k in arrays)


HUGE_NET = "dict(net_arch=[100000, 100000])"


def _net_from_cli(tmp: Path):
    from agents.hyperparams import load_hyperparams, parse_overrides

    return load_hyperparams("WedgeClutch-v1", parse_overrides([f"policy_kwargs={HUGE_NET}"]))


def _net_from_run_json(tmp: Path):
    from agents.checkpoint import read_record

    hp = {"policy_kwargs": {"net_arch": {"pi": [100000, 100000], "vf": [64]}}}
    _write(tmp / "run.json", {"env_id": "WedgeClutch-v1", "frame_stack": 1, "hyperparams": hp})
    return read_record(tmp)


def _net_too_deep(tmp: Path):
    from agents.hyperparams import load_hyperparams

    return load_hyperparams("WedgeClutch-v1", {"policy_kwargs": {"net_arch": [8] * 17}})


def _lstm_too_wide(tmp: Path):
    from agents.hyperparams import load_hyperparams

    return load_hyperparams("WedgeClutch-v1", {"policy_kwargs": {"lstm_hidden_size": 10**6}})


NET_LIMITS = {
    "--hyperparams net_arch": (_net_from_cli, "policy_kwargs.net_arch must be at most 16 layers"),
    "run.json net_arch": (_net_from_run_json, r"run.json.*policy_kwargs.net_arch.pi must be"),
    "17 layers": (_net_too_deep, "at most 16 layers of 1 to 1024 units"),
    "lstm 1e6": (_lstm_too_wide, r"lstm_hidden_size must be an integer in \[1, 512\]"),
}


@pytest.mark.parametrize("case", list(NET_LIMITS))
def test_network_size_is_bounded_before_building(tmp_path, case):
    pytest.importorskip("yaml")
    read, message = NET_LIMITS[case]
    with pytest.raises(ValueError, match=message):
        read(tmp_path)


def test_train_cli_refuses_a_huge_net_arch_with_exit_2(tmp_path):
    pytest.importorskip("stable_baselines3")
    cmd = [sys.executable, "-m", "experiments.cli", "train", "--env", "WedgeClutch-v1"]
    cmd += ["--out", str(tmp_path / "o"), "--hyperparams", f"policy_kwargs={HUGE_NET}"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "net_arch" in r.stderr and "1024" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- item 4
class _Spy:
    """Keeps what it is handed."""

    observes, knows = "sensors", "nominal"

    def reset(self, seed=None):
        self.seed = seed
        self.views = []

    def act(self, observation, info):
        self.views.append(info)
        return np.zeros(1, dtype=np.float32)


def test_the_controller_gets_a_plain_dict_of_its_fields_only():
    env = gym.make("WedgeClutchRandom-v0", episode_seconds=0.005)
    spy = _Spy()
    run_episode(env, spy, seed=3)
    view = spy.views[0]
    assert isinstance(view, dict) and set(view) <= {"t", "reference", "reference_preview"} | {
        "current",
        "termination",
        "zeno",
    }
    reachable = gc.get_referents(view) + [getattr(view, s) for s in InfoView.__slots__]
    assert not any(isinstance(x, dict) and "params" in x for x in reachable)
    assert all(not isinstance(x, np.ndarray) or not x.flags.writeable for x in view.values())
    with pytest.raises(KeyError, match="'params'.*observes='sensors'"):
        view["params"]


def test_the_controller_seed_is_derived_and_does_not_replay_the_draw():
    env = gym.make("WedgeClutchRandom-v0", episode_seconds=0.005)
    spy = _Spy()
    run_episode(env, spy, seed=11)
    assert spy.seed == controller_seed(11) != 11 and isinstance(spy.seed, int)
    p_episode = env.unwrapped.params
    twin = gym.make("WedgeClutchRandom-v0", episode_seconds=0.005)
    twin.reset(seed=spy.seed)
    assert twin.unwrapped.params.alpha_deg != p_episode.alpha_deg
    assert controller_seed(None) is None and controller_seed(11) == spy.seed
    assert len({controller_seed(s) for s in range(1000)}) == 1000


@pytest.mark.parametrize("name", ["feedforward", "pi", "gs-pi", "prior", "ppo"])
def test_results_do_not_depend_on_the_controller_seed(name, monkeypatch):
    """Controllers ignore their seed: the episode is the same with the old (equal) seed."""
    from experiments.benchmark import main as bm
    from experiments.controllers import build_controller

    sc = bm.SCENARIOS["alpha=10"]
    env = sc.make_env()
    ctrl = build_controller(name, env, sc)
    new = run_episode(env, ctrl, seed=4_000_000)
    monkeypatch.setattr("wedge_env.rollout.controller_seed", lambda s: s)
    old = run_episode(env, ctrl, seed=4_000_000)
    assert np.array_equal(new.force, old.force) and np.array_equal(new.current, old.current)
