"""The fast path of the varying-friction plant (wedge_env.drive.HeldDiscretisation): the same
plant and steps as a full rebuild of every mode per step (``DriveKernel(fast=False)``), the
held modes' closed forms equal to build_modes, and the direct balancing equal to the engine's."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401  (registers the ids)
from wedge_env import WedgeClutchParams
from wedge_env.drive import DriveKernel, HeldModes, _pack, _raw_held
from wedge_env.modes import build_modes
from wedge_env.registration import FADE_PLANT
from wedge_env.stepping import balance

#: results of the fast path against the rebuild, relative to each quantity's largest value
RTOL = 1e-9
INFO = ("F_n", "mu_c", "slip_speed", "temperature")


def _sine(k: int) -> float:
    return 0.35 + 0.3 * np.sin(k / 40)


def _fill_hold(k: int) -> float:
    return 0.6 if k < 25 else 0.05


#: (id, seed, actions, decisions): an overload after slip, and the crossing into a self-lock
EPISODES = [
    ("WedgeClutchFade-v0", 0, _sine, 600),
    ("WedgeClutchFade-v1", 1, _fill_hold, 60),
]


def _episode(env_id: str, seed: int, action, n: int, fast: bool):
    env = gym.make(env_id)
    env.reset(seed=seed)
    engine = env.unwrapped._engine
    engine.fast = fast
    calls = {"rebuild": 0}
    rebuild = engine._advance_rebuild

    def counted(*args):
        calls["rebuild"] += 1
        return rebuild(*args)

    engine._advance_rebuild = counted
    rows, modes = [], set()
    for k in range(n):
        _, r, term, trunc, info = env.step(np.array([action(k)], np.float32))
        rows.append(np.r_[info["state"], [info[key] for key in INFO], r])
        modes.add(info["mode"])
        if term or trunc:
            break
    return np.array(rows), modes, calls["rebuild"], len(rows)


@pytest.mark.parametrize(("env_id", "seed", "action", "n"), EPISODES)
def test_fast_path_equals_the_rebuild_of_every_mode(env_id, seed, action, n):
    fast, modes, rebuilds, _ = _episode(env_id, seed, action, n, fast=True)
    slow, _, slow_rebuilds, _ = _episode(env_id, seed, action, n, fast=False)
    assert rebuilds == 0  # every step took the fast path
    assert slow_rebuilds >= len(slow)  # the oracle rebuilt every step
    assert {"slip+"} <= modes  # the friction changed under a slipping wedge
    assert fast.shape == slow.shape
    scale = np.maximum(np.abs(slow).max(axis=0), 1e-300)
    np.testing.assert_array_less(np.abs(fast - slow).max(axis=0) / scale, RTOL)


@pytest.mark.parametrize("mode", range(5))
@pytest.mark.parametrize(("mu", "w"), [(0.1137, 100.0), (0.146, 37.5), (0.15, 0.0), (0.3, 80.0)])
def test_held_modes_are_build_modes(mode, mu, w):
    p = WedgeClutchParams(**FADE_PLANT)
    fit = HeldModes(p)
    assert fit.ok
    ref = _pack(build_modes(p.held(0.0, p.T_amb).replace(mu_c=mu, mu_s=max(p.mu_s, mu),
                                                        slip_speed=w)), mode)  # fmt: skip
    got = fit.pack(mode, mu, w)
    np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-12 * np.abs(ref).max())
    q = _raw_held(p, mu, max(p.mu_s, mu), w)
    assert q == p.held(0.0, p.T_amb).replace(mu_c=mu, mu_s=max(p.mu_s, mu), slip_speed=w)


@pytest.mark.parametrize("mode", range(5))
def test_direct_balancing_is_scipys(mode):
    """The engine's one-matrix balancing (LAPACK dgebal called directly) gives scipy's
    ``matrix_balance(permute=False)`` bit for bit, on the held fade plant's modes."""
    from scipy.linalg import matrix_balance

    p = WedgeClutchParams(**FADE_PLANT).held(40.0, 400.0)
    M = build_modes(p)[mode].augmented
    Mb, d = balance(M)
    Mb0, (d0, _) = matrix_balance(M, permute=False, separate=True)
    assert np.array_equal(Mb, Mb0) and np.array_equal(d, d0)


def test_the_vector_kernel_skips_envs_with_the_held_force():
    """Skipped envs keep their state; their force is the held plant's (fast and rebuilt)."""
    p = WedgeClutchParams(**FADE_PLANT)
    out = []
    for fast in (True, False):
        k = DriveKernel(2, 1e-3, fast=fast)
        k.set_envs(np.arange(2), [p, p.replace(slip_speed=90.0)])
        x, _ = p.equilibrium_state(300.0)
        Z = np.zeros((8, 2))
        Z[:6] = np.array(x)[:, None]
        Z[6], Z[7] = 1.0, 1.0
        mode = np.array([2, 2])
        _, F = k.step(Z, mode, skip=np.array([False, True]))
        out.append((Z.copy(), F.copy()))
    np.testing.assert_allclose(out[0][0], out[1][0], rtol=RTOL, atol=1e-12)
    np.testing.assert_allclose(out[0][1], out[1][1], rtol=RTOL)
    assert out[0][1][1] > 0.0


@pytest.mark.parametrize("mode", range(5))
def test_held_kernel_is_the_engines_kernel(mode):
    """The kernel of a held mode: the engine's flow, screen and Taylor series of that matrix."""
    from wedge_env.stepping import Discretisation

    p = WedgeClutchParams(**FADE_PLANT)
    k = DriveKernel(1, 1e-3)
    k.set_envs(np.zeros(1, dtype=np.intp), [p])
    k.omega[0], k.temp[0] = 60.0, 380.0
    k.mu[0] = p.friction(60.0, 380.0)
    hd = k.held_disc(0)
    kern = hd.kernel(mode, 1e-3)
    ref = Discretisation(hd.params).kernel(mode, 1e-3)
    assert kern.n_sub == ref.n_sub
    scale = np.abs(ref.powers[-1]).max()
    np.testing.assert_allclose(kern.powers[-1], ref.powers[-1], rtol=0, atol=1e-12 * scale)
    S, S0 = kern.screen(kern.n_sub), ref.screen(ref.n_sub)
    np.testing.assert_allclose(S, S0, rtol=0, atol=1e-12 * np.abs(S0).max())
    n = min(len(kern.k), len(ref.k))
    np.testing.assert_allclose(kern.taylor[:n], ref.taylor[:n], rtol=0,
                               atol=1e-12 * np.abs(ref.taylor[:n]).max())  # fmt: skip
