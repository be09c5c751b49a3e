"""The benchmark's registry, executors and run folder: same CSV with every executor, atomic
outputs, resume after an interruption, and one-line errors for bad arguments."""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import sys
from dataclasses import replace

import _shipped as shipped  # tests/_shipped.py
import pytest

from experiments import controllers as reg
from experiments.benchmark import main as bm
from experiments.benchmark.executors import execute
from experiments.benchmark.runner import Task, run_task

#: columns that measure time and so differ between runs
TIMING = ("compute_us_median", "compute_us_p99", "solver_cpu_us_median", "solver_cpu_us_p99")
TIMING += ("wall_s", "compute_us_max", "deadline_misses")

SMALL = replace(
    bm.PRESETS["tiny"],
    name="small",
    controllers=("feedforward", "pi"),
    scenarios=("alpha=10", "alpha=6.5"),
    n_seeds=2,
    map_alpha_deg=(3.0, 10.0),
    map_mu_c=(0.12,),
    map_seeds=1,
    map_controllers=("pi",),
    plots=False,
    progress=False,
)


def _rows(path):
    """CSV rows without the timing columns, in file order."""
    with path.open() as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def _no_timing(path) -> str:
    """The CSV text with the timing columns removed (for byte-level comparison)."""
    buf = io.StringIO()
    rows = _rows(path)
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    res = bm.run_benchmark(SMALL, out, executor="serial")
    return out, res


@pytest.mark.parametrize("env_id", ["WedgeClutch-v0", "WedgeClutchUnstable-v0"])
@pytest.mark.parametrize("name", list(reg.CONTROLLERS))
def test_registry_builds_every_shipped_cell_with_its_contract(name, env_id):
    """A controller whose package and policy are here builds; only the others are Unavailable."""
    if not shipped.must_run(name, env_id):
        with pytest.raises(reg.Unavailable, match=r"mpc|shipped|policy"):
            reg.make_controller(name, env_id)
        return
    ctrl = reg.make_controller(name, env_id)
    spec = reg.CONTROLLERS[name]
    assert (ctrl.observes, ctrl.knows) == (spec.observes, spec.knows)
    assert callable(ctrl.act) and callable(ctrl.reset)


def test_registry_names_and_oracles():
    names = set(reg.CONTROLLERS)
    assert {"feedforward", "pi", "gs-pi", "mpc", "mpc-oracle", "ppo", "ppo-residual"} <= names
    assert "prior" in names and set(shipped.RL) <= names
    assert not reg.CONTROLLERS["mpc"].oracle and reg.CONTROLLERS["mpc-oracle"].oracle
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        reg.make_controller("nope", "WedgeClutch-v0")


def test_the_expected_policies_are_the_shipped_files():
    """The expectation above is not vacuous: the main cells are shipped."""
    assert shipped.policy_for("ppo", "WedgeClutchUnstable-v0") == "plain/WedgeClutchUnstable-v1"
    assert shipped.policy_for("ppo-residual-1ms", "WedgeClutch-v0") == "residual/WedgeClutch-v0"
    assert shipped.policy_for("sac", "WedgeClutch-v0") == "sac/WedgeClutch-v1"
    assert shipped.policy_for("ppo-1ms", "WedgeClutchNearCritical-v0") == "ppo-1ms/WedgeClutch-v0"


def test_nominal_model_is_the_id_with_mismatch_and_random_centre():
    pi = reg.make_controller(
        "pi", "WedgeClutchNearCritical-v0", env_kwargs={"mu_c": 0.14}, model={"mu_c": 0.12}
    )
    assert (pi.params.alpha_deg, pi.params.mu_c) == (7.0, 0.12)
    pi = reg.make_controller("pi", "WedgeClutch-v0", env_kwargs={"alpha_deg": 7.3})
    assert (pi.params.alpha_deg, pi.params.mu_c) == (7.3, 0.12)  # known geometry
    pi = reg.make_controller("pi", "WedgeClutchRandom-v0")
    assert pi.params.alpha_deg == pytest.approx(8.0) and pi.params.mu_c == pytest.approx(0.12)
    assert reg.make_controller("pi-oracle", "WedgeClutchRandom-v0").params is None  # true ones


def test_policy_choice_follows_the_geometry():
    if not importlib.util.find_spec("agents"):
        pytest.skip("agents not installed")
    sc = bm.SCENARIOS
    assert reg.residual_policy_for(sc["alpha=6.5"]) == "residual/WedgeClutchUnstable-v0"
    assert reg.residual_policy_for(sc["alpha=7.3"]) == "residual/WedgeClutchRandom-v0"
    assert reg.plain_policy_for(sc["alpha=6.5"]) == "ppo-1ms/WedgeClutchUnstable-v0"
    assert reg.plain_policy_for(sc["random"]) == "ppo-1ms/WedgeClutch-v0"


