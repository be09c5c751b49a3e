"""``import wedge_env`` stays light: no optional extras, no plotting, no scipy.linalg."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: never loaded by ``import wedge_env`` (the extras and plotting)
EXTRAS = ("torch", "casadi", "stable_baselines3", "sb3_contrib", "ray", "matplotlib", "yaml")


def _loaded(code: str, names: tuple[str, ...]) -> list[str]:
    """Which of ``names`` are in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    report = f"print(json.dumps([m for m in {list(names)!r} if m in sys.modules]))"
    probe = f"{code}\nimport sys, json\n{report}"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_wedge_env_loads_no_extra_and_no_plotting():
    code = (
        f"import wedge_env, wedge_env.render\nassert wedge_env.__file__.startswith({str(ROOT)!r})"
    )
    assert _loaded(code, EXTRAS) == []


def test_making_and_stepping_an_env_loads_no_extra_and_no_plotting():
    code = (
        "import gymnasium as gym, numpy as np\n"
        "env = gym.make('wedge_env:WedgeClutchRandom-v0')\n"
        "env.reset(seed=0)\n"
        "env.step(np.zeros(1, np.float32))\n"
    )
    assert _loaded(code, EXTRAS) == []


def test_the_probe_sees_what_is_loaded():
    """The check itself can fail: rendering a frame does load matplotlib."""
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('wedge_env:WedgeClutch-v0', render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "env.render()\n"
    )
    assert _loaded(code, ("matplotlib",)) == ["matplotlib"]


def test_import_wedge_env_does_not_load_scipy_linalg():
    assert _loaded("import wedge_env", ("scipy.linalg",)) == []


def test_scipy_linalg_is_imported_only_when_a_discretisation_is_built():
    code = "import wedge_env\nwedge_env.Discretisation(wedge_env.WedgeClutchParams())"
    assert _loaded(code, ("scipy.linalg",)) == ["scipy.linalg"]


def test_agents_and_mpc_do_not_import_each_other():
    """``agents`` and ``mpc`` build on ``wedge_env``, never on each other."""
    assert _loaded("import agents", ("mpc", "casadi")) == []
    assert _loaded("import mpc", ("agents", "torch", "stable_baselines3")) == []
