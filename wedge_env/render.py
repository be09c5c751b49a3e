"""``rgb_array`` rendering of an episode so far (matplotlib, imported lazily, Agg backend)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .modes import MODE_KEYS
from .params import WedgeClutchParams

#: frame size [px]
WIDTH, HEIGHT = 720, 540


def render_episode(
    history: Mapping[str, list], params: WedgeClutchParams, t_end: float
) -> np.ndarray:
    """An ``(HEIGHT, WIDTH, 3)`` uint8 frame: force vs reference, current and mode over time."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = np.asarray(history.get("t", []), dtype=float)
    fig = Figure(figsize=(WIDTH / 100, HEIGHT / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax_f, ax_i, ax_m = fig.subplots(3, 1, sharex=True, height_ratios=(3, 1.5, 1))
    ax_f.plot(
        t, np.asarray(history.get("ref", []), dtype=float) / 1e3, "k--", lw=1.2, label="F_ref"
    )
    ax_f.plot(t, np.asarray(history.get("F", []), dtype=float) / 1e3, "C0", lw=1.5, label="F_n")
    ax_f.set_ylabel("force [kN]")
    ax_f.legend(loc="upper left", fontsize=8)
    stable = "stable" if params.slip_stable else "unstable"
    ax_f.set_title(
        f"wedge clutch, alpha = {params.alpha_deg:.2f} deg, mu_c = {params.mu_c:.3f} "
        f"(slip {stable})",
        fontsize=10,
    )
    ax_i.plot(t, history.get("I", []), "C1", lw=1.0)
    ax_i.set_ylabel("current [A]")
    ax_m.step(t, history.get("mode", []), "C2", where="post", lw=1.2)
    ax_m.set_yticks(range(len(MODE_KEYS)), MODE_KEYS, fontsize=7)
    ax_m.set_ylim(-0.5, len(MODE_KEYS) - 0.5)
    ax_m.set_ylabel("mode")
    ax_m.set_xlabel("t [s]")
    ax_m.set_xlim(0.0, t_end)
    for ax in (ax_f, ax_i, ax_m):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    canvas.draw()
    frame = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    return frame
