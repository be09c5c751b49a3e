"""Provenance of a benchmark run: package versions and the git commit."""

from __future__ import annotations

import platform
import subprocess
import tomllib
from importlib import metadata
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[2]
#: the distribution name in this project's pyproject.toml
DIST_NAME = "wedge-env"

_PACKAGES = (
    "wedge-env",
    "numpy",
    "scipy",
    "gymnasium",
    "casadi",
    "torch",
    "stable-baselines3",
    "matplotlib",
    "tqdm",
)


def package_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _installed_version() -> str | None:
    try:
        return metadata.version(DIST_NAME)
    except metadata.PackageNotFoundError:
        return None


def git_commit(root: str | Path = REPO_ROOT) -> dict[str, Any]:
    """HEAD commit of the wedge-env checkout the package runs from, and whether its work tree
    differs from it; ``source`` says where the answer comes from.

    The commit is recorded only when ``root`` (the folder above the package) is the top level of
    a git work tree whose ``pyproject.toml`` names ``wedge-env`` and which tracks this package
    (``experiments/benchmark/provenance.py``); an installed package (say in a ``.venv`` inside a
    user's own repository) records the installed version instead (``commit`` and ``dirty`` None)."""
    root = Path(root)

    def git(*args: str) -> str | None:
        try:
            res = subprocess.run(
                ["git", *args], cwd=root, capture_output=True, text=True, timeout=10
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return res.stdout.strip() if res.returncode == 0 else None

    installed = {"commit": None, "dirty": None, "source": "installed", "version": None}
    top = git("rev-parse", "--show-toplevel")
    if top is None or not _same_dir(Path(top), root) or not _is_wedge_env(root):
        return {**installed, "version": _installed_version()}
    if git("ls-files", "--error-unmatch", "experiments/benchmark/provenance.py") is None:
        return {**installed, "version": _installed_version()}
    status = git("status", "--porcelain", "--untracked-files=no")
    return {
        "commit": git("rev-parse", "HEAD"),
        "dirty": None if status is None else bool(status),
        "source": "git",
        "version": _installed_version(),
    }


def _same_dir(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return False


def _is_wedge_env(root: Path) -> bool:
    """Whether ``root/pyproject.toml`` is this project's (``[project] name = "wedge-env"``)."""
    try:
        doc = tomllib.loads((root / "pyproject.toml").read_text())
    except (OSError, ValueError):
        return False
    project = doc.get("project")
    return isinstance(project, dict) and project.get("name") == DIST_NAME
