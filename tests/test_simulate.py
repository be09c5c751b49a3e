"""simulate() and the exact integrator: docs/model.md acceptance values, static balance, exactness,
event handling details and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from wedge_env import WedgeClutchParams, build_modes, simulate
from wedge_env import modes as hybrid
from wedge_env import stepping as ig
from wedge_env.modes import HOME, MODE_KEYS, N_GUARDS, OPEN, SLIP_POS, STICK, TH_WB
from wedge_env.stepping import scalar

P = WedgeClutchParams()
I_STAR = -0.660419  # docs/model.md: holds 21,617 N at 6.5 deg
#: stick-slip bench case: no plate rotation, steps down and up
BENCH_STEPS = [(0.0, 3.0), (0.35, 1.5), (0.5, 3.5), (0.65, 0.8), (0.8, 2.5)]


@pytest.fixture(scope="module")
def step_3a():
    return simulate(P, [(0.0, 3.0)], 1.0)


def _one(traj, kind, index=0):
    return traj.event_times(kind)[index]


def test_3a_step_acceptance_values(step_3a):
    tr = step_3a
    assert _one(tr, "release") == pytest.approx(1.70e-3, abs=5e-6)
    assert _one(tr, "contact") == pytest.approx(0.23779, abs=5e-6)
    assert tr.force_at(0.3) == pytest.approx(12740, rel=5e-3)
    assert tr.force_at(0.45) == pytest.approx(22036, rel=5e-3)
    assert _one(tr, "separate") == pytest.approx(0.6107, abs=5e-5)
    assert _one(tr, "contact", 1) == pytest.approx(0.7991, abs=5e-5)
    assert [k for _, k in tr.events] == ["release", "contact", "separate", "contact"]
    assert all(type(t) is float for t, _ in tr.events)


def test_trajectory_arrays(step_3a):
    tr = step_3a
    n = 1001
    assert tr.t.shape == (n,) and tr.state.shape == (n, 6) and tr.normal_force.shape == (n,)
    assert tr.mode.shape == (n,) and tr.mode_id.shape == (n,) and tr.current.shape == (n,)
    assert tr.friction_torque.shape == (n,)
    np.testing.assert_allclose(tr.t, np.arange(n) * 1e-3, atol=1e-15)
    assert set(tr.mode) <= {"home", "open", "slip", "stick"}
    assert tr.mode[0] == "home" and tr.mode[100] == "open" and tr.mode[300] == "slip"
    assert np.all(tr.normal_force[tr.mode == "open"] == 0.0)
    assert np.all(tr.normal_force >= 0.0)
    # slipping with s = +1: T_f = mu_c R F_n
    slip = tr.mode == "slip"
    np.testing.assert_allclose(
        tr.friction_torque[slip], P.mu_c * P.R_cp * tr.normal_force[slip], rtol=1e-9
    )
    assert tr.current[0] == 3.0 and tr.params is P


def test_fig12_knife_edge_current_acceptance_values():
    q = P.replace(alpha_deg=6.5)
    assert q.equilibrium_current(21617.0) == pytest.approx(I_STAR, abs=2e-5)
    tr = simulate(q, [(0.0, 1.0), (0.3, I_STAR)], 2.0, start="contact")
    assert tr.force_at(0.3) == pytest.approx(8496, rel=5e-3)
    assert tr.force_at(1.0) == pytest.approx(20924, rel=5e-3)
    assert tr.force_at(2.0) == pytest.approx(21617, rel=5e-3)
    # +-1e-3 A away from I*: runs away (less pull) or drops to zero (more pull)
    up = simulate(q, [(0.0, 1.0), (0.3, I_STAR + 1e-3)], 5.0, start="contact", stop_force=25e3)
    down = simulate(q, [(0.0, 1.0), (0.3, I_STAR - 1e-3)], 5.0, start="contact")
    assert up.events[-1][1] == "overload" and up.t[-1] < 5.0
    assert down.normal_force[-1] == 0.0 and "separate" in [k for _, k in down.events]
    assert down.t[np.argmax(down.normal_force[300:] == 0.0) + 300] < 4.0


@pytest.mark.parametrize("alpha", [8.0, 10.0, 15.0])
@pytest.mark.parametrize("current", [1.0, 3.0])
def test_static_balance_after_long_constant_current(alpha, current):
    q = P.replace(alpha_deg=alpha)
    tr = simulate(q, [(0.0, current)], 15.0)
    assert tr.mode[-1] == "slip"
    expected = q.static_force(current, 1)
    assert tr.normal_force[-1] == pytest.approx(expected, rel=1e-4)
    assert abs(tr.state[-1, 3]) < 1e-3  # the wedge has stopped


def test_static_balance_weakening_direction():
    q = P.replace(slip_speed=-100.0)  # the plate turns the other way: eq. (4)
    tr = simulate(q, [(0.0, 3.0)], 15.0)
    assert tr.normal_force[-1] == pytest.approx(q.static_force(3.0, -1), rel=1e-4)
    assert tr.normal_force[-1] == pytest.approx(1541.3, abs=5.0)


def test_result_does_not_depend_on_the_step_size():
    """Exact integration: the grid only samples the same trajectory."""
    base = simulate(P, [(0.0, 3.0), (0.4, 1.0)], 0.8, dt=1e-3)
    for dt in (2.5e-4, 2e-3, 5e-3):
        tr = simulate(P, [(0.0, 3.0), (0.4, 1.0)], 0.8, dt=dt)
        every = int(round(dt / 1e-3)) if dt > 1e-3 else 1
        if dt < 1e-3:
            idx = np.arange(0, len(tr.t), int(round(1e-3 / dt)))
            np.testing.assert_allclose(tr.normal_force[idx], base.normal_force, rtol=0, atol=1e-6)
        else:
            np.testing.assert_allclose(
                tr.normal_force, base.normal_force[::every], rtol=0, atol=1e-6
            )
        assert [k for _, k in tr.events] == [k for _, k in base.events]
        for (ta, _), (tb, _) in zip(tr.events, base.events, strict=True):
            assert ta == pytest.approx(tb, abs=1e-10)


def test_callable_current_equals_step_list_on_the_grid():
    steps = simulate(P, [(0.0, 2.0), (0.2, 3.0), (0.35, -1.0)], 0.5)
    func = simulate(P, lambda t: 2.0 if t < 0.2 - 1e-9 else (3.0 if t < 0.35 - 1e-9 else -1.0), 0.5)
    np.testing.assert_allclose(func.normal_force, steps.normal_force, atol=1e-6)
    np.testing.assert_allclose(func.state, steps.state, rtol=1e-9, atol=1e-12)


def test_breakpoint_inside_a_step_is_exact():
    """A current step between grid points: the split step must equal a fine grid's result."""
    coarse = simulate(P, [(0.0, 3.0), (0.3004, 0.5)], 0.4, dt=1e-3)
    fine = simulate(P, [(0.0, 3.0), (0.3004, 0.5)], 0.4, dt=2e-4)
    np.testing.assert_allclose(fine.normal_force[::5], coarse.normal_force, atol=1e-6)


