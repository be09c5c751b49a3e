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


def _run(tmp_path: Path, ci: bool) -> subprocess.CompletedProcess:
    shutil.copy(Path(__file__).parent / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_a.py").write_text(_TESTS)
    (tmp_path / "test_b.py").write_text(_MODULE)
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci:
        env["CI"] = "true"
    return subprocess.run(
        [
            *(
                sys.executable,
                "-m",
                "pytest",
                "-q",
                "-p",
                "no:cacheprovider",
                "-p",
                "no:hypothesis",
            ),
            *("--continue-on-collection-errors", str(tmp_path)),
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )


@pytest.mark.parametrize("ci", [False, True])
def test_import_skips_fail_only_on_ci(tmp_path, ci):
    out = _run(tmp_path, ci)
    last = out.stdout.strip().splitlines()[-1]
    if ci:  # the module-level skip is a collection error, the test-level one a failure
        assert out.returncode == 1, out.stdout
        assert "ERROR collecting test_b.py" in out.stdout and "could not import" in out.stdout
        assert "1 failed" in last and "1 passed" in last and "1 skipped" in last, last
        assert "1 error" in last, last
    else:
        assert out.returncode == 0, out.stdout
        assert "1 passed" in last and "3 skipped" in last, last
