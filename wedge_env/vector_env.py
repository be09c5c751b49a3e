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
env), so a batch evaluation can score the 1 ms metrics.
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
        self._n_ref = cfg.n_steps  # last episode index of the reference grid
        self._obs_dim = self.single_observation_space.shape[0]
        self._offsets = np.array((0, *cfg.preview_steps))
        self._randomized = bool(cfg.randomize)
        shared = None if self._randomized else Discretisation(cfg.params)
        self.kernel = BatchKernel(n, cfg.control_dt, shared, cfg.on_zeno)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._arange = np.arange(n)
        # per-env state, one column per env
        self._Zt = np.zeros((8, n))
        self._Zt[7] = 1.0
        self._mode = np.zeros(n, dtype=np.intp)
        self._k = np.zeros(n, dtype=np.intp)
        self._sync: int | None = 0  # the common step count of all envs, if they share one
        self._u = np.zeros(n)
        self._F = np.zeros(n)
        self._grid_t = np.zeros((cfg.grid_length, n))  # F_ref(k dt) [N], time-major
        self._uniform = True  # all envs in one mode
        self._grid = np.zeros((n, cfg.grid_length)) if self.full_info else None
        self._inv_scale = np.ones(n)
        self._self_lock = np.zeros(n, dtype=bool)
        self._noise_t = np.zeros((cfg.n_steps + 1, n)) if cfg.sensor_noise > 0 else None
        self._blank = np.full(n, "", dtype=object)
        self.params = np.full(n, cfg.params, dtype=object)
        self.references: list[Any] = [None] * n
        self._done = np.zeros(n, dtype=bool)
        self._enc = np.zeros(n)  # last encoder readings [rad] (encoder_counts set)
        self._enc_speed = np.zeros(n)  # speeds from them [rad/s]
        self._t_fill = np.zeros(n)  # the episodes' t_fill [s]
        features = cfg.observation == "features"
        self._mem = task.FeatureMemory.zeros(n) if features else None
        self._feat = np.zeros((n, self._obs_dim), np.float32)  # the last features
        self._phi = np.zeros(n)  # shaping potentials of the last observations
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
        if self._randomized:
            self.kernel.set_envs(idx, [ep.params for ep in eps])
        grids = np.array([ep.grid for ep in eps])  # (n, L): written column-wise in one go
        self._grid_t[:, idx] = grids.T
        if self._grid is not None:
            self._grid[idx] = grids
        if self._noise_t is not None:
            self._noise_t[:, idx] = np.array([ep.noise for ep in eps]).T
        self._Zt[:6, idx] = np.array([ep.x0 for ep in eps]).T
        for i, ep in zip(idx.tolist(), eps, strict=True):
            self._mode[i] = ep.mode0
            self._inv_scale[i] = ep.inv_scale
            self._self_lock[i] = ep.termination == "self_lock"
            self.params[i] = ep.params
            self.references[i] = ep.reference
            self._F[i] = output_force(self.kernel.modes(i), ep.mode0, ep.x0)
        self._Zt[6, idx] = 0.0
        if cfg.encoder_counts is not None:
            self._enc[idx] = task.encoder_angle(cfg, self._Zt[0, idx])
            self._enc_speed[idx] = 0.0  # no earlier reading
        self._k[idx] = 0
        self._u[idx] = 0.0
        self._done[idx] = False
        k0 = int(self._k[0])
        self._sync = k0 if (self._k == k0).all() else None
        self._uniform = bool((self._mode == self._mode[0]).all())
        self._t_fill[idx] = [float(ep.reference.t_fill) for ep in eps]
        if self._mem is not None:
            self._mem.clear(idx)
        if cfg.weights.fill > 0:
            self._phi[idx] = self._potential(self._sensors())[idx]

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
        if self._sync is not None:
            return self._grid_t[min(self._sync, self._n_ref)]
        return self._grid_t[np.minimum(self._k, self._n_ref), self._arange]

    def step(self, actions: Any):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = self._actions(actions)
        mode_ar = self.autoreset_mode
        if mode_ar == AutoresetMode.DISABLED and self._done.any():
            bad = np.flatnonzero(self._done)[:8].tolist()
            raise RuntimeError(f"env(s) {bad} ended: reset them with options['reset_mask']")
        cfg = self.config
        self._Zt[6] = a * self.max_current
        w = cfg.weights
        if cfg.decision_steps == 1:  # (every env's flags; NEXT_STEP overwrites the reset envs')
            F, truncated, zeno = self._plant_step(
                self._done if mode_ar == AutoresetMode.NEXT_STEP else None
            )
            f_ref = self._refs()
            pre = self._pre() if w.fill_force > 0 else False
            cost = task.plant_cost(F, f_ref, self._inv_scale, a, w, pre)
            terminated = task.terminal(cfg, F)
            count, traces = 1, None
        else:
            terminated, truncated, zeno, cost, count, traces, f_ref = self._decision(a)
        ended_any = bool(terminated.any())
        left = np.maximum(self._n_ref - self._k, 0) if ended_any else 0
        shaping = None
        if cfg.weights.fill > 0:
            phi = self._potential(self._sensors())
            shaping = task.fill_shaping(cfg.weights, self._phi, phi, terminated)
            self._phi = phi
        reward = task.decision_reward(cfg, cost, count, a, self._u, terminated, left, shaping)
        self._u = a
        term_code = None
        if ended_any:
            term_code = terminated * (1 + self._self_lock)
        ended = terminated | truncated
        current = self._Zt[6].copy()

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
            self._done = ended
            obs = self._observe()
            info = self._info(current, term_code, f_ref, traces)
        elif mode_ar == AutoresetMode.SAME_STEP:
            obs = self._observe()
            info = self._info(current, term_code, f_ref, traces)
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
                for key in PLANT_KEYS:
                    if key in info:
                        info[key][done] = np.nan
                info["final_obs"], info["_final_obs"] = final_obs, ended.copy()
                info["final_info"], info["_final_info"] = final_info, ended.copy()
        else:  # DISABLED
            self._done = ended
            obs = self._observe()
            info = self._info(current, term_code, f_ref, traces)
        if zeno:
            info["zeno"] = np.zeros(self.num_envs, dtype=bool)
            info["zeno"][zeno] = True
            info["_zeno"] = info["zeno"].copy()
        return obs, reward, terminated, truncated, info

    def _decision(self, a: np.ndarray):
        """The plant steps of one env step at the held actions ``a``: every env advances by
        ``decision_steps`` plant steps in one batch each, an env that ends on the way is left
        out of the rest (its end state kept). Returns ``(terminated, truncated, zeno envs,
        cost sums, plant step counts, traces (3, N, d) or None, references now [N])``
        (``decision_steps`` > 1)."""
        cfg = self.config
        w = cfg.weights
        d = cfg.decision_steps
        next_step = self.autoreset_mode == AutoresetMode.NEXT_STEP
        n = self.num_envs
        # envs whose plant results are discarded: ended before (NEXT_STEP: reset after this
        # step) or in an earlier plant step of this decision
        stopped = self._done.copy() if next_step else np.zeros(n, dtype=bool)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        zeno_all: list[int] = []
        traces = np.full((3, n, d), np.nan) if self.full_info else None
        k0 = self._k.copy()
        snaps = []
        cost = None
        for j in range(d):
            F, trunc, zeno = self._plant_step(stopped if next_step or stopped.any() else None)
            zeno_all += zeno
            term = task.terminal(cfg, F)
            c = task.plant_cost(F, self._refs(), self._inv_scale, a, w, self._pre())
            cost = c if j == 0 else cost + c
            if traces is not None:
                traces[0, :, j] = self._k * self.control_dt
                traces[1, :, j] = F
                traces[2, :, j] = self._Zt[6]
            end = (term | trunc) & ~stopped
            if end.any():
                terminated |= term & end
                truncated |= trunc & end
                if j < d - 1:
                    snaps.append(self._snapshot(np.flatnonzero(end), cost))
                stopped |= end
            if stopped.all():
                break
        for idx, snap in snaps:  # the ended envs back to their end
            cost[idx] = self._restore(idx, snap)
        if snaps:
            self._sync = None
        count = self._k - k0
        if traces is not None:
            traces[:, np.arange(d)[None, :] >= count[:, None]] = np.nan
        count = np.maximum(count, 1)
        return terminated, truncated, zeno_all, cost, count, traces, self._refs()

    def _plant_step(self, skip: np.ndarray | None):
        """One plant step of every env (the results of ``skip`` discarded), with its sensor
        readings (encoder, the features' force sum): returns the clamp forces [N], the
        truncation flags and the envs the integrator gave up on (zeno)."""
        self._Zt, _, F, zeno = task.transition(
            self.kernel, self._Zt, self._mode, uniform=self._uniform, skip=skip
        )
        if len(self.kernel.last_slow):
            self._uniform = bool((self._mode == self._mode[0]).all())
        self._F = F
        self._k += 1
        if self._sync is not None:
            self._sync += 1
            truncated = np.full(self.num_envs, self._sync >= self._max_plant)
        else:
            truncated = self._k >= self._max_plant
        if zeno:
            truncated[zeno] = True  # on_zeno="truncate": the episode ends there
        cfg = self.config
        if cfg.encoder_counts is not None:
            q, self._enc_speed = task.encoder_reading(cfg, self._Zt[0], self._enc)
            self._enc = q
        if self._mem is not None:  # the force reading, for the features
            task.feature_add(self._mem, task.force_reading(self._measured()))
        return F, truncated, zeno

    def _pre(self):
        """Whether the plant step just made ended before ``t_fill`` (False without the fill
        cost)."""
        if self.config.weights.fill_force > 0:
            return task.before_fill(self._k * self.control_dt, self._t_fill)
        return False

    def _snapshot(self, idx: np.ndarray, cost: np.ndarray) -> tuple[np.ndarray, dict]:
        """The per-env plant state of envs ``idx`` (ended inside a decision)."""
        snap = {
            "Z": self._Zt[:, idx].copy(),
            "F": self._F[idx].copy(),
            "k": self._k[idx].copy(),
            "enc": self._enc[idx].copy(),
            "enc_speed": self._enc_speed[idx].copy(),
            "cost": cost[idx].copy(),
        }
        if self._mem is not None:
            snap["mem"] = self._mem.take(idx)
        return idx, snap

    def _restore(self, idx: np.ndarray, snap: dict) -> np.ndarray:
        """Put envs ``idx`` back to :meth:`_snapshot`; returns their cost sums."""
        self._Zt[:, idx] = snap["Z"]
        self._F[idx] = snap["F"]
        self._k[idx] = snap["k"]
        self._enc[idx] = snap["enc"]
        self._enc_speed[idx] = snap["enc_speed"]
        if self._mem is not None:
            self._mem.put(idx, snap["mem"])
        return snap["cost"]

    # ------------------------------------------------------------------ pieces
    def _measured(self) -> np.ndarray:
        """The clamp forces [N] the sensors measure now (noise added)."""
        F = self._F
        if self._noise_t is not None:
            if self._sync is not None:
                F = F + self._noise_t[min(self._sync, self._n_ref)]
            else:
                F = F + self._noise_t[np.minimum(self._k, self._n_ref), self._arange]
        return F

    def _ref_part(self) -> np.ndarray:
        """The reference part of the observation, (1 + len(PREVIEW_S), N) float32."""
        if self._sync is not None:
            return ref_obs_values(self._grid_t[min(self._sync, self._n_ref) + self._offsets])
        kr = np.minimum(self._k, self._n_ref)
        return ref_obs_values(self._grid_t[kr[None, :] + self._offsets[:, None], self._arange])

    def _encoder(self):
        return None if self.config.encoder_counts is None else (self._enc, self._enc_speed)

    def _observe(self, idx: np.ndarray | None = None) -> np.ndarray:
        """Observations (N, d) float32. ``observation="features"``: the features of envs ``idx``
        (default all) are made (their memory updated), the others' are the last ones."""
        if self._mem is not None:
            return self._observe_features(idx)
        # (inline: the 1 ms step's hot path) the reference part, made observation entries
        # here (not for the whole grid at reset), and the measured force
        F = self._F
        if self._sync is not None:
            kr = min(self._sync, self._n_ref)
            refo = ref_obs_values(self._grid_t[kr + self._offsets])
            if self._noise_t is not None:
                F = F + self._noise_t[kr]
        else:
            refo = self._ref_part()
            F = self._measured()
        out = np.empty((self._obs_dim, self.num_envs), np.float32).T
        encoder = None if self.config.encoder_counts is None else (self._enc, self._enc_speed)
        return task.observation(self.config, out, F, self._Zt[:6].T, self._u, refo.T, encoder)

    def _sensors(self) -> np.ndarray:
        """The sensor observations (N, 9) float32 (whatever the configured observation)."""
        out = np.empty((len(task.SENSOR_OBS), self.num_envs), np.float32).T
        enc = self._encoder()
        th, om = (self._Zt[0], self._Zt[1]) if enc is None else enc
        return task.observe_sensors(out, self._measured(), th, om, self._u, self._ref_part().T)

    def _observe_features(self, idx: np.ndarray | None) -> np.ndarray:
        sens = self._sensors()
        t = self._k * self.control_dt
        if idx is None:
            task.features(self.config, self._feat, self._mem, sens, t)
        elif idx.size:
            mem = self._mem.take(idx)
            out = np.empty((idx.size, self._obs_dim), np.float32)
            self._feat[idx] = task.features(self.config, out, mem, sens[idx], t[idx])
            self._mem.put(idx, mem)
        return self._feat.copy()

    def _potential(self, sens: np.ndarray) -> np.ndarray:
        """Shaping potentials of the observed motor angles (sensor entry 1, over 20 rad)."""
        theta = sens[:, 1].astype(float) * task.STATE_SCALE[0]
        return task.fill_potential(self.config.weights, theta)

    def _info(
        self,
        current: np.ndarray,
        term_code: np.ndarray | None,
        f_ref: np.ndarray,
        traces: np.ndarray | None = None,
    ):
        n = self.num_envs
        term = self._blank.copy() if term_code is None else _TERM_ARR[term_code]
        info: dict[str, Any] = {"termination": term, "_termination": np.ones(n, dtype=bool)}
        if not self.full_info:
            return info
        if self._sync is not None:
            kr = min(self._sync, self._n_ref)
            preview = self._grid[:, kr + 1 : kr + 1 + INFO_PREVIEW_STEPS].copy()
        else:
            kr = np.minimum(self._k, self._n_ref)
            cols = kr[:, None] + np.arange(1, INFO_PREVIEW_STEPS + 1)
            preview = self._grid[self._arange[:, None], cols]
        info.update(
            task.info(
                self._k * self.control_dt,
                self._Zt[:6].T.copy(),
                _MODE_ARR[self._mode],
                self._F.copy(),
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
        if traces is not None:
            for key, trace in zip(PLANT_KEYS, traces, strict=True):
                info[key], info[f"_{key}"] = trace, np.ones(n, dtype=bool)
        return info

    @property
    def states(self) -> np.ndarray:
        """True states (N, 6) [SI] (a copy)."""
        return self._Zt[:6].T.copy()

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
