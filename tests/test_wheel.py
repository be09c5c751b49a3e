"""The wheel is complete: built from the sources, installed in a fresh venv outside the repository,
it loads every shipped policy (the repository is not on ``sys.path`` there)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP = shutil.ignore_patterns(
    ".git", ".venv", "build", "dist", "*.egg-info", "results", "runs", "__pycache__", ".*cache*"
)

PROBE = """
import json, sys
from pathlib import Path
import numpy as np
import agents, wedge_env
from agents import load_policy, shipped_policies
from agents.policy import POLICY_ROOT, VARIANTS
root = Path(sys.argv[1]).resolve()
loaded = []
for variant in VARIANTS:
    for env_id in shipped_policies(variant):
        name = f"{variant}/{env_id}"
        ctrl = load_policy(name)
        a = ctrl.act(np.zeros(ctrl.spec.obs_dim))
        assert np.isfinite(a).all(), name
        loaded.append(name)
print(json.dumps({
    "agents": agents.__file__, "wedge_env": wedge_env.__file__, "policy_root": str(POLICY_ROOT),
    "loaded": loaded, "repo_on_path": any(Path(p or ".").resolve() == root for p in sys.path),
}))
"""


@pytest.mark.slow
def test_wheel_installs_outside_the_repo_with_every_shipped_policy(tmp_path):
    # no PYTHONPATH: pip would take the repository's metadata for an installed wedge-env
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=SKIP)
    wheels = tmp_path / "wheels"
    pip = [sys.executable, "-m", "pip"]
    build = [*pip, "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(src)]
    subprocess.run(build, check=True, cwd=tmp_path, capture_output=True, timeout=600, env=env)
    (wheel,) = wheels.glob("wedge_env-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
    assert any(n.endswith("dist-info/licenses/LICENSE") for n in names)
    shipped = sorted(
        str(p.relative_to(ROOT)) for p in (ROOT / "agents" / "policies").rglob("policy.*")
    )
    assert shipped and set(shipped) <= set(names), sorted(set(shipped) - set(names))

    venv = tmp_path / "venv"
    subprocess.run([sys._base_executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    install = [*pip, "--python", str(py), "install", "--no-deps", "-q", str(wheel)]
    subprocess.run(install, check=True, cwd=tmp_path, capture_output=True, timeout=600, env=env)
    # the dependencies (numpy, gymnasium, ...) come from this venv's site-packages as a plain
    # path entry: its .pth files (the editable install of the repository) are not executed
    site = Path(
        subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
            capture_output=True,
            text=True,
            check=True,
            env=env,
        ).stdout.strip()
    )
    (site / "deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    res = subprocess.run(
        [str(py), "-I", "-c", PROBE, str(ROOT)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    info = json.loads(res.stdout.strip().splitlines()[-1])
    assert not info["repo_on_path"]
    for key in ("agents", "wedge_env", "policy_root"):
        assert Path(info[key]).is_relative_to(venv), info
    n_shipped = len([p for p in shipped if p.endswith("policy.json")])
    assert len(info["loaded"]) == n_shipped and "ppo-1ms/WedgeClutch-v0" in info["loaded"]
    assert "plain/WedgeClutchUnstable-v1" in info["loaded"]
