"""Closed-loop episodes of the MPC on the registered envs (issue 4's acceptance tests).

Each episode is 1500 steps at about 0.2-0.4 ms per step; the budget is 1-2 seeds per case.
"""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import wedge_env  # noqa: E402, F401  (registers the ids)
from mpc import MPCConfig, MPCController  # noqa: E402
from wedge_env import WedgeClutchParams  # noqa: E402
from wedge_env.rollout import run_episode  # noqa: E402

#: issue 4's RMSE bound: 3 % of the final reference force, after the fill
RMSE_PCT = 3.0


def _episode(env_id, controller, seed, **env_kwargs):
    env = gym.make(env_id, **env_kwargs)
    try:
        return run_episode(env, controller, seed)
    finally:
        env.close()


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("WedgeClutch-v0", {}),
        ("WedgeClutchUnstable-v0", {}),
        ("WedgeClutch-v0", {"alpha_deg": 6.0}),
        ("WedgeClutch-v0", {"alpha_deg": 6.842773}),  # the critical angle
        ("WedgeClutch-v0", {"alpha_deg": 7.3}),
    ],
)
@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow)])
def test_oracle_mpc_tracks_without_termination(env_id, kwargs, seed):
    ctrl = MPCController(MPCConfig(information="oracle"))
    rec = _episode(env_id, ctrl, seed, observation="state", **kwargs)
    m = rec.metrics
    assert rec.termination == ""
    assert len(rec.t) == 1500
    assert m.rmse_pct < RMSE_PCT, m
    assert not any(s["fallback"] for s in rec.stats)
    # the fill and the engaged phase were both used; the fill took < 0.32 s (0.29 s at 6 deg)
    phases = [s["phase"] for s in rec.stats]
    assert phases[0] == "fill" and phases[-1] == "track"
    assert phases.index("track") < 320
    # the current limit was respected by the plan itself
    assert np.max(np.abs(rec.current)) <= 5.0 + 1e-9


@pytest.mark.parametrize(("mu_plant", "seed"), [(0.14, 0), (0.10, 1)])
def test_mu_c_mismatch_at_7_deg_is_offset_free(mu_plant, seed):
    """Plant mu_c = 0.14 at 7 deg is unstable (alpha* = 7.97 deg) while the model (0.12) is
    stable, and the reverse-signed error 0.10: no self-lock, and the disturbance estimate
    removes the steady-state error."""
    model = WedgeClutchParams(alpha_deg=7.0, mu_c=0.12)
    plant = model.replace(mu_c=mu_plant)
    assert plant.slip_stable == (mu_plant < 0.12)
    ctrl = MPCController(MPCConfig(params=model))
    rec = _episode("WedgeClutchNearCritical-v0", ctrl, seed, mu_c=mu_plant)
    assert rec.termination == ""
    F2 = rec.reference[-1]
    last = rec.t > rec.t[-1] - 0.2  # the last 0.2 s hold F_2
    err = rec.force[last] - rec.reference[last]
    assert np.max(np.abs(err)) < 0.005 * F2
    assert rec.metrics.rmse_pct < RMSE_PCT


def test_mismatch_without_disturbance_estimate_leaves_an_offset():
    """The same mismatch with the disturbance estimate off: a steady-state error remains (so
    the test above measures the estimator, not luck)."""
    model = WedgeClutchParams(alpha_deg=7.0, mu_c=0.12)
    ctrl = MPCController(MPCConfig(params=model, disturbance_gain=0.0))
    rec = _episode("WedgeClutchNearCritical-v0", ctrl, 0, mu_c=0.14)
    assert rec.termination == ""
    last = rec.t > rec.t[-1] - 0.2
    err = np.mean(rec.force[last] - rec.reference[last])
    assert abs(err) > 2.0


@pytest.mark.parametrize(("alpha_plant", "information"), [(7.0, "oracle"), (9.0, "sensors")])
def test_unknown_wedge_angle_still_engages_and_holds(alpha_plant, information):
    """Model at 8 deg, plant at 7 deg (the plate is 13 % further: the fill target creeps on
    until contact) or 9 deg (met 11 % early: the contact angle is re-anchored). Degraded
    tracking around the contact, but no termination and no steady-state error."""
    ctrl = MPCController(
        MPCConfig(params=WedgeClutchParams(alpha_deg=8.0), information=information)
    )
    rec = _episode("WedgeClutch-v0", ctrl, 0, alpha_deg=alpha_plant)
    assert rec.termination == ""
    assert "slip+" in rec.mode
    last = rec.t > rec.t[-1] - 0.2
    assert np.max(np.abs(rec.force[last] - rec.reference[last])) < 0.005 * rec.reference[-1]
    assert rec.metrics.rmse_pct < 10.0


