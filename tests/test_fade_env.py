"""The varying-friction ids (issue 24): the crossing of alpha* inside an engagement, the new
parameters' ranges, the info fields of the true-information contract, single vs vector env,
and the existing ids unchanged."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import wedge_env
from wedge_env import WedgeClutchParams
from wedge_env.drive import FRICTION_INFO
from wedge_env.params import FRICTION_MODEL_FIELDS, RANGES
from wedge_env.registration import SCENARIOS_FADE
from wedge_env.rollout import InfoView, allowed_fields

FADE_IDS = sorted(SCENARIOS_FADE)
#: the fixed current profile of the crossing test: 3 A for 0.25 s (the fill), then 0.25 A
FILL_STEPS, FILL_ACTION, HOLD_ACTION = 25, 0.6, 0.05


def _fixed_profile(env_id: str, seed: int) -> list[dict]:
    env = gym.make(env_id)
    _, info = env.reset(seed=seed)
    infos = [info]
    for k in range(env.unwrapped.config.n_decisions):
        a = FILL_ACTION if k < FILL_STEPS else HOLD_ACTION
        _, _, term, trunc, info = env.step(np.array([a], np.float32))
        infos.append(info)
        if term or trunc:
            break
    return infos


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_default_fade_id_crosses_alpha_star_inside_the_engagement(seed):
    """Stable at the start of contact, unstable before the end (mu rose through tan(7 deg))."""
    infos = _fixed_profile("WedgeClutchFade-v1", seed)
    contact = next(i for i in infos if i["mode"] in ("slip+", "slip-", "stick"))
    p = infos[0]["params"]
    assert p.alpha_deg == 7.0 and p.friction_varies
    assert contact["slip_stable"] and contact["mu_c"] < p.tan_alpha
    unstable = [i for i in infos if not i["slip_stable"]]
    assert unstable, "the slip model never became unstable"
    first = unstable[0]
    assert first["t"] < 1.5 and first["mu_c"] > math.tan(math.radians(7.0))
    assert first["slip_speed"] < contact["slip_speed"]  # the driveline slowed down
    assert first["t"] > contact["t"]
    # the friction only rose (the mu-v curve) while the plate slowed
    mus = [i["mu_c"] for i in infos]
    assert mus[-1] > mus[0]
    # after the crossing the constant current cannot hold it: a self-lock
    assert infos[-1]["termination"] == "self_lock"


def test_the_random_fade_family_draws_plants_that_start_stable():
    env = gym.make("WedgeClutchFadeRandom-v1")
    seen = set()
    for seed in range(5):
        _, info = env.reset(seed=seed)
        p = info["params"]
        seen.add((p.mu_c, p.J_d, p.dmu_v, p.slip_speed))
        assert info["slip_stable"] and p.slip_stable_at(p.slip_speed, p.T_0)
        assert not p.slip_stable_at(0.0, p.T_0)  # at rest it is self-locking
    assert len(seen) == 5


#: a value outside the range of every new field, beyond each end where one exists
_OUTSIDE = [
    (name, bad)
    for name in FRICTION_MODEL_FIELDS
    for bad in (RANGES[name][0] - 1.0 - abs(RANGES[name][0]), RANGES[name][1] * 2.0 + 1.0)
]


@pytest.mark.parametrize(("name", "bad"), _OUTSIDE)
def test_every_new_parameter_is_refused_outside_its_range_naming_it(name, bad):
    with pytest.raises(ValueError, match=rf"WedgeClutchParams\.{name} must lie in \[") as exc:
        WedgeClutchParams(**{name: bad})
    assert len(str(exc.value).splitlines()) == 1
    with pytest.raises(ValueError, match=name):  # also as an env kwarg
        gym.make("WedgeClutchFade-v1", **{name: bad})


def test_the_friction_curve_is_the_documented_one():
    p = WedgeClutchParams(
        **{
            k: v
            for k, v in SCENARIOS_FADE["WedgeClutchFade-v1"].items()
            if k in WedgeClutchParams.field_names()
        }
    )
    w, T = 40.0, p.T_amb + 10.0
    expected = p.mu_c + p.dmu_v * math.exp(-w / p.omega_v) + p.dmu_dT * 10.0
    assert p.friction(w, T) == pytest.approx(expected, rel=1e-14)
    assert p.friction(-w, T) == p.friction(w, T)
    assert p.friction(0.0, 1e4) == 0.0  # clipped at 0 (a hot pack: 0.146 - 3e-4 x 9647 K)
    assert p.critical_angle_deg_at(100.0, p.T_amb) < 7.0 < p.critical_angle_deg_at(0.0, p.T_amb)
    held = p.held(50.0, p.T_amb)
    assert not held.friction_varies and held.mu_c == p.friction(50.0, p.T_amb)
    assert held.slip_speed == 50.0 and held.mu_s >= held.mu_c


@pytest.mark.parametrize("env_id", FADE_IDS)
def test_info_carries_the_friction_state_as_state_contract_fields(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    for key in FRICTION_INFO:
        assert key in info
        assert key in allowed_fields("state", "nominal")
        assert key not in allowed_fields("sensors", "true")
    view = InfoView(info, "sensors", "nominal")
    with pytest.raises(KeyError, match="mu_c"):
        view["mu_c"]
    assert InfoView(info, "state", "nominal")["slip_speed"] == info["params"].slip_speed


@pytest.mark.parametrize("env_id", FADE_IDS)
def test_single_and_vector_env_agree(env_id):
    n = 3
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    envs = [gym.make(env_id) for _ in range(n)]
    vo, vi = venv.reset(seed=5)
    for i, e in enumerate(envs):
        o, info = e.reset(seed=5 + i)
        assert np.array_equal(o, vo[i])
    rng = np.random.default_rng(0)
    done = np.zeros(n, dtype=bool)
    steps = 0
    for k in range(60):
        a = np.where(k < 3, 0.6, 0.05 + 0.05 * rng.standard_normal(n)).astype(np.float32)
        vo, vr, vt, vtr, vi = venv.step(a[:, None])
        for i, e in enumerate(envs):
            if done[i]:
                continue
            o, r, t, tr, info = e.step(a[i : i + 1])
            steps += 1
            assert np.array_equal(o, vo[i]) and r == vr[i] and (t, tr) == (vt[i], vtr[i])
            for key in (*FRICTION_INFO, "F_n", "termination"):
                assert info[key] == vi[key][i], (key, k, i)
            if "plant_F_n" in info:  # (the -v1 ids: the plant steps of a decision)
                np.testing.assert_array_equal(info["plant_F_n"], vi["plant_F_n"][i])
            done[i] = t or tr
    assert steps > 100


def test_existing_ids_have_no_varying_friction_and_no_new_info():
    for env_id in (*wedge_env.SCENARIOS, *wedge_env.SCENARIOS_V1):
        env = gym.make(env_id)
        _, info = env.reset(seed=0)
        assert not info["params"].friction_varies, env_id
        assert not set(FRICTION_INFO) & set(info), env_id
        assert type(env.unwrapped._engine).__name__ == "BatchKernel", env_id


def test_a_flat_curve_with_a_driveline_steps_the_wedge_as_the_paper_plant():
    """Friction constant (dmu_v = dmu_dT = 0) but a driveline: the DriveKernel's steps of the
    wedge equal the constant-friction env's (another path through the engine) to 1e-6 N while
    the plate keeps slipping."""
    kw = {"alpha_deg": 10.0, "start": "contact", "episode_seconds": 0.3}
    a = wedge_env.env.WedgeClutchEnv(**kw)
    b = wedge_env.env.WedgeClutchEnv(**kw, J_d=10.0, c_d=0.01)
    a.reset(seed=0)
    _, ib = b.reset(seed=0)
    for k in range(300):
        act = np.array([0.3 if k < 100 else 0.5])
        _, _, _, _, ia = a.step(act)
        _, _, _, _, ib = b.step(act)
        assert abs(ia["F_n"] - ib["F_n"]) <= 1e-6, k
        assert ia["mode"] == ib["mode"]
    assert 90.0 < ib["slip_speed"] < 100.0 and ib["temperature"] > b.params.T_0


def test_the_v0_twins_are_the_1ms_plants_of_the_v1_ids():
    from experiments.cli import _plant
    from wedge_env.registration import DESIGN_V1

    for v1 in ("WedgeClutchFade-v1", "WedgeClutchFadeRandom-v1"):
        v0 = v1.replace("-v1", "-v0")
        assert SCENARIOS_FADE[v1] == {**SCENARIOS_FADE[v0], **DESIGN_V1}
        twin, kwargs = _plant(v1, {})
        assert twin == v0 and kwargs["sensor_noise"] == 20.0
        env = gym.make(v0)
        assert env.spec.max_episode_steps == 1500 and env.observation_space.shape == (9,)


def test_the_benchmark_has_a_scenario_per_fade_plant():
    from experiments.benchmark.scenarios import SCENARIOS as BENCH

    fade, rand = BENCH["fade"], BENCH["fade-random"]
    assert fade.env_id == "WedgeClutchFade-v0" and not fade.randomized
    assert fade.alpha_deg == 7.0 and fade.nominal_params().friction_varies
    assert rand.randomized and rand.alpha_deg is None
    assert set(rand.ranges) == {"mu_c", "dmu_v", "J_d", "slip_speed"}
    centre = rand.nominal_params()
    assert centre.J_d == pytest.approx(0.5) and centre.mu_c == pytest.approx(0.113)


def test_simulate_refuses_a_plant_whose_friction_varies():
    p = WedgeClutchParams(J_d=0.5)
    with pytest.raises(ValueError, match="friction_varies"):
        wedge_env.simulate(p, [(0.0, 1.0)], 0.01)
