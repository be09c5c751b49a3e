"""Independent reference solver of the hybrid wedge clutch: ``solve_ivp`` (Radau) per mode with
located events, written from docs/model.md directly (it does not use ``wedge_env.modes`` or the
exact integrator), used to check :func:`wedge_env.simulate` in the tests and the speed benchmark.

Each mode is integrated with terminal events for its guards (rising through zero), the
transition and impact law of docs/model.md are applied, and the integration restarts. In slip the
normal force and the wedge acceleration are solved from the 2x2 linear system of the wedge and
plate equations at every evaluation instead of from the eliminated closed form.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from wedge_env.params import FRICTION_MODEL_FIELDS, WedgeClutchParams

CurrentSpec = Sequence[tuple[float, float]] | Callable[[float], float]
#: typical magnitude of each state component (for the absolute tolerance)
STATE_SCALE = np.array([100.0, 1e3, 1.0, 10.0, 1e-3, 0.1])


class _Model:
    """Right-hand sides, outputs and guards of every mode, from the docs/model.md equations.

    Only the fields of the parameter object are read: the derived quantities (``tan(alpha)``,
    ``J_w``, ``c_w``, the contact angle) are written here again from docs/model.md, so that an error
    in :class:`~wedge_env.params.WedgeClutchParams`' derived properties shows up as a
    disagreement with this reference.
    """

    def __init__(self, p: WedgeClutchParams) -> None:
        self.p = p
        t = math.tan(p.alpha_deg * math.pi / 180.0)
        R = p.R_cp
        self.t = t
        self.rt = R * t
        #: docs/model.md: J_w = J_wg + J_wb + M_wb R^2 t^2, c_w = c_wg + c_wb + c_swb R^2 t^2
        self.J_w = p.J_wg + p.J_wb + p.M_wb * (R * t) ** 2
        self.c_w = p.c_wg + p.c_wb + p.c_swb * (R * t) ** 2
        #: contact: the wedge closes the clearance, R t theta_wb = S_wb0
        self.theta_contact = p.S_wb0 / (R * t)

    def drive(self, x: np.ndarray) -> float:
        """Shaft torque on the wedge ``n k_sc (theta_m - n theta_wb)`` [N m]."""
        p = self.p
        return p.n * p.k_sc * (x[0] - p.n * x[2])

    def motor_acc(self, x: np.ndarray, current: float) -> float:
        p = self.p
        return (p.K_t * current - p.k_sc * (x[0] - p.n * x[2]) - p.c_m * x[1]) / p.J_m

    def slip_solve(self, x: np.ndarray, s: int) -> tuple[float, float]:
        """``(omega_wb', F_n)`` in slip with sign ``s``: wedge and plate equations solved."""
        p, rt = self.p, self.rt
        e = self.t - s * p.mu_c
        # J_w w' + e R F_n = r1 (wedge), -M_cp R t w' + F_n = r2 (plate, v' = R t w')
        r1 = self.drive(x) - self.c_w * x[3] - rt * p.F_rs
        r2 = p.c_wp * rt * x[3] + p.k_wp * (rt * x[2] - p.S_wb0)
        a12 = e * p.R_cp
        a21 = -p.M_cp * rt
        det = self.J_w - a12 * a21
        acc = (r1 - a12 * r2) / det
        force = (self.J_w * r2 - a21 * r1) / det
        return float(acc), float(force)

    def stick_force_torque(self, x: np.ndarray) -> tuple[float, float]:
        """``(F_n, T_c)`` in stick (wedge at ``slip_speed``, no acceleration)."""
        p, rt = self.p, self.rt
        force = p.c_wp * rt * p.slip_speed + p.k_wp * (rt * x[2] - p.S_wb0)
        torque = rt * (force + p.F_rs) + self.c_w * p.slip_speed - self.drive(x)
        return force, torque

    def rhs(self, mode: str, current: float) -> Callable[[float, np.ndarray], np.ndarray]:
        p, rt = self.p, self.rt

        def f(_t: float, x: np.ndarray) -> np.ndarray:
            dx = np.zeros(6)
            dx[0] = x[1]
            dx[1] = self.motor_acc(x, current)
            if mode in ("home", "open"):
                dx[4] = x[5]
                dx[5] = (-p.k_wp * x[4] - p.c_wp * x[5]) / p.M_cp
            if mode == "open":
                dx[2] = x[3]
                dx[3] = (self.drive(x) - self.c_w * x[3] - rt * p.F_rs) / self.J_w
            elif mode in ("slip+", "slip-"):
                acc, _ = self.slip_solve(x, 1 if mode == "slip+" else -1)
                dx[2], dx[3] = x[3], acc
                dx[4], dx[5] = rt * x[3], rt * acc
            elif mode == "stick":
                dx[2] = p.slip_speed
                dx[4] = rt * p.slip_speed
            return dx

        return f

    def force(self, mode: str, x: np.ndarray) -> float:
        if mode in ("slip+", "slip-"):
            return self.slip_solve(x, 1 if mode == "slip+" else -1)[1]
        if mode == "stick":
            return self.stick_force_torque(x)[0]
        return 0.0

    def guards(self, mode: str) -> list[tuple[str, Callable[[float, np.ndarray], float]]]:
        """``(kind, g(t, x))`` pairs; an event fires when ``g`` rises through zero."""
        p, rt = self.p, self.rt
        if mode == "home":
            return [("release", lambda _t, x: self.drive(x) - rt * p.F_rs)]
        if mode == "open":
            return [
                ("contact", lambda _t, x: rt * x[2] - p.S_wb0 - x[4]),
                ("home", lambda _t, x: -x[2]),
            ]
        if mode in ("slip+", "slip-"):
            s = 1 if mode == "slip+" else -1
            return [
                ("separate", lambda _t, x: -self.slip_solve(x, s)[1]),
                ("relspeed", lambda _t, x: s * (x[3] - p.slip_speed)),
            ]
        mu = p.mu_s * p.R_cp

        def up(_t: float, x: np.ndarray) -> float:
            f, tc = self.stick_force_torque(x)
            return tc - mu * f

        def down(_t: float, x: np.ndarray) -> float:
            f, tc = self.stick_force_torque(x)
            return -tc - mu * f

        return [
            ("slip+", up),
            ("slip-", down),
            ("separate", lambda _t, x: -self.stick_force_torque(x)[0]),
        ]

    # ------------------------------------------------------------------ transitions
    def project(self, x: np.ndarray) -> np.ndarray:
        y = x.copy()
        y[4] = self.rt * y[2] - self.p.S_wb0
        y[5] = self.rt * y[3]
        return y

    def settle_at_zero_speed(self, x: np.ndarray) -> tuple[str, np.ndarray]:
        """Wedge at the plate speed: stick if static friction can hold it, else slip."""
        p = self.p
        y = x.copy()
        y[3] = p.slip_speed
        y = self.project(y)
        force, torque = self.stick_force_torque(y)
        lim = p.mu_s * p.R_cp * force
        if torque > lim:
            return "slip+", y
        if torque < -lim:
            return "slip-", y
        return "stick", y

    def impact(self, x: np.ndarray) -> tuple[str, np.ndarray]:
        """Plastic impact with Coulomb friction impulse (docs/model.md, extended to reversal)."""
        p, rt, R = self.p, self.rt, self.p.R_cp
        ss, w, v = p.slip_speed, x[3], x[5]

        def slide(s: int) -> float:
            e = self.t - s * p.mu_c
            return (self.J_w * w + e * R * p.M_cp * v) / (self.J_w + e * self.t * R**2 * p.M_cp)

        s0 = int(np.sign(ss - w))
        if s0 != 0:
            w_plus = slide(s0)
            rel = ss - w_plus
            if rel * s0 > 0:
                y = x.copy()
                y[3] = w_plus
                return ("slip+" if s0 > 0 else "slip-"), self.project(y)
            if rel == 0:
                return self.settle_at_zero_speed(x)
        # sliding would reverse the relative speed: stick if the impulse is inside the cone
        p_n = p.M_cp * (rt * ss - v)
        p_f = self.J_w * (ss - w) + rt * p_n
        if p_n >= 0 and abs(p_f) <= p.mu_s * R * p_n:
            return self.settle_at_zero_speed(x)
        s1 = -s0 if s0 != 0 else (1 if p_f > 0 else -1)
        y = x.copy()
        y[3] = slide(s1)
        return ("slip+" if s1 > 0 else "slip-"), self.project(y)


@dataclass
class ReferenceRun:
    """Result of :func:`reference_simulate`: events and dense segments ``(t0, t1, mode, sol)``."""

    params: WedgeClutchParams
    events: list[tuple[float, str]] = field(default_factory=list)
    segments: list[tuple[float, float, str, object]] = field(default_factory=list)
    n_rhs: int = 0

    def _locate(self, t: float) -> tuple[float, float, str, object]:
        # last segment whose start is <= t (a grid time on an event takes the new mode)
        for seg in reversed(self.segments):
            if seg[0] <= t + 1e-15:
                return seg
        return self.segments[0]

    def state_at(self, times: np.ndarray) -> np.ndarray:
        out = np.empty((len(times), 6))
        for i, t in enumerate(np.asarray(times, dtype=float)):
            t0, t1, _mode, sol = self._locate(t)
            out[i] = sol(min(max(t, t0), t1)) if callable(sol) else sol
        return out

    def mode_at(self, times: np.ndarray) -> list[str]:
        return [self._locate(t)[2] for t in np.asarray(times, dtype=float)]

    def force_at(self, times: np.ndarray) -> np.ndarray:
        model = _Model(self.params)
        xs = self.state_at(times)
        modes = self.mode_at(times)
        return np.array([max(model.force(m, x), 0.0) for m, x in zip(modes, xs, strict=True)])


def _breakpoints(current: CurrentSpec, t_end: float, dt: float) -> list[tuple[float, float]]:
    """Piecewise-constant current as ``(t_start, amps)`` with the same hold as ``simulate``."""
    if callable(current):
        n = int(round(t_end / dt))
        return [(i * dt, float(current(i * dt))) for i in range(n)]
    pieces = [(float(a), float(b)) for a, b in current]
    if pieces[0][0] > 0.0:
        pieces.insert(0, (0.0, 0.0))
    return [(a, b) for a, b in pieces if a < t_end]


def _initial(model: _Model, start: str) -> tuple[str, np.ndarray]:
    p = model.p
    x = np.zeros(6)
    if start == "home":
        return "home", x
    x[2] = model.theta_contact
    x[0] = p.n * x[2]
    if p.slip_speed == 0.0:
        mode, y = model.settle_at_zero_speed(x)
    else:
        mode, y = ("slip+" if p.slip_speed > 0 else "slip-"), model.project(x)
    if model.force(mode, y) < 0.0:
        return "open", x
    return mode, y


def reference_simulate(
    params: WedgeClutchParams,
    current: CurrentSpec,
    t_end: float,
    dt: float = 1e-3,
    start: str = "home",
    rtol: float = 1e-10,
    atol_scale: float = 1e-3,
    max_events: int = 100_000,
) -> ReferenceRun:
    """Integrate the hybrid model with ``solve_ivp(method="Radau")`` and located events.

    ``current`` as in :func:`wedge_env.simulate` (step list exact, callable held over ``dt``).
    Tolerances: ``rtol`` and ``atol = rtol * atol_scale * STATE_SCALE``.
    """
    model = _Model(params)
    pieces = _breakpoints(current, t_end, dt)
    run = ReferenceRun(params)
    mode, x = _initial(model, start)
    atol = rtol * atol_scale * STATE_SCALE
    t = 0.0
    for k, (t_start, amps) in enumerate(pieces):
        t_stop = pieces[k + 1][0] if k + 1 < len(pieces) else t_end
        t = max(t, t_start)
        while t < t_stop - 1e-15:
            guards = model.guards(mode)
            events = []
            for _kind, g in guards:
                ev = _wrap_event(g)
                events.append(ev)
            rhs = model.rhs(mode, amps)
            jac = _jacobian(rhs, x)
            sol = solve_ivp(
                rhs,
                (t, t_stop),
                x,
                method="Radau",
                rtol=rtol,
                atol=atol,
                events=events,
                dense_output=True,
                jac=jac,
            )
            run.n_rhs += sol.nfev
            if sol.status == -1 and t_stop - sol.t[-1] > 1e-12 * max(1.0, t_stop):
                raise RuntimeError(f"solve_ivp failed in mode {mode} at t={t}: {sol.message}")
            fired = [(float(te[0]), j) for j, te in enumerate(sol.t_events) if len(te)]
            if not fired:
                run.segments.append((t, t_stop, mode, sol.sol))
                x, t = sol.sol(t_stop).copy(), t_stop
                break
            t_ev, j = min(fired)
            x_ev = sol.y_events[j][0].copy()
            run.segments.append((t, t_ev, mode, sol.sol))
            kind = guards[j][0]
            mode, x, kinds = _transition(model, mode, kind, x_ev)
            for name in kinds:
                run.events.append((t_ev, name))
            t = t_ev
            if len(run.events) > max_events:
                raise RuntimeError("too many events in the reference run")
    run.segments.append((t, t, mode, x.copy()))
    return run


def _wrap_event(g: Callable[[float, np.ndarray], float]) -> Callable[[float, np.ndarray], float]:
    def ev(t: float, x: np.ndarray) -> float:
        return g(t, x)

    ev.terminal = True  # type: ignore[attr-defined]
    ev.direction = 1.0  # type: ignore[attr-defined]
    return ev


def _jacobian(rhs: Callable[[float, np.ndarray], np.ndarray], x: np.ndarray) -> np.ndarray:
    """Constant Jacobian of an affine right-hand side by central differences."""
    J = np.empty((6, 6))
    for i in range(6):
        h = 1e-3 * STATE_SCALE[i]
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        J[:, i] = (rhs(0.0, xp) - rhs(0.0, xm)) / (2 * h)
    return J


def _transition(model: _Model, mode: str, kind: str, x: np.ndarray) -> tuple[str, np.ndarray, list]:
    """New mode, state and event names after guard ``kind`` of ``mode`` fired at ``x``."""
    p = model.p
    if kind == "release":
        return "open", x, ["release"]
    if kind == "home":
        y = x.copy()
        y[2] = y[3] = 0.0
        net = model.drive(y) - model.rt * p.F_rs
        return ("open" if net > 0 else "home"), y, ["home"]
    if kind == "separate":
        return "open", x, ["separate"]
    if kind == "contact":
        new, y = model.impact(x)
        if model.force(new, y) < 0.0:
            return "open", y, ["separate"]  # touched and left at once (as wedge_env)
        return new, y, ["contact"]
    if kind == "relspeed":
        new, y = model.settle_at_zero_speed(x)
        if new == mode:  # numerically on the friction-cone boundary: hold
            new = "stick"
        names = ["stick" if new == "stick" else "slip"]
        if model.force(new, y) < 0.0:
            return "open", y, [*names, "separate"]
        return new, y, names
    if kind in ("slip+", "slip-"):
        if model.force(kind, x) < 0.0:
            return "open", x, ["slip", "separate"]
        return kind, x, ["slip"]
    raise AssertionError(kind)


def max_relative_error(a: np.ndarray, b: np.ndarray) -> float:
    """``max |a - b| / max |b|`` (``b`` the reference)."""
    scale = float(np.max(np.abs(b)))
    return float(np.max(np.abs(a - b))) / scale if scale > 0 else float(np.max(np.abs(a)))


def match_events(
    ours: Sequence[tuple[float, str]], ref: Sequence[tuple[float, str]]
) -> tuple[bool, float]:
    """Whether both event lists have the same kinds in order, and the largest time gap [s]."""
    if [k for _, k in ours] != [k for _, k in ref]:
        return False, math.inf
    if not ours:
        return True, 0.0
    return True, max(abs(a - b) for (a, _), (b, _) in zip(ours, ref, strict=True))


# ------------------------------------------------------------------ stored reference arrays
#: the test cases of tests/test_scipy_reference.py: name -> (param changes, current, t_end, start)
REFERENCE_CASES: dict[str, tuple[dict[str, float], list[tuple[float, float]], float, str]] = {
    # the 3 A step at 10 deg: release, contact, separation and re-contact
    "step_3A_10deg": ({}, [(0.0, 3.0)], 0.85, "home"),
    # bench, no plate rotation: stick-slip chatter (about 140 switches), then a step down
    "bench_stick_slip": (
        {"slip_speed": 0.0},
        [(0.0, 3.0), (0.35, 1.5), (0.5, 3.5), (0.65, 0.8), (0.8, 2.5)],
        0.42,
        "home",
    ),
    # unstable slip at 6.5 deg near the knife-edge current of Fig. 12
    "unstable_6p5deg": ({"alpha_deg": 6.5}, [(0.0, 1.0), (0.3, -0.660419)], 0.6, "contact"),
}
#: tolerance of the stored reference runs
REFERENCE_RTOL = 1e-10


def case_params(name: str) -> WedgeClutchParams:
    """The parameters of :data:`REFERENCE_CASES` entry ``name``."""
    return WedgeClutchParams(**REFERENCE_CASES[name][0])


def reference_arrays(name: str, dt: float = 1e-3, rtol: float = REFERENCE_RTOL) -> dict:
    """The Radau run of case ``name`` sampled on the ``dt`` grid: ``t`` [s], ``state`` (n, 6),
    ``force`` [N], ``mode`` (names, slip signs kept), ``event_t`` [s], ``event_kind`` and the
    ``params`` (field values, in :meth:`WedgeClutchParams.field_names` order, the paper's
    fields only)."""
    changes, current, t_end, start = REFERENCE_CASES[name]
    p = case_params(name)
    run = reference_simulate(p, current, t_end, dt=dt, start=start, rtol=rtol)
    t = np.arange(int(round(t_end / dt)) + 1) * dt
    return {
        "t": t,
        "state": run.state_at(t),
        "force": run.force_at(t),
        "mode": np.array(run.mode_at(t)),
        "event_t": np.array([e[0] for e in run.events], dtype=float),
        "event_kind": np.array([e[1] for e in run.events]),
        # the paper's fields (this reference has no varying friction: FRICTION_MODEL_FIELDS off)
        "params": np.array(
            [getattr(p, f) for f in p.field_names() if f not in FRICTION_MODEL_FIELDS]
        ),
    }


def write_reference_data(path: str) -> None:
    """Write :func:`reference_arrays` of every case to one ``.npz`` (keys ``<case>/<array>``)."""
    data = {f"{name}/{k}": v for name in REFERENCE_CASES for k, v in reference_arrays(name).items()}
    np.savez_compressed(path, **data)


def load_reference_data(path: str) -> dict[str, dict[str, np.ndarray]]:
    """The arrays written by :func:`write_reference_data`, by case."""
    out: dict[str, dict[str, np.ndarray]] = {}
    with np.load(path, allow_pickle=False) as npz:
        for key in npz.files:
            case, name = key.split("/", 1)
            out.setdefault(case, {})[name] = npz[key]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m experiments.paper.radau_reference [--out tests/data/radau_reference.npz]``."""
    import argparse

    ap = argparse.ArgumentParser(description="Write the stored Radau reference runs")
    ap.add_argument("--out", default="tests/data/radau_reference.npz")
    args = ap.parse_args(argv)
    write_reference_data(args.out)
    print(f"wrote {len(REFERENCE_CASES)} reference runs to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
