"""What the envs change in the user's process: BLAS threads through threadpoolctl, nothing else."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from wedge_env.threads import limit_blas_threads

_PROBE = """
import json, sys
import numpy, scipy.linalg, gymnasium as gym
import wedge_env
from threadpoolctl import threadpool_info, threadpool_limits
def blas_thread_counts():  # {library file: threads} of every loaded BLAS library
    return {i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
threadpool_limits(2, user_api="blas")  # as on a machine with two cores
before = blas_thread_counts()
env = gym.make("WedgeClutch-v0", **json.loads(sys.argv[1]))
env.close()
print(json.dumps([before, blas_thread_counts()]))
"""


def _probe(kwargs):
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(kwargs)],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(out.stdout)


def test_env_sets_every_blas_library_to_one_thread_and_none_leaves_them():
    before, after = _probe({})
    assert len(before) >= 2  # numpy's and scipy's OpenBLAS
    assert set(before.values()) == {2} and set(after.values()) == {1}
    before, after = _probe({"blas_threads": None})
    assert after == before and set(after.values()) == {2}


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "1"])
def test_bad_thread_counts_are_refused(bad):
    with pytest.raises(ValueError, match="blas_threads"):
        limit_blas_threads(bad)


def test_no_ctypes_and_no_old_alias():
    import wedge_env.threads as threads

    assert not hasattr(threads, "limit_scipy_blas_threads")
    assert "ctypes" not in open(threads.__file__).read()
