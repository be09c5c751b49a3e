"""``WedgeClutchVectorEnv``: N wedge clutches stepped together as numpy arrays.

The native vector env of every registered id (``gymnasium.make_vec(id, num_envs=N)``). It runs
the same task functions (:mod:`wedge_env.task`) and the same exact integrator as the single
env: one kernel product per mode group and step (:class:`wedge_env.stepping.BatchKernel`), the
switches of the flagged envs located in one batch
(:class:`wedge_env.stepping.locator.EventLocator`, the integrator's screens, roots and
transition law) and the rare hard steps redone by
``advance``. Per-env parameters (``randomize``) are discretised in one batch at reset.
Sub-env ``i`` reset with seed ``s + i`` gives the same episodes as a single env reset with that
seed (to rounding of the matrix products, about 1e-12 relative), so ``make_vec(id, N)`` and
``make_vec(id, N, vectorization_mode="sync")`` agree.

Autoreset (``autoreset_mode``, ``metadata["autoreset_mode"]``): gymnasium 1.x ``NEXT_STEP``
(default): the step after an episode ended ignores that env's action and returns its reset
observation with reward 0, ``terminated = truncated = False`` and the reset info.
``SAME_STEP``: the env is reset in the step that ended it; the returned observation is the
reset one and ``info["final_obs"]`` / ``info["final_info"]`` (with masks ``"_final_obs"``,
``"_final_info"``) hold the last observation and info, as ``SyncVectorEnv`` does.
``DISABLED``: no autoreset; call ``reset(options={"reset_mask": mask})``.

Observation, reward, termination and info come from the same functions of :mod:`wedge_env.task`
as in the single env (``encoder_counts`` and every other single-env kwarg included).

``info`` holds every key of the single env's info as arrays over envs (``"mode"``,
``"termination"`` and ``"params"`` as object arrays), each with its ``"_key"`` mask.
``full_info=False`` keeps only ``"termination"`` (for fast training loops).

``decision_steps`` > 1 (the v1 ids): an env step is that many plant steps at the held actions,
each one batched step of all envs (no loop over envs); an env that terminates or truncates on
the way is left out of the rest of the step (its end state kept; the others go on), and the
autoreset modes act per env step as above. ``max_episode_steps`` counts env steps
(``max_plant_steps`` the plant steps). The info's plant traces :data:`PLANT_KEYS` are
``(N, decision_steps)`` arrays, NaN after an env's last plant step of the step (and for a reset
env), so a batch evaluation can score the 1 ms metrics. Every step's info (``full_info``) has
``"plant_sensors"``, ``(N, decision_steps, 3)``: the single env's sensor readings per plant step
(:data:`wedge_env.decide.PLANT_SENSORS`), NaN in the same places.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import task
from .decide import Plant, at, decide, observe, potential
from .drive import DriveKernel, uses_drive
from .env import REAL_KINDS
from .limits import check_vector_size
from .modes import MODE_KEYS, output_force
from .stepping import BatchKernel, Discretisation
from .task import INFO_KEYS, INFO_PREVIEW_STEPS, make_config, observation_space, ref_obs_values
from .threads import limit_blas_threads

_MODE_ARR = np.array(MODE_KEYS, dtype=object)
_TERM_ARR = np.array(["", "overload", "self_lock"], dtype=object)
#: info keys of the plant steps of a decision (``decision_steps`` > 1, ``full_info``)
PLANT_KEYS = ("plant_t", "plant_F_n", "plant_current")


class WedgeClutchVectorEnv(VectorEnv):
    """``num_envs`` wedge clutches (see the module docstring and ``WedgeClutchEnv``).

    Args:
        num_envs: number of sub-envs (at most ``MAX_NUM_ENVS`` = 16384 and ``num_envs`` x grid
            steps per episode <= ``MAX_VECTOR_CELLS`` = 2**25, :mod:`wedge_env.limits`).
        max_episode_steps: truncation [env steps] (``make_vec`` passes the registered 1500,
            or 150 of the v1 ids); the episode also ends after ``episode_seconds``, as in the
            single env.
        autoreset_mode: ``AutoresetMode`` or its value (default ``NEXT_STEP``).
        full_info: whether info carries every key of the single env's info.
        blas_threads: numpy's and scipy's OpenBLAS threads (see :mod:`wedge_env.threads`).
        **kwargs: the single env's kwargs (``alpha_deg``, ``randomize``, ``reference``...).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        full_info: bool = True,
        blas_threads: int | None = 1,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer):
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if render_mode is not None:
            raise ValueError("WedgeClutchVectorEnv has no render modes; render a single env")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError as exc:
            raise ValueError(
                f"autoreset_mode must be an AutoresetMode, got {autoreset_mode!r}"
            ) from exc
        if blas_threads is not None:
            limit_blas_threads(blas_threads)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        check_vector_size(int(num_envs))  # the count first, then with the episode's length
        self.config = cfg = make_config(**kwargs)
        check_vector_size(int(num_envs), cfg.grid_length)  # before the per-env arrays
        self.num_envs = n = int(num_envs)
        self.full_info = bool(full_info)
        self.render_mode = None
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        self.single_observation_space = observation_space(cfg)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.control_dt = cfg.control_dt
        self.max_current = cfg.max_current
        self.force_limit = cfg.force_limit
        self.episode_seconds = cfg.episode_seconds
        d = cfg.decision_steps
        plant = cfg.n_steps
        if max_episode_steps is not None:
            if int(max_episode_steps) < 1:
                raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps!r}")
            plant = min(plant, int(max_episode_steps) * d)
        #: truncation [env steps] and [plant steps]
        self.max_episode_steps = -(-plant // d)
        self.max_plant_steps = self._max_plant = plant
        self._obs_dim = self.single_observation_space.shape[0]
        self._offsets = np.array((0, *cfg.preview_steps))
        self._randomized = bool(cfg.randomize)
        #: varying friction (docs/model.md): the DriveKernel, the single env's stepping
        self._drive = uses_drive(cfg.params, cfg.randomize)
        if self._drive:
            Discretisation(cfg.params).n_sub(cfg.control_dt)  # bad step sizes fail here
            self.kernel = DriveKernel(n, cfg.control_dt, cfg.on_zeno)
        else:
            shared = None if self._randomized else Discretisation(cfg.params)
            self.kernel = BatchKernel(n, cfg.control_dt, shared, cfg.on_zeno)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._arange = np.arange(n)
        z = np.zeros((8, n))
        z[7] = 1.0
        features = cfg.observation == "features"
        # the per-env state of the task core, one column per env
        self._s = Plant(
            z,
            np.zeros(n, dtype=np.intp),
            k=np.zeros(n, dtype=np.intp),
            force=np.zeros(n),
            enc=np.zeros(n),
            enc_speed=np.zeros(n),
            mem=task.FeatureMemory.zeros(n) if features else None,
            u=np.zeros(n),
            phi=np.zeros(n),
            grid=np.zeros((cfg.grid_length, n)),  # F_ref(k dt) [N], time-major
            noise=np.zeros((cfg.n_steps + 1, n)) if cfg.sensor_noise > 0 else None,
            inv_scale=np.ones(n),
            t_fill=np.zeros(n),
            n_ref=cfg.n_steps,
            cols=self._arange,
        )
        self._grid = np.zeros((n, cfg.grid_length)) if self.full_info else None
        self._self_lock = np.zeros(n, dtype=bool)
        self._blank = np.full(n, "", dtype=object)
        self.params = np.full(n, cfg.params, dtype=object)
        self.references: list[Any] = [None] * n
        self._done = np.zeros(n, dtype=bool)
        self._feat = np.zeros((n, self._obs_dim), np.float32)  # the last features
        self._started = False

    # ------------------------------------------------------------------ episodes
    def _seed(self, seed: int | Sequence[int] | None) -> None:
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int or {n} ints, got {len(seeds)}")
        for i, s in enumerate(seeds):
            if s is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(s)

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any] | None = None) -> None:
        """Start new episodes in envs ``idx`` (drawn from their own generators)."""
        cfg = self.config
        eps = [task.initial(cfg, self._rngs[i], options, False) for i in idx.tolist()]
        if not eps:
            return
        if self._randomized or self._drive:
            self.kernel.set_envs(idx, [ep.params for ep in eps])
        s = self._s
        grids = np.array([ep.grid for ep in eps])  # (n, L): written column-wise in one go
        s.grid[:, idx] = grids.T
        if self._grid is not None:
            self._grid[idx] = grids
        if s.noise is not None:
            s.noise[:, idx] = np.array([ep.noise for ep in eps]).T
        s.z[:6, idx] = np.array([ep.x0 for ep in eps]).T
        for i, ep in zip(idx.tolist(), eps, strict=True):
            s.mode[i] = ep.mode0
            s.inv_scale[i] = ep.inv_scale
            self._self_lock[i] = ep.termination == "self_lock"
            self.params[i] = ep.params
            self.references[i] = ep.reference
            s.force[i] = output_force(self.kernel.modes(i), ep.mode0, ep.x0)
            if self._drive:
                self.kernel.force[i] = s.force[i]
        s.z[6, idx] = 0.0
        if cfg.encoder_counts is not None:
            s.enc[idx] = task.encoder_angle(cfg, s.z[0, idx])
            s.enc_speed[idx] = 0.0  # no earlier reading
        s.k[idx] = 0
        s.u[idx] = 0.0
        self._done[idx] = False
        k0 = int(s.k[0])
        s.sync = k0 if (s.k == k0).all() else None
        s.uniform = bool((s.mode == s.mode[0]).all())
        s.t_fill[idx] = [float(ep.reference.t_fill) for ep in eps]
        if s.mem is not None:
            s.mem.clear(idx)
        if cfg.weights.fill > 0:
            s.phi[idx] = potential(cfg, s)[idx]

    def reset(
        self,
        *,
        seed: int | Sequence[int] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs (or those of ``options["reset_mask"]``); ``seed`` int -> env i gets
        ``seed + i``. Other options are the single env's reset options, for every env."""
        self._seed(seed)
        own = int(seed) if isinstance(seed, int | np.integer) else None
        super().reset(seed=own)  # the vector env's own np_random (unused by the episodes)
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict or None, got {options!r}")
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if mask is None:
            idx = self._arange
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError("options['reset_mask'] must be a bool array of shape (N,)")
            if not self._started:
                raise ValueError("the first reset must reset every env (no reset_mask)")
            idx = np.flatnonzero(mask)
        self._reset_envs(idx, opts or None)
        self._started = True
        obs = self._observe(None if mask is None else idx)
        zeros = np.zeros(self.num_envs, dtype=np.intp)
        info = self._info(np.zeros(self.num_envs), zeros, self._refs())
        if mask is not None:
            info = _masked(info, mask)
        return obs, info

    # ------------------------------------------------------------------ step
    def _actions(self, actions: Any) -> np.ndarray:
        n = self.num_envs
        a = np.asarray(actions)
        if a.dtype.kind not in REAL_KINDS:
            raise ValueError(f"actions must be real numbers, got dtype {a.dtype}")
        if a.shape not in ((n, 1), (n,)):
            raise ValueError(f"actions must have shape ({n}, 1), got {a.shape}")
        a = a.astype(float, copy=False).reshape(n)
        if not np.isfinite(a.sum()) and not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a))[:8].tolist()
            raise ValueError(f"actions must be finite; non-finite action in env(s) {bad}")
        return np.minimum(np.maximum(a, -1.0), 1.0)

    def _refs(self) -> np.ndarray:
        """Reference [N] of every env at its current step (N,), a view or a fresh array."""
        return at(self._s, self._s.grid)

    def step(self, actions: Any):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = self._actions(actions)
        mode_ar = self.autoreset_mode
        if mode_ar == AutoresetMode.DISABLED and self._done.any():
            bad = np.flatnonzero(self._done)[:8].tolist()
            raise RuntimeError(f"env(s) {bad} ended: reset them with options['reset_mask']")
        cfg = self.config
        s = self._s
        s.z[6] = a * self.max_current
        d = cfg.decision_steps
        traces = np.full((3, self.num_envs, d), np.nan) if self.full_info and d > 1 else None
        sensors = np.full((self.num_envs, d, 3), np.nan) if self.full_info else None
        stopped = self._done if mode_ar == AutoresetMode.NEXT_STEP else None
        reward, terminated, truncated, zeno, _ = decide(
            cfg, self.kernel, s, a, self._max_plant, stopped, traces, sensors=sensors
        )
        f_ref = self._refs()
        term_code = None
        if terminated.any():
            if self._drive:  # the slip model's stability at that instant
                self._self_lock = ~self.kernel.slip_stable()
            term_code = terminated * (1 + self._self_lock)
        ended = terminated | truncated
        current = s.z[6].copy()

        if mode_ar == AutoresetMode.NEXT_STEP:
            redo = np.flatnonzero(self._done)
            if redo.size:
                self._reset_envs(redo)
                f_ref = self._refs()
                reward[redo] = 0.0
                terminated[redo] = truncated[redo] = ended[redo] = False
                if term_code is not None:
                    term_code[redo] = 0
                current[redo] = 0.0
                if traces is not None:
                    traces[:, redo] = np.nan  # a reset step: no plant steps
                if sensors is not None:
                    sensors[redo] = np.nan
            self._done = ended
            obs = self._observe()
            info = self._info(current, term_code, f_ref, traces, sensors)
        elif mode_ar == AutoresetMode.SAME_STEP:
            obs = self._observe()
            info = self._info(current, term_code, f_ref, traces, sensors)
            done = np.flatnonzero(ended)
            if done.size:
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in done.tolist():
                    final_obs[i] = obs[i].copy()
                final_info = _masked(info, ended)
                self._reset_envs(done)
                obs = self._observe(done)
                reset_info = self._info(np.zeros(self.num_envs), None, self._refs())
                for key, value in reset_info.items():
                    if not key.startswith("_"):
                        info[key][done] = value[done]
                for key in (*PLANT_KEYS, "plant_sensors"):
                    if key in info:
                        info[key][done] = np.nan
                info["final_obs"], info["_final_obs"] = final_obs, ended.copy()
                info["final_info"], info["_final_info"] = final_info, ended.copy()
        else:  # DISABLED
            self._done = ended
            obs = self._observe()
            info = self._info(current, term_code, f_ref, traces, sensors)
        if zeno:
            info["zeno"] = np.zeros(self.num_envs, dtype=bool)
            info["zeno"][zeno] = True
            info["_zeno"] = info["zeno"].copy()
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ pieces
    def _ref_part(self) -> np.ndarray:
        """The reference part of the observation, (1 + len(PREVIEW_S), N) float32."""
        s = self._s
        if s.sync is not None:
            return ref_obs_values(s.grid[min(s.sync, s.n_ref) + self._offsets])
        kr = np.minimum(s.k, s.n_ref)
        return ref_obs_values(s.grid[kr[None, :] + self._offsets[:, None], self._arange])

    def _observe(self, idx: np.ndarray | None = None) -> np.ndarray:
        """Observations (N, d) float32. ``observation="features"``: the features of envs ``idx``
        (default all) are made (their memory updated), the others' are the last ones."""
        s = self._s
        refo = self._ref_part().T
        if s.mem is not None:
            return observe(self.config, s, refo, self._feat, idx).copy()
        out = np.empty((self._obs_dim, self.num_envs), np.float32).T
        return observe(self.config, s, refo, out)

    def _info(
        self,
        current: np.ndarray,
        term_code: np.ndarray | None,
        f_ref: np.ndarray,
        traces: np.ndarray | None = None,
        sensors: np.ndarray | None = None,
    ):
        n = self.num_envs
        term = self._blank.copy() if term_code is None else _TERM_ARR[term_code]
        info: dict[str, Any] = {"termination": term, "_termination": np.ones(n, dtype=bool)}
        if not self.full_info:
            return info
        s = self._s
        if s.sync is not None:
            kr = min(s.sync, s.n_ref)
            preview = self._grid[:, kr + 1 : kr + 1 + INFO_PREVIEW_STEPS].copy()
        else:
            kr = np.minimum(s.k, s.n_ref)
            cols = kr[:, None] + np.arange(1, INFO_PREVIEW_STEPS + 1)
            preview = self._grid[self._arange[:, None], cols]
        info.update(
            task.info(
                s.k * self.control_dt,
                s.z[:6].T.copy(),
                _MODE_ARR[s.mode],
                s.force.copy(),
                np.array(f_ref, dtype=float),
                preview,
                np.array(current, dtype=float),
                self.params.copy(),
                term,
            )
        )
        for key in INFO_KEYS:
            if key != "termination":
                info[f"_{key}"] = np.ones(n, dtype=bool)
        if self._drive:
            for key, value in self.kernel.info().items():
                info[key], info[f"_{key}"] = value, np.ones(n, dtype=bool)
        if traces is not None:
            for key, trace in zip(PLANT_KEYS, traces, strict=True):
                info[key], info[f"_{key}"] = trace, np.ones(n, dtype=bool)
        if sensors is not None:
            info["plant_sensors"], info["_plant_sensors"] = sensors, np.ones(n, dtype=bool)
        return info

    @property
    def states(self) -> np.ndarray:
        """True states (N, 6) [SI] (a copy)."""
        return self._s.z[:6].T.copy()

    def close_extras(self, **kwargs: Any) -> None:
        self._started = False


def _masked(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """``info`` with every ``"_key"`` mask replaced by ``mask`` (copies of the arrays)."""
    out = {}
    for key, value in info.items():
        if key.startswith("_"):
            out[key] = mask.copy()
        else:
            out[key] = value.copy() if isinstance(value, np.ndarray) else value
    return out
