"""The MPC's real-time contract (issue 21): nothing parameter-dependent is built inside ``act``
and ``act_s`` / ``act_cpu_s`` time the whole call."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest

ca = pytest.importorskip("casadi")

import wedge_env  # noqa: E402,F401  (registers the ids)
import wedge_env.modes  # noqa: E402
from mpc import MPCConfig  # noqa: E402
from mpc import ekf as ekf_module  # noqa: E402
from mpc.adaptive import AdaptiveMPC  # noqa: E402
from wedge_env.registration import registered_ids  # noqa: E402
from wedge_env.rollout import run_episode  # noqa: E402
from wedge_env.stepping import Discretisation  # noqa: E402


class _Counter:
    """Counts CasADi Function / solver constructions and model (mode, discretisation) builds."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.n = {"Function": 0, "conic": 0, "nlpsol": 0, "build_modes": 0, "Discretisation": 0}
        self.on = False
        init = ca.Function.__init__

        def function_init(obj, *a, **k):
            self.n["Function"] += self.on
            return init(obj, *a, **k)

        monkeypatch.setattr(ca.Function, "__init__", function_init)
        for name in ("conic", "nlpsol"):
            monkeypatch.setattr(ca, name, self._wrap(name, getattr(ca, name)))
        bm = self._wrap("build_modes", wedge_env.modes.build_modes)
        monkeypatch.setattr(wedge_env.modes, "build_modes", bm)
        monkeypatch.setattr(ekf_module, "build_modes", bm)
        post = Discretisation.__post_init__

        def disc_post(obj, *a, **k):
            self.n["Discretisation"] += self.on
            return post(obj, *a, **k)

        monkeypatch.setattr(Discretisation, "__post_init__", disc_post)

    def _wrap(self, name, f):
        def wrapped(*a, **k):
            self.n[name] += self.on
            return f(*a, **k)

        return wrapped


def test_counter_sees_builds(monkeypatch):
    """The counter itself: a new controller's construction counts (the test below can fail);
    a QP shape not seen before in this process builds its solver (horizon 17)."""
    c = _Counter(monkeypatch)
    c.on = True
    cfg = MPCConfig(horizon=17, fill_horizon=13)
    AdaptiveMPC.for_env("WedgeClutch-v0", model_range=((9.9, 10.1), (0.115, 0.125)), config=cfg)
    assert c.n["Function"] > 0 and c.n["conic"] > 0
    assert c.n["build_modes"] > 0 and c.n["Discretisation"] > 0


@pytest.mark.parametrize(
    ("env_id", "seed"),
    [("WedgeClutchRandom-v0", 3), ("WedgeClutchUnstable-v0", 0), ("WedgeClutchRandom-v0", 11)],
)
def test_nothing_is_built_in_act(monkeypatch, env_id, seed):
    """An episode (model switches, both slips, stick, the EKF over its range) after construction
    and reset builds no CasADi function, solver, mode set or discretisation."""
    c = _Counter(monkeypatch)
    ctrl = AdaptiveMPC.for_env(env_id)
    env = gym.make(env_id, sensor_noise=20.0)
    act = ctrl.act

    def counted_act(observation, info):  # count inside act only (the env builds its plant)
        c.on = True
        try:
            return act(observation, info)
        finally:
            c.on = False

    ctrl.act = counted_act
    rec = run_episode(env, ctrl, seed)
    assert rec.termination == ""
    models = {s["model"] for s in rec.stats}
    assert c.n == dict.fromkeys(c.n, 0), (c.n, models)


def test_act_s_times_the_whole_call():
    """``act_s`` covers the parameter EKF's step (it used to be stamped before it): a slowed
    EKF step shows in ``act_s`` and ``act_cpu_s``, not in the solver's ``wall_s``."""
    ctrl = AdaptiveMPC.for_env("WedgeClutch-v0", model_range=((9.9, 10.1), (0.115, 0.125)))
    step = ctrl.ekf.step

    def slow_step(*a, **k):
        t = time.process_time()
        while time.process_time() - t < 0.02:  # 20 ms of CPU
            pass
        return step(*a, **k)

    ctrl.ekf.step = slow_step
    env = gym.make("WedgeClutch-v0", sensor_noise=20.0, max_episode_steps=5)
    rec = run_episode(env, ctrl, 0)
    act = np.array([s["act_s"] for s in rec.stats])
    cpu = np.array([s["act_cpu_s"] for s in rec.stats])
    wall = np.array([s["wall_s"] for s in rec.stats])
    assert np.all(act >= 0.02) and np.all(cpu >= 0.02)
    assert np.all(act - wall >= 0.02)


