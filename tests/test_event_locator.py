"""The batched event locator of the vector env equals the exact integrator ``advance``."""

from __future__ import annotations

import numpy as np
import pytest

from wedge_env import Discretisation, WedgeClutchParams
from wedge_env.modes import MODE_KEYS, initial_state
from wedge_env.stepping import advance
from wedge_env.stepping.kernels import HEAD, mode_kernels
from wedge_env.stepping.locator import DISMISSED, FALLBACK, LOCATED, EventLocator

H = 1e-3


def _flagged_cases(p: WedgeClutchParams, start: str, currents, rng, n_steps: int, hold: int):
    """(z, mode) at the start of steps whose kernel screen flags, along trajectories of
    ``advance`` under random currents drawn by ``currents(rng)``, each held ``hold`` steps."""
    disc = Discretisation(p)
    kernels = mode_kernels(disc, H)
    cases = []
    for _ in range(4):
        x, mode = initial_state(p, start)
        for t in range(n_steps):
            if t % hold == 0:
                current = currents(rng)
            z = np.r_[x, current, 1.0]
            if (kernels[mode] @ z)[HEAD:].max() > 0.0:
                cases.append((z, mode))
            x, mode = advance(disc, x, mode, z[6], H)
    return disc, cases


SCENARIOS = {
    # home/open chatter under uniformly random currents, contact and separations
    "chatter": (WedgeClutchParams(), "home", 1),
    "engage": (WedgeClutchParams(), "home", 25),
    "unstable": (WedgeClutchParams(alpha_deg=6.5), "contact", 1),
    # the plate at rest: stick and slip of either sign
    "stick-slip": (WedgeClutchParams(alpha_deg=6.5, slip_speed=0.0), "contact", 10),
}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_locator_equals_advance(name):
    p, start, hold = SCENARIOS[name]
    rng = np.random.default_rng(7)
    lo = -1.0 if name == "engage" else -5.0
    disc, cases = _flagged_cases(p, start, lambda r: float(r.uniform(lo, 5)), rng, 300, hold)
    Z = np.array([z for z, _ in cases])
    modes = np.array([m for _, m in cases])
    loc = EventLocator(disc, H)
    X, M, status = loc.advance(Z, modes.copy())
    kinds = set()
    for i, (z, mode) in enumerate(cases):
        events: list = []
        x_ref, m_ref = advance(disc, z[:6], mode, z[6], H, 0.0, events)
        if status[i] == FALLBACK:
            continue
        assert M[i] == m_ref, (i, MODE_KEYS[mode], events)
        scale = 1.0 + np.abs(x_ref)
        np.testing.assert_allclose(X[i] / scale, x_ref / scale, rtol=0, atol=1e-10)
        if status[i] == DISMISSED:
            assert not events and m_ref == mode
        else:
            assert len({t for t, _ in events}) == 1, events  # one switch
            assert abs(loc.last_times[i] - events[0][0]) <= 1e-11
            kinds.add((MODE_KEYS[mode], MODE_KEYS[m_ref]))
    counts = np.bincount(status, minlength=3)
    assert counts[LOCATED] >= 4 and counts[FALLBACK] < 0.25 * len(cases), counts
    expected = {
        "chatter": {("home", "open"), ("open", "home")},
        "engage": {("open", "slip+")},
        "unstable": set(),
        "stick-slip": set(),
    }[name]
    assert expected <= kinds, kinds
    if name == "stick-slip":
        assert {("slip+", "stick"), ("stick", "slip+")} <= kinds, kinds


def test_vector_env_locates_most_switches_batched():
    """Under random actions the vector env's switching steps go through the locator, not
    ``advance``; an empty batch is fine."""
    import gymnasium as gym

    n = 512  # enough flagged envs per step for the locator (a few go to advance directly)
    env = gym.make_vec("WedgeClutch-v0", num_envs=n, full_info=False)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(60):
        env.step(rng.uniform(-1, 1, (n, 1)).astype(np.float32))
    k = env.unwrapped.kernel
    assert k.n_batched > 20 and k.n_slow <= 0.1 * k.n_batched, (k.n_batched, k.n_slow)
    X, M, st = k.locator.advance(np.zeros((0, 8)), np.zeros(0, dtype=np.intp))
    assert X.shape == (0, 6) and len(M) == len(st) == 0


def test_per_env_locator_equals_advance():
    """With per-env parameters (randomised envs) the locator uses each env's own batched
    discretisation and agrees with ``advance`` on that env's ``Discretisation``."""
    from wedge_env.stepping import BatchKernel

    rng = np.random.default_rng(11)
    params = [
        WedgeClutchParams(alpha_deg=float(a), mu_c=float(m))
        for a, m in zip(rng.uniform(6, 10, 4), rng.uniform(0.10, 0.14, 4), strict=True)
    ]
    kernel = BatchKernel(len(params), H)
    kernel.set_envs(np.arange(len(params)), params)
    Z, modes, envs, discs = [], [], [], []
    for i, p in enumerate(params):
        start = "home" if i % 2 else "contact"
        disc, cases = _flagged_cases(p, start, lambda r: float(r.uniform(-5, 5)), rng, 150, 3)
        discs.append(disc)
        Z += [z for z, _ in cases]
        modes += [m for _, m in cases]
        envs += [i] * len(cases)
    Z, modes, envs = np.array(Z), np.array(modes), np.array(envs)
    loc = kernel.locator
    X, M, status = loc.advance(Z, modes.copy(), envs)
    for i in np.flatnonzero(status != FALLBACK):
        events: list = []
        x_ref, m_ref = advance(discs[envs[i]], Z[i, :6], modes[i], Z[i, 6], H, 0.0, events)
        assert M[i] == m_ref, (i, events)
        scale = 1.0 + np.abs(x_ref)
        np.testing.assert_allclose(X[i] / scale, x_ref / scale, rtol=0, atol=1e-9)
        if status[i] == LOCATED:
            assert abs(loc.last_times[i] - events[0][0]) <= 1e-11
        else:
            assert not events
    counts = np.bincount(status, minlength=3)
    assert counts[LOCATED] >= 20 and counts[FALLBACK] < 0.25 * len(Z), counts
