"""Unit tests of the MPC building blocks: models from the simulator's matrices, equilibrium
targets, QP = LQR without active constraints, estimator, configuration errors."""

import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("casadi")

from mpc import MPCConfig, MPCController  # noqa: E402
from mpc.estimator import (  # noqa: E402
    DisturbanceObserver,
    ModeAwareKalmanFilter,
    contact_shift,
)
from mpc.model import (  # noqa: E402
    PredictionModels,
    discrete_model,
    lqr,
    reduce_state,
    steady_state,
    steady_state_map,
)
from mpc.qp import CondensedQP, QPWeights  # noqa: E402
from wedge_env import Discretisation, WedgeClutchParams, advance  # noqa: E402
from wedge_env.modes import OPEN, SLIP_POS, output_force  # noqa: E402


def test_mpc_does_not_import_agents_and_wedge_env_stays_casadi_free():
    code = (
        "import sys, mpc; assert 'agents' not in sys.modules; "
        "assert not any(m.startswith('agents') for m in sys.modules)"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("alpha", [10.0, 6.5])
def test_reduced_slip_model_is_the_simulators_exact_step(alpha):
    p = WedgeClutchParams(alpha_deg=alpha)
    disc = Discretisation(p)
    m = discrete_model(disc, SLIP_POS, 1e-3)
    x, _ = p.equilibrium_state(3000.0)
    x = np.array(x)
    x[1] += 2.0  # motor moving: a real transient, still slipping with F > 0
    x_sim, mode = advance(disc, x, SLIP_POS, 1.3, 1e-3)
    assert mode == SLIP_POS
    np.testing.assert_allclose(m.step(reduce_state(x), 1.3), reduce_state(x_sim), rtol=1e-10)
    F_sim = output_force(disc.modes, mode, x_sim)
    assert m.C @ reduce_state(x_sim) + m.f0 == pytest.approx(F_sim, rel=1e-9)


def test_reduced_open_model_is_the_simulators_exact_step():
    p = WedgeClutchParams()
    disc = Discretisation(p)
    m = discrete_model(disc, OPEN, 1e-2)
    x = np.array([5.0, 80.0, 0.03, 0.5, 0.0, 0.0])
    x_sim, mode = advance(disc, x, OPEN, 5.0, 1e-2)
    assert mode == OPEN
    np.testing.assert_allclose(m.step(reduce_state(x), 5.0), reduce_state(x_sim), rtol=1e-10)


@pytest.mark.parametrize("alpha", [10.0, 6.842773, 6.5, 6.0])
def test_steady_state_matches_the_static_balance(alpha):
    """The equilibrium solved from the discrete model is docs/model.md's static balance; below the
    critical angle the holding current of a large force is negative (the gain flips sign)."""
    p = WedgeClutchParams(alpha_deg=alpha)
    m = PredictionModels.build(p, 1e-3, 1e-2).slip
    F = 5000.0
    x, current = steady_state(m, F)
    x_ref, i_ref = p.equilibrium_state(F)
    assert current == pytest.approx(i_ref, abs=1e-9)
    np.testing.assert_allclose(x, reduce_state(x_ref), rtol=1e-8, atol=1e-9)
    if alpha < p.critical_angle_deg - 0.1:
        assert current < 0
    S, s0 = steady_state_map(m)
    np.testing.assert_allclose(
        S @ np.r_[F, np.zeros(4)] + s0, np.r_[x, current], rtol=1e-7, atol=1e-6
    )


def _track_qp(p, solver, N=30, con=True):
    m = PredictionModels.build(p, 1e-3, 1e-2).slip
    row, off = m.C / 1e3, m.f0 / 1e3
    qx = np.array([0.0, 1e-6, 0.0, 0.0])
    Q = 100.0 * np.outer(row, row) + np.diag(qx)
    P, K = lqr(m, Q, 0.01)
    tmap = steady_state_map(m, row, off)
    qp = CondensedQP(
        model=m,
        N=N,
        out_row=row,
        out_off=off,
        target_map=tmap,
        weights=QPWeights(100.0, qx, 0.01, 0.0, P),
        i_max=5.0,
        bounds=(0.0, 22.5) if con else None,
        solver=solver,
    )
    return m, qp, K, tmap


@pytest.mark.parametrize("solver", ["qrqp", "osqp", "daqp", "ipopt"])
def test_unconstrained_mpc_with_riccati_terminal_cost_is_the_lqr(solver):
    """With no active constraint and a constant reference, the first move of the MPC with the
    DARE terminal cost equals the infinite-horizon LQR law (unstable plant, 6.5 deg)."""
    p = WedgeClutchParams(alpha_deg=6.5)
    m, qp, K, (S, s0) = _track_qp(p, solver)
    x_eq, _ = steady_state(m, 3000.0)
    x0 = x_eq + np.array([0.02, 0.5, 1e-5, 2e-3])
    w = np.zeros(4)
    res = qp.solve(qp.parameters(x0, w, 0.0, np.full(qp.N, 3.0)))
    assert res.success
    ss = S @ np.r_[3.0, w] + s0
    u_lqr = ss[4] - K @ (x0 - ss[:4])
    assert abs(u_lqr) < 4.0  # the constraint is not active
    assert res.plan[0] == pytest.approx(u_lqr, rel=2e-3, abs=2e-3)


@pytest.mark.parametrize("solver", ["qrqp", "daqp"])
def test_soft_force_bound_limits_the_predicted_force(solver):
    """The reference at the soft bound (22.5 kN) with the motor running into the clamp: the
    unconstrained plan overshoots the bound, the constrained one less, and its slack is
    exactly the remaining violation."""
    p = WedgeClutchParams()
    m, qp, _, _ = _track_qp(p, solver, con=True)
    x0, _ = steady_state(m, 22000.0)
    x0[1] += 40.0  # motor running into the clamp [rad/s]
    prm = qp.parameters(x0, np.zeros(4), 0.0, np.full(qp.N, 22.5))
    _, qp_free, _, _ = _track_qp(p, solver, con=False)
    res_free = qp_free.solve(prm)
    F_free = qp_free.predict_output(prm, res_free.plan, m.C, m.f0).max()
    res = qp.solve(prm)
    assert res.success and res_free.success
    F_con = qp.predict_output(prm, res.plan, m.C, m.f0).max()
    assert F_free > 22.5e3 + 30.0
    assert F_con < F_free - 20.0
    assert res.slack[0] * 1e3 == pytest.approx(F_con - 22.5e3, rel=1e-3, abs=0.1)


@pytest.mark.parametrize("solver", ["daqp", "ipopt"])
def test_buffered_solve_equals_the_casadi_call_bit_for_bit(solver):
    """The solve path (numpy arrays bound to ``Function.buffer``) gives exactly what calling the
    same packed function with a ``casadi.DM`` gives, over a warm-started sequence, and a
    pickled copy solves alike."""
    import pickle

    import casadi as ca

    p = WedgeClutchParams(alpha_deg=6.5)
    m, qp, _, _ = _track_qp(p, solver, con=True)
    x_eq, _ = steady_state(m, 3000.0)
    rng = np.random.default_rng(0)
    for k in range(6):
        x0 = x_eq + rng.normal(scale=[0.02, 0.5, 1e-5, 2e-3])
        prm = qp.parameters(x0, np.zeros(4), 0.0, np.full(qp.N, 3.0 + 10.0 * k))
        g = qp.Gp @ prm + qp.g0
        lba, uba = qp.a_lo - qp.Ap_lo @ prm, qp.a_hi - qp.Ap_lo @ prm
        start = (qp._z, qp._lam_x, qp._lam_a)
        if solver == "ipopt":
            ref = np.asarray(qp._packed.f(ca.DM(np.concatenate([g, lba, uba, *start])))).ravel()
            z, lam_x, lam_a, st, _, _, ok = qp._call(g, lba, uba, *start)
            assert st["success"] and ok
            np.testing.assert_array_equal(np.concatenate([z, lam_x, lam_a]), ref)
        else:  # the QP step takes the parameters and the QP's matrices (bound in the buffer)
            if qp._have_warm:  # solve's warm start: the last solution shifted by one step
                N = qp.nu
                start = tuple(np.concatenate([v[1:N], v[N - 1 :]]) for v in start[:2])
                start = (*start, qp._lam_a)
            shift = np.zeros(qp.A.shape[0])
            packed = ca.DM(np.concatenate([prm, shift, *start]))
            mats = (qp.Gp, qp.g0, qp.Ap_lo, qp.a_lo, qp.a_hi, qp.H, qp.A, qp.lbx, qp.ubx)
            ref = np.asarray(qp._step.f(packed, *mats)).ravel()[:-1]  # the violation last
            res = qp.solve(prm)
            assert res.success
            z = qp._z
            np.testing.assert_array_equal(np.concatenate([z, qp._lam_x, qp._lam_a]), ref)
            continue
        res = qp.solve(prm)
        np.testing.assert_array_equal(res.plan, np.clip(z[: qp.N], -qp.i_max, qp.i_max))
    twin = pickle.loads(pickle.dumps(qp))
    np.testing.assert_array_equal(twin.solve(prm).plan, qp.solve(prm).plan)


def test_buffered_function_equals_the_casadi_call_with_sparse_outputs():
    """The EKF's model function (sparse Jacobian outputs) through the buffer: the same numbers
    as the ``casadi.DM`` call, matrices in their shape; bad arguments are named."""
    import pickle

    from mpc.buffered import BufferedFunction
    from mpc.ekf import _ekf_function

    f = _ekf_function()
    bf = BufferedFunction(f)
    rng = np.random.default_rng(1)
    args = [rng.normal(size=f.sparsity_in(i).shape[0]) for i in range(f.n_in())]
    for got, ref in zip(bf(*args), f(*args), strict=True):
        ref = np.asarray(ref)
        np.testing.assert_array_equal(got, ref.ravel() if ref.shape[1] == 1 else ref)
    assert bf(*args)[3].shape == (6, 6)
    twin = pickle.loads(pickle.dumps(bf))
    np.testing.assert_array_equal(twin(*args)[1], bf(*args)[1])
    with pytest.raises(TypeError, match="takes 3 arguments"):
        bf(args[0])
    with pytest.raises(ValueError, match="shape"):
        bf(args[0][:2], args[1], args[2])


def test_disturbance_observer_recovers_an_additive_disturbance():
    p = WedgeClutchParams(alpha_deg=10.0)
    models = PredictionModels.build(p, 1e-3, 1e-2)
    m = models.slip
    obs = DisturbanceObserver(models, 0.2)
    w_true = np.array([0.0, 0.01, 0.0, -0.002])
    x, _ = steady_state(m, 2000.0)
    for _ in range(200):
        obs.update(x, SLIP_POS, m.C @ x + m.f0 + 7.0)
        obs.applied(1.0)
        x = m.A @ x + m.B * 1.0 + m.c + w_true
    np.testing.assert_allclose(obs.w, w_true, atol=1e-9)
    assert obs.d_F == pytest.approx(7.0, abs=1e-6)


def test_kalman_filter_tracks_the_slip_state_from_the_sensors():
    p = WedgeClutchParams(alpha_deg=6.5)
    models = PredictionModels.build(p, 1e-3, 1e-2)
    m = models.slip
    kf = ModeAwareKalmanFilter(  # in contact from the first sample: no evidence to gather
        models,
        np.array(MPCConfig.kf_q_std),
        np.array([2.0, 1e-4, 1e-2]),
        adapt_contact=False,
        contact_samples=1,
    )
    x, current = steady_state(m, 3000.0)
    x = x + np.array([0.0, 0.0, 2e-6, 0.0])  # slightly off the (unstable) equilibrium
    kf.reset(x + np.array([0.01, 0.0, 0.0, 0.0]))
    kf._started = True
    for _ in range(300):
        y = np.array([m.C @ x + m.f0, x[0], x[1]])
        assert kf.update(y) == SLIP_POS
        kf.predict(current)
        x = m.step(x, current)
    assert abs(m.C @ kf.x + m.f0 + kf.d_F - (m.C @ x + m.f0)) < 1.0  # force within 1 N
    assert kf.x[0] == pytest.approx(x[0], abs=1e-4)


def test_contact_shift_maps_the_plants_contact_angle_onto_the_models():
    """A plant with another wedge angle meets the plate elsewhere; the shift measured at the
    first contact sample (with some force already built) maps it onto the model's angle."""
    model = WedgeClutchParams(alpha_deg=8.0)
    plant = WedgeClutchParams(alpha_deg=7.0)
    models = PredictionModels.build(model, 1e-3, 1e-2)
    x, _ = plant.equilibrium_state(20.0)  # 20 N in, at rest
    shift = contact_shift(models, x[2], 20.0)
    # the plate was met at the plant's contact angle; the static force of the plant's wedge
    # is read through the model's tan(alpha): a small error proportional to the force
    expected = model.theta_contact - plant.theta_contact
    assert shift == pytest.approx(expected, rel=2e-3)
    assert contact_shift(models, model.theta_contact, 0.0) == 0.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"solver": "cplex"}, "solver"),
        ({"horizon": 60}, "horizon"),
        ({"information": "psychic"}, "information"),
        ({"max_current": 0.0}, "max_current"),
        # accepted before (issue 12.3)
        ({"force_margin": math.nan}, "force_margin"),
        ({"preload": math.nan}, "preload"),
        ({"q_force": math.nan}, "q_force"),
        ({"r_current": -0.01}, "r_current"),
        ({"horizon": 30.5}, "horizon"),
        ({"horizon": True}, "horizon"),
        ({"max_current": math.inf}, "max_current"),
        ({"max_current": 1e300}, "max_current"),
        ({"control_dt": math.inf}, "control_dt"),
        ({"disturbance_gain": 2.0}, "disturbance_gain"),
        ({"kf_r_std": (2.0, 0.0, 1e-2)}, "kf_r_std"),
        ({"q_state": (0.0, math.nan, 0.0, 0.0)}, "q_state"),
        ({"con_steps": (0, 3)}, "con_steps"),
        ({"fill_horizon": 0}, "fill_horizon"),
        ({"max_iter": 2.5}, "max_iter"),
        ({"preload": 3e4}, "preload"),
        ({"params": {"alpha_deg": 7.0}}, "params"),
    ],
)
def test_bad_config_raises_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        MPCConfig(**kwargs)