def test_grid_is_prepared_and_clipped():
    """Every grid point of model_range is built at construction (the fill QP shared along the
    friction axis: the open mode has no friction); an estimate outside the range keys to the
    nearest prepared point."""
    ctrl = AdaptiveMPC.for_env("WedgeClutch-v0", model_range=((9.8, 10.2), (0.11, 0.13)))
    assert ctrl._key_lo == (-2, -1) and ctrl._key_hi == (2, 1)
    machs = [ctrl._cache[ctrl._grid_params((a, m))] for a in range(-2, 3) for m in (-1, 0, 1)]
    assert len({id(m) for m in machs}) == 15
    for a in range(-2, 3):
        row = [ctrl._cache[ctrl._grid_params((a, m))] for m in (-1, 0, 1)]
        assert row[0].fill is row[1].fill is row[2].fill
        assert np.array_equal(row[0].models.open_fill.A, row[2].models.open_fill.A)
    assert len({id(m.fill) for m in machs}) == 5
    assert ctrl._key_of(14.0, 10.0, 0.1, 0) == 2 and ctrl._key_of(0.0, 0.12, 0.01, 1) == -1


def test_coarse_points_beyond_the_family_are_prepared_and_keyed():
    """With the default model range, coarse angle points out to the estimates' range are
    built too (plants outside the family); an estimate beyond the fine range keys to the
    nearest of them, with a hysteresis of 0.65 coarse steps there."""
    ctrl = AdaptiveMPC.for_env("WedgeClutch-v0", grid=(0.5, 0.03), outer_alpha_step=1.0)
    assert ctrl._key_lo[0] == -4 and ctrl._key_hi[0] == 4  # 8..12 deg (alpha_range's top)
    assert ctrl._alpha_keys == [-10, -8, -6, *range(-4, 5)]  # 5, 6, 7 deg beyond
    for ka in (-10, -8, -6):
        assert ctrl._grid_params((ka, 0)) in ctrl._cache
    assert ctrl._key_of(6.2, 10.0, 0.5, 0) == -8 and ctrl._key_of(5.4, 10.0, 0.5, 0) == -10
    assert ctrl._key_of(7.9, 10.0, 0.5, 0) == -4  # back inside: the fine points
    ctrl._model_key = (-8, 0)
    assert ctrl._key_of(6.55, 10.0, 0.5, 0) == -8 and ctrl._key_of(6.7, 10.0, 0.5, 0) == -6
    none = AdaptiveMPC.for_env("WedgeClutch-v0", grid=(0.5, 0.03), outer_alpha_step=None)
    assert none._key_of(5.4, 10.0, 0.5, 0) == -4


