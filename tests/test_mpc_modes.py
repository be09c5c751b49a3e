"""The MPC's models of slip- and stick (mpc.model), its contact-mode choice, and closed loops
that visit those modes: the bench case slip_speed = 0 (the engaged steady state sits at the
stick/slip boundary) and a plate turning backwards (slip- throughout)."""

import collections

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import wedge_env  # noqa: E402, F401  (registers the ids)
from mpc import MPCConfig, MPCController  # noqa: E402
from mpc.adaptive import AdaptiveMPC  # noqa: E402
from mpc.model import (  # noqa: E402
    NX,
    PredictionModels,
    contact_mode,
    discrete_model,
    reduce_flow,
    reduce_state,
    steady_state,
)
from mpc.qp import CondensedQP, QPWeights  # noqa: E402
from wedge_env import Discretisation, WedgeClutchParams, advance  # noqa: E402
from wedge_env.modes import (  # noqa: E402
    OM_WB,
    SLIP_NEG,
    SLIP_POS,
    STICK,
    output_force,
    project_contact,
    stick_or_slip,
)
from wedge_env.rollout import run_episode  # noqa: E402

#: references the bench clutch can follow at 5 A: with slip_speed = 0 the friction on a wedge
#: that advances weakens the actuation (slip-: n K_t I = R t F_rs + (t + mu_c) R F_n), so
#: 5 A hold only about 2.6 kN at 10 deg (8.1 kN in slip+)
BENCH_RANGES = {"F_1": (500.0, 1500.0), "F_2": (1500.0, 2500.0)}
_I_OMWB = 3


def _slip_neg_state(p: WedgeClutchParams, force: float, speed: float) -> np.ndarray:
    """The slip- equilibrium holding ``force`` with the wedge (and the motor) moving at
    ``speed`` [rad/s of the wedge]."""
    x = np.array(p.equilibrium_state(force, -1)[0])
    x[OM_WB], x[1] = speed, p.n * speed
    project_contact(p, x)
    return x


@pytest.mark.parametrize(("alpha", "ss", "speed"), [(10.0, 0.0, 0.3), (6.5, -100.0, 0.0)])
def test_reduced_slip_neg_model_is_the_simulators_exact_step(alpha, ss, speed):
    """slip- (the wedge faster than the plate): the 4-state model's step is the simulator's,
    on the bench (the wedge advancing on a plate at rest) and on a plate turning backwards."""
    p = WedgeClutchParams(alpha_deg=alpha, slip_speed=ss)
    disc = Discretisation(p)
    m = discrete_model(disc, SLIP_NEG, 1e-3)
    x = _slip_neg_state(p, 2000.0, speed)
    x[1] += 5.0  # motor moving: a real transient
    current = p.equilibrium_current(2000.0, -1) + 1.0  # keeps the wedge advancing
    x_sim, mode = advance(disc, x, SLIP_NEG, current, 1e-3)
    assert mode == SLIP_NEG
    np.testing.assert_allclose(m.step(reduce_state(x), current), reduce_state(x_sim), rtol=1e-10)
    F_sim = output_force(disc.modes, mode, x_sim)
    assert m.C @ reduce_state(x_sim) + m.f0 == pytest.approx(F_sim, rel=1e-9)


@pytest.mark.parametrize("alpha", [10.0, 6.5])
def test_slip_neg_steady_state_is_the_static_balance(alpha):
    """n K_t I = R t F_rs + (t + mu_c) R F_n (docs/model.md, s = -1): 1,541.3 N at 3 A."""
    p = WedgeClutchParams(alpha_deg=alpha, slip_speed=0.0)
    m = PredictionModels.build(p, 1e-3, 1e-2).slip_neg
    x, current = steady_state(m, 2000.0)
    t, R = p.tan_alpha, p.R_cp
    assert current == pytest.approx((R * t * p.F_rs + (t + p.mu_c) * R * 2000.0) / (p.n * p.K_t))
    np.testing.assert_allclose(x, reduce_state(p.equilibrium_state(2000.0, -1)[0]), atol=1e-9)
    if alpha == 10.0:
        assert steady_state(m, 1541.3)[1] == pytest.approx(3.0, abs=1e-4)


