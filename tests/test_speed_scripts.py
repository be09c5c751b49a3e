"""experiments.speed: every ``bench_*`` script runs with its smallest arguments, writes its
table and rewrites only its own rows of the speed table (``--speed-csv``); every committed row
of docs/results/speed.csv names the script that writes it."""

from __future__ import annotations

import contextlib
import csv
import importlib
import io
import re
import shlex
import shutil
from pathlib import Path

import pytest

from experiments.speed import bench_env
from experiments.speed.speed_csv import FIELDS

ROOT = Path(__file__).resolve().parents[1]
SPEED_CSV = ROOT / "docs" / "results" / "speed.csv"
MEASURED = re.compile(r"^\d{4}-\d{2}-\d{2}[^,]*, `python -m experiments\.speed\.(\w+)[ `]")

#: script, its smallest arguments, the report it writes (in --out), the rows it rewrites,
#: columns it may leave empty
CASES = [
    (
        "bench_sim",
        ["--cases", "3 A step, 10 deg, 1 s", "--rtol", "1e-6", "--ref-rtol", "1e-8"],
        "bench_sim.md",
        {"bench_sim:step"},
        {"ours"},
    ),
    ("bench_env", ["--seconds", "0.01", "--sizes", "2"], "bench_env.md", {"bench_env:single"}, ()),
    ("bench_import", ["--runs", "1"], "bench_import.md", {"bench_import:import"}, ()),
    ("bench_fade", ["--episodes", "1", "--steps", "5"], "bench_fade.md", {"bench_fade:single"}, ()),
    (
        "bench_render",
        ["--steps", "20", "--slow-frames", "2"],
        "bench_render.md",
        {"bench_render:frame"},
        (),
    ),
    ("bench_agents", ["--backends"], "bench_agents.md", {"bench_agents:forward"}, {"ratio"}),
    pytest.param(
        "bench_mpc",
        ["--seeds", "1", "--solvers", "daqp", "ipopt"],
        "bench_mpc.md",
        {"bench_mpc:daqp"},
        (),
        marks=pytest.mark.slow,  # two 1.5 s episodes through IPOPT, about a minute
    ),
]
#: the scripts whose --out is the report file, not its folder
OUT_IS_FILE = ("bench_agents", "bench_mpc")


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_every_committed_row_names_the_script_that_writes_it():
    rows = _rows(SPEED_CSV)
    assert rows and tuple(rows[0]) == FIELDS
    keys = [r["key"] for r in rows]
    assert len(set(keys)) == len(keys), "two rows with one key"
    for r in rows:
        script = r["key"].split(":")[0]
        m = MEASURED.match(r["measured"])
        assert m is not None, f"{r['key']}: measured {r['measured']!r} names no command"
        assert m[1] == script, f"{r['key']}: measured by {m[1]}"
        usage = io.StringIO()
        module = importlib.import_module(f"experiments.speed.{script}")
        with pytest.raises(SystemExit), contextlib.redirect_stdout(usage):
            module.main(["--help"])
        assert "--speed-csv" in usage.getvalue(), f"{script} cannot write its rows"


@pytest.mark.parametrize(("script", "argv", "report", "keys", "may_be_empty"), CASES)
def test_speed_script_writes_its_table_and_only_its_rows(
    script, argv, report, keys, may_be_empty, tmp_path, capsys
):
    if script == "bench_agents":
        pytest.importorskip("stable_baselines3")
    if script == "bench_mpc":
        pytest.importorskip("casadi")
    mod = importlib.import_module(f"experiments.speed.{script}")
    speed = tmp_path / "speed.csv"
    shutil.copy(SPEED_CSV, speed)
    before = _rows(speed)
    out = ["--out", str(tmp_path / report) if script in OUT_IS_FILE else str(tmp_path)]
    mod.main([*argv, *out, "--speed-csv", str(speed)])
    text = (tmp_path / report).read_text()
    assert "|---" in text and text.startswith("# ")
    after = _rows(speed)
    assert [r["key"] for r in after] == [r["key"] for r in before]  # same rows, same order
    for old, new in zip(before, after, strict=True):
        if new["key"] not in keys:
            assert new == old, f"{script} rewrote {new['key']}"
            continue
        assert new != old
        assert MEASURED.match(new["measured"])[1] == script
        assert f"experiments.speed.{script} {shlex.join(argv)}" in new["measured"]
        for col in ("what", "ours", "reference", "ratio"):
            assert new[col] or col in may_be_empty, f"{new['key']}: empty {col}"
    assert "updated" in capsys.readouterr().err


def test_bench_env_vector_rows():
    rows = bench_env.speed_rows(
        50e3,
        {"WedgeClutch-v0": 60e3},
        {64: (1e6, 1e6, 1e6), 1024: (13e6, 1.2e6, 2.7e6), 4096: (14e6, 1.85e6, 3.3e6)},
        ["--sizes", "64", "1024", "4096"],
    )
    assert [r["key"] for r in rows] == [
        "bench_env:single",
        "bench_env:vector-1024",
        "bench_env:vector-4096",
    ]
    single, v1024, v4096 = rows
    assert (single["ours"], single["ratio"]) == ("60 k steps/s", "1.2x")
    assert v1024["ours"] == "1.2 M / 2.7 M env-steps/s"
    assert (v1024["reference"], v1024["ratio"]) == ("`CartPoleVectorEnv` 13 M", "0.092x / 0.21x")
    assert (v4096["reference"], v4096["ratio"]) == ("target 2 M", "0.93x / 1.6x")
    assert v4096["measured"].endswith(
        "`python -m experiments.speed.bench_env --sizes 64 1024 4096`"
    )


def test_bench_rl_writes_its_table_and_only_its_throughput_row(tmp_path, capsys):
    """The throughput run of the yml entry and the fast recipe rewrites ``bench_rl:ppo-fast``
    (the learning row comes from ``--learning`` runs) and keeps every other row."""
    pytest.importorskip("stable_baselines3")
    from experiments.speed import bench_rl

    speed = tmp_path / "speed.csv"
    shutil.copy(SPEED_CSV, speed)
    before = _rows(speed)
    argv = ["--algos", "ppo", "ppo-fast", "--seconds", "0.3"]
    bench_rl.main([*argv, "--out", str(tmp_path / "throughput.csv"), "--speed-csv", str(speed)])
    assert [r["algo"] for r in _rows(tmp_path / "throughput.csv")] == ["ppo", "ppo-fast"]
    after = _rows(speed)
    keys = [r["key"] for r in after]
    assert keys[: len(before)] == [r["key"] for r in before] and "bench_rl:ppo-fast" in keys
    for new in after:
        old = next((r for r in before if r["key"] == new["key"]), None)
        if new["key"] != "bench_rl:ppo-fast":
            assert new == old, f"bench_rl rewrote {new['key']}"
            continue
        assert new != old and MEASURED.match(new["measured"])[1] == "bench_rl"
        assert f"experiments.speed.bench_rl {shlex.join(argv)}" in new["measured"]
        assert all(new[col] for col in ("what", "ours", "reference", "ratio"))
    assert "updated" in capsys.readouterr().err