def test_compiled_and_casadi_paths_give_the_same_actions(tmp_path, monkeypatch):
    """The per-step functions as compiled C (the QP step: vectors, daqp solve, check; the
    parameter EKF's step; the Kalman filter's update) and through CasADi's
    virtual machine: the same actions to 1e-9 over 3 episodes; the compiled libraries land in
    $WEDGE_ENV_CACHE, keyed by their code's hash."""
    from mpc import compiled

    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("WEDGE_ENV_CACHE", str(tmp_path))
    monkeypatch.setattr(compiled, "_memo", {})
    monkeypatch.setattr(compiled, "_state", {})
    rng = ((7.5, 8.5), (0.11, 0.13))
    fast = AdaptiveMPC.for_env("WedgeClutchRandom-v0", model_range=rng)
    assert compiled.path().startswith("compiled C")
    slow = AdaptiveMPC.for_env(
        "WedgeClutchRandom-v0", model_range=rng, config=MPCConfig(compile=False)
    )
    assert fast.ekf._f.is_compiled and not slow.ekf._f.is_compiled
    assert fast._kf._update.is_compiled and not slow._kf._update.is_compiled
    qp_fast, qp_slow = (c._cache[c.params].track for c in (fast, slow))
    assert qp_fast._step.is_compiled and not qp_slow._step.is_compiled
    # compiled: the Kalman update and the slip's QP step fused; through CasADi: apart
    assert qp_fast._filtered.is_compiled and qp_slow._filtered is None
    fill_fast, fill_slow = (c._cache[c.params].fill for c in (fast, slow))
    assert fill_fast._filtered.is_compiled and fill_slow._filtered is None
    libs = sorted(p.name for p in tmp_path.iterdir())
    assert any(n.startswith("qp_step_daqp_") for n in libs) and all(n.endswith(".so") for n in libs)
    assert any(n.startswith("filtered_daqp_") for n in libs)
    assert any(n.startswith("fill_daqp_") for n in libs)
    fused = []
    solve_filtered = qp_fast.solve_filtered.__func__

    def counted(qp, *a, **k):
        fused.append(qp)
        return solve_filtered(qp, *a, **k)

    monkeypatch.setattr(type(qp_fast), "solve_filtered", counted)
    env = gym.make("WedgeClutchRandom-v0", sensor_noise=20.0)
    for seed in (0, 1, 2):
        fused.clear()
        a = run_episode(env, fast, seed)
        n_fused = len(fused)
        b = run_episode(env, slow, seed)
        assert len(fused) == n_fused  # the CasADi path never fuses
        np.testing.assert_allclose(a.current, b.current, rtol=0, atol=1e-9 * 5.0)
        assert {s["model"] for s in a.stats} == {s["model"] for s in b.stats}
        slips = sum(s["qp_mode"] in ("slip+", "slip-") for s in a.stats)
        fills = sum(s["phase"] == "fill" for s in a.stats)
        tracked = sum(q.shift_warm for q in fused)  # the fill QP's warm start is unshifted
        # every slip and fill decision: one fused call (of its slip's or the fill's QP)
        assert slips > 500 and fills > 100
        assert tracked == slips and len(fused) - tracked == fills


