"""A benchmark run's output folder: atomic writes, metadata first, one file per finished task.

Layout: ``benchmark_meta.json`` (written first with ``"complete": false``, rewritten with
``"complete": true`` at the very end), ``episodes/<task>.json`` + ``.npz`` (each finished task:
its rows and notes, its compute times and trace; the json is written last, so it marks the task
done), then ``benchmark.csv`` (rewritten as tasks arrive), the tables and the plots. Every file
is written to a temporary name and renamed, so an interrupted run never leaves a half-written
file, and ``resume`` skips the tasks whose files exist. Files are read back with the project's
bounded loaders (:mod:`wedge_env.files`): nothing is unpickled, env ids are checked.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from wedge_env.atomic import folder_entries, write_atomic
from wedge_env.atomic import write_text as write_text_atomic
from wedge_env.files import read_json, read_npz

from .runner import Result, Task, TaskResult, Trace

META = "benchmark_meta.json"
EPISODES = "episodes"
#: files a run writes (``--overwrite`` removes these and nothing else)
OUTPUT_GLOBS = (META, "benchmark.csv", "success_map.csv", "controllers.csv", "benchmark.md")
OUTPUT_GLOBS += ("tracking_*.png", "metric_by_angle.png", "success_map.png")


class FolderInUse(ValueError):
    """The output folder holds another run (use ``--overwrite`` or ``--resume``)."""


def _file_stem(task: Task) -> str:
    return hashlib.sha1(task.key.encode()).hexdigest()[:20]


class RunFolder:
    """The output folder of one benchmark run (module docstring)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.episodes = self.path / EPISODES

    # ------------------------------------------------------------------ lifecycle
    def prepare(self, config: dict[str, Any], overwrite: bool, resume: bool) -> None:
        """Create the folder, or check it may be used: an existing non-empty folder needs
        ``overwrite`` (its run's files are removed) or ``resume`` (same configuration)."""
        if overwrite and resume:
            raise ValueError("--overwrite and --resume exclude each other")
        if self.path.exists() and not self.path.is_dir():
            raise ValueError(f"--out {self.path}: not a directory")
        busy = bool(folder_entries(self.path))  # the run's own claim marker does not count
        if resume and not busy:
            raise FolderInUse(f"--resume: {self.path} holds no run to resume (no {META})")
        if busy and resume:
            old = self.read_meta()
            if old is None:
                raise FolderInUse(f"--resume: {self.path} holds no {META} to resume")
            if old.get("config") != config:
                raise FolderInUse(
                    f"--resume: {self.path} holds a run with another configuration; use the "
                    "same options, or --overwrite"
                )
            return
        if busy and not overwrite:
            raise FolderInUse(
                f"--out {self.path} is not empty; pass --overwrite to replace its benchmark "
                "files or --resume to finish the run in it"
            )
        if busy:
            for pattern in OUTPUT_GLOBS:
                for f in self.path.glob(pattern):
                    f.unlink()
            shutil.rmtree(self.episodes, ignore_errors=True)
        self.path.mkdir(parents=True, exist_ok=True)

    def read_meta(self) -> dict[str, Any] | None:
        """The run's metadata, ``None`` if there is none; a file that is not a safe JSON object
        (:func:`wedge_env.files.read_json`) raises :class:`FolderInUse` naming it."""
        path = self.path / META
        if not path.is_file():
            return None
        try:
            return read_json(path, "benchmark metadata file")
        except ValueError as exc:
            raise FolderInUse(str(exc)) from None

    def write_meta(self, meta: dict[str, Any]) -> Path:
        path = self.path / META
        write_text_atomic(path, json.dumps(meta, indent=2, default=str))
        return path

    # ------------------------------------------------------------------ tasks
    def save(self, res: TaskResult) -> None:
        """Store a finished task: arrays first, the json (the completion mark) last."""
        stem = _file_stem(res.task)
        arrays: dict[str, np.ndarray] = {}
        for k, r in enumerate(res.results):
            arrays[f"compute_s_{k}"] = r.compute_s
            if r.solver_cpu_s is not None:
                arrays[f"solver_cpu_s_{k}"] = r.solver_cpu_s
            if r.record is not None:
                for name in ("t", "force", "reference", "current"):
                    arrays[f"trace_{name}_{k}"] = getattr(r.record, name)
        doc = {
            "key": res.task.key,
            "note": res.note,
            "rows": [r.row for r in res.results],
            "terminations": [
                None if r.record is None else r.record.termination for r in res.results
            ],
        }
        write_atomic(self.episodes / f"{stem}.npz", lambda p: _savez(p, arrays))
        write_text_atomic(self.episodes / f"{stem}.json", json.dumps(doc))

    def load(self, task: Task) -> TaskResult | None:
        """The stored result of ``task``, ``None`` if it has not finished."""
        stem = _file_stem(task)
        path = self.episodes / f"{stem}.json"
        if not path.is_file():
            return None
        try:
            doc = read_json(path, "benchmark episode file")
            if doc.get("key") != task.key:
                return None
            arrays = read_npz(
                path.with_suffix(".npz"), None, "benchmark episode file", finite=False
            )
        except (ValueError, FileNotFoundError) as exc:
            raise FolderInUse(f"--resume: {exc}") from None
        results = []
        for k, (row, term) in enumerate(zip(doc["rows"], doc["terminations"], strict=True)):
            trace = None
            if term is not None:
                t, f, ref, cur = (
                    arrays[f"trace_{n}_{k}"] for n in ("t", "force", "reference", "current")
                )
                trace = Trace(t, f, ref, cur, term)
            results.append(
                Result(
                    row["controller"],
                    row["scenario"],
                    int(row["seed"]),
                    row,
                    arrays[f"compute_s_{k}"],
                    trace,
                    arrays.get(f"solver_cpu_s_{k}"),
                )
            )
        return TaskResult(task, results, doc["note"])


def _savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    with path.open("wb") as f:
        np.savez(f, **arrays)
