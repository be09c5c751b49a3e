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


ROOT = Path(__file__).resolve().parents[1]
#: the distribution of each module a test may skip on (``pytest.importorskip``)
DISTRIBUTIONS = {
    "casadi": "casadi",
    "torch": "torch",
    "stable_baselines3": "stable-baselines3",
    "sb3_contrib": "sb3-contrib",
    "yaml": "pyyaml",
    "hypothesis": "hypothesis",
    "rl_zoo3": "rl-zoo3",
    "ray": "ray",
}


def _extra_packages(extras: set[str]) -> set[str]:
    """The distribution names the extras install (``all`` and its nested extras expanded)."""
    import re
    import tomllib

    table = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    opt = table["optional-dependencies"]
    names, todo = set(), list(extras)
    while todo:
        for req in opt[todo.pop()]:
            name = re.split(r"[\[=<>!~ ;]", req, maxsplit=1)[0].lower()
            if name == "wedge-env":
                todo += re.search(r"\[(.*)\]", req).group(1).split(",")
            else:
                names.add(name)
    names |= {re.split(r"[\[=<>!~ ;]", r, maxsplit=1)[0].lower() for r in table["dependencies"]}
    return names


def test_ci_installs_and_requires_every_module_a_test_skips_on():
    """Issue 23: the Ray test was skipped on CI (``[all]`` lacks ``[ray]``). Every third-party
    module a test skips on is required by conftest on CI and installed by the Makefile."""
    import re

    from conftest import OPTIONAL

    skipped = set()
    for path in (ROOT / "tests").glob("*.py"):
        skipped |= set(re.findall(r'importorskip\("([A-Za-z_0-9]+)', path.read_text()))
    skipped -= {"agents", "mpc", "wedge_env", "experiments", "no_such_module_for_wedge_env_tests"}
    skipped -= {"matplotlib"}  # a core dependency
    assert "ray" in skipped and skipped <= set(OPTIONAL), sorted(skipped - set(OPTIONAL))
    (line,) = re.findall(
        r'pip install --quiet -e "\.\[([a-z,]+)\]"', (ROOT / "Makefile").read_text()
    )
    installed = _extra_packages(set(line.split(",")))
    assert {DISTRIBUTIONS[m] for m in OPTIONAL} <= installed, sorted(installed)
