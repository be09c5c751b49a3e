"""Episode metrics of the tracking task, exactly as docs/task.md defines them."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

#: band around the holding force for ``settle_s`` (fraction of ``F_final``)
SETTLE_BAND = 0.05
#: success: zero terminations and ``rmse_pct`` at most this
SUCCESS_RMSE_PCT = 5.0


@dataclass(frozen=True)
class EpisodeMetrics:
    """Scores of one episode (docs/task.md "Metrics").

    ``rmse_n`` [N] and ``rmse_pct`` [% of F_final] over the tracking window (from ``t_fill``);
    ``overshoot_pct`` [%]; ``settle_s`` [s] after the last ramp end (inf if never settled);
    ``effort`` = integral of I^2 dt [A^2 s]; ``termination`` "" / "self_lock" / "overload";
    ``compute_us_median`` and ``compute_us_p99`` [us] per ``act`` call (nan if not timed).
    """

    rmse_n: float
    rmse_pct: float
    overshoot_pct: float
    settle_s: float
    effort: float
    termination: str
    compute_us_median: float
    compute_us_p99: float

    @property
    def success(self) -> bool:
        return self.termination == "" and self.rmse_pct <= SUCCESS_RMSE_PCT

    def as_dict(self) -> dict:
        d = asdict(self)
        d["success"] = self.success
        return d


def episode_metrics(
    t: np.ndarray,
    force: np.ndarray,
    current: np.ndarray,
    reference,
    t_end: float,
    termination: str = "",
    compute_s: np.ndarray | None = None,
) -> EpisodeMetrics:
    """Metrics of one episode.

    Args:
        t: sample times [s] (after each control step), increasing.
        force: clamp force ``F_n`` [N] at ``t``.
        current: motor current [A] applied over the step ending at ``t``.
        reference: the episode's reference (callable with ``t_fill``, ``F_final``,
            ``t_ramp_end``; see :mod:`wedge_env.reference`).
        t_end: nominal episode length [s]; a terminated episode is extended to it with the force
            held at its last value (so a crash never looks good).
        termination: "" if the episode ran to its end, else the termination reason.
        compute_s: wall time [s] of each ``act`` call, optional.
    """
    t = np.asarray(t, dtype=float)
    force = np.asarray(force, dtype=float)
    current = np.asarray(current, dtype=float)
    if t.shape != force.shape or t.shape != current.shape or t.ndim != 1 or t.size < 2:
        raise ValueError("t, force and current must be 1-d arrays of the same length >= 2")
    dt = float(np.median(np.diff(t)))
    effort = float(np.sum(current**2) * dt)
    if termination:
        n_more = max(int(round((t_end - t[-1]) / dt)), 0)
        t = np.concatenate([t, t[-1] + dt * np.arange(1, n_more + 1)])
        force = np.concatenate([force, np.full(n_more, force[-1])])
    F_final = float(reference.F_final)
    window = t >= reference.t_fill - 1e-12
    err = force[window] - np.asarray(reference(t[window]), dtype=float)
    rmse = float(np.sqrt(np.mean(err**2))) if err.size else float("nan")
    overshoot = float(max(np.max(err, initial=0.0), 0.0))
    settle = float("inf")
    if not termination:
        after = t >= reference.t_ramp_end - 1e-12
        outside = np.abs(force - F_final) > SETTLE_BAND * F_final
        idx = np.flatnonzero(after & outside)
        if idx.size == 0:
            settle = 0.0
        elif idx[-1] + 1 < t.size:
            settle = float(max(t[idx[-1] + 1] - reference.t_ramp_end, 0.0))
    if compute_s is not None and len(compute_s):
        us = np.asarray(compute_s, dtype=float) * 1e6
        med, p99 = float(np.median(us)), float(np.percentile(us, 99))
    else:
        med = p99 = float("nan")
    return EpisodeMetrics(
        rmse_n=rmse,
        rmse_pct=100.0 * rmse / F_final,
        overshoot_pct=100.0 * overshoot / F_final,
        settle_s=settle,
        effort=effort,
        termination=termination,
        compute_us_median=med,
        compute_us_p99=p99,
    )


class PlantTrace:
    """The samples one episode is scored on, collected from the env's step infos.

    :meth:`add` takes the info of an env step: of a step of several plant steps
    (``decision_steps`` > 1) its 1 ms samples ``plant_t``, ``plant_F_n``, ``plant_current``,
    else the step's ``t``, ``F_n``, ``current``. ``i`` picks env ``i`` of a vector env's info
    (its NaN padding after an early end dropped). :meth:`metrics` scores them
    (:func:`episode_metrics`)."""

    __slots__ = ("_t", "_f", "_c", "plant")

    def __init__(self) -> None:
        self._t: list = []
        self._f: list = []
        self._c: list = []
        #: whether the samples are plant samples of multi-step env steps
        self.plant = False

    def add(self, info, i: int | None = None) -> None:
        """Append the samples of one env step (``info``; row ``i`` of a vector env's info)."""
        if "plant_t" in info:
            t, f, c = info["plant_t"], info["plant_F_n"], info["plant_current"]
            if i is not None:
                t, f, c = t[i], f[i], c[i]
            t, f, c = np.asarray(t), np.asarray(f), np.asarray(c)
            ok = np.isfinite(t)  # (NaN after the last plant step of an env step that ended early)
            if not ok.all():
                t, f, c = t[ok], f[ok], c[ok]
            self.plant = True
            self._t.append(np.asarray(t, dtype=float))
            self._f.append(np.asarray(f, dtype=float))
            self._c.append(np.asarray(c, dtype=float))
        elif i is None:
            self._t.append(info["t"])
            self._f.append(info["F_n"])
            self._c.append(info["current"])
        else:
            self._t.append(float(info["t"][i]))
            self._f.append(float(info["F_n"][i]))
            self._c.append(float(info["current"][i]))

    def samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t [s], F_n [N], current [A])`` of the samples so far (float64)."""
        if self.plant:
            return tuple(np.concatenate(x) for x in (self._t, self._f, self._c))
        return tuple(np.asarray(x, dtype=float) for x in (self._t, self._f, self._c))

    def metrics(
        self, reference, t_end: float, termination: str = "", compute_s=None
    ) -> EpisodeMetrics:
        """:func:`episode_metrics` of the samples (arguments as there)."""
        return episode_metrics(*self.samples(), reference, t_end, termination, compute_s)
