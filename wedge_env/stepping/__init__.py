"""The stepping engine: exact, event-located integration of the hybrid wedge clutch.

One algorithm with a scalar and a batched path that share every primitive:

- :mod:`~wedge_env.stepping.flows`: the flows of every mode over a step (the one matrix
  exponential :func:`expm_pade`, the one balancing :func:`balance`, :func:`balanced_flow`, the
  guard and guard-rate rows, the screen rows, the sub-interval grid and the local Taylor series
  :func:`~.flows.taylor_terms`), cached per parameter set in :class:`Discretisation`;
- :mod:`~wedge_env.stepping.roots`: the guard screen :func:`may_cross`, the graze rule
  :func:`~.roots.graze_tolerance` and the one root finder :func:`~.roots.poly_roots`
  (safeguarded Newton on a guard's local polynomial; one guard on floats or many on arrays,
  the same root to the last bit);
- :mod:`~wedge_env.stepping.scalar`: :func:`advance`, one clutch over one step, every switch
  located (sign changes and grazes) and its transition law applied;
- :mod:`~wedge_env.stepping.kernels` and :mod:`~wedge_env.stepping.batched`:
  :class:`BatchKernel`, ``N`` clutches per step in one kernel product per mode, the flagged ones
  located in one batch (:mod:`~wedge_env.stepping.locator`) or, for the rare steps with several
  switches or a graze, by :func:`advance`. The single env is its ``N = 1`` case.

:func:`wedge_env.simulate`, both envs and the MPC's prediction model all step through here.
"""

from .batched import BatchKernel
from .flows import (
    MAX_SUB_INTERVALS,
    Discretisation,
    ZenoError,
    balance,
    expm_pade,
    flows,
    n_samples,
    taylor_order,
)
from .roots import may_cross
from .scalar import advance, first_crossing

__all__ = [
    "MAX_SUB_INTERVALS",
    "BatchKernel",
    "Discretisation",
    "ZenoError",
    "advance",
    "balance",
    "expm_pade",
    "first_crossing",
    "flows",
    "may_cross",
    "n_samples",
    "taylor_order",
]
