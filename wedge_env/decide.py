"""One decision of the task: ``decision_steps`` plant steps at a held action, of one env or N.

The one decision loop of the task core, in gymnasium's functional style (the state in, the
state out): :class:`Plant` holds an episode's state between plant steps, of one env (Python
scalars: the single env, stepped by the engine's scalar path) or of ``N`` (arrays over envs: the
vector env, one batched engine step per plant step); :func:`decide` makes the plant steps of
one env step (the action held, the cost summed, the sensors read after every plant step, an env
that ends on the way left out of the rest) and gives its reward; :func:`observe` and
:func:`sensor_observation` read the sensors after it (force noise, encoder, features, the fill
potential: :mod:`wedge_env.sensors`). The single env is the ``N = 1`` path of these functions;
:class:`wedge_env.decision.DecisionAdapter` builds the same features from the readings of every
plant step that :func:`decide` reports (``info["plant_sensors"]``) with the same memory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .rewards import before_fill, decision_reward, plant_cost
from .sensors import (
    FORCE_SCALE,
    SENSOR_OBS,
    FeatureMemory,
    angle_reading,
    encoder_reading,
    feature_add,
    features,
    fill_potential,
    fill_shaping,
    force_reading,
    observation,
    observe_sensors,
)
from .task import TaskConfig, terminal, transition

#: the columns of ``info["plant_sensors"]``: one row of sensor readings per plant step of an
#: env step (:func:`decide`), NaN rows after its last plant step
PLANT_SENSORS = ("F_n_measured [N]", "theta_m [rad]", "omega_m [rad/s]")


@dataclass(eq=False, slots=True)
class Plant:
    """An episode's state between plant steps: of one env (``cols`` None; Python scalars) or of
    ``N`` (``cols = arange(N)``; arrays over envs, ``z`` columns)."""

    #: ``[x, I, 1]``: (8,) or (8, N) (state [SI], held current [A])
    z: np.ndarray
    #: mode index (int or (N,) intp)
    mode: Any
    #: plant steps made (int or (N,) intp)
    k: Any = 0
    #: clamp force F_n after the last plant step [N] (noise-free)
    force: Any = 0.0
    #: last encoder reading [rad] and the speed from it [rad/s] (``encoder_counts`` set)
    enc: Any = 0.0
    enc_speed: Any = 0.0
    #: the features' memory (``observation="features"``), else None
    mem: FeatureMemory | None = None
    #: last action (in [-1, 1]) and the shaping potential of the last observation
    u: Any = 0.0
    phi: Any = 0.0
    #: ``F_ref(k control_dt)`` [N]: a list (one env) or (L, N)
    grid: Any = None
    #: force sensor noise [N] after ``k`` steps: a list or (n_steps + 1, N); None: off
    noise: Any = None
    #: ``1 / max(F_final, 500 N)`` and ``t_fill`` [s] of the episodes
    inv_scale: Any = 1.0
    t_fill: Any = 0.0
    #: last row of the episode tables (``n_steps``)
    n_ref: int = 0
    #: ``arange(N)``, or None for one env
    cols: np.ndarray | None = None
    #: the common ``k`` of all N envs, if they share one (row lookups without a gather)
    sync: int | None = 0
    #: whether all N envs are known to be in one mode
    uniform: bool = True
    #: one env: the state (6,) after the last plant step, a fresh array (N envs: ``z[:6].T``)
    x: np.ndarray | None = None


def at(s: Plant, table):
    """Row ``min(k, n_ref)`` of an episode ``table`` (``grid``, ``noise``) for every env."""
    if s.cols is None:
        k = s.k
        return table[k if k <= s.n_ref else s.n_ref]
    if s.sync is not None:
        return table[min(s.sync, s.n_ref)]
    return table[np.minimum(s.k, s.n_ref), s.cols]


def measured(s: Plant):
    """The clamp force [N] the sensor measures now (noise added)."""
    if s.noise is None:
        return s.force
    if s.cols is None:  # (one env: the per-plant-step hot path, without a call)
        k = s.k
        return s.force + s.noise[k if k <= s.n_ref else s.n_ref]
    return s.force + at(s, s.noise)


def decide(
    config: TaskConfig,
    engine,
    s: Plant,
    a,
    max_plant: int,
    stopped: np.ndarray | None = None,
    traces: np.ndarray | None = None,
    record=None,
    sensors: np.ndarray | None = None,
) -> tuple:
    """One env step: ``config.decision_steps`` plant steps at the actions ``a`` (the current
    ``a max_current`` already in ``s.z[6]``), ending at the plant step that terminates
    (``F_n > force_limit``) or truncates (``k >= max_plant``, or ``on_zeno="truncate"``).

    N envs: each plant step is one batched engine step of all envs; ``stopped`` (bool (N,))
    envs are left out (their results discarded, e.g. envs about to be reset), and so is an env
    that ends on the way (its end state kept, the others go on). ``traces`` ((3, d) or
    (3, N, d), NaN-filled): the plant steps' time [s], ``F_n`` [N] and current [A] written in,
    NaN after an env's last plant step. ``record(s)`` is called after every plant step (the
    render history). ``sensors`` ((d, 3) or (N, d, 3), NaN-filled; one env: or a list, the
    rows appended): the sensor readings of the
    plant steps written in (:data:`PLANT_SENSORS`: the measured force [N] with its noise, the
    encoder's angle [rad] and speed [rad/s], or the exact ones), the values the sensor
    observation and the features are built from, NaN after an env's last plant step. Updates
    ``s`` (``u`` = ``a``, ``phi``) and returns ``(reward, terminated,
    truncated, zeno, count)`` (scalars for one env, arrays over envs for N): whether the env
    step terminated / truncated (the plant step limit or ``on_zeno``), the envs the integrator
    gave up on (one env: a bool; N: a list of env indices) and the plant steps made (>= 1).
    """
    w = config.weights
    d = config.decision_steps
    dt = config.control_dt
    fill = w.fill_force > 0
    encoder = config.encoder_counts is not None
    one = s.cols is None
    rows: list[tuple] | None = [] if one and traces is not None else None
    srows: list[tuple] | None = None
    if one and sensors is not None:  # (one env: a list is filled in place, the cheap path)
        srows = sensors if isinstance(sensors, list) else []
    if one:
        k0 = s.k
    else:
        n = len(s.cols)
        k0 = s.k.copy() if d > 1 else None
        # the envs left out (None: none yet, the common case without allocations)
        stopped = None if stopped is None or not stopped.any() else stopped.copy()
        zeno_envs: list[int] = []
        snaps = []
    # the plant state in locals (one env: Python scalars, written back after the loop; N envs:
    # the arrays of ``s``, ``k`` updated in place)
    z, mode, k, force, enc, enc_speed = s.z, s.mode, s.k, s.force, s.enc, s.enc_speed
    mem, noise, grid, n_ref = s.mem, s.noise, s.grid, s.n_ref
    t_fill, inv_scale = s.t_fill, s.inv_scale
    if one:
        on_zeno, limit, current = config.on_zeno, config.force_limit, float(z[6])
    cost = 0.0
    for j in range(d):
        # the plant step at the held current z[6], then its sensor readings
        if one:
            x, mode, force, zeno = transition(engine, z, mode, k * dt, on_zeno)
            k += 1
            kr = k if k <= n_ref else n_ref
        else:
            s.z, _, s.force, zeno = transition(engine, z, mode, uniform=s.uniform, skip=stopped)
            z, force = s.z, s.force
            if len(engine.last_slow):
                s.uniform = bool((mode == mode[0]).all())
            k += 1  # (in place: s.k)
            if s.sync is not None:
                s.sync += 1
        if encoder:
            enc, enc_speed = encoder_reading(config, z[0], enc)
            if not one:
                s.enc, s.enc_speed = enc, enc_speed
        if one:
            if mem is not None or srows is not None:  # (measured(s) without a call)
                f_meas = force if noise is None else force + noise[kr]
                if mem is not None:
                    feature_add(mem, force_reading(f_meas))
                if srows is not None:
                    srows.append((f_meas, enc, enc_speed) if encoder else (f_meas, x[0], x[1]))
        else:
            if mem is not None or sensors is not None:
                f_meas = measured(s)
                if mem is not None:
                    feature_add(mem, force_reading(f_meas))
                if sensors is not None:
                    sensors[:, j, 0] = f_meas
                    sensors[:, j, 1] = enc if encoder else z[0]
                    sensors[:, j, 2] = enc_speed if encoder else z[1]
        # its cost and end
        if one:
            term = force > limit  # terminal(config, force), without a call
            f_ref = grid[kr]  # at(s, s.grid)
        else:
            term = terminal(config, force)
            f_ref = at(s, grid)
        pre = fill and before_fill(k * dt, t_fill)
        c = plant_cost(force, f_ref, inv_scale, a, w, pre)
        cost = c if j == 0 else cost + c
        if traces is not None:
            if one:  # (rows of Python floats: cheaper than numpy item writes)
                rows.append((k * dt, force, current))
            else:
                traces[0, :, j] = k * dt
                traces[1, :, j] = force
                traces[2, :, j] = z[6]
        if record is not None:
            if one:
                s.x, s.mode, s.k, s.force, s.enc, s.enc_speed = x, mode, k, force, enc, enc_speed
            record(s)
        if one:
            trunc = zeno or k >= max_plant
            if term or trunc:
                break
            continue
        if s.sync is not None:
            trunc = np.full(n, s.sync >= max_plant)
        else:
            trunc = k >= max_plant
        if zeno:
            trunc[zeno] = True  # on_zeno="truncate": the episode ends there
            zeno_envs += zeno
        if stopped is None:  # every env still in: the flags are this plant step's
            end = term | trunc
            if j == 0:
                terminated, truncated = term, trunc
            else:
                terminated |= term
                truncated |= trunc
            if end.any():
                if j < d - 1:
                    snaps.append(_snapshot(s, np.flatnonzero(end), cost))
                stopped = end
        else:
            end = (term | trunc) & ~stopped
            if j == 0:
                terminated, truncated = term & end, trunc & end
            elif end.any():
                terminated |= term & end
                truncated |= trunc & end
            if end.any():
                if j < d - 1:
                    snaps.append(_snapshot(s, np.flatnonzero(end), cost))
                stopped |= end
        if stopped is not None and stopped.all():
            break
    if one:
        s.x, s.mode, s.k, s.force, s.enc, s.enc_speed = x, mode, k, force, enc, enc_speed
    if one:
        terminated, truncated, zeno_envs, count = term, trunc, zeno, j + 1
        left = max(s.n_ref - s.k, 0)
        if traces is not None:
            traces[:, :count] = np.array(rows).T
        if sensors is not None and srows is not sensors:
            sensors[:count] = srows
    else:
        for idx, snap in snaps:  # the envs that ended on the way back to their end
            cost[idx] = _restore(s, idx, snap)
        if snaps:
            s.sync = None
        if d == 1:
            count = 1
        else:
            count = s.k - k0
            after = np.arange(d)[None, :] >= count[:, None]
            if traces is not None:
                traces[:, after] = np.nan
            if sensors is not None:
                sensors[after] = np.nan
            count = np.maximum(count, 1)
        left = np.maximum(s.n_ref - s.k, 0) if terminated.any() else 0
    shaping = None
    if w.fill > 0:
        phi = potential(config, s)
        shaping = fill_shaping(w, s.phi, phi, terminated)
        s.phi = phi
    r = decision_reward(config, cost, count, a, s.u, terminated, left, shaping)
    s.u = a
    return r, terminated, truncated, zeno_envs, count


def _snapshot(s: Plant, idx: np.ndarray, cost: np.ndarray) -> tuple[np.ndarray, dict]:
    """The per-env plant state of envs ``idx`` (ended inside a decision)."""
    snap = {
        "z": s.z[:, idx].copy(),
        "force": s.force[idx].copy(),
        "k": s.k[idx].copy(),
        "enc": s.enc[idx].copy(),
        "enc_speed": s.enc_speed[idx].copy(),
        "cost": cost[idx].copy(),
    }
    if s.mem is not None:
        snap["mem"] = s.mem.take(idx)
    return idx, snap


def _restore(s: Plant, idx: np.ndarray, snap: dict) -> np.ndarray:
    """Put envs ``idx`` back to :func:`_snapshot`; returns their cost sums."""
    s.z[:, idx] = snap["z"]
    s.force[idx] = snap["force"]
    s.k[idx] = snap["k"]
    s.enc[idx] = snap["enc"]
    s.enc_speed[idx] = snap["enc_speed"]
    if s.mem is not None:
        s.mem.put(idx, snap["mem"])
    return snap["cost"]


def sensor_observation(config: TaskConfig, s: Plant, u, ref_obs) -> np.ndarray:
    """The sensor observation (:data:`~wedge_env.sensors.SENSOR_OBS`, (9,) or (N, 9) float32)
    now: the measured force, the encoder's angle and speed (or the exact ones), the action
    ``u`` and the reference part ``ref_obs`` ((5,) or (N, 5))."""
    if config.encoder_counts is None:
        th, om = s.z[0], s.z[1]
    else:
        th, om = s.enc, s.enc_speed
    m = len(SENSOR_OBS)
    out = np.empty(m, np.float32) if s.cols is None else np.empty((m, len(s.cols)), np.float32).T
    return observe_sensors(out, measured(s), th, om, u, ref_obs)


def potential(config: TaskConfig, s: Plant):
    """The fill shaping potential of the observed motor angle now (the encoder's, or the exact
    one, as the sensor observation reports it: :func:`~wedge_env.sensors.angle_reading`)."""
    theta = s.z[0] if config.encoder_counts is None else s.enc
    return fill_potential(config.weights, angle_reading(theta))


def observe(config: TaskConfig, s: Plant, ref_obs, out: np.ndarray, idx=None) -> np.ndarray:
    """The configured observation now into ``out`` ((d,) or (N, d) float32; ``ref_obs`` the
    reference part). ``observation="features"`` (N envs): the features of envs ``idx`` (None:
    all) are made (their memory updated), the others' entries of ``out`` are kept."""
    if s.mem is None:
        enc = None if config.encoder_counts is None else (s.enc, s.enc_speed)
        x = s.x if s.cols is None else s.z[:6].T
        return observation(config, out, measured(s), x, s.u, ref_obs, enc)
    sens = sensor_observation(config, s, s.u, ref_obs)
    t = s.k * config.control_dt
    if idx is None:
        return features(config, out, s.mem, sens, t)
    if idx.size:
        mem = s.mem.take(idx)
        part = np.empty((idx.size, out.shape[-1]), np.float32)
        out[idx] = features(config, part, mem, sens[idx], t[idx])
        s.mem.put(idx, mem)
    return out


def read_sensors(mem: FeatureMemory, sens: np.ndarray) -> None:
    """Add the force reading of a sensor observation (entry 0, over 5 kN: equal to
    :func:`~wedge_env.sensors.force_reading` of the measured force) to the features' memory."""
    feature_add(mem, float(sens[0]) * FORCE_SCALE)


__all__ = [
    "PLANT_SENSORS",
    "Plant",
    "at",
    "decide",
    "measured",
    "observe",
    "potential",
    "read_sensors",
    "sensor_observation",
]