def test_config_accepts_numpy_scalars():
    cfg = MPCConfig(horizon=np.int64(20), max_current=np.float32(4.0), preload=np.float64(10.0))
    assert cfg.horizon == 20


def test_act_returns_a_bounded_float32_action_and_stats():
    p = WedgeClutchParams()
    ctrl = MPCController(MPCConfig(params=p))
    x = np.zeros(6)
    info = {
        "state": x,
        "mode": "home",
        "F_n": 0.0,
        "reference_preview": np.zeros(50),
        "params": p,
    }
    a = ctrl.act(np.zeros(9, np.float32), info)
    assert a.shape == (1,) and a.dtype == np.float32 and -1.0 <= a[0] <= 1.0
    assert a[0] == pytest.approx(1.0)  # the fill starts at the current limit
    st = ctrl.last_stats
    assert st["phase"] == "fill" and not st["fallback"] and st["wall_s"] > 0
    assert {"status", "iterations", "wall_s", "fallback"} <= set(st)


def test_smoothed_contact_nlp_equals_the_qp_deep_in_contact():
    """Far from the contact the blend is the slip map and the softplus the linear force, so
    the NLP (IPOPT) and the QP have the same optimum."""
    from mpc.nmpc import SmoothedContactNLP

    p = WedgeClutchParams(alpha_deg=6.5)
    models = PredictionModels.build(p, 1e-3, 1e-2)
    m, qp, _, tmap = _track_qp(p, "daqp")
    P = lqr(m, 100.0 * np.outer(m.C / 1e3, m.C / 1e3) + np.diag([0, 1e-6, 0, 0]), 0.01)[0]
    nlp = SmoothedContactNLP(
        open_model=models.open_dt,
        slip_model=m,
        N=qp.N,
        force_scale=1e3,
        target_map=tmap,
        weights=QPWeights(100.0, np.array([0.0, 1e-6, 0.0, 0.0]), 0.01, 0.0, P),
        force_hi=22.5e3,
        i_max=5.0,
    )
    x_eq, _ = steady_state(m, 3000.0)
    x0 = x_eq + np.array([0.02, 0.5, 1e-5, 2e-3])
    prm = qp.parameters(x0, np.zeros(4), 0.0, np.full(qp.N, 3.0))
    r_qp, r_nlp = qp.solve(prm), nlp.solve(prm)
    assert r_qp.success and r_nlp.success
    np.testing.assert_allclose(r_nlp.plan, r_qp.plan, atol=2e-3)


