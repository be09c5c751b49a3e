"""Run folders are untrusted input; outputs of one run are never mixed with another's."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import zipfile

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

import torch  # noqa: E402

from agents import export as export_mod  # noqa: E402
from agents import train as train_mod  # noqa: E402
from agents.checkpoint import load_run, load_weights  # noqa: E402

TINY = ["n_envs=2", "n_steps=128", "batch_size=128", "n_epochs=1", "residual=false"]
FAST = ["--eval-freq", "256", "--eval-episodes", "1", "--track-episodes", "1", "--no-progress"]


class _Evil:
    """Unpickling this runs a shell command (what a crafted run folder would hold)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("safety") / "run"
    argv = ["--env", "WedgeClutch-v0", "--timesteps", "256", "--seed", "2", "--out", str(out)]
    return train_mod.run([*argv, *FAST, "--backend", "native", "--hyperparams", *TINY])


def _crafted_run(tiny, root, marker, weights: bool):
    """A run folder whose checkpoint files would create ``marker`` when unpickled."""
    run = root / "crafted"
    (run / "final").mkdir(parents=True)
    shutil.copy(tiny.out / "run.json", run / "run.json")
    evil = pickle.dumps(_Evil(marker))
    (run / "final" / "vecnormalize.pkl").write_bytes(evil)
    with zipfile.ZipFile(run / "final" / "model.zip", "w") as zf:
        zf.writestr("data", json.dumps({"policy_class": {":serialized:": evil.hex()}}))
    (run / "final_vecnormalize.pkl").write_bytes(evil)  # the layout before policy.pt existed
    if weights:
        torch.save(_Evil(marker), run / "final" / "policy.pt")
        shutil.copy(tiny.out / "final" / "vecnormalize.json", run / "final")
    return run


def test_the_crafted_weights_file_really_runs_code(tiny, tmp_path):
    """Sanity check of the attack: an unrestricted torch.load of it creates the marker."""
    marker = tmp_path / "pwned_unrestricted"
    run = _crafted_run(tiny, tmp_path, marker, weights=True)
    torch.load(run / "final" / "policy.pt", weights_only=False)
    assert marker.exists()


