"""Smoke test: the package imports without torch or casadi."""

import subprocess
import sys


def test_import_does_not_pull_heavy_deps():
    code = (
        "import sys, wedge_env; "
        "heavy = ('torch', 'casadi', 'stable_baselines3', 'matplotlib'); "
        "bad = [m for m in heavy if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
