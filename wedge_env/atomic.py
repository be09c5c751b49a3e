"""Atomic output for every writer of the project (run folders, benchmark results, exported
policies): a file or a directory appears complete or not at all (temporary beside it + rename),
and an output folder is claimed by one run at a time (:func:`claim_folder`).

Files get the mode the user's umask gives any new file (0644 under umask 022). Temporaries
carry the writer's pid; those of a dead process are removed by the next writer of the same
name and by the next run that claims the folder. Standard library only; nothing in
:mod:`wedge_env` imports it at start-up.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import json
import os
import re
import secrets
import shutil
import socket
from collections.abc import Callable, Iterator
from pathlib import Path

try:  # the lock is held by the kernel where it can be (POSIX); else the pid decides
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

#: the marker of a run holding its output folder (:func:`claim_folder`)
LOCK_NAME = ".wedge-env.lock"
#: temporaries of :func:`atomic_path` (``.<name>.<pid>.<random>.tmp``) and :func:`atomic_dir`
#: (``.<name>.tmp<pid>``, ``.<name>.old<pid>``): the pid of the writer
_TEMP = re.compile(r"^\..+?(?:\.(\d+)\.[0-9a-f]{8}\.tmp|\.(?:tmp|old)(\d+))$")


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this machine (a zombie counts as dead)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    try:  # Linux: a killed process stays a zombie until its parent reaps it
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as f:
            return f.read().rsplit(")", 1)[-1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def _temp_pid(name: str) -> int | None:
    m = _TEMP.match(name)
    return None if m is None else int(m.group(1) or m.group(2))


def clean_stale_temporaries(folder: str | Path, prefix: str = "") -> list[Path]:
    """Remove the temporaries in ``folder`` (names starting with ``.<prefix>``) whose writer
    process is dead; returns what was removed."""
    removed = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for p in entries:
        pid = _temp_pid(p.name)
        if pid is None or not p.name.startswith(f".{prefix}") or pid_alive(pid):
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p)
    return removed


def _new_file(folder: Path, name: str) -> Path:
    """A new empty file ``.<name>.<pid>.<random>.tmp`` in ``folder``, created with the mode the
    umask gives (``mkstemp`` would give 0600)."""
    while True:
        tmp = folder / f".{name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return tmp


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yields a fresh temporary file path beside ``path`` (its folder is created); renamed onto
    ``path`` if the block succeeds, removed otherwise."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_temporaries(path.parent, path.name + ".")
    tmp = _new_file(path.parent, path.name)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_atomic(path: str | Path, write: Callable[[Path], None]) -> Path:
    """``write(tmp)`` into a temporary file beside ``path``, then rename it to ``path``."""
    with atomic_path(path) as tmp:
        write(tmp)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    return write_atomic(path, lambda tmp: tmp.write_text(text))


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yields a fresh temporary directory; on success it replaces the directory ``path``.

    Between the two renames only the old or the new complete directory exists (never a mix);
    an interrupted block leaves the old directory untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_temporaries(path.parent, path.name + ".")
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    old = path.with_name(f".{path.name}.old{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        yield tmp
        if path.exists():
            os.replace(path, old)
        os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)


# --------------------------------------------------------------------------- folder claims
class FolderError(ValueError):
    """An output folder cannot be used (not a directory, cannot be created, busy)."""


class FolderBusy(FolderError):
    """Another live run holds the output folder."""


def folder_entries(path: str | Path) -> list[Path]:
    """The entries of ``path`` other than the run lock (``[]`` if it is not a directory)."""
    try:
        return [p for p in Path(path).iterdir() if p.name != LOCK_NAME]
    except (NotADirectoryError, FileNotFoundError):
        return []


def _describe(holder: dict) -> str:
    return (
        f"pid {holder.get('pid')} on {holder.get('host')}, started {holder.get('started_utc')}"
        if holder
        else "another run"
    )


class FolderClaim:
    """The claim of one run on its output folder (:func:`claim_folder`)."""

    def __init__(self, path: Path, fd: int, created: bool) -> None:
        self.path = path
        self.lock = path / LOCK_NAME
        self._fd: int | None = fd
        self._created = created

    def release(self) -> None:
        """Remove the marker (and the folder, if this claim created it and it stayed empty)."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            if os.stat(self.lock).st_ino == os.fstat(self._fd).st_ino:
                self.lock.unlink()
        os.close(self._fd)
        self._fd = None
        if self._created:
            with contextlib.suppress(OSError):
                self.path.rmdir()  # only if empty

    def __enter__(self) -> FolderClaim:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _read_holder(lock: Path) -> dict:
    try:
        doc = json.loads(lock.read_text())
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _try_lock(fd: int) -> bool:
    if fcntl is None:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            return False
        raise
    return True


def claim_folder(path: str | Path, option: str = "--out") -> FolderClaim:
    """Claim the output folder ``path`` for this process until :meth:`FolderClaim.release`
    (or the end of a ``with`` block); the folder is created if needed.

    The claim is the file ``LOCK_NAME`` in the folder, created with ``O_EXCL`` and holding
    pid, host and start time (and, on POSIX, an ``flock`` the kernel drops when the process
    dies). A marker whose process is dead is stale: the next run takes it over (and removes
    the dead run's temporaries). :class:`FolderBusy` names the folder and its live holder;
    :class:`FolderError` naming ``option`` if the folder cannot be created."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FolderError(f"{option} {path}: exists and is not a directory")
    created = not path.exists()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FolderError(f"{option} {path}: cannot create ({exc.strerror or exc})") from None
    lock = path / LOCK_NAME
    me = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    for _ in range(20):
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            fd = _take_over(lock)
            if fd is None:
                holder = _read_holder(lock)
                if not lock.exists():
                    continue  # released meanwhile: try again
                raise FolderBusy(
                    f"{option} {path}: in use by {_describe(holder)} (marker {lock}); wait "
                    "for that run to finish or choose another folder"
                ) from None
        except OSError as exc:
            raise FolderError(f"{option} {path}: cannot write ({exc.strerror or exc})") from None
        if not _try_lock(fd):  # a taker-over got the kernel lock first
            os.close(fd)
            continue
        try:  # the file may have been released and removed before our lock: try again
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        claim = FolderClaim(path, fd, created)
        clean_stale_temporaries(path)
        for sub in folder_entries(path):  # e.g. episodes/, best_rmse/
            if sub.is_dir() and not sub.is_symlink():
                clean_stale_temporaries(sub)
        return claim
    raise FolderBusy(f"{option} {path}: could not claim the folder (contended)")


def _take_over(lock: Path) -> int | None:
    """An fd of the existing marker if its holder is dead (stale), else None. Where ``flock``
    exists the kernel's lock decides (a recycled pid cannot keep a dead run's claim); else the
    recorded pid on this host."""
    try:
        fd = os.open(lock, os.O_RDWR)
    except FileNotFoundError:
        return None
    if fcntl is not None:
        if _try_lock(fd):
            return fd
    else:  # pragma: no cover - Windows
        holder = _read_holder(lock)
        pid = holder.get("pid")
        if holder.get("host") == socket.gethostname() and isinstance(pid, int):
            if pid == os.getpid() or not pid_alive(pid):
                return fd
    os.close(fd)
    return None
