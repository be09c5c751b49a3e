"""``rgb_array`` rendering of an episode so far (matplotlib, imported lazily, Agg canvas).

:class:`EpisodeRenderer` builds its figure once; while an episode's history grows it draws only
the segments added since the last frame onto the canvas (the data lines are animated artists,
outside the background), so a frame costs a few milliseconds instead of a full figure layout
and draw (about 0.5 s). Everything is redrawn only when the episode (its parameters or its
history), the time span or an axis range changes. :func:`render_episode` is the one-shot form
(a new figure per call).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .modes import MODE_KEYS
from .params import WedgeClutchParams

#: frame size [px]
WIDTH, HEIGHT = 720, 540
#: initial force axis [kN] (the engagement reference holds at most 6 kN); grows with the data
FORCE_RANGE_KN = (-0.5, 7.0)
#: initial current axis [A] (the default limit is 5 A); grows with the data
CURRENT_RANGE_A = (-5.5, 5.5)


def _grow(lo: float, hi: float, data: np.ndarray) -> tuple[float, float]:
    """``(lo, hi)`` widened by 25 % of the span beyond any finite data outside it."""
    finite = data[np.isfinite(data)]
    if finite.size == 0:
        return lo, hi
    dmin, dmax = float(finite.min()), float(finite.max())
    span = max(hi - lo, dmax - dmin)
    if dmin < lo:
        lo = dmin - 0.25 * span
    if dmax > hi:
        hi = dmax + 0.25 * span
    return lo, hi


def _rgb(rgba: np.ndarray) -> np.ndarray:
    """A new ``(h, w, 3)`` array of the RGB channels (one plane at a time: 4x faster than
    ``rgba[..., :3].copy()``, whose innermost loop is only 3 bytes long)."""
    out = np.empty(rgba.shape[:2] + (3,), np.uint8)
    for c in range(3):
        out[..., c] = rgba[..., c]
    return out


class EpisodeRenderer:
    """Frames of one env's episodes, drawn on one reused figure.

    Call it as ``renderer(history, params, t_end)`` with the history lists ``t`` [s], ``F`` and
    ``ref`` [N], ``I`` [A] and ``mode`` (mode indices); returns an ``(HEIGHT, WIDTH, 3)`` uint8
    frame. Pickling or copying drops the figure (it is rebuilt on the next call).
    """

    def __init__(self) -> None:
        self._fig: Any = None
        self._key: tuple | None = None
        self._times: Any = None  # the history's time list drawn last
        self._n = 0  # its points drawn on the canvas
        self._t_last: float | None = None
        self.full_draws = 0  #: number of background redraws (for tests and benchmarks)

    def __getstate__(self) -> dict[str, Any]:
        state = {"_fig": None, "_key": None, "_times": None, "_n": 0, "_t_last": None}
        return {**state, "full_draws": 0}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    @property
    def figure(self) -> Any:
        """The matplotlib ``Figure`` (None before the first frame)."""
        return self._fig

    def _build(self) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(WIDTH / 100, HEIGHT / 100), dpi=100)
        self._canvas = FigureCanvasAgg(fig)
        ax_f, ax_i, ax_m = fig.subplots(3, 1, sharex=True, height_ratios=(3, 1.5, 1))
        # each frame draws only the newest segments: solid lines (a dash pattern would restart)
        # with round caps (the union of round-capped segments is the round-joined polyline)
        kw = dict(animated=True, solid_capstyle="round")
        (ref,) = ax_f.plot([], [], color="0.35", lw=1.0, label="F_ref", **kw)
        (force,) = ax_f.plot([], [], "C0", lw=1.5, label="F_n", **kw)
        (current,) = ax_i.plot([], [], "C1", lw=1.0, **kw)
        (mode,) = ax_m.plot([], [], "C2", lw=1.2, drawstyle="steps-post", **kw)
        self._lines = (ref, force, current, mode)
        ax_f.set_ylabel("force [kN]")
        ax_f.legend(loc="upper left", fontsize=8)
        self._title = ax_f.set_title(" ", fontsize=10)
        ax_i.set_ylabel("current [A]")
        ax_m.set_yticks(range(len(MODE_KEYS)), MODE_KEYS, fontsize=7)
        ax_m.set_ylim(-0.5, len(MODE_KEYS) - 0.5)
        ax_m.set_ylabel("mode")
        ax_m.set_xlabel("t [s]")
        for ax in (ax_f, ax_i, ax_m):
            ax.grid(alpha=0.3)
        ax_f.set_ylim(*FORCE_RANGE_KN)
        ax_i.set_ylim(*CURRENT_RANGE_A)
        fig.tight_layout()
        self._axes = (ax_f, ax_i, ax_m)
        self._fig = fig

    def __call__(
        self, history: Mapping[str, list], params: WedgeClutchParams, t_end: float
    ) -> np.ndarray:
        if self._fig is None:
            self._build()
        ax_f, ax_i = self._axes[:2]
        times = history.get("t", [])
        n = len(times)
        stable = "stable" if params.slip_stable else "unstable"
        title = (
            f"wedge clutch, alpha = {params.alpha_deg:.2f} deg, mu_c = {params.mu_c:.3f} "
            f"(slip {stable})"
        )
        # the same history (the same list object, grown since the last frame, its last drawn
        # point unchanged): draw only the new segments
        same = (
            self._key is not None
            and self._key[:2] == (title, float(t_end))
            and times is self._times
            and 0 < self._n <= n
            and times[self._n - 1] == self._t_last
        )
        if same:
            data = self._columns(history, self._n - 1)
            f_lim = _grow(*ax_f.get_ylim(), np.concatenate(data[1:3]))
            i_lim = _grow(*ax_i.get_ylim(), data[3])
        else:  # a new history: the initial ranges, grown to fit it
            data = self._columns(history, 0)
            f_lim = _grow(*FORCE_RANGE_KN, np.concatenate(data[1:3]))
            i_lim = _grow(*CURRENT_RANGE_A, data[3])
        key = (title, float(t_end), f_lim, i_lim)
        if not same or key != self._key:  # redraw the background, then every point
            if same:
                data = self._columns(history, 0)
            self._redraw(key)
        for line, y in zip(self._lines, data[1:], strict=True):
            line.set_data(data[0], y)
            line.axes.draw_artist(line)
        self._times = times
        self._n = n
        self._t_last = times[-1] if n else None
        return _rgb(np.asarray(self._canvas.buffer_rgba()))

    @staticmethod
    def _columns(history: Mapping[str, list], start: int) -> list[np.ndarray]:
        """``t`` [s], reference and force [kN], current [A], mode index, from ``start``."""
        out = []
        for key, scale in (("t", 1.0), ("ref", 1e-3), ("F", 1e-3), ("I", 1.0), ("mode", 1.0)):
            out.append(np.asarray(history.get(key, [])[start:], dtype=float) * scale)
        return out

    def _redraw(self, key: tuple) -> None:
        """Draw the background (axes, title) for ``key`` = (title, t_end, force, current range)."""
        title, t_end, f_lim, i_lim = key
        ax_f, ax_i, ax_m = self._axes
        self._title.set_text(title)
        ax_m.set_xlim(0.0, t_end)
        ax_f.set_ylim(*f_lim)
        ax_i.set_ylim(*i_lim)
        self._canvas.draw()  # the data lines are animated: not drawn here
        self._key = key
        self.full_draws += 1

    def close(self) -> None:
        """Release the figure (the next call builds a new one)."""
        self.__setstate__(self.__getstate__())


def render_episode(
    history: Mapping[str, list], params: WedgeClutchParams, t_end: float
) -> np.ndarray:
    """An ``(HEIGHT, WIDTH, 3)`` uint8 frame: force vs reference, current and mode over time.

    One-shot (builds a figure per call); an env should keep an :class:`EpisodeRenderer`.
    """
    return EpisodeRenderer()(history, params, t_end)