@pytest.mark.parametrize("weights", [False, True], ids=["pickles-only", "crafted-policy.pt"])
def test_crafted_run_folder_is_refused_without_running_code(tiny, tmp_path, capsys, weights):
    marker = tmp_path / "pwned"
    run = _crafted_run(tiny, tmp_path, marker, weights)
    match = "refused" if weights else "trust-pickle"
    with pytest.raises(ValueError, match=match):
        load_run(run, "final")
    # the two command lines that read run folders: one line on stderr, exit 2
    assert export_mod.main([str(run), "--out", str(tmp_path / "x"), "--which", "final"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err
    out = tmp_path / "new"
    code = train_mod.main(
        ["--env", "WedgeClutch-v0", "--out", str(out), "--init-from", f"{run}:final"]
    )
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--init-from" in err[0] and "Traceback" not in err[0], err
    assert not marker.exists()
    assert not (tmp_path / "x").exists() and not out.exists()


def test_load_weights_refuses_non_tensor_pickles(tmp_path):
    path = tmp_path / "w.pt"
    torch.save({"a": torch.zeros(2), "b": [1, 2]}, path)  # plain, but not a state dict
    with pytest.raises(ValueError, match="state dict"):
        load_weights(path)
    torch.save({"a": torch.ones(3)}, path)
    assert torch.equal(load_weights(path)["a"], torch.ones(3))


def test_trust_pickle_reads_sb3_files_with_a_warning(tiny, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny.out, run)
    for which in ("final",):
        (run / which / "policy.pt").unlink()
    with pytest.raises(ValueError, match="trust-pickle"):
        load_run(run, "final")
    with pytest.warns(UserWarning, match="unpickling"):
        model, vn, _ = load_run(run, "final", trust_pickle=True)
    safe, safe_vn, _ = load_run(tiny.out, "final")
    for k, w in safe.policy.state_dict().items():
        assert torch.equal(w, model.policy.state_dict()[k]), k
    assert np.array_equal(vn.obs_rms.mean, safe_vn.obs_rms.mean)


def test_vecnormalize_json_values_are_checked(tiny, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny.out, run)
    path = run / "final" / "vecnormalize.json"
    data = json.loads(path.read_text())
    for field, value in (("clip_obs", -1.0), ("epsilon", float("nan")), ("gamma", "x")):
        path.write_text(json.dumps({**data, field: value}))
        with pytest.raises(ValueError, match=field):
            load_run(run, "final")
    bad = {**data, "obs_rms": {**data["obs_rms"], "var": [-1.0] * len(data["obs_rms"]["var"])}}
    path.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="obs_rms"):
        load_run(run, "final")


def test_existing_out_is_refused_without_overwrite(tiny, tmp_path, capsys):
    before = (tiny.out / "eval_log.csv").read_text()
    argv = ["--env", "WedgeClutch-v0", "--timesteps", "64", "--out", str(tiny.out)]
    assert train_mod.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--overwrite" in err[0]
    assert (tiny.out / "eval_log.csv").read_text() == before
    other = tmp_path / "not_a_run"
    other.mkdir()
    (other / "thesis.tex").write_text("precious")
    argv = ["--env", "WedgeClutch-v0", "--timesteps", "64", "--out", str(other), "--overwrite"]
    assert train_mod.main(argv) == 2
    assert "not a training run" in capsys.readouterr().err
    assert (other / "thesis.tex").read_text() == "precious"


def test_interrupted_overwrite_credits_nothing_to_the_old_run(tiny, tmp_path, monkeypatch):
    """--overwrite, then Ctrl-C at the first evaluation: run.json names the new run's seed and
    says 'interrupted', no checkpoint of the old run is left, and export refuses the folder."""
    from agents.callbacks import TrackingEvalCallback

    run = tmp_path / "run"
    shutil.copytree(tiny.out, run)

    def interrupt(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(TrackingEvalCallback, "_on_step", interrupt)
    argv = ["--env", "WedgeClutch-v0", "--timesteps", "512", "--seed", "7", "--out", str(run)]
    argv += ["--overwrite", *FAST, "--backend", "native", "--hyperparams", *TINY]
    with pytest.raises(KeyboardInterrupt):
        train_mod.run(argv)
    rec = json.loads((run / "run.json").read_text())
    assert rec["status"] == "interrupted" and rec["seed"] == 7
    assert not (run / "final").exists() and not (run / "best_rmse").exists()
    assert not (run / "eval_log.csv").exists()
    with pytest.raises(ValueError, match="interrupted"):
        export_mod.export_run(run, tmp_path / "policy", which="best", evaluate=False)
    assert not (tmp_path / "policy").exists()


def test_warm_start_loads_the_safe_checkpoint(tiny, tmp_path):
    """--init-from builds the new model with the old run's final weights and statistics."""
    argv = ["--env", "WedgeClutch-v0", "--out", str(tmp_path / "warm"), "--backend", "native"]
    argv += ["--init-from", f"{tiny.out}:final", "--hyperparams", *TINY]
    args = train_mod.build_parser().parse_args(argv)
    train_mod.check_args(args)
    cfg = train_mod.load_config(args)
    venv, eval_env = train_mod.make_envs(cfg, args)
    model = train_mod.make_model(cfg, args, venv)
    old = tiny.model.policy.state_dict()
    for k, w in model.policy.state_dict().items():
        if k != "log_std":
            assert torch.equal(w, old[k]), k
    from agents.envs import find_vec_normalize

    vn = find_vec_normalize(venv)
    assert np.array_equal(vn.obs_rms.mean, tiny.vecnormalize.obs_rms.mean)
    venv.close()
    eval_env.close()