@pytest.mark.parametrize(
    ("env_id", "noise"),
    [("WedgeClutch-v0", 0.0), ("WedgeClutchUnstable-v0", 0.0), ("WedgeClutchUnstable-v0", 20.0)],
)
def test_sensors_only_with_kalman_filter(env_id, noise):
    cfg = MPCConfig(information="sensors", kf_r_std=(noise + 1.0, 1e-4, 1e-2))
    ctrl = MPCController(cfg)
    rec = _episode(env_id, ctrl, 0, observation="sensors", sensor_noise=noise)
    assert rec.termination == ""
    assert rec.metrics.rmse_pct < RMSE_PCT
    assert {s["mode"] for s in rec.stats} == {"home", "open", "slip+"}  # estimated modes


def test_sensors_setting_does_not_read_the_true_state():
    """Hide ``info["state"]``: the sensors controller still runs."""

    class Hide(gym.Wrapper):
        def _strip(self, info):
            return {k: v for k, v in info.items() if k not in ("state", "mode", "F_n")}

        def reset(self, **kw):
            obs, info = self.env.reset(**kw)
            return obs, self._strip(info)

        def step(self, action):
            obs, r, term, trunc, info = self.env.step(action)
            self.last_info = info
            return obs, r, term, trunc, self._strip(info)

    env = Hide(gym.make("WedgeClutchUnstable-v0", episode_seconds=0.5))
    ctrl = MPCController(MPCConfig(information="sensors", params=WedgeClutchParams(alpha_deg=6.5)))
    obs, info = env.reset(seed=3)
    ctrl.reset(3)
    for _ in range(500):
        obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
        assert not term
        if trunc:
            break
    assert env.last_info["mode"] == "slip+"
    assert abs(env.last_info["F_n"] - env.last_info["reference"]) < 0.03 * 2000.0


def test_soft_force_bound_prevents_overload():
    """force_limit below the drawn holding force: the MPC holds the soft bound (0.9 of the
    limit) instead of overloading."""
    ctrl = MPCController(MPCConfig(force_limit=4000.0))
    rec = _episode("WedgeClutch-v0", ctrl, 1, force_limit=4000.0)  # seed 1: F_2 = 5.8 kN
    assert rec.reference[-1] > 4000.0
    assert rec.termination == ""
    assert rec.force.max() < 4000.0
    assert rec.force[-1] == pytest.approx(3600.0, abs=20.0)


@pytest.mark.parametrize(("solver", "seconds"), [("qrqp", 0.7), ("osqp", 0.7), ("ipopt", 0.7)])
def test_other_solvers_close_the_loop(solver, seconds):
    ctrl = MPCController(MPCConfig(solver=solver))
    rec = _episode("WedgeClutchUnstable-v0", ctrl, 0, episode_seconds=seconds)
    assert rec.termination == ""
    assert rec.metrics.rmse_pct < RMSE_PCT
    assert {s["solver"] for s in rec.stats} == {solver}


def test_smoothed_contact_nlp_variant_takes_over_the_approach():
    """The IPOPT NLP variant: the fill QP hands over before contact (the NLP sees the plate
    within its horizon), the arrival is soft and the loop tracks (0.45 s: ~3 s of IPOPT)."""
    ctrl = MPCController(MPCConfig(solver="ipopt-nlp"))
    rec = _episode("WedgeClutchUnstable-v0", ctrl, 0, episode_seconds=0.45)
    assert rec.termination == ""
    phases = [s["phase"] for s in rec.stats]
    k_track = phases.index("track")
    k_contact = rec.mode.index("slip+")
    assert k_track < k_contact  # the NLP planned the last part of the approach
    assert rec.force[: k_contact + 20].max() < 300.0  # soft arrival (preload 50 N)
    assert rec.metrics.rmse_pct < RMSE_PCT
    assert not any(s["fallback"] for s in rec.stats)