def test_stick_slip_bench_case_chatters():
    q = P.replace(slip_speed=0.0)
    tr = simulate(q, BENCH_STEPS, 1.0)
    kinds = [k for _, k in tr.events]
    assert kinds.count("stick") > 100 and kinds.count("slip") > 100
    gaps = np.diff([t for t, k in tr.events if k in ("stick", "slip")])
    assert gaps.min() < 6e-4  # switches closer than one control step
    stick = tr.mode == "stick"
    assert np.all(tr.state[stick, 3] == 0.0)  # the wedge stands still with the plate
    # static friction holds in stick: |T_c| <= mu_s R F_n
    assert np.all(np.abs(tr.friction_torque[stick]) <= q.mu_s * q.R_cp * tr.normal_force[stick])


def test_graze_between_guard_samples_is_located():
    """Regression: in the bench case the wedge touches zero speed for ~0.1 ms, between two
    guard samples (both negative); the Radau reference (rtol 1e-10) sticks at 0.39312777 s."""
    q = P.replace(slip_speed=0.0)
    tr = simulate(q, BENCH_STEPS, 0.395)
    sticks = np.array(tr.event_times("stick"))
    assert np.min(np.abs(sticks - 0.3931277734726395)) < 1e-6


def test_stop_force_overload():
    tr = simulate(P.replace(alpha_deg=6.5), [(0.0, 1.0)], 3.0, stop_force=25e3)
    assert tr.events[-1][1] == "overload"
    assert tr.normal_force[-1] > 25e3 >= tr.normal_force[-2]
    assert len(tr.t) == len(tr.normal_force) < 3001
    assert np.all(np.isfinite(tr.state))