@pytest.mark.parametrize("ss", [0.0, 0.5])
def test_stick_model_is_the_simulators_exact_step_on_the_stick_manifold(ss):
    """Stick lives on omega_wb = slip_speed: its model's step is the simulator's, the force
    depends on theta_wb alone, and any omega_wb is mapped onto the plate's speed. (With the
    plate turning, the current must also carry the wedge's damping c_w slip_speed.)"""
    p = WedgeClutchParams(slip_speed=ss)
    disc = Discretisation(p)
    m = discrete_model(disc, STICK, 1e-3)
    x = np.array(p.equilibrium_state(2000.0, 1)[0])
    x[OM_WB] = ss
    project_contact(p, x)
    mid = p.R_cp * p.tan_alpha * (2000.0 + p.F_rs) + p.c_w * ss  # T_c = 0: mid-cone
    current = mid / (p.n * p.K_t)
    x[0] = p.n * x[2] + p.K_t * current / p.k_sc + 1e-3  # the motor off its rest
    x[1] = p.n * ss  # turning with the wedge
    x_sim, mode = advance(disc, x, STICK, current, 1e-3)
    assert mode == STICK
    np.testing.assert_allclose(m.step(reduce_state(x), current), reduce_state(x_sim), rtol=1e-12)
    assert m.C @ reduce_state(x_sim) + m.f0 == pytest.approx(
        output_force(disc.modes, mode, x_sim), rel=1e-12
    )
    assert np.flatnonzero(m.C).tolist() == [2]  # theta_wb only
    assert not m.A[:, _I_OMWB].any() and not m.A[_I_OMWB].any() and m.c[_I_OMWB] == ss
    off = reduce_state(x) + np.array([0.0, 0.0, 0.0, 3.0])  # a wedge-speed estimate off by 3
    assert m.step(off, current)[_I_OMWB] == ss
    with pytest.raises(ValueError, match="stick has no equilibrium"):
        steady_state(m, 2000.0)


def test_stick_holds_inside_the_static_friction_cone_and_breaks_away_outside():
    """The bench at rest holding 2 kN: with the current inside the static cone
    ``R t F_rs + (t - mu_s) R F_n <= n K_t I <= R t F_rs + (t + mu_s) R F_n`` the simulator
    stays in stick with the force unchanged and the motor at the stick model's rest
    (``theta_m - n theta_wb = K_t I / k_sc``); 2 % beyond either edge it breaks away into the
    slip on that side. ``contact_mode`` (zero bands) agrees with the simulator's law."""
    p = WedgeClutchParams(slip_speed=0.0)
    disc = Discretisation(p)
    st = PredictionModels.build(p, 1e-3, 1e-2).stick
    t, R, F = p.tan_alpha, p.R_cp, 2000.0
    lo = (R * t * p.F_rs + (t - p.mu_s) * R * F) / (p.n * p.K_t)
    hi = (R * t * p.F_rs + (t + p.mu_s) * R * F) / (p.n * p.K_t)
    x0 = np.array(p.equilibrium_state(F, 1)[0])
    for current, expect in [
        (lo + 0.02 * (hi - lo), STICK),
        (hi - 0.02 * (hi - lo), STICK),
        (lo - 0.02 * (hi - lo), SLIP_POS),
        (hi + 0.02 * (hi - lo), SLIP_NEG),
    ]:
        x = x0.copy()
        x[0] = p.n * x[2] + p.K_t * current / p.k_sc  # the motor at rest under the current
        assert stick_or_slip(p, disc.modes, x)[0] == expect
        assert contact_mode(p, disc.modes, STICK, reduce_state(x)) == expect
        x1, mode, xr = x, STICK, reduce_state(x)
        for _ in range(300):  # 0.3 s: the simulator, and the stick model from the same state
            x1, mode = advance(disc, x1, mode, current, 1e-3)
            xr = st.step(xr, current)
            if expect != STICK and mode != STICK:
                break
        assert mode == expect
        if expect == STICK:
            assert output_force(disc.modes, mode, x1) == pytest.approx(F, rel=1e-12)
            np.testing.assert_allclose(xr, reduce_state(x1), rtol=1e-9, atol=1e-9)
            assert xr[0] - p.n * xr[2] == pytest.approx(p.K_t * current / p.k_sc, rel=1e-6)


def test_contact_mode_follows_the_slip_until_the_relative_speed_crosses_the_band():
    p = WedgeClutchParams(slip_speed=0.0)
    modes = Discretisation(p).modes
    x = reduce_state(_slip_neg_state(p, 2000.0, 0.0))
    x[0] = p.n * x[2] + p.K_t * p.equilibrium_current(2000.0, -1) / p.k_sc
    for speed, prev, band, expect in [
        (0.02, 1, 0.0, SLIP_NEG),  # entering contact advancing: slip-
        (-0.02, 1, 0.0, SLIP_POS),  # backing off: slip+
        (0.0, 1, 0.0, STICK),  # at rest, the slip- holding current is inside the static cone
        (-0.004, SLIP_NEG, 0.005, SLIP_NEG),  # inside the hysteresis band: still slip-
        (-0.006, SLIP_NEG, 0.005, STICK),  # beyond it: the static friction decides
    ]:
        x[_I_OMWB] = speed
        assert contact_mode(p, modes, prev, x, band) == expect, (speed, prev, band)
    p100 = WedgeClutchParams()  # a turning plate: every engaged state slips forwards
    assert contact_mode(p100, Discretisation(p100).modes, 1, x, 0.005) == SLIP_POS