def test_fused_update_and_qp_step_equal_the_two_calls_and_the_casadi_vm():
    """The compiled fused call (Kalman update, QP vectors from the updated estimate, daqp,
    check) gives what the update and the QP step give apart (through CasADi), and what the
    same fused function gives through CasADi's virtual machine, to 1e-9, over a warm-started
    sequence on a slip model."""
    from mpc import compiled
    from mpc.estimator import _kf_update, kf_update_function, measurement_rows
    from mpc.machinery import _build
    from mpc.model import PredictionModels
    from wedge_env.modes import SLIP_POS
    from wedge_env.params import WedgeClutchParams

    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    p = WedgeClutchParams(alpha_deg=8.0)
    fast = _build(MPCConfig(information="sensors", params=p), p).track_for(SLIP_POS)
    slow = _build(MPCConfig(information="sensors", params=p, compile=False), p)
    slow = slow.track_for(SLIP_POS)
    assert fast.qp._filtered is not None and slow.qp._filtered is None
    models = PredictionModels.build(p, 1e-3, 1e-2)
    H, off = measurement_rows(models, SLIP_POS)
    B = models.for_mode(SLIP_POS).B
    kf = _kf_update(False)
    vm = fast.qp._filtered.f  # the fused function itself, through the virtual machine
    x_eq = np.array([30.0, 0.0, 0.18, 0.0])
    rng = np.random.default_rng(4)
    R = np.array([400.0, 1e-8, 1e-4])
    for k in range(8):
        xi = np.concatenate([x_eq + rng.normal(scale=[0.05, 0.5, 2e-4, 2e-3]), [0.01, 20.0]])
        Pk = np.diag(rng.uniform(0.5, 2.0, 6)) * [1e-4, 1e-2, 1e-8, 1e-4, 1e-6, 1e2]
        y = H @ xi + off + rng.normal(scale=[20.0, 1e-4, 1e-2])
        ref = np.full(30, 2000.0 + 300.0 * k)
        warm = fast.qp._have_warm
        res, xi_f, P_f = fast.qp.solve_filtered(xi, Pk, y, R, 0.5, ref)
        rest = fast.qp._filtered.ins[7].copy()  # u_prev, reference, shift, warm start
        xi_s, P_s = kf(xi, Pk, y, H, off, np.ones(3), R)
        pr = slow.qp.parameters(xi_s[:4], B * xi_s[4], 0.5, (ref - xi_s[5]) / 1e3)
        res_s = slow.qp.solve(pr)
        assert res.success and res_s.success and warm == (k > 0)
        np.testing.assert_allclose(xi_f, xi_s, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(P_f, P_s, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(res.plan, res_s.plan, rtol=0, atol=1e-9)
        mats = [fast.qp._filtered._in[i] for i in range(vm.n_in())]
        mats[0], mats[1], mats[2], mats[6], mats[7] = xi, Pk.T.ravel(), y, R, rest
        shapes = [vm.sparsity_in(i).shape for i in range(vm.n_in())]
        out = vm(*[ca.DM(np.reshape(m, s, order="F")) for m, s in zip(mats, shapes, strict=True)])
        plan = np.clip(np.asarray(out[2]).ravel()[: fast.qp.nu], -5.0, 5.0)
        np.testing.assert_allclose(plan, res.plan, rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.asarray(out[0]).ravel(), xi_f, rtol=1e-12, atol=1e-12)
    assert kf_update_function().name() == "kf_update"


def test_without_a_compiler_the_casadi_path_runs(monkeypatch):
    """CC naming no compiler: the functions run through CasADi, and the path says so."""
    from mpc import compiled

    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    monkeypatch.setattr(compiled, "_memo", {})
    monkeypatch.setattr(compiled, "_state", {})
    ctrl = AdaptiveMPC.for_env("WedgeClutch-v0", model_range=((10.0, 10.0), (0.12, 0.12)))
    assert not ctrl.ekf._f.is_compiled and not ctrl._cache[ctrl.params].track._step.is_compiled
    assert compiled.path().startswith("CasADi virtual machine (no C compiler")


@pytest.mark.parametrize("env_id", registered_ids())
def test_mpc_of_every_id_runs_on_its_1ms_sensors_plant(env_id):
    """make_controller("mpc", id) for every registered id (the -v1 ids included): the nominal
    model of the id's family, the id's force-noise spec, one short episode on the id's 1 ms
    sensors plant (what ``wedge-env evaluate --env <id>`` runs); the id's own env at 10 ms
    decisions (a -v1 id, or decision_steps 2 / 10) is refused in one line, before the reset."""
    from experiments.controllers import make_controller
    from wedge_env.decision import plant_env
    from wedge_env.registration import nominal_params

    one_ms = {"decision_steps": 1, "observation": "sensors"} if env_id.endswith("-v1") else {}
    ctrl = make_controller("mpc-1ms", env_id, env_kwargs=one_ms)  # (the id at 1 ms)
    p, max_current = nominal_params(env_id)
    assert (ctrl.params.alpha_deg, ctrl.params.mu_c) == (p.alpha_deg, p.mu_c)
    assert ctrl.config.max_current == max_current and ctrl.sensor_noise >= 20.0
    env = gym.wrappers.TimeLimit(plant_env(env_id), 60)
    rec = run_episode(env, ctrl, 0)
    assert rec.termination == "" and len(rec.stats) == 60
    assert np.all(np.isfinite(rec.current))
    slow_envs = [gym.make(env_id, decision_steps=k) for k in (2, 10)]
    if env_id.endswith("-v1"):
        slow_envs.append(gym.make(env_id))
    for env in slow_envs:
        with pytest.raises(ValueError, match=r"needs observation \(9,\) at 1 plant step") as exc:
            run_episode(env, ctrl, 0)
        assert "\n" not in str(exc.value)


def test_sensor_noise_spec_is_passed_from_the_env():
    """The registry hands the env's force-noise std to the MPC (at least the tuned 20 N)."""
    from experiments.controllers import make_controller

    assert (
        make_controller("mpc", "WedgeClutch-v0", env_kwargs={"sensor_noise": 60.0}).sensor_noise
        == 60.0
    )
    assert make_controller("mpc", "WedgeClutch-v0").sensor_noise == 20.0
    assert (
        AdaptiveMPC.for_env("WedgeClutch-v1", env_kwargs={"sensor_noise": 80.0}).sensor_noise
        == 80.0
    )