def test_start_contact_and_bad_start():
    x, mode = hybrid.initial_state(P, "contact")
    assert x[TH_WB] == pytest.approx(P.theta_contact)
    assert mode == OPEN  # the return spring pulls the wedge off with zero current
    x, mode = hybrid.initial_state(P, "home")
    assert mode == HOME and not x.any()
    with pytest.raises(ValueError, match="start"):
        simulate(P, [(0.0, 1.0)], 0.1, start="middle")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"current": [(0.0, math.nan)]}, "not finite"),
        ({"current": [(0.0, 1.0), (0.1, math.inf)]}, "not finite"),
        ({"current": lambda t: math.nan}, "not finite"),
        ({"current": lambda t: "x"}, "number"),
        ({"current": [(0.0, "a")]}, "number"),
        ({"current": []}, "empty"),
        ({"current": [(0.1, 1.0), (0.05, 2.0)]}, "increasing"),
        ({"current": [(math.nan, 1.0)]}, "finite"),
        ({"current": [1.0, 2.0]}, "pairs"),
        ({"dt": -1e-3}, "dt"),
        ({"dt": 0.0}, "dt"),
        ({"dt": math.nan}, "dt"),
        ({"t_end": -1.0}, "t_end"),
        ({"t_end": math.inf}, "t_end"),
        ({"t_end": 1e-4}, "t_end"),
        ({"t_end": 100.0, "dt": 100.0}, "dt"),  # was 110 s and 5.5 GB (issue 12.1)
    ],
)
def test_bad_input_raises_clear_value_errors(kwargs, match):
    args = {"current": [(0.0, 1.0)], "t_end": 0.1, "dt": 1e-3} | kwargs
    with pytest.raises(ValueError, match=match):
        simulate(P, args["current"], args["t_end"], dt=args["dt"])


def test_bad_params_and_advance_input():
    with pytest.raises(TypeError):
        simulate({"alpha_deg": 10.0}, [(0.0, 1.0)], 0.1)
    with pytest.raises(ValueError, match="k_wp"):
        simulate(P.replace(k_wp=-1.0), [(0.0, 1.0)], 0.1)
    disc = ig.Discretisation(P)
    with pytest.raises(ValueError, match="current"):
        ig.advance(disc, np.zeros(6), HOME, math.nan, 1e-3)
    with pytest.raises(ValueError, match="step"):
        ig.advance(disc, np.zeros(6), HOME, 1.0, -1e-3)


def test_the_work_of_one_step_is_bounded():
    """Sub-intervals per step are capped (no hang, no memory blow-up): a step too long for the
    fastest mode is refused with a ValueError naming the step, before any work."""
    disc = ig.Discretisation(P)
    assert disc.n_sub(1e-3) <= ig.MAX_SUB_INTERVALS
    with pytest.raises(ValueError, match="h=5 s.*MAX_SUB_INTERVALS"):
        disc.n_sub(5.0)
    with pytest.raises(ValueError, match="MAX_SUB_INTERVALS"):
        ig.advance(disc, np.zeros(6), HOME, 1.0, 5.0)
    # the stiffest corner inside the parameter ranges needs ~4e4 sub-intervals per 1 ms
    corner = P.replace(
        J_wg=1e-4, J_wb=1e-4, M_wb=0.01, M_cp=0.01, c_wb=1e3, c_wp=1e4, k_wp=1e9, R_cp=1.0
    )
    stiff = ig.Discretisation(corner)  # building it is cheap
    with pytest.raises(ValueError, match="k_wp"):
        stiff.n_sub(1e-3)
    with pytest.raises(ValueError, match="MAX_SUB_INTERVALS"):
        simulate(corner, [(0.0, 1.0)], 0.01)
    traj = simulate(P, [(0.0, 3.0)], 2.0, dt=0.1)  # the largest grid: 800 sub-intervals
    assert np.isfinite(traj.normal_force).all() and traj.normal_force[-1] > 0


