"""The single Gymnasium env: API checks, contract of info, determinism, physics, bad input."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import wedge_env
from wedge_env import WedgeClutchParams, simulate, task
from wedge_env.modes import MODE_KEYS
from wedge_env.task import INFO_PREVIEW_STEPS

IDS = list(wedge_env.SCENARIOS)
INFO_KEYS = set(task.INFO_KEYS)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env(env_id):
    # made outside: gym.make warns that a -v1 of the id exists (not the checker's business)
    env, env_state = gym.make(env_id), gym.make(env_id, observation="state")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(env.unwrapped)
        check_env(env_state.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)  # (outside: gym.make warns that a -v1 of the id exists)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env)


def test_make_without_import():
    code = (
        "import gymnasium as gym; e = gym.make('wedge_env:WedgeClutchUnstable-v0'); "
        "e.reset(seed=0); assert abs(e.unwrapped.params.alpha_deg - 6.5) < 1e-12; "
        "assert e.spec.max_episode_steps == 1500"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_registered_scenarios():
    alphas = {"WedgeClutch-v0": 10.0, "WedgeClutchNearCritical-v0": 7.0}
    alphas["WedgeClutchUnstable-v0"] = 6.5
    for env_id, alpha in alphas.items():
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, wedge_env.env.WedgeClutchEnv)
        env.reset(seed=0)
        assert env.unwrapped.params.alpha_deg == alpha
        assert env.spec.max_episode_steps == 1500
        assert env.spec.vector_entry_point == "wedge_env.vector_env:WedgeClutchVectorEnv"
    env = gym.make("WedgeClutchRandom-v0")
    draws = []
    for seed in range(40):
        env.reset(seed=seed)
        p = env.unwrapped.params
        draws.append((p.alpha_deg, p.mu_c))
    a, m = np.array(draws).T
    assert a.min() >= 6.0 and a.max() <= 10.0 and a.std() > 0.5
    assert m.min() >= 0.10 and m.max() <= 0.14 and m.std() > 0.005
    stable = [WedgeClutchParams(alpha_deg=x, mu_c=y).slip_stable for x, y in draws]
    assert 0 < sum(stable) < len(stable)  # the scenario crosses the stability boundary


def test_info_contract_and_attributes():
    env = gym.make("WedgeClutch-v0")
    obs, info = env.reset(seed=3)
    base = env.unwrapped
    for name in ("params", "reference", "control_dt", "max_current", "force_limit"):
        assert hasattr(base, name)
    assert base.control_dt == 1e-3 and base.max_current == 5.0 and base.force_limit == 25e3
    assert base.episode_seconds == 1.5
    assert set(info) >= INFO_KEYS
    assert info["t"] == 0.0 and info["current"] == 0.0 and info["termination"] == ""
    assert info["mode"] == "home" and info["F_n"] == 0.0
    ref = base.reference
    for _ in range(1, 400):
        obs, _, _, _, info = env.step(np.array([0.5], np.float32))
        assert set(info) >= INFO_KEYS
    t = info["t"]
    assert t == pytest.approx(399e-3, abs=1e-12)
    assert info["mode"] in MODE_KEYS and info["state"].shape == (6,)
    assert info["current"] == pytest.approx(2.5, rel=1e-6)
    assert info["reference"] == pytest.approx(float(ref(t)), abs=1e-9)
    prev = info["reference_preview"]
    assert prev.shape == (INFO_PREVIEW_STEPS,)
    np.testing.assert_allclose(prev, ref(t + 1e-3 * np.arange(1, 51)), atol=1e-9)
    assert info["params"] is base.params
    assert obs.dtype == np.float32 and obs.shape == (9,)
    assert obs[0] == pytest.approx(info["F_n"] / 5000, rel=1e-6)
    assert obs[4] == pytest.approx(info["reference"] / 5000, rel=1e-6)
    assert obs[8] == pytest.approx(float(ref(t + 0.05)) / 5000, rel=1e-6, abs=1e-7)


def test_constant_current_matches_simulate():
    """The env steps the same exact integrator as simulate()."""
    env = gym.make("WedgeClutch-v0")
    env.reset(seed=0)
    forces = []
    for _ in range(450):
        _, _, term, _, info = env.step(np.array([0.6], np.float32))
        forces.append(info["F_n"])
        assert not term
    amps = float(np.float32(0.6)) * 5.0
    traj = simulate(WedgeClutchParams(), [(0.0, amps)], 0.45)
    np.testing.assert_allclose(forces, traj.normal_force[1:], rtol=1e-9, atol=1e-6)
    assert forces[299] == pytest.approx(12740, rel=5e-3)  # docs/model.md acceptance value


def _rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(np.concatenate([obs, [r, info["F_n"]], info["state"]]))
        if term or trunc:
            break
    return np.concatenate(out)


@pytest.mark.parametrize("env_id", ["WedgeClutchRandom-v0", "WedgeClutchUnstable-v0"])
def test_determinism(env_id):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (600, 1)).astype(np.float32)
    a = _rollout(gym.make(env_id, sensor_noise=20.0), 7, actions)
    b = _rollout(gym.make(env_id, sensor_noise=20.0), 7, actions)
    c = _rollout(gym.make(env_id, sensor_noise=20.0), 8, actions)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_sensor_noise_only_on_the_observed_force():
    env = gym.make("WedgeClutch-v0", sensor_noise=50.0)
    env.reset(seed=0)
    diffs = []
    for _ in range(300):
        obs, _, _, _, info = env.step(np.array([0.3], np.float32))
        diffs.append(obs[0] * 5000 - info["F_n"])
    assert 30 < np.std(diffs) < 70  # the noise std [N], float32 rounding aside


def test_action_clipping_and_bad_actions():
    env = gym.make("WedgeClutch-v0").unwrapped
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([3.0], np.float32))
    assert info["current"] == 5.0
    _, _, _, _, info = env.step(-7.0)
    assert info["current"] == -5.0
    for bad in (np.array([np.nan], np.float32), [np.inf], np.array([-np.inf])):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(2))


def test_bad_kwargs_raise_value_error_naming_them():
    cases = {
        "alpha_deg": {"alpha_deg": 95.0},
        "k_wp": {"k_wp": -1.0},
        "observation": {"observation": "pixels"},
        "reference": {"reference": "sine"},
        "control_dt": {"control_dt": 0.0},
        "max_current": {"max_current": float("nan")},
        "randomize": {"randomize": {"alpha": (6, 10)}},
        "mu_c": {"randomize": {"mu_c": (0.1, 0.2)}},  # above mu_s at the high end
        "bogus": {"bogus": 1},
        "w_track": {"w_track": -1.0},
        "start": {"start": "middle"},
        "decision_steps": {"decision_steps": 0},
        "features": {"observation": "featurs"},
        "contact_start_prob": {"contact_start_prob": 1.5},
        "fill_force": {"fill_force": -1.0},
        "w_pre": {"w_pre": -0.1},
        "w_fill": {"w_fill": float("nan")},
        "w_abs": {"w_abs": -1.0},
        "shaping_gamma": {"shaping_gamma": 1.5},
    }
    for name, kwargs in cases.items():
        with pytest.raises(ValueError, match=name):
            gym.make("WedgeClutch-v0", **kwargs)
    env = gym.make("WedgeClutch-v0")
    with pytest.raises(ValueError, match="initial_force"):
        env.reset(options={"initial_force": -5.0})
    with pytest.raises(ValueError, match="option"):
        env.reset(options={"speed": 1})


def test_param_override_and_callable_reference():
    env = gym.make("WedgeClutch-v0", mu_c=0.11, k_wp=1.2e7, reference=lambda t: 3000.0 * (t > 0.3))
    _, info = env.reset(seed=0)
    assert info["params"].mu_c == 0.11 and info["params"].k_wp == 1.2e7
    ref = env.unwrapped.reference
    assert ref.F_final == 3000.0 and ref.t_fill == pytest.approx(0.301)
    # a reference object is used as is
    from wedge_env.reference import StepReference

    step_ref = StepReference(0.3, 2000.0, 1e4)
    env = gym.make("WedgeClutch-v0", reference=step_ref)
    env.reset(seed=0)
    assert env.unwrapped.reference is step_ref


def test_reward_bounded_and_termination_penalty():
    env = gym.make("WedgeClutch-v0", reward_clip=4.0)
    env.reset(seed=0)
    rewards = []
    term = False
    while not term:
        _, r, term, trunc, info = env.step(np.array([1.0], np.float32))
        if not term:
            rewards.append(r)
        assert not trunc
    assert -4.0 <= min(rewards) and max(rewards) <= 0.0
    assert info["termination"] == "overload" and info["F_n"] > 25e3
    steps_left = 1500 - round(info["t"] * 1e3)
    assert r == pytest.approx(-4.0 - 4.0 * steps_left)


def test_self_lock_at_zero_current():
    """At 6.5 deg, above the I = 0 equilibrium force, the force runs away with zero current."""
    p = WedgeClutchParams(alpha_deg=6.5)
    f_eq = p.static_force(0.0)  # unstable equilibrium at I = 0 [N]
    assert 3000 < f_eq < 4500
    env = gym.make("WedgeClutchUnstable-v0")
    _, info = env.reset(seed=0, options={"initial_force": f_eq + 2500.0})
    assert info["mode"] == "slip+" and info["F_n"] == pytest.approx(f_eq + 2500.0, rel=1e-6)
    while True:
        _, _, term, trunc, info = env.step(np.zeros(1, np.float32))
        if term or trunc:
            break
    assert term and info["termination"] == "self_lock"
    # below the equilibrium force the same zero current releases the clutch instead
    env.reset(seed=0, options={"initial_force": f_eq - 1000.0})
    for _ in range(1500):
        _, _, term, trunc, info = env.step(np.zeros(1, np.float32))
        if term or trunc:
            break
    assert not term and info["F_n"] < f_eq - 1000.0


def test_pickle_roundtrip_continues_identically():
    env = gym.make("WedgeClutchRandom-v0")
    env.reset(seed=5)
    for _ in range(250):
        env.step(np.array([0.4], np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(100):
        a = np.array([0.2], np.float32)
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_render_rgb_array():
    env = gym.make("WedgeClutch-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(300):
        env.step(np.array([0.5], np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 10  # not a blank image


def test_grazing_contact_is_located_not_zeno():
    """Regression: an impact whose contact force is slightly negative separates, and the
    re-contact a few microseconds later is located (it used to loop at zero time: ZenoError)."""
    from wedge_env.modes import OPEN
    from wedge_env.stepping import Discretisation, advance

    x = np.array(
        [17.713227868771106, 6.842029682179228, 0.10799904438264761]
        + [0.04164487677502335, 5.187499898940017e-09, -4.090774076051406e-05]
    )
    events = []
    advance(Discretisation(WedgeClutchParams()), x, OPEN, 1.5567705035209656, 1e-3, 0.0, events)
    kinds = [k for _, k in events]
    assert kinds[:2] == ["separate", "contact"]
    assert 1e-6 < events[1][0] - events[0][0] < 1e-4


def test_pi_controller_tracks_within_ten_percent_after_the_fill():
    """The task is feasible: fixed-gain PI keeps WedgeClutch-v0 within 10 % of F_final."""
    from wedge_env.baselines import PIController
    from wedge_env.rollout import run_episode

    env = gym.make("WedgeClutch-v0")
    for seed in (0, 1, 2):
        rec = run_episode(env, PIController(), seed=seed)
        ref = env.unwrapped.reference
        assert rec.termination == "" and len(rec.t) == 1500
        window = rec.t >= ref.t_fill
        err = np.abs(rec.force[window] - rec.reference[window]) / ref.F_final
        assert err.max() < 0.10, (seed, err.max())
        assert rec.metrics.rmse_pct < 3.0


def test_feedforward_controller_runs_and_fill_variants():
    from wedge_env.baselines import FeedforwardController
    from wedge_env.rollout import run_episode

    env = gym.make("WedgeClutch-v0")
    braked = run_episode(env, FeedforwardController(), seed=0)
    full = run_episode(env, FeedforwardController(fill="full"), seed=0)
    assert braked.termination == "" and full.termination == ""
    # full current until contact hits the plate fast: a large force overshoot during the fill
    assert full.force.max() > 15e3 > braked.force.max()
    # the open-loop current follows the static force balance on the reference
    p = WedgeClutchParams()
    k = len(braked.t) - 1
    assert braked.current[k] == pytest.approx(p.equilibrium_current(braked.reference[k]), rel=1e-6)
    with pytest.raises(ValueError, match="fill"):
        FeedforwardController(fill="slow")


# ----------------------------------------------------------------------------- input edges
@pytest.mark.parametrize("bad", ["0.5", True, np.array([1 + 1j]), np.array([object()])])
def test_non_real_actions_raise_value_error(bad):
    env = gym.make("WedgeClutch-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_numpy_scalar_kwargs_are_accepted():
    env = gym.make("WedgeClutch-v0", alpha_deg=np.float32(8.0), max_current=np.float64(4.0))
    _, info = env.reset(seed=0)
    assert info["params"].alpha_deg == pytest.approx(8.0) and env.unwrapped.max_current == 4.0
    assert type(info["params"].alpha_deg) is float


def test_step_after_termination_raises_until_reset():
    env = gym.make("WedgeClutch-v0", force_limit=200.0).unwrapped
    env.reset(seed=0)
    term = False
    for _ in range(1500):
        *_, term, _, _ = env.step(1.0)
        if term:
            break
    assert term
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0.0)
    env.reset(seed=1)
    env.step(0.0)


def test_reset_options_must_be_a_dict():
    env = gym.make("WedgeClutch-v0")
    with pytest.raises(ValueError, match="options"):
        env.reset(options="abc")


@pytest.mark.parametrize(
    ("ranges", "key"),
    [
        ({"F_2": (-100.0, 50.0)}, "F_2"),
        ({"F_1": (-1.0, 5.0)}, "F_1"),
        ({"F_2": (1e300, 1e300)}, "F_2"),
        ({"F_2": (0.0, 0.0)}, "F_2"),
        ({"rate": (0.0, 0.0)}, "rate"),
        ({"t_fill": (1.0, 2.0)}, "t_fill"),
        ({"t_2": (0.5, 1.6)}, "t_2"),
        ({"F_3": (1.0, 2.0)}, "F_3"),
        ({"rate": (2.0, 1.0)}, "rate"),
    ],
)
def test_impossible_reference_ranges_are_refused_at_make(ranges, key):
    with pytest.raises(ValueError, match=key):
        gym.make("WedgeClutch-v0", reference_ranges=ranges)


def test_random_reference_in_a_short_episode():
    env = gym.make("WedgeClutch-v0", reference="random", episode_seconds=0.3)
    env.reset(seed=0)
    assert env.unwrapped.reference.F_final > 0


def test_a_step_too_long_for_the_fastest_mode_is_refused_at_make():
    """The sub-interval count of a step is capped: no accepted input hangs (issue 12.1)."""
    with pytest.raises(ValueError, match="J_m"):
        gym.make("WedgeClutch-v0", J_m=1e-300)
    with pytest.raises(ValueError, match="k_wp"):
        gym.make("WedgeClutch-v0", k_wp=1e13)
    with pytest.raises(ValueError, match="max_current"):
        gym.make("WedgeClutch-v0", max_current=1e300)


def test_registered_specs_round_trip_through_json():
    from gymnasium.envs.registration import EnvSpec

    for env_id in IDS:
        spec = gym.spec(env_id)
        assert EnvSpec.from_json(spec.to_json()) == spec


# ----------------------------------------------------------------------------- encoder
def test_encoder_counts_quantise_the_sensor_angle_and_speed():
    counts = 500
    pitch = 2 * np.pi / counts
    exact = gym.make("WedgeClutch-v0").unwrapped
    enc = gym.make("WedgeClutch-v0", encoder_counts=counts).unwrapped
    o1, _ = exact.reset(seed=3)
    o2, _ = enc.reset(seed=3)
    assert o2[2] == 0.0
    prev = 0.0
    quantised = 0
    for k in range(400):
        a = np.array([0.6 if k < 200 else -0.3], np.float32)
        o1, r1, *_, i1 = exact.step(a)
        o2, r2, *_, i2 = enc.step(a)
        assert r1 == r2 and np.array_equal(i1["state"], i2["state"])
        theta = i1["state"][0]
        q = np.floor(theta / pitch) * pitch
        assert o2[1] == np.float32(q / 20.0)
        assert o2[2] == np.float32((q - prev) / 1e-3 / 200.0)
        assert q <= theta < q + pitch
        quantised += o1[1] != o2[1]
        prev = q
        np.testing.assert_array_equal(np.delete(o1, [1, 2]), np.delete(o2, [1, 2]))
    assert quantised > 300  # the exact angle is almost never on the grid
    for bad in (0, -3, 1.5, True, "100"):
        with pytest.raises(ValueError, match="encoder_counts"):
            gym.make("WedgeClutch-v0", encoder_counts=bad)


def test_encoder_counts_vector_env_equals_single_envs():
    n = 3
    vec = gym.make_vec("WedgeClutch-v0", num_envs=n, encoder_counts=256)
    singles = [gym.make("WedgeClutch-v0", encoder_counts=256) for _ in range(n)]
    ov, _ = vec.reset(seed=10)
    os_ = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(ov, np.array(os_))
    rng = np.random.default_rng(0)
    for _ in range(300):
        a = rng.uniform(-0.2, 1.0, (n, 1)).astype(np.float32)
        ov, *_ = vec.step(a)
        os_ = [e.step(a[i])[0] for i, e in enumerate(singles)]
        np.testing.assert_allclose(ov, np.array(os_), atol=1e-6)