def test_forced_solver_failures_fall_back_and_are_flagged():
    """40 consecutive failures while holding the unstable clutch: the loop keeps running on
    the rest of the last plan and then the LQR law, flags every such step, and does not
    self-lock."""
    env = gym.make("WedgeClutchUnstable-v0")
    ctrl = MPCController(MPCConfig())
    obs, info = env.reset(seed=0)
    ctrl.reset(0)
    flags = []
    for k in range(1500):
        if k == 500:
            ctrl.force_failures(40)
        obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
        flags.append(ctrl.last_stats["fallback"])
        assert not term
        if trunc:
            break
    flags = np.array(flags)
    assert flags[500:540].all() and not flags[:500].any() and not flags[540:].any()
    assert abs(info["F_n"] - info["reference"]) < 0.03 * info["reference"]


def test_tiny_iteration_limit_fails_every_solve_without_crashing():
    ctrl = MPCController(MPCConfig(solver="qrqp", max_iter=1))
    rec = _episode("WedgeClutch-v0", ctrl, 0, episode_seconds=0.4)
    assert len(rec.t) == 400
    fb = [s["fallback"] for s in rec.stats]
    assert sum(fb) > 300
    assert all(np.isfinite(rec.current)) and np.max(np.abs(rec.current)) <= 5.0


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [10.0, 7.3, 6.842773, 6.5, 6.0])
@pytest.mark.parametrize("information", ["oracle", "sensors"])
def test_sweep_many_seeds(alpha, information):
    ctrl = MPCController(MPCConfig(information=information))
    for seed in range(10):
        rec = _episode("WedgeClutch-v0", ctrl, seed, alpha_deg=alpha)
        assert rec.termination == ""
        assert rec.metrics.rmse_pct < RMSE_PCT


def _perturbed_run(information, bad_steps, corrupt, solver_error_at=(), steps=560):
    """Run an episode, corrupting the inputs at ``bad_steps`` with ``corrupt(k, obs, info)``."""
    env = gym.make("WedgeClutch-v0", observation="sensors")
    ctrl = MPCController(MPCConfig(information=information))
    obs, info = env.reset(seed=0)
    ctrl.reset(0)
    stats = []
    for k in range(steps):
        o, i = obs, info
        if k in bad_steps:
            o, i = corrupt(k, obs.copy(), dict(info))
        if k in solver_error_at:
            mach = ctrl._mach

            def boom(*args, **kwargs):
                raise RuntimeError("Error in Function::call for 'mpc_qp' [Conic]")

            mach.track.solve, restore = boom, mach.track.solve
        action = ctrl.act(o, i)
        if k in solver_error_at:
            mach.track.solve = restore
        stats.append(ctrl.last_stats)
        obs, _, term, trunc, info = env.step(action)
        assert not term and np.all(np.isfinite(action))
    return stats, info


def _nan_everywhere(k, obs, info):
    info["state"] = np.full(6, np.nan)
    info["F_n"] = np.inf if k % 2 else np.nan
    obs[:] = np.nan
    preview = np.array(info["reference_preview"], dtype=float)
    preview[k % preview.size] = np.nan if k % 3 else np.inf
    info["reference_preview"] = preview
    return obs, info


@pytest.mark.parametrize("information", ["oracle", "sensors"])
def test_nan_inputs_are_rejected_held_and_flagged_and_the_loop_recovers(information):
    """Issue 12.3: one NaN used to break every later solve. Bad samples in the tracking phase
    (and one at the very first step) are held, flagged, and the episode goes on unharmed."""
    bad = {0, 450, 451, 452, 500}
    stats, info = _perturbed_run(information, bad, _nan_everywhere)
    source = "state" if information == "oracle" else "observation"
    for k, st in enumerate(stats):
        if k in bad:
            assert set(st["rejected"]) == {source, "reference_preview"}, (k, st)
        else:
            assert st["rejected"] == (), (k, st)
    assert not any(st["fallback"] for st in stats[453:])
    assert abs(info["F_n"] - info["reference"]) < 0.03 * info["reference"]


def test_a_solver_exception_goes_to_the_fallback():
    stats, info = _perturbed_run("oracle", set(), _nan_everywhere, solver_error_at={450, 451})
    for k in (450, 451):
        assert stats[k]["fallback"] and "error" in stats[k]["status"], stats[k]
    assert not any(st["fallback"] for st in stats[452:])
    assert abs(info["F_n"] - info["reference"]) < 0.05 * info["reference"]