def test_from_scratch_policy_choice(monkeypatch):
    """The -v1 twin's policy where the geometry matches and one is shipped, else the Random one;
    an error naming the variant when neither is shipped."""
    agents = pytest.importorskip("agents")
    sc = bm.SCENARIOS
    have = {"plain": ["WedgeClutchUnstable-v1", "WedgeClutchRandom-v1"], "sac": []}
    monkeypatch.setattr(agents, "shipped_policies", lambda v=None: have[v or "plain"])
    # a randomised family uses its own twin's policy once one is shipped, else the Random one
    assert reg.from_scratch_policy_for(sc["fade-random"]) == "plain/WedgeClutchRandom-v1"
    have["plain"].append("WedgeClutchFadeRandom-v1")
    assert reg.from_scratch_policy_for(sc["fade-random"]) == "plain/WedgeClutchFadeRandom-v1"
    assert reg.from_scratch_policy_for(sc["fade"]) == "plain/WedgeClutchRandom-v1"
    assert reg.from_scratch_policy_for(sc["alpha=6.5"]) == "plain/WedgeClutchUnstable-v1"
    assert reg.from_scratch_policy_for(sc["alpha=10"]) == "plain/WedgeClutchRandom-v1"
    assert reg.from_scratch_policy_for(sc["alpha=7.3"]) == "plain/WedgeClutchRandom-v1"
    assert reg.from_scratch_policy_for(sc["random"]) == "plain/WedgeClutchRandom-v1"
    with pytest.raises(ValueError, match="no sac policy shipped for this plant"):
        reg.from_scratch_policy_for(sc["alpha=6.5"], "sac")
    assert reg.v1_twin("WedgeClutchRandom-v0") == "WedgeClutchRandom-v1"


def test_process_executor_gives_the_serial_csv(serial_run, tmp_path):
    out, res = serial_run
    bm.run_benchmark(SMALL, tmp_path, executor="process", workers=2)
    assert _no_timing(tmp_path / "benchmark.csv") == _no_timing(out / "benchmark.csv")
    assert (tmp_path / "success_map.csv").read_text() == (out / "success_map.csv").read_text()
    assert len(_rows(out / "benchmark.csv")) == 2 * 2 * 2


def test_a_task_rerun_anywhere_reproduces_its_rows(serial_run):
    out, res = serial_run
    sc = bm.with_sensors(bm.SCENARIOS["alpha=10"], res.meta["sensors"])
    tasks = bm.make_tasks("main", [sc], ("pi", "feedforward"), [4_000_001])
    got = []
    execute(list(reversed(tasks)), got.append, "serial")
    assert [r.task.controller for r in got] == ["feedforward", "pi"]
    ref = {(r["controller"], r["scenario"], r["seed"]): r for r in _rows(out / "benchmark.csv")}
    for tr in got:
        row = tr.results[0].row
        want = ref[(tr.task.controller, "alpha=10", "4000001")]
        assert repr(row["rmse_pct"]) == want["rmse_pct"] and row["observes"] == want["observes"]


def test_interrupted_run_keeps_finished_episodes_and_resumes(serial_run, tmp_path, monkeypatch):
    out, _ = serial_run
    import experiments.benchmark.executors as ex

    calls = {"n": 0}
    real = ex.run_task

    def dies_after_two(task: Task):
        calls["n"] += 1
        if calls["n"] > 2:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(ex, "run_task", dies_after_two)
    with pytest.raises(KeyboardInterrupt):
        bm.run_benchmark(SMALL, tmp_path, executor="serial")
    meta = json.loads((tmp_path / "benchmark_meta.json").read_text())
    assert meta["complete"] is False and meta["config"]["name"] == "small"
    kept = _rows(tmp_path / "benchmark.csv")
    assert len(kept) == 4  # two finished tasks of two seeds, nothing half-written
    assert not list(tmp_path.glob("**/*.tmp"))
    # a new run refuses the folder; --resume finishes it without redoing the two tasks
    with pytest.raises(bm.FolderInUse, match="--overwrite"):
        bm.run_benchmark(SMALL, tmp_path, executor="serial")
    monkeypatch.setattr(ex, "run_task", real)
    res = bm.run_benchmark(SMALL, tmp_path, executor="serial", resume=True)
    assert res.meta["complete"] and res.meta["resumed_tasks"] == 2
    assert _no_timing(tmp_path / "benchmark.csv") == _no_timing(out / "benchmark.csv")
    # resuming with other options is refused
    with pytest.raises(bm.FolderInUse, match="another configuration"):
        bm.run_benchmark(replace(SMALL, n_seeds=1), tmp_path, resume=True)


