"""Explicit ``params`` against an id's defaults, bounded currents, and work/memory bounded before
anything is allocated (issue 19 items 9-11): tables of (call, expected message fragment)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import wedge_env  # noqa: F401  (registers the ids)
from experiments.benchmark import presets
from wedge_env import limits
from wedge_env.params import CURRENT_LIMIT, WedgeClutchParams
from wedge_env.simulate import MAX_STEPS, simulate
from wedge_env.vector_env import WedgeClutchVectorEnv

P = WedgeClutchParams()


# ----------------------------------------------------------------------------- item 9: params
#: (env id, make kwargs, fragments of the error): an explicit ``params`` that disagrees with a
#: field keyword (the id's registered value or one given) is refused, naming both values
PARAMS_CONFLICTS = [
    ("WedgeClutch-v0", {"params": P.replace(alpha_deg=20.0)}, ["params.alpha_deg = 20", "10"]),
    ("WedgeClutch-v1", {"params": P.replace(alpha_deg=20.0)}, ["params.alpha_deg = 20", "10"]),
    (
        "WedgeClutchNearCritical-v0",
        {"params": P.replace(mu_c=0.13)},  # alpha_deg 10 (the default) against the id's 7
        ["params.alpha_deg = 10", "alpha_deg = 7"],
    ),
    ("WedgeClutchUnstable-v0", {"params": P}, ["params.alpha_deg = 10", "alpha_deg = 6.5"]),
    (  # both given: the keyword does not silently win either
        "WedgeClutchNearCritical-v0",
        {"params": P.replace(mu_c=0.13), "alpha_deg": 7.0},
        ["params.alpha_deg = 10", "alpha_deg = 7"],
    ),
    (
        "WedgeClutch-v0",
        {"params": P.replace(mu_c=0.13), "mu_c": 0.11},
        ["params.mu_c = 0.13", "mu_c = 0.11"],
    ),
    # a random family draws mu_c in [0.10, 0.14] per episode: a params outside it conflicts
    (
        "WedgeClutchRandom-v0",
        {"params": P.replace(mu_c=0.2, mu_s=0.25)},
        ["params.mu_c = 0.2", "randomize['mu_c']"],
    ),
    (
        "WedgeClutchRandom-v1",
        {"params": P.replace(alpha_deg=12.0)},
        ["params.alpha_deg = 12", "randomize['alpha_deg']"],
    ),
]


@pytest.mark.parametrize(("env_id", "kwargs", "fragments"), PARAMS_CONFLICTS)
def test_explicit_params_conflicting_with_a_field_keyword_is_refused(env_id, kwargs, fragments):
    for make in (
        lambda: gym.make(env_id, **kwargs),
        lambda: gym.make_vec(env_id, num_envs=2, **kwargs),
    ):
        with pytest.raises(ValueError) as err:
            make()
        for text in fragments:
            assert text in str(err.value), str(err.value)


#: (env id, make kwargs, expected fields of the episode's parameters; None: drawn in the range)
PARAMS_ACCEPTED = [
    ("WedgeClutch-v0", {"params": P.replace(alpha_deg=20.0), "alpha_deg": 20.0}, {"alpha_deg": 20}),
    ("WedgeClutch-v0", {"params": P.replace(k_wp=1.2e7)}, {"alpha_deg": 10, "k_wp": 1.2e7}),
    (
        "WedgeClutchNearCritical-v1",
        {"params": P.replace(alpha_deg=7.0, mu_c=0.11)},
        {"alpha_deg": 7, "mu_c": 0.11},
    ),
    (
        "WedgeClutchNearCritical-v0",
        {"params": P.replace(alpha_deg=7.0, mu_c=0.13), "alpha_deg": 7.0},
        {"alpha_deg": 7, "mu_c": 0.13},
    ),
    # random families: params gives the fixed fields, the randomized ones are drawn per episode
    ("WedgeClutchRandom-v0", {"params": P.replace(k_wp=1.2e7)}, {"k_wp": 1.2e7, "alpha_deg": None}),
    ("WedgeClutchRandom-v1", {"params": P.replace(alpha_deg=8.0)}, {"alpha_deg": None}),
    ("WedgeClutchRandom-v0", {"params": P.replace(mu_c=0.11)}, {"mu_c": None}),
]


@pytest.mark.parametrize(("env_id", "kwargs", "expected"), PARAMS_ACCEPTED)
def test_explicit_params_are_what_the_episodes_run(env_id, kwargs, expected):
    ranges = gym.spec(env_id).kwargs.get("randomize") or {}
    env = gym.make(env_id, **kwargs)
    draws = set()
    for seed in range(3):
        _, info = env.reset(seed=seed)
        p = info["params"]
        for name, value in expected.items():
            if value is None:
                lo, hi = ranges[name]
                assert lo <= getattr(p, name) <= hi
                draws.add(getattr(p, name))
            else:
                assert getattr(p, name) == value, name
        for name in set(p.field_names()) - set(expected) - set(ranges):
            assert getattr(p, name) == getattr(kwargs["params"], name), name
    assert len(draws) == (3 if any(v is None for v in expected.values()) else 0)
    vec = gym.make_vec(env_id, num_envs=2, **kwargs)
    _, info = vec.reset(seed=0)
    assert [q.to_dict() for q in info["params"]] == [
        env.reset(seed=s)[1]["params"].to_dict() for s in (0, 1)
    ]


def test_without_params_the_ids_keep_their_registered_plant():
    for env_id, kwargs in wedge_env.SCENARIOS.items():
        env = gym.make(env_id)
        assert env.unwrapped.config.params == P.replace(alpha_deg=kwargs["alpha_deg"])


# ----------------------------------------------------------------------------- item 10: current
#: (simulate kwargs, fragment of the ValueError)
BAD_CURRENTS = [
    ({"current": [(0.0, 1e250)]}, "max_current"),
    ({"current": [(0.0, -1e250)]}, "max_current"),
    ({"current": [(0.0, 1.0), (0.05, CURRENT_LIMIT * 1.001)]}, "at t_start=0.05"),
    ({"current": lambda t: 2e3}, "max_current"),
    ({"current": lambda t: 1.0 if t < 0.05 else 1e9}, "I(0.05)"),
    ({"current": [(0.0, 6.0)], "max_current": 5.0}, "6 A"),
    ({"current": [(0.0, True)]}, "number"),
    ({"current": lambda t: np.bool_(True)}, "number"),
    ({"current": [(0.0, 1.0)], "max_current": 0.0}, "max_current"),
    ({"current": [(0.0, 1.0)], "max_current": math.nan}, "max_current"),
    ({"current": [(0.0, 1.0)], "max_current": 2 * CURRENT_LIMIT}, "max_current"),
]


@pytest.mark.parametrize(("kwargs", "match"), BAD_CURRENTS)
def test_simulate_refuses_currents_beyond_max_current(kwargs, match):
    args = {"t_end": 0.1} | kwargs
    with pytest.raises(ValueError, match="current") as err:
        simulate(P, args.pop("current"), **args)
    assert match in str(err.value)


@pytest.mark.parametrize("t_far", [1e300, -1e300])
def test_step_times_far_outside_the_run_are_exact_and_quiet(t_far):
    """A step at +-1e300 s: never reached (or in force from the start), without a cast warning."""
    steps = sorted([(0.0, 2.0), (t_far, 1.0)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr = simulate(P, steps, 0.1)
    np.testing.assert_array_equal(tr.current, np.full(len(tr.t), 2.0))  # the t = 0 step holds


@pytest.mark.parametrize("amps", [CURRENT_LIMIT, -CURRENT_LIMIT])
@pytest.mark.parametrize("alpha", [10.0, 6.5])
def test_simulate_at_the_current_bound_stays_finite(amps, alpha):
    tr = simulate(P.replace(alpha_deg=alpha), [(0.0, amps)], 0.2)
    assert np.isfinite(tr.state).all() and np.isfinite(tr.normal_force).all()
    assert (tr.normal_force > 1e5).any() == (amps > 0)
    tr = simulate(P, [(0.0, 5.0)], 0.01, max_current=5.0)  # the envs' default bound is inclusive
    assert tr.current[0] == 5.0


# ----------------------------------------------------------------------------- item 11: bounds
#: (call, fragments of the ValueError): refused before any large allocation
TOO_LARGE = [
    (lambda: simulate(P, [(0.0, 1.0)], 50_000.0), ["t_end", f"{MAX_STEPS}"]),
    (lambda: simulate(P, [(0.0, 1.0)], 10.0, dt=1e-6), ["t_end", "steps"]),
    (
        lambda: gym.make("WedgeClutch-v0", control_dt=1e-5, episode_seconds=3600),
        ["episode_seconds / control_dt", f"{limits.MAX_PLANT_STEPS}"],
    ),
    (
        lambda: gym.make("WedgeClutch-v1", control_dt=1e-4, episode_seconds=3600),
        ["episode_seconds / control_dt", "GB"],
    ),
    (
        lambda: gym.make_vec("WedgeClutch-v0", num_envs=10**6),
        ["num_envs", f"{limits.MAX_NUM_ENVS}"],
    ),
    (
        lambda: gym.make_vec("WedgeClutch-v0", num_envs=2, control_dt=1e-5, episode_seconds=3600),
        ["episode_seconds / control_dt"],
    ),
    (lambda: WedgeClutchVectorEnv(num_envs=10**6), ["num_envs", f"{limits.MAX_NUM_ENVS}"]),
    (lambda: WedgeClutchVectorEnv(num_envs=np.int64(10**9)), ["num_envs"]),
    (
        lambda: gym.make_vec("WedgeClutch-v0", num_envs=64, episode_seconds=3600),
        ["num_envs", "grid steps per episode", "GB"],
    ),
    (
        lambda: presets.BenchmarkConfig(n_seeds=10**9),
        ["n_seeds", f"{presets.MAX_EPISODES}"],
    ),
    (
        lambda: presets.BenchmarkConfig(n_seeds=5000, map_seeds=0),
        ["episodes", f"{presets.MAX_EPISODES}"],
    ),
]


@pytest.mark.parametrize(("call", "fragments"), TOO_LARGE)
def test_work_and_memory_are_bounded_before_allocating(call, fragments):
    with pytest.raises(ValueError) as err:
        call()
    for text in fragments:
        assert text in str(err.value), str(err.value)


def test_the_largest_uses_in_the_project_stay_valid():
    """The limits leave the benchmark presets, ``bench_env``'s 4096 envs, ``train``'s n_envs
    <= 4096 and the documented 1 h episode at 1 ms valid."""
    from experiments.speed.bench_env import SIZES

    for cfg in presets.PRESETS.values():
        assert presets.episode_count(cfg) <= presets.MAX_EPISODES
    assert max(SIZES) <= limits.MAX_NUM_ENVS
    vec = gym.make_vec("WedgeClutch-v1", num_envs=4096)
    assert vec.num_envs == 4096
    vec.close()
    env = gym.make("WedgeClutch-v0", episode_seconds=3600)  # 3.6e6 plant steps: allowed
    assert env.unwrapped.n_steps == limits.MAX_PLANT_STEPS
    tr = simulate(P, [(0.0, 1.0)], MAX_STEPS * 1e-3 / 100)  # far inside, but runs
    assert len(tr.t) == MAX_STEPS // 100 + 1