def test_reduction_refuses_a_flow_that_reads_the_plate():
    p = WedgeClutchParams()
    disc = Discretisation(p)
    Phi = disc.flow(SLIP_NEG, 1e-3).copy()
    Phi[0, 4] = 1e-6  # theta_m reading S_cp
    with pytest.raises(AssertionError, match="couples the plate"):
        reduce_flow(SLIP_NEG, Phi, disc.modes[SLIP_NEG], p.slip_speed)
    with pytest.raises(ValueError, match="mode"):
        discrete_model(disc, 7, 1e-3)
    models = PredictionModels.build(p, 1e-3, 1e-2)
    assert [models.for_mode(k).mode for k in range(5)] == list(range(5))


def test_guard_keeps_the_slip_neg_plan_from_reversing_the_wedge():
    """slip- on the bench: the plate at rest, the wedge advancing, the reference 300 N below
    the force. Unguarded, the plan backs the wedge off (which slip- cannot do: the wedge would
    stick and then slip+); with the guard ``omega_wb >= slip_speed`` (here with a stiff slack
    penalty) the plan stops it."""
    p = WedgeClutchParams(slip_speed=0.0)
    m = PredictionModels.build(p, 1e-3, 1e-2).slip_neg
    x0 = reduce_state(_slip_neg_state(p, 2000.0, 0.05))
    Fs = 1e3
    row, off = m.C / Fs, m.f0 / Fs
    from mpc.model import lqr, steady_state_map

    qx = np.array([0.0, 1e-6, 0.0, 0.0])
    P, _ = lqr(m, 100.0 * np.outer(row, row) + np.diag(qx), 0.01)
    scale = p.force_per_wedge_rad * 1e-3 / Fs
    g_row = np.zeros(NX)
    g_row[_I_OMWB] = scale
    plans = {}
    for guarded in (False, True):
        qp = CondensedQP(
            model=m,
            N=30,
            out_row=row,
            out_off=off,
            target_map=steady_state_map(m, row, off),
            weights=QPWeights(100.0, qx, 0.01, 0.0, P, w_s=1e8, w_s1=1e6),
            i_max=5.0,
            bounds=(0.0, 22.5),
            guards=((g_row, 0.0, 0.0),) if guarded else (),
            guard_steps=tuple(range(1, 31)),
        )
        prm = qp.parameters(x0, np.zeros(4), 0.0, np.full(30, 1.7))
        res = qp.solve(prm)
        assert res.success
        speed = np.zeros(NX)
        speed[_I_OMWB] = 1.0
        plans[guarded] = qp.predict_output(prm, res.plan, speed, 0.0)
    assert plans[False].min() < -0.01
    assert plans[True].min() > -1e-4


def _bench_episode(ctrl, seed, **kwargs):
    kw = {"slip_speed": 0.0, "reference_ranges": BENCH_RANGES, **kwargs}
    env = gym.make("WedgeClutch-v0", **kw)
    try:
        return run_episode(env, ctrl, seed)
    finally:
        env.close()


def _up_and_down(t):
    """1 kN, then 2 kN, then back to 1 kN (ramps of 20 kN/s): the wedge must back off."""
    return float(np.interp(t, [0.3, 0.35, 0.6, 0.65, 0.95, 1.0], [0, 1e3, 1e3, 2e3, 2e3, 1e3]))


def test_oracle_mpc_predicts_with_the_true_modes_own_model_on_the_bench():
    """slip_speed = 0: a rising force advances the wedge (slip-), a falling one backs it off
    (slip+: the plate then turns faster than the wedge), a held force sticks. The QP predicts
    with the mode's model (a stick with a steady reference holds its current, no QP).
    Measured: rmse 0.64 % (0.79 % when every contact mode was predicted as slip+)."""
    ctrl = MPCController(MPCConfig(information="oracle"))
    rec = _bench_episode(ctrl, 0, observation="state", reference=_up_and_down)
    assert rec.termination == ""
    pairs = collections.Counter(
        (m, s["qp_mode"]) for m, s in zip(rec.mode, rec.stats, strict=True) if s["phase"] == "track"
    )
    for mode in ("slip-", "slip+"):
        total = sum(v for (m, _), v in pairs.items() if m == mode)
        assert total > 20 and pairs[(mode, mode)] >= 0.95 * total, pairs
    assert pairs[("stick", "stick")] > 500
    up = (rec.t > 0.6) & (rec.t < 0.65)
    down = (rec.t > 0.95) & (rec.t < 1.0)
    qp_mode = np.array([s["qp_mode"] for s in rec.stats])
    assert np.mean(qp_mode[up] == "slip-") > 0.8
    assert np.mean(qp_mode[down] == "slip+") > 0.8
    assert rec.metrics.rmse_pct < 0.7, rec.metrics