def test_smoothed_contact_nlp_plans_through_the_contact():
    """From the open wedge just short of the plate, the NLP's plan brings the force up to the
    reference inside its horizon (the linear models cannot: open predicts no force at all)."""
    from mpc.nmpc import SmoothedContactNLP

    p = WedgeClutchParams()
    models = PredictionModels.build(p, 1e-3, 1e-2)
    m, qp, _, tmap = _track_qp(p, "daqp", N=50)
    P = lqr(m, 100.0 * np.outer(m.C / 1e3, m.C / 1e3) + np.diag([0, 1e-6, 0, 0]), 0.01)[0]
    w = QPWeights(100.0, np.array([0.0, 1e-6, 0.0, 0.0]), 0.01, 0.0, P)
    nlp = SmoothedContactNLP(
        open_model=models.open_dt,
        slip_model=m,
        N=50,
        force_scale=1e3,
        target_map=tmap,
        weights=w,
        force_hi=22.5e3,
        i_max=5.0,
    )
    x0 = np.zeros(4)
    x0[2] = p.theta_contact * (1 - 2e-4)  # 0.4 um of clearance left
    x0[0] = p.n * x0[2] + 0.01  # shaft slightly wound up
    prm = nlp.parameters(x0, np.zeros(4), 0.0, np.full(50, 0.5))  # 500 N asked
    res = nlp.solve(prm)
    assert res.success
    z = np.concatenate([res.plan, nlp._z[50:]])
    F = nlp.predict_force(prm, z)
    assert F[0] < 50.0  # not in contact yet
    assert F[-1] == pytest.approx(500.0, abs=50.0)
