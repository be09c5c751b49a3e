"""Property tests over random valid parameters and current sequences (hypothesis).

For every run: finite values, ``F_n >= 0``, states consistent with their mode (plate on the
wedge in contact, no interpenetration without contact, the slip direction, stick at the plate
speed, static friction holding), a mode sequence that the event list explains, and the energy
balance over steps without switches: stored energy change = input power - dissipation +
friction power, integrated exactly (Van Loan) from energy and power written from docs/model.md.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from wedge_env import WedgeClutchParams, simulate
from wedge_env.modes import HOME, MODE_KEYS, OPEN, SLIP_NEG, SLIP_POS, STICK
from wedge_env.stepping import Discretisation, advance

SETTINGS = settings(
    max_examples=30,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

#: allowed (mode before -> modes after) for every event kind
ALLOWED = {
    "release": {HOME: {OPEN}},
    "home": {OPEN: {HOME, OPEN}},
    "contact": {OPEN: {SLIP_POS, SLIP_NEG, STICK}},
    # from open: the plate touched and left at once (impact with a negative contact force)
    "separate": {SLIP_POS: {OPEN}, SLIP_NEG: {OPEN}, STICK: {OPEN}, OPEN: {OPEN}},
    "stick": {SLIP_POS: {STICK}, SLIP_NEG: {STICK}},
    "slip": {STICK: {SLIP_POS, SLIP_NEG}, SLIP_POS: {SLIP_NEG}, SLIP_NEG: {SLIP_POS}},
}


@st.composite
def wedge_params(draw) -> WedgeClutchParams:
    mu_c = draw(st.floats(0.08, 0.15))
    return WedgeClutchParams(
        alpha_deg=draw(st.floats(6.0, 20.0)),
        mu_c=mu_c,
        mu_s=mu_c + draw(st.floats(0.005, 0.06)),
        slip_speed=draw(st.sampled_from([0.0, 100.0, -100.0]) | st.floats(-200.0, 200.0)),
        k_wp=draw(st.floats(5e6, 3e7)),
        F_rs=draw(st.floats(0.0, 400.0)),
        S_wb0=draw(st.floats(5e-4, 3e-3)),
        M_cp=draw(st.floats(0.3, 1.5)),
        k_sc=draw(st.floats(10.0, 40.0)),
        c_wp=draw(st.floats(20.0, 300.0)),
    )


@st.composite
def current_steps(draw) -> tuple[list[tuple[float, float]], float]:
    pieces = draw(
        st.lists(st.tuples(st.floats(0.02, 0.15), st.floats(-5.0, 5.0)), min_size=1, max_size=5)
    )
    steps, t = [], 0.0
    for duration, amps in pieces:
        steps.append((round(t, 4), amps))  # breakpoints mostly off the 1 ms grid
        t += duration
    return steps, min(max(t, 0.05), 0.5)


def _quadratic_forms(p: WedgeClutchParams, mode: int) -> tuple[np.ndarray, np.ndarray]:
    """``(H, Q)`` with stored energy ``E = z^T H z`` and power ``dE/dt = z^T Q z``,
    ``z = [theta_m, omega_m, theta_wb, omega_wb, S_cp, v_cp, I, 1]``, from docs/model.md."""
    t, R, n = p.tan_alpha, p.R_cp, p.n
    H = np.zeros((8, 8))
    H[1, 1], H[3, 3], H[5, 5] = p.J_m / 2, p.J_w / 2, p.M_cp / 2  # kinetic (J_w has M_wb)
    H[0, 0], H[2, 2], H[0, 2] = p.k_sc / 2, p.k_sc * n**2 / 2, -p.k_sc * n / 2  # shaft
    H[2, 0] = H[0, 2]
    H[4, 4] = p.k_wp / 2  # wave plate
    H[2, 7] = H[7, 2] = R * t * p.F_rs / 2  # return spring potential R t F_rs theta_wb
    Q = np.zeros((8, 8))
    Q[1, 6] = Q[6, 1] = p.K_t / 2  # K_t I omega_m
    Q[1, 1] -= p.c_m
    Q[3, 3] -= p.c_w
    Q[5, 5] -= p.c_wp
    # friction power T_f omega_wb, T_f affine in z: T_f = tf @ z
    tf = np.zeros(8)
    if mode in (SLIP_POS, SLIP_NEG):
        s = 1 if mode == SLIP_POS else -1
        e = t - s * p.mu_c
        # F_n from the wedge and plate equations with v_cp' = R t omega_wb'
        fn = np.zeros(8)
        drive = np.zeros(8)
        drive[0], drive[2], drive[3], drive[7] = (
            n * p.k_sc,
            -(n**2) * p.k_sc,
            -p.c_w,
            -R * t * p.F_rs,
        )
        fn += p.M_cp * R * t * drive / p.J_w
        fn[5] += p.c_wp
        fn[4] += p.k_wp
        fn /= 1.0 + p.M_cp * R**2 * t * e / p.J_w
        tf = s * p.mu_c * R * fn
    elif mode == STICK:
        fn = np.zeros(8)
        fn[5], fn[4] = p.c_wp, p.k_wp  # v_cp = R t slip_speed, no acceleration
        tf = R * t * fn
        tf[7] += R * t * p.F_rs + p.c_w * p.slip_speed
        tf[0] -= n * p.k_sc
        tf[2] += n**2 * p.k_sc
    Q[3, :] += tf / 2
    Q[:, 3] += tf / 2
    return H, Q


def _integral(M: np.ndarray, Q: np.ndarray, h: float) -> np.ndarray:
    """``int_0^h expm(M^T s) Q expm(M s) ds`` (Van Loan's block exponential)."""
    C = np.zeros((16, 16))
    C[:8, :8], C[:8, 8:], C[8:, 8:] = -M.T, Q, M
    F = expm(C * h)
    return F[8:, 8:].T @ F[:8, 8:]


def _check_mode_sequence(traj) -> None:
    """Every mode change on the grid is explained by the events in between (an event on a grid
    time may fall on either side of that sample)."""
    possible = {int(traj.mode_id[0])}
    events = [(t, k) for t, k in traj.events if k != "overload"]

    def apply(modes: set[int], kind: str, time: float) -> set[int]:
        nxt = set().union(*(ALLOWED[kind].get(m, set()) for m in modes))
        assert nxt, f"event {kind} at {time} impossible from {[MODE_KEYS[m] for m in modes]}"
        return nxt

    e = 0
    for i in range(1, len(traj.t)):
        while e < len(events) and events[e][0] < traj.t[i] - 1e-12:
            possible = apply(possible, events[e][1], events[e][0])
            e += 1
        m = int(traj.mode_id[i])
        k = e
        while m not in possible and k < len(events) and events[k][0] <= traj.t[i] + 1e-12:
            possible = apply(possible, events[k][1], events[k][0])
            k += 1
        assert m in possible, (traj.t[i], MODE_KEYS[m])
        e, possible = k, {m}
    assert e == len(events)


def _check_states(p: WedgeClutchParams, traj) -> None:
    rt = p.R_cp * p.tan_alpha
    x, mid = traj.state, traj.mode_id
    scale_s = p.S_wb0 + np.max(np.abs(x[:, 4])) + 1e-9
    scale_v = np.max(np.abs(x[:, 5])) + rt * (abs(p.slip_speed) + np.max(np.abs(x[:, 3]))) + 1e-9
    gap = rt * x[:, 2] - p.S_wb0 - x[:, 4]
    contact = np.isin(mid, [SLIP_POS, SLIP_NEG, STICK])
    # the plate coordinates are integrated copies in contact: rounding drift only (absolute
    # floors 1e-13 m and 1e-10 m/s for runs with tiny motion)
    assert np.all(np.abs(gap[contact]) <= 1e-9 * scale_s + 1e-13)
    assert np.all(np.abs(rt * x[contact, 3] - x[contact, 5]) <= 1e-9 * scale_v + 1e-10)
    assert np.all(gap[~contact] <= 1e-9 * scale_s + 1e-13)  # no interpenetration without contact
    home = mid == HOME
    assert np.all(x[home, 2] == 0.0) and np.all(x[home, 3] == 0.0)
    assert np.all(x[mid == OPEN, 2] >= -1e-12)
    speed_tol = 1e-9 * (abs(p.slip_speed) + 1.0)
    rel = p.slip_speed - x[:, 3]
    assert np.all(rel[mid == SLIP_POS] >= -speed_tol)
    assert np.all(rel[mid == SLIP_NEG] <= speed_tol)
    assert np.all(x[mid == STICK, 3] == p.slip_speed)
    stick = mid == STICK
    lim = p.mu_s * p.R_cp * traj.normal_force[stick]
    assert np.all(np.abs(traj.friction_torque[stick]) <= lim * (1 + 1e-9) + 1e-9)


@SETTINGS
@given(p=wedge_params(), cur=current_steps(), start=st.sampled_from(["home", "contact"]))
def test_random_runs_are_consistent(p, cur, start):
    steps, t_end = cur
    traj = simulate(p, steps, t_end, start=start, stop_force=5e4)
    assert np.all(np.isfinite(traj.state)) and np.all(np.isfinite(traj.normal_force))
    assert np.all(traj.normal_force >= 0.0)
    assert np.all(np.isfinite(traj.friction_torque))
    times = [t for t, _ in traj.events]
    assert times == sorted(times) and all(type(t) is float for t in times)
    assert all(0.0 <= t <= traj.t[-1] + 1e-12 for t in times)
    assert traj.normal_force[-1] <= 5e4 or traj.events[-1][1] == "overload"
    _check_mode_sequence(traj)
    _check_states(p, traj)


@SETTINGS
@given(p=wedge_params(), cur=current_steps(), start=st.sampled_from(["home", "contact"]))
def test_energy_balance_over_steps_without_switches(p, cur, start):
    steps, t_end = cur
    traj = simulate(p, steps, t_end, start=start, stop_force=5e4)
    disc = Discretisation(p)
    ev_times = np.array([t for t, _ in traj.events] or [-1.0])
    breaks = np.array([a for a, _ in steps])
    chosen: dict[int, int] = {}
    for i in range(len(traj.t) - 1):
        t0, t1 = traj.t[i], traj.t[i + 1]
        quiet = not np.any((ev_times > t0 - 1e-12) & (ev_times <= t1 + 1e-12))
        quiet &= not np.any((breaks > t0 + 1e-12) & (breaks < t1 - 1e-12))
        m = int(traj.mode_id[i])
        if quiet and m == traj.mode_id[i + 1] and chosen.get(m, 0) < 2:
            chosen[m] = chosen.get(m, 0) + 1
            h = 1e-3  # the grid step (what simulate used)
            x1, m1 = advance(disc, traj.state[i], m, traj.current[i], h)
            assert m1 == m
            np.testing.assert_allclose(x1, traj.state[i + 1], rtol=1e-9, atol=1e-12)
            H, Q = _quadratic_forms(p, m)
            z0 = np.r_[traj.state[i], traj.current[i], 1.0]
            z1 = np.r_[x1, traj.current[i], 1.0]
            e0, e1 = z0 @ H @ z0, z1 @ H @ z1
            work = z0 @ _integral(disc.modes[m].augmented, Q, h) @ z0
            # scale: the size of the terms that cancel
            H_abs, Q_abs = np.abs(H), np.abs(Q)
            scale = abs(z0) @ H_abs @ abs(z0) + abs(z1) @ H_abs @ abs(z1)
            scale += h * (abs(z0) @ Q_abs @ abs(z0) + abs(z1) @ Q_abs @ abs(z1))
            assert abs(e1 - e0 - work) <= 1e-9 * scale, (MODE_KEYS[m], e1 - e0, work, scale)
    assert chosen  # at least one quiet step was checked


def test_energy_balance_detects_a_wrong_model():
    """The check above can fail: with a wrong plate stiffness in the energy it does."""
    p = WedgeClutchParams()
    traj = simulate(p, [(0.0, 3.0)], 0.3)
    disc = Discretisation(p)
    i = 280
    m = int(traj.mode_id[i])
    assert m == SLIP_POS
    H, Q = _quadratic_forms(p.replace(k_wp=1.1 * p.k_wp), m)
    z0 = np.r_[traj.state[i], 3.0, 1.0]
    z1 = np.r_[traj.state[i + 1], 3.0, 1.0]
    work = z0 @ _integral(disc.modes[m].augmented, Q, 1e-3) @ z0
    assert abs(z1 @ H @ z1 - z0 @ H @ z0 - work) > 1e-3 * abs(work)
