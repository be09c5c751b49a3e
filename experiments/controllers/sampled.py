"""The classical baselines at a decision period of several plant steps (the benchmark's 10 ms).

On an env of ``decision_steps`` = ``d`` plant steps per env step the action is held for ``d``
plant steps; the baselines of :mod:`wedge_env.baselines` read the reference one plant step ahead
(``info["reference_preview"]``, spaced ``control_dt``) and take its slope over their ``dt``. Here
they see the preview resampled on the decision grid, ``F_ref(t + lead + k d control_dt)``: the
feedforward aims at the reference ``lead`` into the hold and the slope is taken over the decision
period. They read the latest sensor reading (the observation), nothing of the 1 ms readings.

:data:`GAINS_10MS`: the PI's gains and ``lead`` for a 10 ms period, tuned on the benchmark's
scenarios with validation seeds (the ``select`` block of :mod:`agents.seeds`, never the
benchmark's own): see ``experiments/controllers/tune_pi_10ms.py``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wedge_env.baselines import FeedforwardController, PIController

from .gain_scheduled import GainScheduledPI

#: the PI at 10 ms decisions: ``kp`` [A/N], ``ki`` [A/(N s)], ``kd`` [A/(rad/s)], ``lead``
#: [plant steps]: 1.5 x, 0.5 x, 1 x the 1 ms gains, the reference 5 ms into the hold
#: (tune_pi_10ms.py, 2 validation seeds x 8 scenarios: mean RMSE 2.70 % against 2.85 % with
#: the 1 ms gains); and the braked fill's ``speed_gain`` [A/(rad/s)] and ``brake_fraction``
#: (the feedforward's too): its 1 ms speed loop (1.0, 0.8) overshoots at a 10 ms hold (worst
#: episode 13 % RMSE); 0.2 and 0.65 gave a mean of 1.6 % against 3.8 % (worst 6.8 %) on 4
#: validation seeds x the 7 fixed-plant scenarios (a grid of 0.1-1.0 x 0.5-0.8)
GAINS_10MS: dict[str, float] = {
    "kp": 1.125e-2,
    "ki": 0.05,
    "kd": 0.3,
    "lead": 5,
    "speed_gain": 0.2,
    "brake_fraction": 0.65,
}
#: the entries of :data:`GAINS_10MS` that are the fill's (every baseline takes them)
FILL_KEYS = ("speed_gain", "brake_fraction")


class _OnDecisionGrid:
    """Mixin: ``act`` sees ``info["reference_preview"]`` on the decision grid (module doc)."""

    steps: int = 1
    lead: int = 1

    def _on_grid(self, info: Any) -> dict[str, Any]:
        view = dict(info)
        preview = np.asarray(info["reference_preview"])
        view["reference_preview"] = preview[self.lead - 1 :: self.steps]
        return view

    def act(self, observation: np.ndarray, info: Any) -> np.ndarray:
        return super().act(observation, self._on_grid(info))


class SampledFeedforward(_OnDecisionGrid, FeedforwardController):
    """:class:`~wedge_env.baselines.FeedforwardController` deciding every ``steps`` plant
    steps (``lead`` [plant steps] into the hold for its reference)."""

    def __init__(self, *args: Any, steps: int, lead: int, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.steps, self.lead = int(steps), int(lead)


class SampledPI(_OnDecisionGrid, PIController):
    """:class:`~wedge_env.baselines.PIController` deciding every ``steps`` plant steps, ``dt``
    the decision period [s]."""

    def __init__(self, *args: Any, steps: int, lead: int, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.steps, self.lead = int(steps), int(lead)


class SampledGainScheduledPI(_OnDecisionGrid, GainScheduledPI):
    """:class:`~.gain_scheduled.GainScheduledPI` deciding every ``steps`` plant steps."""

    def __init__(self, *args: Any, steps: int, lead: int, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.steps, self.lead = int(steps), int(lead)