@pytest.mark.parametrize(("ss", "bound"), [(100.0, 0.15), (0.0, 0.17), (-100.0, 0.15)])
def test_oracle_mpc_tracks_a_turning_a_resting_and_a_reversed_plate(ss, bound):
    """The same engagement (10 deg) with the plate turning forwards (slip+), at rest (slip-,
    stick) and backwards (slip- throughout). Measured rmse 0.133 / 0.149 / 0.133 %; with every
    contact mode predicted as slip+ (before) 0.133 / 0.194 / 0.162 %."""
    ctrl = MPCController(MPCConfig(information="oracle"))
    rec = _bench_episode(ctrl, 3_000_000, observation="state", slip_speed=ss)
    assert rec.termination == "" and rec.metrics.rmse_pct < bound, rec.metrics
    used = {s["qp_mode"] for s in rec.stats if s["phase"] == "track"}
    if ss == 0.0:
        assert {"slip-", "stick"} <= used
    else:
        assert used == {"slip+" if ss > 0 else "slip-"}


def test_adaptive_mpc_on_the_bench_estimates_the_friction_from_slip_neg():
    """AdaptiveMPC (20 N force noise, 4096-count encoder) on the bench: its EKF tells slip-,
    stick and slip+ apart, estimates mu_c only while the wedge clearly slides (a stick with
    the slip- current looks like a slip+ of lower friction), and the MPC tracks. Measured:
    rmse 0.216 %, mu_c within 0.0012 (0.208 %, within 0.0003, before the fill's target
    followed the estimated angle, ``fill_trim``: a different touch-down); before 0.233 %
    (the EKF saw a stick throughout, so it could not estimate mu_c: at the true value only
    because the nominal was)."""
    kw = {"sensor_noise": 20.0, "encoder_counts": 4096}
    p = gym.make("WedgeClutch-v0", slip_speed=0.0).unwrapped.params
    ctrl = AdaptiveMPC(params=p)
    rec = _bench_episode(ctrl, 3_000_000, **kw)
    assert rec.termination == "" and rec.metrics.rmse_pct < 0.22, rec.metrics
    assert abs(rec.stats[-1]["mu_hat"] - p.mu_c) < 0.002
    est = [s["mode"] for s in rec.stats]
    agree = np.mean([e == m for e, m in zip(est, rec.mode, strict=True)])
    assert agree > 0.85, collections.Counter(zip(rec.mode, est, strict=True))


def test_each_slip_has_its_qp_built_once_per_parameter_set():
    """prepare() builds the QPs of both slips; a machinery built for slip+ only builds the
    slip- one on its first use, once. Near a resting plate the QPs carry the mode guards;
    with the plate turning (|slip_speed| > guard_speed) the QP is the unguarded one."""
    from mpc.controller import _build

    bench = WedgeClutchParams(slip_speed=0.0)
    ctrl = MPCController(MPCConfig(params=bench))
    mach = ctrl._cache[bench]
    assert set(mach.tracks) == {SLIP_POS, SLIP_NEG}
    assert mach.tracks[SLIP_NEG].qp.model.mode == SLIP_NEG
    # two guards per step (speed, overshoot) in the one-way slip at rest, on a second slack
    assert mach.tracks[SLIP_NEG].qp.nz == 30 + 3
    assert len(mach.tracks[SLIP_NEG].qp.guard_steps) == 2 * len(mach.tracks[SLIP_NEG].qp.con_steps)
    lazy = _build(MPCConfig(), bench)
    assert set(lazy.tracks) == {SLIP_POS}
    first = lazy.track_for(SLIP_NEG)
    assert lazy.track_for(SLIP_NEG) is first
    turning = _build(MPCConfig(), WedgeClutchParams())
    assert turning.track.nz == 30 + 2 and turning.track.guard_steps == ()
    with pytest.raises(ValueError, match="slip"):
        turning.track_for(STICK)
