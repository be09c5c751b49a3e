"""One root finder for both paths of the stepping engine: ``roots.poly_roots`` gives each
polynomial's root to the last bit whether it is called on floats (the scalar path) or on arrays
(the batched event locator), and both paths call it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wedge_env import Discretisation, WedgeClutchParams, simulate
from wedge_env.modes import initial_state
from wedge_env.stepping import advance, roots
from wedge_env.stepping.flows import EVENT_TOL
from wedge_env.stepping.kernels import HEAD, mode_kernels
from wedge_env.stepping.locator import LOCATED, EventLocator
from wedge_env.stepping.roots import FLOAT_LANES, horner, poly_roots

H = 1e-3


def _taylor_like(rng: np.random.Generator, length: float) -> np.ndarray:
    """A guard series like the engine's: 28 terms of norm 2.5 per sub-interval ``length``,
    negative at 0, positive at ``length``."""
    k = np.arange(28)
    while True:
        c = rng.standard_normal(28) * (2.5 / length) ** k / np.array([math.factorial(i) for i in k])
        c[0] = -abs(c[0])
        if horner(c.tolist(), length)[0] > 0.0:
            return c


#: cases with a triple root: the root is only known to the rounding of the polynomial there
ILL = {"flat", "triple"}
#: name: (coefficients, ta, tb, a root in [ta, tb] (None: not known in closed form))
CASES = {
    "secant": ([-0.3, 1.0], 0.0, 1.0, 0.3),
    # a left end exactly on zero (a touch): the iteration starts from the midpoint
    "touch": ([0.0, -0.5, 1.0], 0.0, 1.0, 0.5),
    # the secant point is the root and the derivative vanishes there: the Newton step is NaN
    "flat": ([-0.125, 0.75, -1.5, 1.0], 0.0, 1.0, 0.5),
    # a triple root: Newton converges linearly, many steps (arrays, then floats mid-way)
    "triple": ([-0.027, 0.27, -0.9, 1.0], 0.0, 1.0, 0.3),
    "inner": ([-0.42, 0.1, 1.0], 0.2, 0.9, None),
    "narrow": ([-0.3, 1.0], 0.3 - 4e-13, 0.3 + 4e-13, 0.3),
    "taylor": (None, 0.0, 1.25e-4, None),
}


@pytest.mark.parametrize("settle", [False, True])
@pytest.mark.parametrize("n", [3, 4 * FLOAT_LANES])
@pytest.mark.parametrize("name", list(CASES))
def test_batched_roots_equal_scalar_bit_for_bit(name, n, settle):
    base, ta, tb, root = CASES[name]
    rng = np.random.default_rng(len(name))
    rows = []
    for i in range(n):
        if base is None:
            rows.append(_taylor_like(rng, tb))
            continue
        c = np.array(base, dtype=float)
        if i:  # nearby polynomials, the bracket kept
            c[0] += (tb - ta) * 1e-3 * rng.uniform(-1.0, 1.0) * abs(c[1])
        if horner(c.tolist(), ta)[0] > 0.0 or horner(c.tolist(), tb)[0] <= 0.0:
            c = np.array(base, dtype=float)
        rows.append(c)
    C = np.array(rows)
    ga = np.array([horner(c.tolist(), ta)[0] for c in C])
    gb = np.array([horner(c.tolist(), tb)[0] for c in C])
    assert np.all(ga <= 0.0) and np.all(gb > 0.0)
    batched = poly_roots(C, ta, tb, ga, gb, settle)
    lanes = zip(C, ga, gb, strict=True)
    one = [poly_roots(c.tolist(), ta, tb, float(a), float(b), settle) for c, a, b in lanes]
    assert all(isinstance(t, float) for t in one)
    assert np.array_equal(batched, np.array(one)), np.max(np.abs(batched - one))
    assert np.all((ta <= batched) & (batched <= tb))
    if root is not None:
        assert abs(batched[0] - root) <= (1e-5 if name in ILL else 4 * EVENT_TOL)
    if settle:  # the settled roots: within EVENT_TOL of the bisected ones
        full = poly_roots(C, ta, tb, ga, gb)
        assert np.max(np.abs(batched - full)) <= (1e-5 if name in ILL else EVENT_TOL)
    for c, t in zip(C, batched, strict=True):  # a sign change within EVENT_TOL of t
        lo, hi = max(ta, t - 2 * EVENT_TOL), min(tb, t + 2 * EVENT_TOL)
        assert horner(c.tolist(), lo)[0] <= 1e-9 * np.abs(c).max() or name in ILL
        assert horner(c.tolist(), hi)[0] > -1e-9 * np.abs(c).max() or name in ILL


def test_batched_roots_with_per_lane_brackets():
    """``ta, tb`` as arrays (one bracket per lane) give the scalar roots too."""
    rng = np.random.default_rng(3)
    C = np.array([_taylor_like(rng, 1.25e-4) for _ in range(2 * FLOAT_LANES)])
    tb = rng.uniform(0.6, 1.0, len(C)) * 1.25e-4
    keep = np.array([horner(c.tolist(), t)[0] > 0.0 for c, t in zip(C, tb, strict=True)])
    C, tb = C[keep], tb[keep]
    ta = np.zeros(len(C))
    ga, gb = (
        C[:, 0].copy(),
        np.array([horner(c.tolist(), t)[0] for c, t in zip(C, tb, strict=True)]),
    )
    batched = poly_roots(C, ta, tb, ga, gb)
    lanes = zip(C, tb, ga, gb, strict=True)
    one = [poly_roots(c.tolist(), 0.0, float(t), float(a), float(b)) for c, t, a, b in lanes]
    assert np.array_equal(batched, one)


def test_one_root_finder_serves_both_paths(monkeypatch):
    """The scalar path (``simulate``: ``advance``) and the batched event locator both locate
    their switches with ``roots.poly_roots``, the only root finder of the module."""
    assert not hasattr(roots, "poly_root")  # the former scalar-only root finder is gone
    calls = {"floats": 0, "arrays": 0}
    original = roots.poly_roots

    def counting(c, ta, tb, ga, gb, settle=False):
        calls["arrays" if isinstance(ga, np.ndarray) else "floats"] += 1
        return original(c, ta, tb, ga, gb, settle)

    monkeypatch.setattr(roots, "poly_roots", counting)
    p = WedgeClutchParams()
    tr = simulate(p, [(0.0, 3.0), (0.4, 1.0), (0.6, -1.0)], 0.9)
    assert tr.events and calls["floats"] >= len(tr.events) and calls["arrays"] == 0
    # contacts and home/open chatter: one-switch steps, located together by the batched locator
    disc = Discretisation(p)
    rng = np.random.default_rng(0)
    Z, modes = [], []
    kernels = mode_kernels(disc, H)
    x, mode = initial_state(p, "home")
    for t in range(1200):
        if t % 25 == 0:
            current = rng.uniform(-1.0, 5.0)
        z = np.r_[x, current, 1.0]
        if (kernels[mode] @ z)[HEAD:].max() > 0.0:
            Z.append(z)
            modes.append(mode)
        x, mode = advance(disc, x, mode, z[6], H)
    calls["floats"] = 0
    loc = EventLocator(disc, H)
    _, _, status = loc.advance(np.array(Z), np.array(modes))
    assert (status == LOCATED).sum() >= 4
    assert calls["arrays"] >= 1
