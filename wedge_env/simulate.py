"""``simulate``: open-loop runs of the exact hybrid model, returned as a :class:`Trajectory`."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .integrator import Discretisation, advance, initial_state
from .modes import IN_CONTACT, MODE_NAMES
from .params import WedgeClutchParams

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


def _check_amps(value: float, where: str) -> float:
    try:
        amps = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"current {where} must be a number, got {value!r}") from exc
    if not math.isfinite(amps):
        raise ValueError(f"current {where} is not finite: {value!r}")
    return amps


def _step_schedule(spec: Sequence[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    try:
        pairs = [(float(a), b) for a, b in spec]
    except (TypeError, ValueError) as exc:
        raise ValueError(
            "current must be a callable I(t) or a list of (t_start, amps) pairs"
        ) from exc
    if not pairs:
        raise ValueError("current step list is empty")
    times = np.array([a for a, _ in pairs])
    amps = np.array([_check_amps(b, f"at t_start={a}") for a, b in pairs])
    if not np.all(np.isfinite(times)):
        raise ValueError("current step start times must be finite")
    if np.any(np.diff(times) <= 0):
        raise ValueError("current step start times must be strictly increasing")
    return times, amps


def simulate(
    params: WedgeClutchParams,
    current: CurrentSpec,
    t_end: float,
    dt: float = 1e-3,
    start: str = "home",
    stop_force: float | None = None,
    disc: Discretisation | None = None,
) -> Trajectory:
    """Simulate the wedge clutch exactly for ``t_end`` seconds.

    Args:
        params: the parameter set.
        current: a list of ``(t_start [s], amps [A])`` steps (zero before the first), exact at
            any switching time; or a callable ``I(t)`` sampled at the start of each ``dt`` step
            and held over it (zero-order hold).
        t_end: simulated time [s], > 0.
        dt: output/step grid [s], > 0.
        start: ``"home"`` or ``"contact"`` (MODEL.md initial states).
        stop_force: optional clamp force [N]; the run stops (event ``overload``) once ``F_n``
            exceeds it at a grid point.
        disc: optional :class:`~wedge_env.integrator.Discretisation` of ``params`` to reuse
            (its kernels are cached per step size: repeated runs skip the setup).
    """
    if not isinstance(params, WedgeClutchParams):
        raise TypeError(f"params must be a WedgeClutchParams, got {type(params).__name__}")
    for name, val in (("t_end", t_end), ("dt", dt)):
        if not (isinstance(val, int | float) and math.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {val!r}")
    n = int(round(t_end / dt))
    if n < 1:
        raise ValueError(f"t_end ({t_end}) must be at least one step dt ({dt})")
    if n > 50_000_000:
        raise ValueError(f"t_end/dt = {n} steps is too many")
    if callable(current):
        func = current
        sched = None
    else:
        sched = _step_schedule(current)

    if disc is None:
        disc = Discretisation(params)
    elif disc.params != params:
        raise ValueError("disc was built for other parameters than params")
    x, mode = initial_state(params, start)
    events: list[tuple[float, str]] = []
    ts = np.arange(n + 1) * dt
    states = np.empty((n + 1, 6))
    forces = np.empty(n + 1)
    torques = np.empty(n + 1)
    amps = np.zeros(n + 1)
    mode_ids = np.empty(n + 1, dtype=np.int8)
    last = n
    if sched is not None:
        times, levels = sched
        # level in force at every step start, and the steps with a breakpoint strictly inside
        start_idx = (np.searchsorted(times, ts + 1e-15, side="right") - 1).tolist()
        cell = np.floor(times / dt).astype(np.int64)
        split = {
            int(c)
            for c, b in zip(cell, times, strict=True)
            if 0 <= c < n and ts[c] + 1e-15 < b < ts[c + 1] - 1e-15
        }
        level_list = levels.tolist()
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
        t0 = ts[i]
        if sched is None:
            I = _check_amps(func(t0), f"I({t0:g})")
            amps[i] = I
            x, mode = advance(disc, x, mode, I, dt, t0, events)
            continue
        if i not in split:
            k = start_idx[i]
            I = level_list[k] if k >= 0 else 0.0
            amps[i] = I
            x, mode = advance(disc, x, mode, I, dt, t0, events)
            continue
        # split the step at every schedule breakpoint inside it
        t_a = t0
        t1 = ts[i + 1]
        first = True
        while t_a < t1 - 1e-15:
            idx = int(np.searchsorted(times, t_a + 1e-15, side="right")) - 1
            I = levels[idx] if idx >= 0 else 0.0
            nxt = times[idx + 1] if idx + 1 < len(times) else math.inf
            t_b = min(t1, nxt) if nxt > t_a + 1e-15 else t1
            if first:
                amps[i] = I
                first = False
            dur = t_b - t_a
            if abs(dur - dt) <= 1e-9 * dt:
                dur = dt  # keep the cached nominal discretisation
            x, mode = advance(disc, x, mode, I, dur, t_a, events)
            t_a = t_b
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
