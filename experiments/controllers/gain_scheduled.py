"""The gain-scheduled PI: the classical PI of :mod:`wedge_env.baselines`, gains on the model.

``GainScheduledPI``: the fixed-gain PI of :class:`wedge_env.baselines.PIController` (tuned once
at 10 deg) with its force gains scheduled on the model's geometry and friction:

* the clamp force per motor radian is ``k_wp R tan(alpha) / n``, so ``kp`` and ``ki`` scale with
  ``tan(alpha_10) / tan(alpha)`` to keep the loop gain from current to force;
* in slip at rest ``n K_t I = R t F_rs + e R F_n`` with ``e = tan(alpha) - mu_c``, so the force
  error sees the static stiffness ``e R + n K_t kp``; the friction part ``e R`` falls as the
  angle nears the critical one and turns negative below it, and ``kp`` gets
  ``(e_10 - e) R / (n K_t)`` on top to keep that stiffness at its 10 deg value.

Measured (benchmark, see the README): with the speed damping of the baseline PI the
proportional term already dominates ``e R``, so the schedule lowers the RMSE by only 15-20 %
below 7 deg (e.g. 1.4 -> 1.1 % at 6 deg, 6.5 -> 5.4 % at 3 deg).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wedge_env.baselines import PIController
from wedge_env.params import WedgeClutchParams

#: the parameters the fixed gains were tuned at
TUNED_AT = WedgeClutchParams(alpha_deg=10.0)


def scheduled_gains(
    p: WedgeClutchParams, kp: float, ki: float, tuned: WedgeClutchParams = TUNED_AT
) -> tuple[float, float]:
    """``(kp, ki)`` [A/N, A/(N s)] for the model ``p`` from gains tuned at ``tuned``."""
    s = p.slip_sign
    ratio = tuned.tan_alpha / p.tan_alpha
    kp_s = kp * ratio + (tuned.e(s) - p.e(s)) * p.R_cp / (p.n * p.K_t)
    return kp_s, ki * kp_s / kp


class GainScheduledPI(PIController):
    """:class:`~wedge_env.baselines.PIController` with ``kp``, ``ki`` scheduled on the model's
    wedge angle and friction (module docstring). Same arguments as ``PIController``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._base = (self.kp, self.ki)
        self._for: WedgeClutchParams | None = None

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        p = self._model(info)
        if p is not self._for:
            self.kp, self.ki = scheduled_gains(p, *self._base)
            self._for = p
        return super().act(observation, info)
