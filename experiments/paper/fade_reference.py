"""Independent reference of the varying-friction model (docs/model.md, "Friction that changes
during an engagement"): the friction continuous in time, solved by ``scipy.integrate.solve_ivp``
at a tight tolerance with located events. Used by tests/test_fade_reference.py to measure the
error of the env's simulation (friction held over each 1 ms step, ``wedge_env.drive``).

Written from the document, not from ``wedge_env``'s code: only the fields of the parameter
object are read (``tan(alpha)``, ``J_w``, ``c_w``, the contact angle and ``mu(omega_s, T)`` are
written here again), the modes are not ``wedge_env.modes``'s. The state is the wedge's six,
the slip speed ``omega_s`` and the pack temperature ``T``; in slip the normal force and the
wedge's acceleration are solved from the 2x2 system of the wedge and plate equations with
``mu(omega_s(t), T(t))`` at every evaluation. Events: the guards of docs/model.md's modes
(with the slip speed ``omega_s(t)`` in the relative-speed guard and in ``stick``) and lock-up
(``omega_s`` falls to 0; then it stays 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from wedge_env.params import WedgeClutchParams

#: typical magnitude of each state component (for the absolute tolerance)
STATE_SCALE = np.array([100.0, 1e3, 1.0, 10.0, 1e-3, 0.1, 100.0, 300.0])
SLIP = {"slip+": 1, "slip-": -1}


class FadeModel:
    """Right-hand sides, outputs and guards of every mode, from docs/model.md (fields only)."""

    def __init__(self, p: WedgeClutchParams) -> None:
        self.p = p
        t = math.tan(p.alpha_deg * math.pi / 180.0)
        self.t, self.R = t, p.R_cp
        self.rt = p.R_cp * t
        self.J_w = p.J_wg + p.J_wb + p.M_wb * (p.R_cp * t) ** 2
        self.c_w = p.c_wg + p.c_wb + p.c_swb * (p.R_cp * t) ** 2
        self.theta_contact = p.S_wb0 / (p.R_cp * t)
        #: whether a driveline decelerates (J_d > 0) and whether the plate has locked up
        self.driveline = p.J_d > 0.0
        self.locked = False

    def mu(self, y: np.ndarray) -> float:
        """``mu(omega_s, T) = mu_c + dmu_v exp(-|omega_s| / omega_v) + dmu_dT (T - T_amb)``,
        clipped to [0, 1]."""
        p = self.p
        m = p.mu_c + p.dmu_v * math.exp(-abs(y[6]) / p.omega_v) + p.dmu_dT * (y[7] - p.T_amb)
        return min(max(m, 0.0), 1.0)

    def drive(self, y: np.ndarray) -> float:
        p = self.p
        return p.n * p.k_sc * (y[0] - p.n * y[2])

    def slip_solve(self, y: np.ndarray, s: int) -> tuple[float, float]:
        """``(omega_wb', F_n)`` in slip of sign ``s``."""
        p, rt = self.p, self.rt
        e = self.t - s * self.mu(y)
        r1 = self.drive(y) - self.c_w * y[3] - rt * p.F_rs
        r2 = p.c_wp * rt * y[3] + p.k_wp * (rt * y[2] - p.S_wb0)
        a12, a21 = e * self.R, -p.M_cp * rt
        det = self.J_w - a12 * a21
        return (r1 - a12 * r2) / det, (self.J_w * r2 - a21 * r1) / det

    def stick_force_torque(self, y: np.ndarray) -> tuple[float, float]:
        p, rt, w = self.p, self.rt, y[6]
        force = p.c_wp * rt * w + p.k_wp * (rt * y[2] - p.S_wb0)
        return force, rt * (force + p.F_rs) + self.c_w * w - self.drive(y)

    def force(self, mode: str, y: np.ndarray) -> float:
        if mode in SLIP:
            return self.slip_solve(y, SLIP[mode])[1]
        if mode == "stick":
            return self.stick_force_torque(y)[0]
        return 0.0

    def rhs(self, mode: str, current: float) -> Callable[[float, np.ndarray], np.ndarray]:
        p, rt = self.p, self.rt

        def f(_t: float, y: np.ndarray) -> np.ndarray:
            dy = np.zeros(8)
            dy[0] = y[1]
            dy[1] = (p.K_t * current - p.k_sc * (y[0] - p.n * y[2]) - p.c_m * y[1]) / p.J_m
            force = 0.0
            if mode in ("home", "open"):
                dy[4] = y[5]
                dy[5] = (-p.k_wp * y[4] - p.c_wp * y[5]) / p.M_cp
            if mode == "open":
                dy[2] = y[3]
                dy[3] = (self.drive(y) - self.c_w * y[3] - rt * p.F_rs) / self.J_w
            elif mode in SLIP:
                acc, force = self.slip_solve(y, SLIP[mode])
                dy[2], dy[3] = y[3], acc
                dy[4], dy[5] = rt * y[3], rt * acc
            elif mode == "stick":
                force = self.stick_force_torque(y)[0]
                dy[2] = y[6]
                dy[4] = rt * y[6]
            force = max(force, 0.0)
            torque = p.n_faces * self.mu(y) * self.R * force  # clutch torque [N m]
            if self.driveline and not self.locked:
                dy[6] = (-torque * math.copysign(1.0, y[6]) - p.c_d * y[6]) / p.J_d
            dy[7] = (torque * abs(y[6]) - p.h_th * (y[7] - p.T_amb)) / p.C_th
            return dy

        return f

    def guards(self, mode: str) -> list[tuple[str, Callable[[float, np.ndarray], float]]]:
        """``(kind, g(t, y))``: an event fires when ``g`` rises through zero."""
        p, rt = self.p, self.rt
        out: list[tuple[str, Callable]] = []
        if self.driveline and not self.locked:
            sign = 1.0 if self.p.slip_speed >= 0.0 else -1.0
            out.append(("lockup", lambda _t, y: -sign * y[6]))
        if mode == "home":
            out.append(("release", lambda _t, y: self.drive(y) - rt * p.F_rs))
        elif mode == "open":
            out.append(("contact", lambda _t, y: rt * y[2] - p.S_wb0 - y[4]))
            out.append(("home", lambda _t, y: -y[2]))
        elif mode in SLIP:
            s = SLIP[mode]
            out.append(("separate", lambda _t, y: -self.slip_solve(y, s)[1]))
            out.append(("relspeed", lambda _t, y: s * (y[3] - y[6])))
        else:

            def up(_t: float, y: np.ndarray) -> float:
                f, tc = self.stick_force_torque(y)
                return tc - max(p.mu_s, self.mu(y)) * p.R_cp * f

            def down(_t: float, y: np.ndarray) -> float:
                f, tc = self.stick_force_torque(y)
                return -tc - max(p.mu_s, self.mu(y)) * p.R_cp * f

            out += [
                ("slip+", up),
                ("slip-", down),
                ("separate", lambda _t, y: -self.stick_force_torque(y)[0]),
            ]
        return out

    # ------------------------------------------------------------------ transitions
    def project(self, y: np.ndarray) -> np.ndarray:
        z = y.copy()
        z[4] = self.rt * z[2] - self.p.S_wb0
        z[5] = self.rt * z[3]
        return z

    def settle(self, y: np.ndarray) -> tuple[str, np.ndarray]:
        """Wedge at the plate's speed: stick if static friction holds it, else slip."""
        z = y.copy()
        z[3] = z[6]
        z = self.project(z)
        force, torque = self.stick_force_torque(z)
        lim = max(self.p.mu_s, self.mu(z)) * self.p.R_cp * force
        if torque > lim:
            return "slip+", z
        if torque < -lim:
            return "slip-", z
        return "stick", z

    def impact(self, y: np.ndarray) -> tuple[str, np.ndarray]:
        """Plastic impact with a Coulomb friction impulse (docs/model.md's law)."""
        p, rt, R = self.p, self.rt, self.R
        ss, w, v = y[6], y[3], y[5]
        mu = self.mu(y)

        def slide(s: int) -> float:
            e = self.t - s * mu
            return (self.J_w * w + e * R * p.M_cp * v) / (self.J_w + e * self.t * R**2 * p.M_cp)

        s0 = int(np.sign(ss - w))
        if s0 != 0:
            z = y.copy()
            z[3] = slide(s0)
            rel = ss - z[3]
            if rel * s0 > 0:
                return ("slip+" if s0 > 0 else "slip-"), self.project(z)
            if rel == 0:
                return self.settle(y)
        p_n = p.M_cp * (rt * ss - v)
        p_f = self.J_w * (ss - w) + rt * p_n
        if p_n >= 0 and abs(p_f) <= max(p.mu_s, mu) * R * p_n:
            return self.settle(y)
        s1 = -s0 if s0 != 0 else (1 if p_f > 0 else -1)
        z = y.copy()
        z[3] = slide(s1)
        return ("slip+" if s1 > 0 else "slip-"), self.project(z)

    def transition(self, mode: str, kind: str, y: np.ndarray) -> tuple[str, np.ndarray, list]:
        p = self.p
        if kind == "lockup":
            self.locked = True
            z = y.copy()
            z[6] = 0.0
            # the plate stops: a slip whose relative speed is already reversed settles now
            if mode in SLIP and SLIP[mode] * (z[3] - 0.0) >= 0.0:
                new, z = self.settle(z)
                return new, z, ["lockup", "stick" if new == "stick" else "slip"]
            if mode == "stick":
                new, z = self.settle(z)
                return new, z, ["lockup"]
            return mode, z, ["lockup"]
        if kind == "release":
            return "open", y, ["release"]
        if kind == "home":
            z = y.copy()
            z[2] = z[3] = 0.0
            return ("open" if self.drive(z) - self.rt * p.F_rs > 0 else "home"), z, ["home"]
        if kind == "separate":
            return "open", self.project(y), ["separate"]
        if kind == "contact":
            new, z = self.impact(y)
            if self.force(new, z) < 0.0:
                return "open", z, ["separate"]
            return new, z, ["contact"]
        if kind == "relspeed":
            new, z = self.settle(y)
            if new == mode:
                new = "stick"
            names = ["stick" if new == "stick" else "slip"]
            if self.force(new, z) < 0.0:
                return "open", z, [*names, "separate"]
            return new, z, names
        if kind in SLIP:
            z = self.project(y)
            if self.force(kind, z) < 0.0:
                return "open", z, ["slip", "separate"]
            return kind, z, ["slip"]
        raise AssertionError(kind)


@dataclass
class FadeRun:
    """Result of :func:`fade_reference`: events and dense segments ``(t0, t1, mode, sol)``."""

    params: WedgeClutchParams
    events: list[tuple[float, str]] = field(default_factory=list)
    segments: list[tuple[float, float, str, object, bool]] = field(default_factory=list)

    def _locate(self, t: float):
        for seg in reversed(self.segments):
            if seg[0] <= t + 1e-15:
                return seg
        return self.segments[0]

    def state_at(self, times: Sequence[float]) -> np.ndarray:
        out = np.empty((len(times), 8))
        for i, t in enumerate(np.asarray(times, dtype=float)):
            t0, t1, _m, sol, _lk = self._locate(t)
            out[i] = sol(min(max(t, t0), t1)) if callable(sol) else sol
        return out

    def mode_at(self, times: Sequence[float]) -> list[str]:
        return [self._locate(t)[2] for t in np.asarray(times, dtype=float)]

    def force_at(self, times: Sequence[float]) -> np.ndarray:
        model = FadeModel(self.params)
        ys, modes = self.state_at(times), self.mode_at(times)
        return np.array([max(model.force(m, y), 0.0) for m, y in zip(modes, ys, strict=True)])

    def mu_at(self, times: Sequence[float]) -> np.ndarray:
        model = FadeModel(self.params)
        return np.array([model.mu(y) for y in self.state_at(times)])


def _initial(model: FadeModel, start: str) -> tuple[str, np.ndarray]:
    p = model.p
    y = np.zeros(8)
    y[6], y[7] = p.slip_speed, p.T_0
    if start == "home":
        return "home", y
    y[2] = model.theta_contact
    y[0] = p.n * y[2]
    if p.slip_speed == 0.0:
        mode, z = model.settle(y)
    else:
        mode, z = ("slip+" if p.slip_speed > 0 else "slip-"), model.project(y)
    if model.force(mode, z) < 0.0:
        return "open", y
    return mode, z


def _event(g: Callable[[float, np.ndarray], float]) -> Callable[[float, np.ndarray], float]:
    """A terminal event of ``solve_ivp`` that fires when ``g`` rises through zero."""

    def ev(t: float, y: np.ndarray) -> float:
        return g(t, y)

    ev.terminal = True  # type: ignore[attr-defined]
    ev.direction = 1.0  # type: ignore[attr-defined]
    return ev


def fade_reference(
    params: WedgeClutchParams,
    currents: Sequence[float],
    dt: float = 1e-3,
    start: str = "home",
    rtol: float = 1e-11,
    method: str = "DOP853",
    force_limit: float = math.inf,
    max_events: int = 100_000,
) -> FadeRun:
    """Integrate the continuous varying-friction model with the current ``currents[k]`` [A]
    held over ``[k dt, (k+1) dt)``; stops early after the clamp force exceeds ``force_limit``
    [N] (at the end of that step). Tolerances: ``rtol`` and ``atol = rtol * 1e-3 *
    STATE_SCALE``."""
    model = FadeModel(params)
    run = FadeRun(params)
    mode, y = _initial(model, start)
    atol = rtol * 1e-3 * STATE_SCALE
    t = 0.0
    for k, amps in enumerate(currents):
        t_stop = (k + 1) * dt
        while t < t_stop - 1e-15:
            guards = model.guards(mode)
            events = [_event(g) for _kind, g in guards]
            sol = solve_ivp(
                model.rhs(mode, float(amps)),
                (t, t_stop),
                y,
                method=method,
                rtol=rtol,
                atol=atol,
                events=events,
                dense_output=True,
            )
            if sol.status == -1:
                raise RuntimeError(f"solve_ivp failed in mode {mode} at t={t}: {sol.message}")
            fired = [(float(te[0]), j) for j, te in enumerate(sol.t_events) if len(te)]
            if not fired:
                run.segments.append((t, t_stop, mode, sol.sol, model.locked))
                y, t = sol.sol(t_stop).copy(), t_stop
                break
            t_ev, j = min(fired)
            run.segments.append((t, t_ev, mode, sol.sol, model.locked))
            mode, y, names = model.transition(mode, guards[j][0], sol.sol(t_ev).copy())
            run.events += [(t_ev, name) for name in names]
            t = t_ev
            if len(run.events) > max_events:
                raise RuntimeError("too many events in the reference run")
        if model.force(mode, y) > force_limit:
            break
    run.segments.append((t, t, mode, y.copy(), model.locked))
    return run


#: the plant of the WedgeClutchFade ids (wedge_env.registration.FADE_PLANT, written again)
FADE = {
    "alpha_deg": 7.0,
    "mu_c": 0.1137,
    "dmu_v": 0.032,
    "omega_v": 50.0,
    "J_d": 0.5,
    "c_d": 0.02,
    "dmu_dT": -3e-4,
    "C_th": 345.0,
    "h_th": 10.0,
}
#: the fade plant with a flat curve and no temperature term: mu constant (0.118), the hold is
#: not involved
FLAT = {**FADE, "mu_c": 0.118, "dmu_v": 0.0, "dmu_dT": 0.0}


@dataclass(frozen=True)
class FadeCase:
    """A test case: parameter fields, current profile ``[(t_start, amps), ...]``, seconds,
    start, whether the friction hold is involved (the tolerance), whether it is slow."""

    params: dict
    profile: tuple
    seconds: float
    start: str
    hold: bool
    slow: bool
    force_limit: float = 25e3


#: test cases of tests/test_fade_reference.py
FADE_CASES: dict[str, FadeCase] = {
    # from contact, 0.3 s: constant mu, the slip speed falls (fast)
    "flat_contact": FadeCase(FLAT, ((0.0, 1.0), (0.1, 0.3)), 0.3, "contact", False, False),
    # from contact, 0.4 s: the mu-v curve and the temperature term (fast)
    "fade_contact": FadeCase(FADE, ((0.0, 1.0), (0.1, 0.3)), 0.4, "contact", True, False),
    # a whole episode from home with constant mu: release, contact, 1.5 s of slip
    "flat_episode": FadeCase(FLAT, ((0.0, 3.0), (0.25, 0.3)), 1.5, "home", False, True),
    # the crossing: from home, the fixed current profile of the crossing test, until the
    # force runs away past 25 kN (self-lock) after mu rose through tan(7 deg)
    "fade_crossing": FadeCase(FADE, ((0.0, 3.0), (0.25, 0.25)), 1.5, "home", True, True),
    # lock-up: a light driveline (0.1 kg m^2) stops at about 9 kN, then the wedge sticks
    "fade_lockup": FadeCase(
        {**FADE, "J_d": 0.1}, ((0.0, 3.0), (0.25, 0.2)), 0.8, "home", True, True
    ),
    # no driveline (slip speed held at 100 rad/s), a small pack that heats and a friction that
    # rises with temperature: the crossing made by the temperature term alone
    "thermal_only": FadeCase(
        {**FADE, "J_d": 0.0, "dmu_v": 0.0, "C_th": 100.0, "dmu_dT": 5e-4},
        ((0.0, 1.0), (0.1, 0.25)),
        1.0,
        "contact",
        True,
        True,
        15e3,
    ),
}


def currents_of(profile: Sequence[tuple[float, float]], t_end: float, dt: float = 1e-3) -> list:
    """The per-step currents [A] of a piecewise-constant profile ``[(t_start, amps), ...]``."""
    n = int(round(t_end / dt))
    out = []
    for k in range(n):
        amps = 0.0
        for t0, a in profile:
            if k * dt >= t0 - 1e-12:
                amps = a
        out.append(float(amps))
    return out


__all__ = [
    "FADE",
    "FADE_CASES",
    "FLAT",
    "FadeCase",
    "FadeModel",
    "FadeRun",
    "currents_of",
    "fade_reference",
]
