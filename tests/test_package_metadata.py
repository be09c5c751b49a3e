"""The sdist carries the docs the README links to, and the package metadata's long description
(README.md as the package index shows it, without the repository) links only to absolute URLs
or in-page anchors: images under the raw GitHub address, files on GitHub."""

from __future__ import annotations

import email
import os
import re
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RAW = "https://raw.githubusercontent.com/wedge-env/wedge-env/main/"
BLOB = "https://github.com/wedge-env/wedge-env/blob/main/"
_SKIP = shutil.ignore_patterns(
    ".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", ".*cache*"
)


def _skip(folder: str, names: list[str]) -> set[str]:
    """What not to copy: the venv, caches and build folders, and the top-level run outputs."""
    top = {"results", "runs"} if Path(folder) == ROOT else set()
    return set(_SKIP(folder, names)) | (top & set(names))


#: the files the README links to that are no Python package data
DOCS = ("docs/model.md", "docs/task.md", "agents/README.md", "README.md", "LICENSE")
_LINK = re.compile(r"(!?)\[[^\]]*\]\(([^)\s]+)\)")


def _build(kind: str, src: Path, out: Path) -> Path:
    """Build the sdist or wheel of ``src`` into ``out`` with this venv's setuptools."""
    code = f"from setuptools import build_meta as b; print(b.build_{kind}({str(out)!r}))"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=src, capture_output=True, text=True, env=env, timeout=600
    )
    assert res.returncode == 0, res.stderr[-3000:]
    return out / res.stdout.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(sdist names, wheel names, wheel METADATA message): the wheel is built from the unpacked
    sdist, as pip does."""
    tmp = tmp_path_factory.mktemp("dist")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=_skip)
    sdist = _build("sdist", src, tmp / "sdist")
    with tarfile.open(sdist) as tf:
        names = [n.split("/", 1)[1] for n in tf.getnames() if "/" in n]
        tf.extractall(tmp / "unpacked", filter="data")
    (unpacked,) = (tmp / "unpacked").iterdir()
    wheel = _build("wheel", unpacked, tmp / "wheel")
    with zipfile.ZipFile(wheel) as zf:
        in_wheel = zf.namelist()
        (meta,) = [n for n in in_wheel if n.endswith(".dist-info/METADATA")]
        message = email.message_from_bytes(zf.read(meta))
    return names, in_wheel, message


def test_sdist_ships_the_linked_docs(built):
    names, in_wheel, _ = built
    want = {*DOCS, *(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))}
    assert want <= set(names), sorted(want - set(names))
    assert "docs/results/benchmark/tracking_highlights.png" in names
    assert "agents/README.md" in in_wheel  # beside the package it describes


def test_long_description_links_are_absolute(built):
    *_, message = built
    assert message["Description-Content-Type"].startswith("text/markdown")
    text = message.get_payload()
    assert text.startswith("# wedge-env")
    links = _LINK.findall(re.sub(r"```.*?```", "", text, flags=re.S))
    assert len(links) > 10, links  # the parser sees the README's links
    for is_image, target in links:
        if target.startswith("#"):
            continue
        assert target.startswith(RAW if is_image else (BLOB, "https://")), target
        if target.startswith((RAW, BLOB)):  # it names a file of the repository
            path = target.removeprefix(RAW).removeprefix(BLOB).split("#")[0]
            assert (ROOT / path).exists(), target
    # the clone's README keeps them relative (they work there and on GitHub)
    assert "](docs/task.md" in (ROOT / "README.md").read_text()
    assert f"]({BLOB}docs/task.md" in text
    assert "Homepage, https://github.com/wedge-env/wedge-env" in message.get_all("Project-URL")
