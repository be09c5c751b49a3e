"""With CI=true a missing optional dependency fails the run instead of skipping (conftest)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

_TESTS = """
import pytest

def test_runs():
    assert True

def test_skips_inside():
    pytest.importorskip("no_such_module_for_wedge_env_tests")

def test_plain_skip_stays_a_skip():
    pytest.skip("not an import")
"""
_MODULE = 'import pytest\npytest.importorskip("no_such_module_for_wedge_env_tests")\n'


def _run(tmp_path: Path, ci: bool, module_skip: bool) -> subprocess.CompletedProcess:
    shutil.copy(Path(__file__).parent / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_a.py").write_text(_TESTS)
    if module_skip:
        (tmp_path / "test_b.py").write_text(_MODULE)
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci:
        env["CI"] = "true"
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs", str(tmp_path)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )


@pytest.mark.parametrize("ci", [False, True])
def test_import_skips_in_tests_fail_only_on_ci(tmp_path, ci):
    out = _run(tmp_path, ci, module_skip=False)
    last = out.stdout.strip().splitlines()[-1]
    if ci:
        assert out.returncode == 1, out.stdout
        assert "1 failed" in last and "1 passed" in last and "1 skipped" in last, last
    else:
        assert out.returncode == 0, out.stdout
        assert "1 passed" in last and "2 skipped" in last, last


def test_a_module_skipped_for_a_missing_import_stops_the_ci_run(tmp_path):
    out = _run(tmp_path, True, module_skip=True)
    assert out.returncode != 0
    assert "ERROR collecting test_b.py" in out.stdout and "could not import" in out.stdout
    assert _run(tmp_path, False, module_skip=True).returncode == 0
