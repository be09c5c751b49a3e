"""The wheel is complete: built from the sources, installed in a fresh venv outside the repository,
it loads every shipped policy (the repository is not on ``sys.path`` there); installed with its
``[all,ray]`` extras, the console script works as a user calls it (issue 23)."""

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


#: no PYTHONPATH: pip would take the repository's metadata for an installed wedge-env
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
PIP = [sys.executable, "-m", "pip"]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel built from a copy of the sources."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=SKIP)
    wheels = tmp / "wheels"
    build = [*PIP, "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(src)]
    subprocess.run(build, check=True, cwd=tmp, capture_output=True, timeout=600, env=ENV)
    (path,) = wheels.glob("wedge_env-*.whl")
    return path


@pytest.mark.slow
def test_wheel_installs_outside_the_repo_with_every_shipped_policy(tmp_path, wheel):
    env, pip = ENV, PIP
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


def _user(venv: Path, tmp_path: Path, *argv: str, timeout: float = 600):
    """``wedge-env argv`` of the venv, run from a folder outside the repository."""
    return subprocess.run(
        [str(venv / "bin" / "wedge-env"), *argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**ENV, "MPLBACKEND": "Agg"},
    )


@pytest.mark.slow
def test_wheel_with_all_extras_works_as_users_call_it(tmp_path, wheel):
    """Issue 23 items 1-4 from the installed wheel (``pip install "wedge-env[all,ray]"`` in a
    fresh venv, the dependencies installed by pip, not borrowed): ``evaluate --policy`` on a -v1
    id, a policy that does not fit refused in one line, ``run_episode`` refusing a -v1 policy on
    a -v0 env, gymnasium's sync and async vector envs through a termination, and a sweep on a
    -v1 id with the Ray executor that ends without SB3's warning. About 3-5 min, most of it pip
    installing torch and ray from its cache."""
    venv = tmp_path / "venv"
    subprocess.run([sys._base_executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    install = [*PIP, "--python", str(py), "install", "-q", f"{wheel}[all,ray]"]
    res = subprocess.run(
        install, cwd=tmp_path, capture_output=True, text=True, timeout=1800, env=ENV
    )
    assert res.returncode == 0, res.stderr[-3000:]

    def cli(line: str) -> subprocess.CompletedProcess:
        return _user(venv, tmp_path, *line.split())

    # 2 + 3: a SAC policy under --controller ppo on a -v1 id, named in the output
    res = cli(
        "evaluate --env WedgeClutch-v1 --controller ppo --policy sac/WedgeClutch-v1 --seeds 2"
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.startswith("ppo (policy sac/WedgeClutch-v1) on WedgeClutch-v1"), res.stdout
    assert "success 100%" in res.stdout
    # 2: a bare id is the residual controller's own variant
    res = cli(
        "evaluate --env WedgeClutchUnstable-v1 --controller ppo-residual-1ms "
        "--policy WedgeClutchUnstable-v0 --seeds 1"
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert "(policy residual/WedgeClutchUnstable-v0)" in res.stdout
    # 3: a mismatch refused before the first step, one line naming both
    res = cli("evaluate --env WedgeClutch-v1 --controller pi --env-kwarg observation=sensors")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    probe = (
        "import gymnasium as gym, wedge_env\n"
        "from agents import load_policy\n"
        "from wedge_env.rollout import run_episode\n"
        "try:\n"
        "    run_episode(gym.make('WedgeClutch-v0'), load_policy('plain/WedgeClutch-v1'), 0)\n"
        "except ValueError as exc:\n"
        "    print(exc)\n"
    )
    res = subprocess.run(
        [str(py), "-c", probe], cwd=tmp_path, capture_output=True, text=True, timeout=300, env=ENV
    )
    assert "plain/WedgeClutch-v1 needs observation (13,)" in res.stdout, res.stderr[-3000:]
    assert "env WedgeClutch-v0 gives observation (9,)" in res.stdout

    # 1: gymnasium's own sync and async vector envs through a termination inside a decision
    probe = (
        "import gymnasium as gym, numpy as np\n"
        "for mode in ('sync', 'async'):\n"
        "    env = gym.make_vec('wedge_env:WedgeClutchUnstable-v1', 2, vectorization_mode=mode)\n"
        "    env.reset(seed=0)\n"
        "    for _ in range(150):\n"
        "        _, _, term, _, info = env.step(np.array([[1.0], [0.0]], np.float32))\n"
        "        if term[0]:\n"
        "            break\n"
        "    assert term[0] and info['plant_F_n'].shape == (2, 10), info['plant_F_n'].shape\n"
        "    env.close(terminate=True) if mode == 'async' else env.close()\n"
        "    print(mode, 'ok')\n"
    )
    res = subprocess.run(
        [str(py), "-c", probe], cwd=tmp_path, capture_output=True, text=True, timeout=300, env=ENV
    )
    assert res.stdout.split() == ["sync", "ok", "async", "ok"], res.stderr[-3000:]

    # 4: a short sweep on a -v1 id on Ray
    out = tmp_path / "sweep"
    res = _user(
        venv,
        tmp_path,
        "sweep",
        "--env",
        "WedgeClutch-v1",
        "--seeds",
        "0",
        "--timesteps",
        "2048",
        "--eval-episodes",
        "1",
        "--executor",
        "ray",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(out),
        timeout=900,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert "1 trials (1 run now, ray)" in res.stdout and (out / "sweep.csv").is_file()
    assert "mini-batch" not in res.stderr, res.stderr[-3000:]
