"""Nothing lost, nothing left behind (issue 19.5-19.8): one run per output folder, no orphaned
worker after ``kill -9``, output files with the umask's mode, stale temporaries removed, and the
git commit recorded only from a wedge-env checkout."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wedge_env.atomic import (
    LOCK_NAME,
    FolderBusy,
    FolderError,
    atomic_dir,
    claim_folder,
    pid_alive,
    write_text,
)

ROOT = Path(__file__).resolve().parents[1]
HAS_RL = all(importlib.util.find_spec(m) for m in ("yaml", "torch", "stable_baselines3"))
LINUX = sys.platform.startswith("linux")
BENCH = ["benchmark", "--tiny", "--controllers", "pi", "--scenarios", "alpha=10", "--map-seeds"]
BENCH += ["0", "--no-plots", "--no-progress", "--executor", "serial"]


def _dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "experiments.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


# --------------------------------------------------------------------------- 19.5 claims
def test_a_claim_is_exclusive_released_and_taken_over_when_stale(tmp_path):
    out = tmp_path / "new" / "run"
    with claim_folder(out) as claim:
        holder = json.loads((out / LOCK_NAME).read_text())
        assert holder["pid"] == os.getpid() and holder["host"] == socket.gethostname()
        assert "started_utc" in holder
        with pytest.raises(FolderBusy, match=str(out)):
            claim_folder(out)
        assert claim.lock.exists()
    assert not out.exists()  # created by the claim, left empty: removed with it
    out.mkdir(parents=True)
    (out / LOCK_NAME).write_text(json.dumps({"pid": _dead_pid(), "host": socket.gethostname()}))
    with claim_folder(out):  # a dead run's marker is stale: taken over
        assert json.loads((out / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert out.is_dir() and not (out / LOCK_NAME).exists()


@pytest.mark.parametrize(
    ("where", "message"),
    [("file.txt", "not a directory"), ("file.txt/sub", "cannot create")],
)
def test_a_folder_that_cannot_be_claimed_names_the_option(tmp_path, where, message):
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(FolderError, match=f"--out {tmp_path / where}: .*{message}"):
        claim_folder(tmp_path / where)


#: each command on a folder held by another live run: exit 2, one line naming the folder
HELD = [
    ("benchmark", BENCH),
    ("sweep", ["sweep", "--timesteps", "64", "--eval-episodes", "1", "--no-progress"]),
    (
        "train",
        [
            "train",
            "--env",
            "WedgeClutch-v0",
            "--timesteps",
            "64",
            "--hyperparams",
            "n_envs=1",
            "n_steps=64",
            "batch_size=64",
            "--eval-episodes",
            "1",
            "--track-episodes",
            "1",
            "--curve-episodes",
            "0",
            "--no-progress",
        ],
    ),
]


@pytest.mark.parametrize(("command", "argv"), HELD, ids=[h[0] for h in HELD])
def test_a_folder_held_by_a_live_run_is_refused(command, argv, tmp_path, capsys):
    if command != "benchmark" and not HAS_RL:
        pytest.skip("rl extra missing")
    from experiments.cli import main

    out = tmp_path / "out"
    with claim_folder(out):  # the other run (this process) holds the folder
        code = main([*argv, "--out", str(out)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2, err
        assert len(err) == 1 and f"--out {out}: in use by pid {os.getpid()}" in err[0], err
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written


def test_two_benchmarks_on_one_new_folder_one_wins(tmp_path):
    """Issue 19.5: both used to run and exit 0, the folder ending with the second's files."""
    out = tmp_path / "race"
    argv = [sys.executable, "-m", "experiments.cli", *BENCH, "--seeds", "4", "--out", str(out)]
    procs = [
        subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    done = [p.communicate(timeout=300) for p in procs]
    codes = [p.returncode for p in procs]
    assert sorted(codes) == [0, 2], (codes, [d[1][-500:] for d in done])
    loser = done[codes.index(2)][1].strip().splitlines()
    assert len(loser) == 1 and f"--out {out}" in loser[0], loser
    winner = done[codes.index(0)][0]
    assert f"outputs in {out}/" in winner
    meta = json.loads((out / "benchmark_meta.json").read_text())
    assert meta["complete"] and not (out / LOCK_NAME).exists()


# --------------------------------------------------------------------------- 19.6 orphans
def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            tree.setdefault(ppid, []).append(int(d.name))
    return tree


def _descendants(pid: int) -> set[int]:
    tree, out, todo = _children(), set(), [pid]
    while todo:
        for c in tree.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


@pytest.mark.skipif(not LINUX, reason="reads /proc")
def test_kill_9_of_a_process_benchmark_leaves_no_process_behind(tmp_path):
    """Issue 19.6: the forkserver, the resource tracker and the workers used to stay alive."""
    argv = [*BENCH[:-2], "--executor", "process", "--workers", "2", "--seeds", "200"]
    argv[argv.index("alpha=10")] = "alpha=10,alpha=7.3"  # two tasks: two workers
    proc = subprocess.Popen(
        [sys.executable, "-m", "experiments.cli", *argv, "--out", str(tmp_path / "b")],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    kids: set[int] = set()
    try:
        deadline = time.monotonic() + 240  # imports on a loaded machine
        while time.monotonic() < deadline and proc.poll() is None:
            kids = _descendants(proc.pid)
            if len(kids) >= 4:  # resource tracker, forkserver and its two workers
                break
            time.sleep(0.1)
        assert proc.poll() is None and len(kids) >= 4, kids
        time.sleep(0.5)  # the workers are inside their tasks
        kids |= _descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 15  # workers poll every 0.5 s
        alive = set(kids)
        while alive and time.monotonic() < deadline:
            alive = {k for k in alive if pid_alive(k)}
            time.sleep(0.1)
        assert not alive, [Path(f"/proc/{k}/cmdline").read_bytes()[:120] for k in alive]
    finally:
        for k in kids:  # never leave a process of this test behind
            if pid_alive(k):
                os.kill(k, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()


# --------------------------------------------------------------------------- 19.7 modes
@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_atomic_files_get_the_mode_of_the_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        path = write_text(tmp_path / "a.txt", "x")
        with atomic_dir(tmp_path / "ckpt") as tmp:
            write_text(tmp / "policy.json", "{}")
    finally:
        os.umask(old)
    for p in (path, tmp_path / "ckpt" / "policy.json"):
        assert p.stat().st_mode & 0o777 == 0o666 & ~umask, (p, oct(p.stat().st_mode))


def test_a_benchmark_writes_every_file_with_the_umask_mode(tmp_path):
    out = tmp_path / "b"
    res = subprocess.run(
        [sys.executable, "-m", "experiments.cli", *BENCH, "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=lambda: os.umask(0o022),
    )
    assert res.returncode == 0, res.stderr[-1000:]
    files = [p for p in out.rglob("*") if p.is_file()]
    assert {p.name for p in files} >= {"benchmark.csv", "benchmark.md", "benchmark_meta.json"}
    assert {oct(p.stat().st_mode & 0o777) for p in files} == {"0o644"}


#: temporaries a killed writer leaves: (name, is a directory)
TEMPORARIES = [
    (".best_rmse.tmp{pid}", True),
    (".best_rmse.old{pid}", True),
    (".run.json.{pid}.0123abcd.tmp", False),
]


@pytest.mark.parametrize(("name", "is_dir"), TEMPORARIES)
def test_stale_temporaries_of_a_dead_writer_are_removed(tmp_path, name, is_dir):
    dead, live = (tmp_path / name.format(pid=p) for p in (_dead_pid(), os.getpid()))
    for p in (dead, live):
        p.mkdir() if is_dir else p.write_text("half")
    with claim_folder(tmp_path):  # the next run in the folder
        pass
    assert not dead.exists() and live.exists()  # a live writer's temporary is kept
    shutil.rmtree(live) if is_dir else live.unlink()
    # the next writer of the same name cleans up too
    stale = tmp_path / "episodes" / name.format(pid=_dead_pid())
    stale.parent.mkdir()
    stale.mkdir() if is_dir else stale.write_text("half")
    target = "best_rmse" if "best_rmse" in name else "run.json"
    if is_dir:
        with atomic_dir(stale.parent / target) as tmp:
            (tmp / "x").write_text("1")
    else:
        write_text(stale.parent / target, "{}")
    assert sorted(p.name for p in stale.parent.iterdir()) == [target]


@pytest.mark.skipif(not HAS_RL, reason="rl extra missing")
def test_a_killed_training_leaves_no_temporary_after_the_next_run(tmp_path):
    out = tmp_path / "run"
    stale = out / f".best_rmse.tmp{_dead_pid()}"
    stale.mkdir(parents=True)
    (stale / "policy.pt").write_bytes(b"half")
    (out / "run.json").write_text(json.dumps({"status": "running"}))
    res = _cli(
        *HELD[2][1],
        "--eval-freq",
        "64",
        "--overwrite",
        "--out",
        str(out),
        "--export",
        str(tmp_path / "policy"),
    )
    assert res.returncode == 0, res.stderr[-2000:]
    leftovers = [p.name for p in out.rglob(".*")]
    assert leftovers == [], leftovers
    mode = 0o666 & ~_umask()  # what any new file gets
    for p in [out / "run.json", *(tmp_path / "policy").iterdir()]:
        assert p.stat().st_mode & 0o777 == mode, (p, oct(p.stat().st_mode))


def _umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old


# --------------------------------------------------------------------------- 19.8 git commit
def _git(cwd: Path, *args: str) -> None:
    subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


@pytest.mark.skipif(shutil.which("git") is None, reason="no git")
def test_the_commit_is_recorded_only_from_a_wedge_env_checkout(tmp_path):
    from importlib import metadata

    from experiments.benchmark import provenance

    version = metadata.version("wedge-env")
    # a user's own repository with the package installed into a .venv inside it
    user = tmp_path / "user"
    site = user / ".venv" / "lib" / "site-packages"
    shutil.copytree(ROOT / "experiments", site / "experiments")
    (user / "pyproject.toml").write_text('[project]\nname = "my-thesis"\n')
    _git(user, "init", "-q")
    _git(user, "-c", "user.name=u", "-c", "user.email=u@x", "add", "-A")
    _git(user, "-c", "user.name=u", "-c", "user.email=u@x", "commit", "-qm", "mine")
    for root in (site, user):  # the folder above the package, and the user's top level
        got = provenance.git_commit(root)
        assert got["commit"] is None and got["source"] == "installed", (root, got)
        assert got["version"] == version
    # a checkout that calls itself wedge-env but does not track the package is not one either
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "pyproject.toml").write_text('[project]\nname = "wedge-env"\n')
    _git(fake, "init", "-q")
    _git(fake, "-c", "user.name=u", "-c", "user.email=u@x", "add", "-A")
    _git(fake, "-c", "user.name=u", "-c", "user.email=u@x", "commit", "-qm", "x")
    assert provenance.git_commit(fake)["commit"] is None
    # no git at all
    assert provenance.git_commit(tmp_path)["source"] == "installed"


@pytest.mark.skipif(shutil.which("git") is None, reason="no git")
def test_this_checkout_records_its_commit():
    from experiments.benchmark import provenance

    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    if head.returncode != 0:
        pytest.skip("not running from a git checkout")
    got = provenance.git_commit()
    assert got["source"] == "git" and got["commit"] == head.stdout.strip()
    assert isinstance(got["dirty"], bool)