#: parameter sets whose slip modes a home-made batched balancing (before issue 20) scaled
#: otherwise than LAPACK's gebal: the batched flows then differed from the Discretisation's
BALANCE_CASES = [
    {"K_t": 0.15548771057150415, "c_swb": 179.66519229470532, "k_wp": 14955970.591481611,
     "slip_speed": 118.55419844806947},
    {"J_wg": 0.0046667673730342585, "R_cp": 0.07671743194434348, "mu_c": 0.06624255612772915,
     "mu_s": 0.14255090499739304},
    {"J_m": 0.0005365269118449532, "J_wg": 0.002040084031561565, "K_t": 0.05943866215602785,
     "mu_s": 0.21436563311955092},
]  # fmt: skip


@pytest.mark.parametrize(
    "case",
    [
        "clutch modes",
        "random sparse, wide range",
    ],
)
def test_batched_balance_is_lapacks(case):
    """``balance`` on a stack is LAPACK's gebal (scipy's ``matrix_balance``) bit for bit."""
    from scipy.linalg import matrix_balance

    rng = np.random.default_rng(1)
    if case == "clutch modes":
        ps = [P.replace(**c) for c in BALANCE_CASES]
        ps += [P.replace(alpha_deg=a, mu_c=m) for a in (6.0, 8.0, 10.0) for m in (0.10, 0.13)]
        A = np.array([[m.augmented for m in build_modes(p)] for p in ps]).reshape(-1, 8, 8)
    else:
        A = rng.standard_normal((300, 8, 8)) * np.exp(rng.uniform(-20, 20, (300, 8, 1)))
        A *= np.exp(rng.uniform(-20, 20, (300, 1, 8))) * (rng.random((300, 8, 8)) < 0.5)
    Mb, d = ig.balance(A)
    for k in range(len(A)):
        Mb_k, (d_k, _) = matrix_balance(A[k], permute=False, separate=True)
        np.testing.assert_array_equal(d[k], d_k)
        np.testing.assert_array_equal(Mb[k], Mb_k)


def test_batched_flows_equal_the_discretisation():
    """The vector env's batched expm (balanced Pade-13) is the Discretisation's, bit for bit
    (the same balancing, the same exponential, the same held rows)."""
    from wedge_env.stepping import flows as _flows

    ps = [P.replace(alpha_deg=a, mu_c=m) for a, m in [(6.2, 0.13), (9.5, 0.10), (10.0, 0.12)]]
    ps += [P.replace(**changes) for changes in BALANCE_CASES]
    discs = [ig.Discretisation(p) for p in ps]
    aug = np.stack([[m.augmented for m in d.modes] for d in discs])
    for h in (1e-3, 1e-3 / 8):
        E = _flows(aug, h)
        for i, d in enumerate(discs):
            for m in range(5):
                np.testing.assert_array_equal(E[i, m], d.flow(m, h))


# ------------------------------------------------------------------ integrator internals
@pytest.mark.parametrize("mode", range(5))
def test_flow_matches_scipy_expm(mode):
    disc = ig.Discretisation(P)
    M = disc.modes[mode].augmented
    scale = np.array([100.0, 1e3, 1.0, 10.0, 1e-3, 0.1, 1.0, 1.0])
    for h in (1e-7, 3e-5, 1.25e-4, 1e-3, 5e-3):
        E, ref = disc.flow(mode, h), expm(M * h)
        err = np.abs(E - ref) / scale[:, None] * scale[None, :]  # in typical state units
        assert err.max() < 1e-10, (mode, h, err.max())


