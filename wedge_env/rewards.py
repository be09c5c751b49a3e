"""The reward of the task: its weights (:class:`RewardWeights`), the cost of a plant step, the
reward of an env step and the termination penalty.

Part of the task core (:mod:`wedge_env.task` re-exports every name); floats (one env) or numpy
arrays over envs alike.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .task import TaskConfig

#: tolerance [s] of "before t_fill" (as the tracking window of the metrics)
T_FILL_TOL = 1e-12


def _weight(default: float | None, kwarg: str) -> Any:
    """A :class:`RewardWeights` field of default ``default`` set by the env kwarg ``kwarg``."""
    return dataclasses.field(default=default, metadata={"kwarg": kwarg})


@dataclass(frozen=True)
class RewardWeights:
    """Reward per env step ``-min(mean_k cost_k + w_rate (u - u_prev)^2, clip) + shaping`` over
    the decision's plant steps ``k`` with ``cost_k = w_abs |e_k| + w_track e_k^2 + w_current
    u^2``, ``e_k = (F_n - F_ref) / max(F_final, 500 N)`` (true force) and ``u`` the action
    (current / max_current); with one plant step per env step and ``w_abs = 0`` the v0 reward
    ``-min(w_track e^2 + w_current u^2 + w_rate (u - u_prev)^2, clip)``.

    ``fill_force`` > 0 [N]: before ``t_fill`` (where ``F_ref = 0``) ``cost_k = w_pre
    min(|F_n - fill_force| / fill_force, 1)`` instead (arrive at contact with a light preload).
    ``fill`` > 0: potential-based shaping ``shaping_gamma Phi(s') - Phi(s)`` with ``Phi = fill
    min(max(theta_m, 0) / FILL_ANGLE, 1)`` of the observed motor angle, ``Phi = 0`` after a
    termination (a potential: the optimal policy is unchanged). On termination
    ``termination_penalty`` is subtracted; ``None`` means ``clip`` times the env steps left (a
    crash costs as much as the worst reward for the rest of the episode, so it never pays)."""

    track: float = _weight(1.0, "w_track")
    current: float = _weight(1e-3, "w_current")
    rate: float = _weight(1e-2, "w_rate")
    clip: float = _weight(4.0, "reward_clip")
    termination_penalty: float | None = _weight(None, "termination_penalty")
    abs: float = _weight(0.0, "w_abs")
    fill_force: float = _weight(0.0, "fill_force")
    pre: float = _weight(1.0, "w_pre")
    fill: float = _weight(0.0, "w_fill")
    shaping_gamma: float = _weight(0.99, "shaping_gamma")


#: the env kwarg of every :class:`RewardWeights` field, ``{kwarg: field}``
REWARD_KWARGS: dict[str, str] = {
    f.metadata["kwarg"]: f.name for f in dataclasses.fields(RewardWeights)
}


# ----------------------------------------------------------------------------- reward, end
def plant_cost(force, f_ref, inv_scale, u, w: RewardWeights, pre=False):
    """``cost_k`` of one plant step (see :class:`RewardWeights`): the clamp force ``force`` [N]
    after it, the reference ``f_ref`` [N] then, ``inv_scale = 1 / max(F_final, 500 N)``, the
    action ``u``; ``pre``: whether the step ends before ``t_fill`` (the fill cost replaces the
    tracking cost there when ``w.fill_force`` > 0). Floats or arrays."""
    e = (force - f_ref) * inv_scale
    cost = w.track * e * e + w.current * u * u
    if w.abs:
        cost = cost + w.abs * abs(e)
    if w.fill_force > 0 and (pre is True or (pre is not False and np.any(pre))):
        miss = abs(force - w.fill_force) / w.fill_force
        c_pre = w.pre * np.minimum(miss, 1.0)
        cost = np.where(pre, c_pre, cost) if np.ndim(cost) else float(c_pre)
    return cost


def before_fill(t, t_fill):
    """Whether a plant step ending at ``t`` [s] is before the episode's ``t_fill`` [s] (outside
    the tracking window of the metrics); floats or arrays."""
    return t < t_fill - T_FILL_TOL


def decision_reward(
    config: TaskConfig, cost_sum, count, u, u_prev, terminated, plant_steps_left, shaping=None
):
    """Reward of an env step: ``-min(cost_sum / count + w_rate (u - u_prev)^2, reward_clip)``
    (``cost_sum`` the sum of :func:`plant_cost` over the ``count`` plant steps of the decision),
    less :func:`termination_penalty` where it ``terminated`` (``plant_steps_left``: plant steps
    left in the episode, over ``decision_steps`` = env steps left), plus ``shaping`` (None: no
    term). Floats or arrays; with ``count = 1`` and one plant step per env step this is
    :func:`reward` bit for bit."""
    w = config.weights
    cost = cost_sum if type(count) is int and count == 1 else cost_sum / count
    du = u - u_prev
    cost = cost + w.rate * du * du
    r = (
        -(cost if cost < w.clip else w.clip)
        if isinstance(cost, float)
        else -np.minimum(cost, w.clip)
    )
    if terminated is True or (terminated is not False and terminated.any()):
        d = config.decision_steps
        left = plant_steps_left if d == 1 else plant_steps_left / d
        r = r - termination_penalty(left, w) * terminated
    if shaping is not None:
        r = r + shaping
    return r


def termination_penalty(steps_left, w: RewardWeights):
    """Penalty [reward units] subtracted on the terminating step (see :class:`RewardWeights`);
    ``steps_left`` (env steps left) is a number or an array."""
    if w.termination_penalty is not None:
        return w.termination_penalty * np.ones_like(steps_left, dtype=float)
    return w.clip * steps_left
