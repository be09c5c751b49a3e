"""The batched step of the varying-friction plant (wedge_env.drive.DriveKernel.step): the same
floats as stepping each env alone (the single env's path, DriveKernel._advance), the quiet steps
made without it, and its shared tables bounded."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401  (registers the ids)
from wedge_env import WedgeClutchParams
from wedge_env.drive import DriveKernel
from wedge_env.registration import FADE_PLANT, SCENARIOS_FADE

KEYS = ("state", "F_n", "mu_c", "slip_speed", "temperature", "slip_stable", "plant_F_n")


def _episode(env_id: str, n: int, decisions: int, alone: bool):
    """obs, rewards, flags and info arrays of ``decisions`` steps of ``make_vec(env_id, n)``
    (``alone``: every env stepped by ``_advance``, one at a time)."""
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    kernel = env.unwrapped.kernel
    if alone:
        set_envs = kernel.set_envs

        def each(idx, params):
            set_envs(idx, params)
            kernel._batch, kernel._each = kernel._batch[:0], list(range(n))

        kernel.set_envs = each
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    out = []
    for k in range(decisions):
        a = np.where(k < 25, 0.6, 0.05 + 0.1 * rng.random(n)).astype(np.float32)[:, None]
        obs, r, term, trunc, info = env.step(a)
        out.append([obs, r, term, trunc, *(info[key] for key in KEYS if key in info)])
    return out


@pytest.mark.parametrize("env_id", list(SCENARIOS_FADE))
def test_batched_step_is_each_env_stepped_alone(env_id):
    decisions = 60 if "-v1" in env_id else 400
    batched = _episode(env_id, 6, decisions, alone=False)
    alone = _episode(env_id, 6, decisions, alone=True)
    for k, (row_b, row_a) in enumerate(zip(batched, alone, strict=True)):
        for b, a in zip(row_b, row_a, strict=True):
            assert np.array_equal(b, a, equal_nan=True), k  # bit for bit


def test_quiet_steps_are_batched():
    """Only the steps whose screen sees a possible switch go to ``_advance``."""
    env = gym.make_vec("WedgeClutchFade-v1", num_envs=8, vectorization_mode="vector_entry_point")
    kernel = env.unwrapped.kernel
    calls = []
    advance = kernel._advance
    kernel._advance = lambda i, *args: calls.append(i) or advance(i, *args)
    env.reset(seed=0)
    steps, modes = 0, set()
    for k in range(40):
        _, _, _, _, info = env.step(np.full((8, 1), 0.6 if k < 25 else 0.1, np.float32))
        steps += int(np.isfinite(info["plant_F_n"]).sum())
        modes |= set(info["mode"])
    assert steps >= 8 * 10 * 30 and {"open", "slip+"} <= modes  # contact, slip
    assert 0 < len(calls) < 0.05 * steps


def test_shared_screens_are_freed_with_their_envs():
    """Home/open screens of parameter sets no env uses any more are dropped."""
    p = WedgeClutchParams(**FADE_PLANT)
    kernel = DriveKernel(2, 1e-3)
    idx = np.arange(2)
    for k in range(12):  # a new wave-plate stiffness per episode: new home/open modes
        kernel.set_envs(idx, [p.replace(k_wp=1.2e7 + 1e5 * k), p.replace(k_wp=1.25e7 + 1e5 * k)])
        live = sum(u > 0 for u in kernel._screen_users)
        assert live == 4 and len(kernel._screen_ids) == 4
    assert len(kernel._screens) <= 8  # freed slots are reused
    assert kernel._batched.all()
