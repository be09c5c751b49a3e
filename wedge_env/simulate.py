"""``simulate``: open-loop runs of the exact hybrid model, returned as a :class:`Trajectory`."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .modes import IN_CONTACT, MODE_NAMES, initial_state
from .params import CURRENT_LIMIT, WedgeClutchParams, check_current
from .stepping import Discretisation, advance

CurrentSpec = Sequence[tuple[float, float]] | Callable[[float], float]


@dataclass(frozen=True)
class Trajectory:
    """Sampled run of the wedge clutch at the step grid ``t``.

    Attributes: ``t`` [s] (n,), ``state`` (n, 6) in SI units, ``normal_force`` ``F_n`` [N] (n,),
    ``friction_torque`` ``T_f`` [N m] (n,), ``current`` [A] applied from each sample on (n,; the
    last sample repeats the level before it),
    ``mode`` names (``home``, ``open``, ``slip``, ``stick``) (n,), ``mode_id`` ints of
    :data:`wedge_env.modes.MODE_KEYS` (n,), ``events`` list of ``(time [s], kind)``.
    """

    t: np.ndarray
    state: np.ndarray
    normal_force: np.ndarray
    friction_torque: np.ndarray
    current: np.ndarray
    mode: np.ndarray
    mode_id: np.ndarray
    events: list[tuple[float, str]]
    params: WedgeClutchParams

    def event_times(self, kind: str) -> list[float]:
        """Times [s] of all events of ``kind``."""
        return [t for t, k in self.events if k == kind]

    def force_at(self, time: float) -> float:
        """``F_n`` [N] at the grid point nearest ``time`` [s]."""
        return float(self.normal_force[int(np.argmin(np.abs(self.t - time)))])


def _check_amps(value: float, where: str, max_current: float = CURRENT_LIMIT) -> float:
    if isinstance(value, bool | np.bool_):
        raise ValueError(f"current {where} must be a number, got {value!r}")
    try:
        amps = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"current {where} must be a number, got {value!r}") from exc
    if not math.isfinite(amps):
        raise ValueError(f"current {where} is not finite: {value!r}")
    if abs(amps) > max_current:
        raise ValueError(
            f"current {where} is {amps:g} A, beyond max_current = {max_current:g} A (|I| <= "
            f"max_current, as the envs bound their current)"
        )
    return amps


def _step_schedule(
    spec: Sequence[tuple[float, float]], max_current: float = CURRENT_LIMIT
) -> tuple[np.ndarray, np.ndarray]:
    try:
        pairs = [(float(a), b) for a, b in spec]
    except (TypeError, ValueError) as exc:
        raise ValueError(
            "current must be a callable I(t) or a list of (t_start, amps) pairs"
        ) from exc
    if not pairs:
        raise ValueError("current step list is empty")
    times = np.array([a for a, _ in pairs])
    amps = np.array([_check_amps(b, f"at t_start={a:g}", max_current) for a, b in pairs])
    if not np.all(np.isfinite(times)):
        raise ValueError("current step start times must be finite")
    if np.any(np.diff(times) <= 0):
        raise ValueError("current step start times must be strictly increasing")
    return times, amps


#: largest output/step grid of :func:`simulate` [s] (as the envs' ``control_dt``)
MAX_DT = 0.1
#: most steps of one :func:`simulate` run: about 0.13 GB (a trajectory holds ~100 B per
#: step, ~130 B at the peak) and under a minute at ~40 us per step
MAX_STEPS = 1_000_000


class _Plan:
    """The current of a run as pieces ``(t_start [s], duration [s], amps [A])`` per grid step:
    a callable sampled at the step start (zero-order hold), or a step list, exact at every
    breakpoint (a step with a breakpoint strictly inside is split there)."""

    def __init__(
        self, current: CurrentSpec, ts: np.ndarray, dt: float, max_current: float = CURRENT_LIMIT
    ) -> None:
        self.ts, self.dt, n = ts, dt, len(ts) - 1
        self.max_current = max_current
        if callable(current):
            self.func = current
            return
        self.func = None
        times, levels = self.times, self.levels = _step_schedule(current, max_current)
        # level in force at every step start, and the steps with a breakpoint strictly inside
        self.start_idx = (np.searchsorted(times, ts + 1e-15, side="right") - 1).tolist()
        # clipped: a step time far outside the run (1e300 s) is never reached, and no cast
        cell = np.floor(np.clip(times / dt, -1.0, n + 1.0)).astype(np.int64)
        self.split = {
            int(c)
            for c, b in zip(cell, times, strict=True)
            if 0 <= c < n and ts[c] + 1e-15 < b < ts[c + 1] - 1e-15
        }
        self.level_list = levels.tolist()

    def pieces(self, i: int) -> list[tuple[float, float, float]]:
        """The pieces of grid step ``i`` (from ``ts[i]`` to ``ts[i + 1]``)."""
        t0, dt = self.ts[i], self.dt
        if self.func is not None:
            return [(t0, dt, _check_amps(self.func(t0), f"I({t0:g})", self.max_current))]
        if i not in self.split:
            k = self.start_idx[i]
            return [(t0, dt, self.level_list[k] if k >= 0 else 0.0)]
        times, levels = self.times, self.levels
        out = []
        t_a, t1 = t0, self.ts[i + 1]
        while t_a < t1 - 1e-15:
            idx = int(np.searchsorted(times, t_a + 1e-15, side="right")) - 1
            amps = levels[idx] if idx >= 0 else 0.0
            nxt = times[idx + 1] if idx + 1 < len(times) else math.inf
            t_b = min(t1, nxt) if nxt > t_a + 1e-15 else t1
            dur = t_b - t_a
            if abs(dur - dt) <= 1e-9 * dt:
                dur = dt  # keep the cached nominal discretisation
            out.append((t_a, dur, amps))
            t_a = t_b
        return out


def _grid_steps(t_end: float, dt: float) -> int:
    """Number of grid steps of a run; ValueError naming ``t_end``/``dt`` when out of range."""
    for name, val in (("t_end", t_end), ("dt", dt)):
        if not (isinstance(val, int | float) and math.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {val!r}")
    if dt > MAX_DT:
        raise ValueError(f"dt must be <= {MAX_DT} s (the grid of a run), got {dt!r}")
    n = int(round(t_end / dt))
    if n < 1:
        raise ValueError(f"t_end ({t_end}) must be at least one step dt ({dt})")
    if n > MAX_STEPS:
        raise ValueError(
            f"t_end/dt = {t_end!r}/{dt!r} = {n} steps is too many (at most {MAX_STEPS}: about "
            f"0.13 GB and a minute of work): shorten t_end or lengthen dt"
        )
    return n


def simulate(
    params: WedgeClutchParams,
    current: CurrentSpec,
    t_end: float,
    dt: float = 1e-3,
    start: str = "home",
    stop_force: float | None = None,
    disc: Discretisation | None = None,
    max_current: float = CURRENT_LIMIT,
) -> Trajectory:
    """Simulate the wedge clutch exactly for ``t_end`` seconds.

    Args:
        params: the parameter set.
        current: a list of ``(t_start [s], amps [A])`` steps (zero before the first), exact at
            any switching time; or a callable ``I(t)`` sampled at the start of each ``dt`` step
            and held over it (zero-order hold).
        t_end: simulated time [s], > 0.
        dt: output/step grid [s], in ``(0, MAX_DT]``.
        start: ``"home"`` or ``"contact"`` (docs/model.md initial states).
        stop_force: optional clamp force [N]; the run stops (event ``overload``) once ``F_n``
            exceeds it at a grid point.
        disc: optional :class:`~wedge_env.stepping.Discretisation` of ``params`` to reuse
            (its kernels are cached per step size: repeated runs skip the setup).
        max_current: bound [A] of ``|I|`` (default and largest: the envs' limit
            :data:`~wedge_env.params.CURRENT_LIMIT`, 1 kA); a current beyond it, not finite or
            not a number raises ``ValueError`` naming its time (a step list before the run).
    """
    if not isinstance(params, WedgeClutchParams):
        raise TypeError(f"params must be a WedgeClutchParams, got {type(params).__name__}")
    if params.friction_varies:
        raise ValueError(
            "simulate runs the paper's constant-friction plant; these params have "
            "friction_varies (J_d, dmu_v or dmu_dT non-zero, docs/model.md): run a WedgeClutchEnv "
            "with them instead"
        )
    max_current = check_current(max_current, "max_current")
    n = _grid_steps(t_end, dt)
    ts = np.arange(n + 1) * dt
    plan = _Plan(current, ts, dt, max_current)
    if disc is None:
        disc = Discretisation(params)
    elif disc.params != params:
        raise ValueError("disc was built for other parameters than params")
    disc.n_sub(dt)  # a step too long for the fastest mode fails here, before the run
    x, mode = initial_state(params, start)
    events: list[tuple[float, str]] = []
    states = np.empty((n + 1, 6))
    forces = np.empty(n + 1)
    torques = np.empty(n + 1)
    amps = np.zeros(n + 1)
    mode_ids = np.empty(n + 1, dtype=np.int8)
    last = n
    # F_n and T_f of every mode in one product: rows (F, T) and offsets (f0, t0)
    out_rows = [np.vstack([m.F, m.T]) for m in disc.modes]
    out_offs = [(m.f0, m.t0) for m in disc.modes]
    for i in range(n + 1):
        states[i], mode_ids[i] = x, mode
        if IN_CONTACT[mode]:
            ft = (out_rows[mode] @ x).tolist()
            f = ft[0] + out_offs[mode][0]
            f = f if f > 0.0 else 0.0
            forces[i] = f
            torques[i] = ft[1] + out_offs[mode][1] if f > 0.0 else 0.0
        else:
            f = forces[i] = torques[i] = 0.0
        if stop_force is not None and f > stop_force:
            events.append((float(ts[i]), "overload"))
            last = i
            break
        if i == n:
            break
        pieces = plan.pieces(i)
        amps[i] = pieces[0][2]
        for t_a, dur, I in pieces:
            x, mode = advance(disc, x, mode, I, dur, t_a, events)
    if last > 0:
        amps[last] = amps[last - 1]  # nothing is applied from the last sample: repeat the level
    sl = slice(0, last + 1)
    mode_ids = mode_ids[sl]
    return Trajectory(
        t=ts[sl],
        state=states[sl],
        normal_force=forces[sl],
        friction_torque=torques[sl],
        current=amps[sl],
        mode=np.array([MODE_NAMES[m] for m in mode_ids]),
        mode_id=mode_ids,
        events=events,
        params=params,
    )