def test_overwrite_replaces_the_old_run(serial_run, tmp_path):
    (tmp_path / "benchmark_meta.json").write_text('{"old": true}')
    (tmp_path / "keep.txt").write_text("not ours")
    cfg = replace(SMALL, scenarios=("alpha=10",), controllers=("feedforward",), map_seeds=0)
    res = bm.run_benchmark(cfg, tmp_path, executor="serial", overwrite=True)
    meta = json.loads((tmp_path / "benchmark_meta.json").read_text())
    assert meta["complete"] and "old" not in meta and res.meta["episodes"] == 2
    assert (tmp_path / "keep.txt").exists()


def _one_line_error(capsys, argv, name):
    code = bm.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert len(err) == 1 and name in err[0] and "Traceback" not in err[0], err
    return err[0]


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (["--seed0", "-5"], "--seed0"),
        (["--seed0", "x"], "--seed0"),
        (["--seeds", "0"], "--seeds"),
        (["--controllers", "pi,nope"], "--controllers"),
        (["--scenarios", "alpha=11"], "--scenarios"),
        (["--map-alpha", "95"], "--map-alpha"),
        (["--map-seeds", "9"], "--map-seeds"),
        (["--workers", "0"], "--workers"),
        (["--executor", "dask"], "--executor"),
        (["--overwrite", "--resume"], "--resume"),
    ],
)
def test_bad_arguments_exit_2_naming_the_argument(capsys, tmp_path, args, name):
    out = tmp_path / "out"
    _one_line_error(capsys, ["--tiny", "--out", str(out), *args], name)
    assert not out.exists()  # nothing written before the arguments are checked


def test_non_empty_out_is_refused(capsys, tmp_path):
    (tmp_path / "benchmark.csv").write_text("old")
    line = _one_line_error(capsys, ["--tiny", "--out", str(tmp_path)], "--out")
    assert "--overwrite" in line and (tmp_path / "benchmark.csv").read_text() == "old"


def test_ray_missing_names_the_extra(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    line = _one_line_error(capsys, ["--tiny", "--executor", "ray", "--out", str(tmp_path)], "ray")
    assert 'pip install "wedge-env[ray]"' in line


def test_run_task_notes_a_controller_error(monkeypatch):
    def broken(build):
        class Broken:
            def reset(self, seed=None):
                pass

            def act(self, observation, info):
                raise RuntimeError("boom")

        return Broken()

    monkeypatch.setitem(
        bm.CONTROLLERS, "broken", bm.ControllerSpec("broken", broken, "sensors", "nominal", "t")
    )
    res = run_task(Task("main", "broken", bm.SCENARIOS["alpha=10"], (1, 2)))
    assert res.results == [] and res.note.startswith("error at seed 1: RuntimeError: boom")


@pytest.mark.slow
def test_tiny_preset_same_csv_serial_process_ray(tmp_path):
    pytest.importorskip("ray")
    cfg = replace(bm.PRESETS["tiny"], plots=False)
    texts = {}
    for name, kw in (("serial", {}), ("process", {"workers": 2}), ("ray", {"workers": 2})):
        bm.run_benchmark(cfg, tmp_path / name, executor=name, **kw)
        texts[name] = _no_timing(tmp_path / name / "benchmark.csv")
    assert texts["serial"] == texts["process"] == texts["ray"]


def test_serial_process_and_ray_give_the_same_csv(tmp_path):
    """Issue 23: the Ray executor runs in CI (``make test``; the ray extra is installed there and
    tests/conftest.py requires it): a small run, map cells included, gives the same CSVs on the
    three executors. The whole tiny preset on each is the slow test above."""
    pytest.importorskip("ray")
    cfg = replace(
        bm.PRESETS["tiny"],
        controllers=("feedforward", "pi", "ppo"),
        map_controllers=("pi",),
        plots=False,
    )
    texts = {}
    for name, kw in (("serial", {}), ("process", {"workers": 2}), ("ray", {"workers": 2})):
        res = bm.run_benchmark(cfg, tmp_path / name, executor=name, **kw)
        assert res.meta["executor"] == name and res.meta["map_episodes"] == 2
        texts[name] = _no_timing(tmp_path / name / "benchmark.csv")
        texts[name] += (tmp_path / name / "success_map.csv").read_text()
    assert texts["serial"] == texts["process"] == texts["ray"]
    assert texts["serial"].count("\n") > 6  # 3 controllers x 2 scenarios, 2 map cells
