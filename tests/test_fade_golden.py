"""Golden records of the fade ids' episodes: the batched stepping of the varying-friction plant
gives the same floats as the per-env stepping it replaced (bit for bit).

Every case runs whole episodes (single env: ``gymnasium.make``; vector env:
``make_vec(..., vectorization_mode="vector_entry_point")`` with N = 1 or 32) with actions from
the noisy force P controller of :mod:`experiments.speed.bench_env` (its noise seeded, so the
actions depend on the observations: any change of the plant's floats changes the rest of the
episode) and records obs, reward, terminated, truncated and every info field.
:data:`DIGESTS` holds the sha256 of each case's record as made by the per-env stepping
(``main`` at 7b4b024, numpy 2.4.6 on x86-64 OpenBLAS): a changed bit anywhere fails the case.
On another floating-point platform (:func:`platform_digest`: BLAS kernels, numpy's SIMD exp)
the digests do not apply and the cases skip; tests/test_drive_batch.py compares the batched
stepping with the per-env one in-process on any platform.

To compare array by array (and see by how much a record differs): record into a folder with
``python -m tests.test_fade_golden DIR`` (e.g. on main first), then run this file with
``FADE_GOLDEN_DIR=DIR``.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401  (registers the ids)

#: (name, env id, kind ("single" or the vector env's N), seed, episodes of the single env /
#: env steps of the vector env (None: one episode, each env's first, and the autoreset step))
CASES = [
    ("fade_v0_single", "WedgeClutchFade-v0", "single", 0, 2),
    ("fade_v1_single", "WedgeClutchFade-v1", "single", 3, 3),
    ("fadernd_v0_single", "WedgeClutchFadeRandom-v0", "single", 1, 2),
    ("fadernd_v1_single", "WedgeClutchFadeRandom-v1", "single", 4, 3),
    ("fade_v0_vec1", "WedgeClutchFade-v0", 1, 2, None),
    ("fade_v1_vec1", "WedgeClutchFade-v1", 1, 5, None),
    ("fadernd_v0_vec1", "WedgeClutchFadeRandom-v0", 1, 6, None),
    ("fadernd_v1_vec1", "WedgeClutchFadeRandom-v1", 1, 7, None),
    ("fade_v0_vec32", "WedgeClutchFade-v0", 32, 10, None),
    ("fade_v1_vec32", "WedgeClutchFade-v1", 32, 20, None),
    ("fadernd_v0_vec32", "WedgeClutchFadeRandom-v0", 32, 30, None),
    ("fadernd_v1_vec32", "WedgeClutchFadeRandom-v1", 32, 40, None),
    ("fade_v1_vec32_long", "WedgeClutchFade-v1", 32, 50, 400),  # autoresets, mixed phases
    ("fadernd_v1_vec32_long", "WedgeClutchFadeRandom-v1", 32, 60, 400),
    ("fade_v1_vec32_hold", "WedgeClutchFade-v1", 32, 90, None),  # fill, hold: lock-up
    ("fadernd_v1_vec32_hold", "WedgeClutchFadeRandom-v1", 32, 91, None),
    ("fade_v0_single_hold", "WedgeClutchFade-v0", "single", 92, 1),
    ("const_v1_vec32", "WedgeClutch-v1", 32, 70, None),  # constant friction: untouched
    ("constrnd_v1_vec32", "WedgeClutchRandom-v1", 32, 80, None),
]

#: :func:`platform_digest` where :data:`DIGESTS` were recorded
PLATFORM = "48a1debbdaf200040618bba13057f452ae4c4d40b97689f1e3342bf05a40fa20"


def platform_digest() -> str:
    """sha256 of a few results that differ between floating-point platforms in their last bits
    (BLAS gemv / gemm, LAPACK solve and eigenvalues, numpy's exp)."""
    rng = np.random.default_rng(0)
    A, B = rng.standard_normal((60, 8)), rng.standard_normal((8, 8))
    z, x = rng.standard_normal(8), rng.uniform(-5.0, 5.0, 999)
    parts = (A @ z, A @ B, np.linalg.solve(B, A.T), np.sort_complex(np.linalg.eigvals(B)))
    h = hashlib.sha256()
    for a in (*parts, np.exp(x), np.array([np.exp(v) for v in x[:64]])):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


#: sha256 of each case's record on the per-env stepping (see the module docstring)
DIGESTS: dict[str, str] = {
    "fade_v0_single": "c27b09f05480fb4fb4e175fa5f2bf006faa72110063b01c85db9d911bfe5f2bf",
    "fade_v1_single": "98836449c88d2d3ab46b862b49b8f63f46bca7c57936ec5a3f2898b59385d0c2",
    "fadernd_v0_single": "273c705cd25b9c575511854ac364e615ef9b7a1b38159b0dad5fd6c44093f08e",
    "fadernd_v1_single": "42e5e57208d416a5604954456e60471f22573fc868687b8d3c79f873167e5072",
    "fade_v0_vec1": "8c05a2ea53ae434052cd8b8703009aa59ceaedf78e68ff06707386f61bbbe869",
    "fade_v1_vec1": "aef2ddae80b4ae7b4a49e669460c0368ce39a8308c13cc9b41b7602b760cc697",
    "fadernd_v0_vec1": "53e2bf0e1d59eabc1a06184fc57c794d96ca730cc23d482c90ab950d4af31a14",
    "fadernd_v1_vec1": "956283c39bddce43d693d29ab168892255a83c8a65bade3c302477a9e1d11dfc",
    "fade_v0_vec32": "0c758db85e3e72f14fc224bc26e0c1a51f02f5a2dea8607f27ee363dc81d3bd4",
    "fade_v1_vec32": "7c0cbdce64dcd34a917d9a5f13602b5122655faa9de69b604c98deccf3e99896",
    "fadernd_v0_vec32": "e80fcae6d5c3b373aa48d6354665087cbd91664d5aba20d2cc1340704ae235a1",
    "fadernd_v1_vec32": "ba36cc75636f87e712a82645bc4256a8add066c83020e0651e792e87fde21c56",
    "fade_v1_vec32_long": "f0f9a7d1bec408781f59f03264a4d89fa95667458a6d3fbad307dc207933546f",
    "fadernd_v1_vec32_long": "c6a5251c1c2b1b52c144b3b795785d0807de673feba59030105b0fff3c54ff06",
    "fade_v1_vec32_hold": "db77c08354935e65781ab7ddcb76849b58bd752c4447cf7459d361974a320a08",
    "fadernd_v1_vec32_hold": "3761ec1c2ef5ad218adc272bc51900f337a075c89621fbe8278a5ece78f89a3f",
    "fade_v0_single_hold": "4a1aebf4009a192ee7ed319438a49e952d68ed9d48be256960943c4009be08fa",
    "const_v1_vec32": "82653d93a7b45671ee48f1f741bff10664de7cab89dbce59d967e505faed3d55",
    "constrnd_v1_vec32": "5515bfe1fc092ffbcd56a411b5b3fe8e1e103cb0e7bbe8efaa9c0bcc8462adf8",
}

#: the cases run without ``--runslow``-style marking (the fast ones)
FAST = {"fade_v1_single", "fade_v1_vec1", "fadernd_v1_vec1", "fade_v1_vec32"}


def _policy(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The engaging policy of experiments.speed.bench_env (copied: tests import no experiments)."""
    u = 0.25 + 4.0 * (obs[:, 4] - obs[:, 0]) - 0.4 * obs[:, 2]
    u += 0.1 * rng.standard_normal(len(obs))
    return np.clip(u, -1.0, 1.0).astype(np.float32)[:, None]


def _hold(k: int, n: int, fill: int) -> np.ndarray:
    """A fixed action sequence (no feedback): a fill pulse of ``fill`` steps, then a low
    current that differs from env to env (contact, slip, lock-up or a self-lock)."""
    u = 0.6 if k < fill else 0.05 + 0.05 * np.sin(k / (0.3 * fill) + np.arange(n))
    return np.broadcast_to(np.asarray(u, dtype=np.float32), (n,))[:, None].copy()


def _actions(name: str, k: int, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Case ``name``'s actions ``(n, 1)`` at step ``k`` from the observations ``(n, d)``."""
    if name.endswith("_hold"):
        return _hold(k, len(obs), 25 if "_v1_" in name else 250)
    return _policy(obs, rng)


def _value(v) -> np.ndarray:
    """An info value as an array of numbers or strings (objects by their repr)."""
    a = np.asarray(v)
    if a.dtype == object:
        return np.array([repr(x) for x in a.ravel()]).reshape(a.shape)
    if a.dtype.kind in "US":
        return a
    return a


def _add(rec: dict[str, list], prefix: str, obs, reward, term, trunc, info) -> None:
    rec.setdefault(f"{prefix}obs", []).append(np.asarray(obs))
    rec.setdefault(f"{prefix}reward", []).append(np.asarray(reward, dtype=float))
    rec.setdefault(f"{prefix}terminated", []).append(np.asarray(term))
    rec.setdefault(f"{prefix}truncated", []).append(np.asarray(trunc))
    for key in sorted(info):
        value = info[key]
        if key in ("final_obs", "final_info"):
            continue
        rec.setdefault(f"{prefix}info.{key}", []).append(_value(value))


def _stack(rec: dict[str, list]) -> dict[str, np.ndarray]:
    out = {}
    for key, values in rec.items():
        shapes = {v.shape for v in values}
        if len(shapes) == 1:
            out[key] = np.stack(values)
        else:  # (e.g. a single env's preview near the episode's end): one flat array
            out[key] = np.concatenate([v.ravel() for v in values])
            out[f"{key}#len"] = np.array([v.size for v in values])
    return out


def record(name: str) -> dict[str, np.ndarray]:
    """The record of case ``name`` (:data:`CASES`)."""
    _, env_id, kind, seed, count = next(c for c in CASES if c[0] == name)
    rng = np.random.default_rng(seed)
    rec: dict[str, list] = {}
    if kind == "single":
        env = gym.make(env_id)
        for ep in range(count):
            obs, info = env.reset(seed=seed + ep)
            _add(rec, f"ep{ep}.reset.", obs, 0.0, False, False, info)
            for k in range(10**6):
                a = _actions(name, k, obs[None], rng)[0]
                obs, r, term, trunc, info = env.step(a)
                _add(rec, f"ep{ep}.", obs, r, term, trunc, info)
                if term or trunc:
                    break
        env.close()
        return _stack(rec)
    env = gym.make_vec(env_id, num_envs=kind, vectorization_mode="vector_entry_point")
    obs, info = env.reset(seed=seed)
    _add(rec, "reset.", obs, np.zeros(kind), np.zeros(kind, bool), np.zeros(kind, bool), info)
    steps = count if count is not None else env.unwrapped.max_episode_steps + 1
    for k in range(steps):
        obs, r, term, trunc, info = env.step(_actions(name, k, obs, rng))
        _add(rec, "", obs, r, term, trunc, info)
    env.close()
    return _stack(rec)


def digest(rec: dict[str, np.ndarray]) -> str:
    """sha256 of a record: every array's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for key in sorted(rec):
        a = np.ascontiguousarray(rec[key])
        h.update(f"{key}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _params(names):
    return [pytest.param(n, marks=() if n in FAST else pytest.mark.slow, id=n) for n in names]


@pytest.mark.parametrize("name", _params([c[0] for c in CASES]))
def test_record_is_bit_identical_to_the_golden_one(name):
    rec = record(name)
    folder = os.environ.get("FADE_GOLDEN_DIR")
    if folder:
        with np.load(Path(folder) / f"{name}.npz", allow_pickle=False) as ref:
            assert sorted(ref.files) == sorted(rec), name
            for key in ref.files:
                a, b = rec[key], ref[key]
                assert a.shape == b.shape and a.dtype == b.dtype, (name, key)
                if not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                    err = np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)
                    raise AssertionError(f"{name}: {key} differs (max relative {err:.3g})")
    if platform_digest() != PLATFORM:
        pytest.skip("the golden digests were recorded on another floating-point platform")
    assert digest(rec) == DIGESTS[name], name


def main(argv: list[str]) -> None:
    """Record every case into the folder ``argv[0]`` (``name.npz``) and print the digests."""
    out = Path(argv[0])
    out.mkdir(parents=True, exist_ok=True)
    names = argv[1:] or [c[0] for c in CASES]
    for name in names:
        rec = record(name)
        np.savez(out / f"{name}.npz", **rec)
        print(f'    "{name}": "{digest(rec)}",', flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
