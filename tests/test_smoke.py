"""Smoke test: the package imports without torch or casadi."""

import subprocess
import sys


def test_import_does_not_pull_heavy_deps():
    code = (
        "import sys, wedge_env; "
        "heavy = ('torch', 'casadi', 'stable_baselines3', 'matplotlib', 'ray', 'scipy.linalg'); "
        "bad = [m for m in heavy if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_scipy_linalg_is_imported_only_when_a_discretisation_is_built():
    code = (
        "import sys, wedge_env; "
        "assert 'scipy.linalg' not in sys.modules; "
        "wedge_env.Discretisation(wedge_env.WedgeClutchParams()); "
        "assert 'scipy.linalg' in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
