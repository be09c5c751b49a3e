"""Every example of the README and the docs/ pages runs: each ```python block as a script and
each ```sh block as a shell script, in a scratch folder, with this venv's ``python`` and
``wedge-env`` first on the PATH. A block that takes minutes (a benchmark, a training) is
marked on the line before its fence with ``<!-- example: not run (reason) -->``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: the fence languages run, and how
RUNNERS = {"python": [sys.executable, "-c"], "sh": ["bash", "-euo", "pipefail", "-c"]}
_FENCE = re.compile(r"^```(?P<lang>[\w-]*)[^\n]*\n(?P<body>.*?)^```\s*$", re.M | re.S)
_SKIP = re.compile(r"<!-- example: not run \((?P<reason>[^)]+)\) -->\s*$")


def blocks(text: str) -> list[tuple[int, str, str, str | None]]:
    """(line, language, code, reason not run or None) of every fenced block of ``text``."""
    out = []
    for m in _FENCE.finditer(text):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        skip = _SKIP.search(before)
        line = text.count("\n", 0, m.start()) + 1
        out.append((line, m["lang"], m["body"], skip["reason"] if skip else None))
    return out


def _cases() -> list:
    return list(_iter_cases())


def _iter_cases():
    for page in PAGES:
        for line, lang, code, reason in blocks(page.read_text()):
            name = f"{page.relative_to(ROOT)}:{line}"
            marks = [pytest.mark.skip(reason=f"marked not run: {reason}")] if reason else []
            yield pytest.param(lang, code, id=name, marks=marks)


def test_the_parser_sees_fences_and_markers():
    text = (
        "intro\n```python\nprint(1)\n```\n\n<!-- example: not run (long) -->\n```sh\nsleep 1\n```\n"
        "```sh\necho a\n```\n"
    )
    assert blocks(text) == [
        (2, "python", "print(1)\n", None),
        (7, "sh", "sleep 1\n", "long"),
        (10, "sh", "echo a\n", None),
    ]
    readme = blocks((ROOT / "README.md").read_text())
    assert sum(r is None and lang == "python" for _, lang, _, r in readme) >= 3
    assert sum(r is None and lang == "sh" for _, lang, _, r in readme) >= 1


@pytest.mark.parametrize(("lang", "code"), _cases())
def test_example_runs(lang, code, tmp_path):
    assert lang in RUNNERS, f"a ```{lang} block: mark it not run or use one of {list(RUNNERS)}"
    bin_dir = str(Path(sys.executable).parent)
    env = dict(os.environ, PATH=bin_dir + os.pathsep + os.environ.get("PATH", ""))
    env["MPLBACKEND"] = "Agg"
    res = subprocess.run(
        [*RUNNERS[lang], code], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=900
    )
    assert res.returncode == 0, f"exit {res.returncode}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
