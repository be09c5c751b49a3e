"""Clamp-force reference profiles of the tracking task (docs/task.md).

A reference is a callable ``t [s] -> F_ref [N]`` (scalar or array) with three attributes used by
the metrics: ``t_fill`` (start of the tracking window [s]), ``F_final`` (the holding force that
normalises the errors [N]) and ``t_ramp_end`` (end of the last ramp [s]).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

#: default draw ranges of the ``engagement`` profile (docs/task.md): times [s], forces [N],
#: rates [N/s]
ENGAGEMENT_RANGES: dict[str, tuple[float, float]] = {
    "t_fill": (0.25, 0.35),
    "F_1": (500.0, 2000.0),
    "t_2": (0.6, 0.9),
    "F_2": (3000.0, 6000.0),
    "rate": (5000.0, 20000.0),
}
#: the force sensors' range [N]: references stay inside it
SENSOR_RANGE = (500.0, 6000.0)


def _ramp(t: np.ndarray, t0: float, f0: float, f1: float, rate: float) -> np.ndarray:
    """From ``f0`` at ``t0`` towards ``f1`` at ``rate`` [N/s], then held (before t0: f0)."""
    step = np.clip((t - t0) * rate, 0.0, abs(f1 - f0))
    return f0 + np.sign(f1 - f0) * step


@dataclass(frozen=True)
class EngagementReference:
    """Two-step engagement of the paper's Fig. 7: zero until ``t_fill`` [s]; a ramp at ``rate_1``
    [N/s] to ``F_1`` [N]; from ``t_2`` [s] a ramp at ``rate_2`` [N/s] from the level reached
    to ``F_2`` [N], held to the end."""

    t_fill: float
    F_1: float
    t_2: float
    F_2: float
    rate_1: float
    rate_2: float

    @property
    def level_at_t2(self) -> float:
        """Force [N] reached by the first ramp at ``t_2`` (``F_1`` unless the ramp is too slow)."""
        return float(min(self.F_1, max(self.t_2 - self.t_fill, 0.0) * self.rate_1))

    @property
    def F_final(self) -> float:
        return self.F_2

    @property
    def t_ramp_end(self) -> float:
        return self.t_2 + abs(self.F_2 - self.level_at_t2) / self.rate_2

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        first = _ramp(t, self.t_fill, 0.0, self.F_1, self.rate_1)
        second = _ramp(t, self.t_2, self.level_at_t2, self.F_2, self.rate_2)
        return np.where(t < self.t_fill, 0.0, np.where(t < self.t_2, first, second))


@dataclass(frozen=True)
class StepReference:
    """Zero until ``t_fill`` [s], then ``force`` [N] (a ramp at ``rate`` [N/s]; inf = a jump)."""

    t_fill: float
    force: float
    rate: float = float("inf")

    @property
    def F_final(self) -> float:
        return self.force

    @property
    def t_ramp_end(self) -> float:
        return self.t_fill + (self.force / self.rate if np.isfinite(self.rate) else 0.0)

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if np.isfinite(self.rate):
            return np.where(t < self.t_fill, 0.0, _ramp(t, self.t_fill, 0.0, self.force, self.rate))
        return np.where(t < self.t_fill, 0.0, self.force)


@dataclass(frozen=True)
class PiecewiseReference:
    """Zero until ``t_fill`` [s], then levels ``forces[i]`` [N] from ``times[i]`` [s] on, each
    change a ramp at ``rate`` [N/s] (so every level is physically reachable)."""

    t_fill: float
    times: tuple[float, ...]
    forces: tuple[float, ...]
    rate: float

    @property
    def F_final(self) -> float:
        return self.forces[-1]

    @property
    def t_ramp_end(self) -> float:
        levels = (0.0, *self.forces)
        return self.times[-1] + abs(levels[-1] - levels[-2]) / self.rate

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        prev = 0.0
        for t_i, f_i in zip(self.times, self.forces, strict=True):
            out = np.where(t >= t_i, _ramp(t, t_i, prev, f_i, self.rate), out)
            prev = f_i
        return out


@dataclass(frozen=True)
class CallableReference:
    """A user callable ``t -> F_ref`` [N]; ``t_fill`` is where it first exceeds 0 on the episode
    grid, ``F_final`` its value at the episode end."""

    func: Callable[[float], float]
    t_fill: float
    F_final: float
    t_ramp_end: float

    @classmethod
    def from_callable(cls, func: Callable, t_end: float, dt: float) -> CallableReference:
        grid = np.arange(int(round(t_end / dt)) + 1) * dt
        vals = np.array([float(func(float(t))) for t in grid])
        if not np.all(np.isfinite(vals)):
            raise ValueError("reference callable returned a non-finite force")
        pos = np.flatnonzero(vals > 0)
        t_fill = float(grid[pos[0]]) if pos.size else float(t_end)
        final = float(vals[-1])
        if final <= 0:
            raise ValueError("reference callable must end at a positive force")
        far = np.flatnonzero(np.abs(vals - final) > 1e-9 * max(1.0, final))
        t_ramp_end = float(grid[far[-1] + 1]) if far.size and far[-1] + 1 < grid.size else t_fill
        return cls(func, t_fill, final, t_ramp_end)

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.vectorize(lambda s: float(self.func(float(s))), otypes=[float])(t)


def _uniform(rng: np.random.Generator, ranges: Mapping, key: str) -> float:
    lo, hi = ranges[key]
    return float(rng.uniform(lo, hi))


#: largest ramp rate of a reference [N/s] (100 x the fastest default ramp)
MAX_RATE = 2e6


def check_engagement_ranges(
    ranges: Mapping[str, tuple[float, float]], episode_seconds: float, force_limit: float
) -> dict[str, tuple[float, float]]:
    """Validate user draw ranges of the engagement profile (the names of
    :data:`ENGAGEMENT_RANGES`, each a finite pair ``lo <= hi``) against the episode: forces in
    ``[0, force_limit)`` with ``F_2 > 0`` (the holding force normalises the errors), ``rate``
    in ``(0, MAX_RATE]`` N/s, ``t_fill`` and ``t_2`` in ``[0, episode_seconds)`` s. Returns the
    ranges as float pairs; ValueError naming the key otherwise."""
    if not isinstance(ranges, Mapping):
        raise ValueError("reference_ranges must be a dict name -> (lo, hi)")
    out = {}
    for key, val in ranges.items():
        if key not in ENGAGEMENT_RANGES:
            raise ValueError(
                f"reference_ranges: unknown key {key!r}; known: {sorted(ENGAGEMENT_RANGES)}"
            )
        try:
            lo, hi = (float(v) for v in val)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"reference_ranges[{key!r}] must be a pair (lo, hi), got {val!r}"
            ) from exc
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ValueError(f"reference_ranges[{key!r}] must be finite with lo <= hi, got {val!r}")
        if key in ("F_1", "F_2"):
            low_ok = lo > 0.0 if key == "F_2" else lo >= 0.0
            if not low_ok or hi >= force_limit:
                raise ValueError(
                    f"reference_ranges[{key!r}] = {val!r} must lie in "
                    f"{'(0' if key == 'F_2' else '[0'}, force_limit={force_limit:g}) N"
                )
        elif key == "rate":
            if not (lo > 0.0 and hi <= MAX_RATE):
                raise ValueError(
                    f"reference_ranges['rate'] = {val!r} must lie in (0, {MAX_RATE:g}] N/s"
                )
        elif not (lo >= 0.0 and hi < episode_seconds):
            raise ValueError(
                f"reference_ranges[{key!r}] = {val!r} must lie in [0, episode_seconds="
                f"{episode_seconds:g}) s"
            )
        out[key] = (lo, hi)
    return out


def draw_engagement(
    rng: np.random.Generator, ranges: Mapping[str, tuple[float, float]] | None = None
) -> EngagementReference:
    """Draw an engagement profile from ``ranges`` (default :data:`ENGAGEMENT_RANGES`)."""
    r = {**ENGAGEMENT_RANGES, **(ranges or {})}
    for key, val in r.items():
        if key not in ENGAGEMENT_RANGES:
            raise ValueError(
                f"unknown engagement range {key!r}; known: {sorted(ENGAGEMENT_RANGES)}"
            )
        lo, hi = val
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ValueError(f"engagement range {key!r} must be finite (lo, hi) with lo <= hi")
    t_fill = _uniform(rng, r, "t_fill")
    F_1 = _uniform(rng, r, "F_1")
    t_2 = max(_uniform(rng, r, "t_2"), t_fill)
    F_2 = _uniform(rng, r, "F_2")
    rate_1 = _uniform(rng, r, "rate")
    rate_2 = _uniform(rng, r, "rate")
    return EngagementReference(t_fill, F_1, t_2, F_2, rate_1, rate_2)


def draw_step(rng: np.random.Generator) -> StepReference:
    """A step to a force in the sensor range after a fill time drawn as for ``engagement``."""
    return StepReference(
        _uniform(rng, ENGAGEMENT_RANGES, "t_fill"),
        float(rng.uniform(*SENSOR_RANGE)),
        _uniform(rng, ENGAGEMENT_RANGES, "rate"),
    )


def draw_random(rng: np.random.Generator, t_end: float) -> PiecewiseReference:
    """Piecewise-constant levels in the sensor range, each held 0.15-0.4 s, ramps 5-20 kN/s."""
    t = _uniform(rng, ENGAGEMENT_RANGES, "t_fill")
    t_fill = t
    times, forces = [], []
    while not times or t < t_end - 0.1:  # at least one level, also in short episodes
        times.append(t)
        forces.append(float(rng.uniform(*SENSOR_RANGE)))
        t += float(rng.uniform(0.15, 0.4))
    return PiecewiseReference(
        t_fill, tuple(times), tuple(forces), _uniform(rng, ENGAGEMENT_RANGES, "rate")
    )