def test_local_taylor_flow_matches_the_kernel():
    disc = ig.Discretisation(P)
    kern = disc.kernel(SLIP_POS, 1e-3)
    z = np.r_[np.array(P.equilibrium_state(5000.0)[0]) * 1.01, 2.0, 1.0]
    loc = scalar._Local(kern, z)
    scale = np.array([100.0, 1e3, 1.0, 10.0, 1e-3, 0.1, 1.0, 1.0])
    for tau in np.linspace(0.0, kern.delta, 7):
        exact = disc.flow(SLIP_POS, tau) @ z
        assert np.max(np.abs(loc.state(tau) - exact) / scale) < 1e-12
    assert np.max(np.abs(loc.state(kern.delta) - kern.powers[1] @ z) / scale) < 1e-12


def test_stacked_layout_is_kept():
    disc = ig.Discretisation(P)
    h = 1e-3
    n_sub = ig.n_samples(h)
    assert n_sub == disc.n_sub(h) == 8
    for mode in range(5):
        K = disc.stacked(mode, h)
        assert K.shape == (6 + (n_sub + 1) * N_GUARDS, 8)
        z = np.r_[np.linspace(0.1, 0.6, 6), 1.5, 1.0]
        y = K @ z
        np.testing.assert_allclose(y[:6], (disc.flow(mode, h) @ z)[:6], rtol=1e-12)
        m = disc.modes[mode]
        x3 = (disc.flow(mode, 3 * h / n_sub) @ z)[:6]
        np.testing.assert_allclose(
            y[6 + 3 * N_GUARDS : 6 + 4 * N_GUARDS], m.G @ x3 + m.g0, rtol=1e-9, atol=1e-9
        )
    assert disc.stacked_all(h).shape == (5, 6 + (n_sub + 1) * N_GUARDS, 8)


def test_first_crossing():
    s = -np.ones((5, N_GUARDS))
    assert ig.first_crossing(s) is None
    s[3, 1] = 0.5
    assert ig.first_crossing(s) == (3, 1)


def test_zeno_guard(monkeypatch):
    q = P.replace(slip_speed=0.0)
    monkeypatch.setattr(scalar, "MAX_EVENTS_PER_STEP", 1)
    with pytest.raises(ig.ZenoError, match="mode switches"):
        simulate(q, BENCH_STEPS, 0.4)


def test_transition_rules():
    disc = ig.Discretisation(P)
    modes = disc.modes
    # impact at the default slip speed: slip with s = +1, plate on the wedge
    x = np.zeros(6)
    x[TH_WB] = P.theta_contact
    x[3] = 0.5
    mode, y = hybrid.impact(P, modes, x)
    assert mode == SLIP_POS
    assert y[3] == pytest.approx(
        P.J_w * 0.5 / (P.J_w + P.e(1) * P.tan_alpha * P.R_cp**2 * P.M_cp), rel=1e-14
    )
    assert y[5] == pytest.approx(P.R_cp * P.tan_alpha * y[3], rel=1e-14)
    # bench: impact while the wedge moves on a still plate -> weakening slip (s = -1)
    qb = P.replace(slip_speed=0.0)
    mb = ig.Discretisation(qb).modes
    assert hybrid.impact(qb, mb, x)[0] == 3
    # a wedge at zero speed against a still plate, no drive: static friction holds it
    x0 = x.copy()
    x0[3] = 0.0
    x0[TH_WB] += 1e-4  # pressed into the plate
    force = qb.k_wp * qb.R_cp * qb.tan_alpha * 1e-4
    rt = qb.R_cp * qb.tan_alpha
    x0[0] = qb.n * x0[TH_WB] + rt * (force + qb.F_rs) / (qb.n * qb.k_sc)  # drive balances it
    mode, y = hybrid.stick_or_slip(qb, mb, x0)
    assert mode == STICK and y[3] == 0.0
    assert MODE_KEYS[mode] == "stick"


def test_reusing_a_discretisation():
    disc = ig.Discretisation(P)
    a = simulate(P, [(0.0, 3.0)], 0.3, disc=disc)
    b = simulate(P, [(0.0, 3.0)], 0.3, disc=disc)
    np.testing.assert_array_equal(a.normal_force, b.normal_force)
    np.testing.assert_array_equal(a.normal_force, simulate(P, [(0.0, 3.0)], 0.3).normal_force)
    with pytest.raises(ValueError, match="other parameters"):
        simulate(P.replace(alpha_deg=8.0), [(0.0, 3.0)], 0.3, disc=disc)
