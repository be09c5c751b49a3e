"""``WedgeClutchVectorEnv``: N wedge clutches stepped together as numpy arrays.

The native vector env of every registered id (``gymnasium.make_vec(id, num_envs=N)``). It runs
the same task functions (:mod:`wedge_env.task`) and the same exact integrator as the single
env: one kernel product per mode group and step (:class:`wedge_env.batch.BatchKernel`), the
switches of the flagged envs located in one batch (:class:`wedge_env.batch.EventLocator`, the
integrator's screens, roots and transition law) and the rare hard steps redone by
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
from .batch import BatchKernel
from .env import REAL_KINDS
from .integrator import Discretisation
from .modes import MODE_KEYS, output_force
from .task import INFO_KEYS, INFO_PREVIEW_STEPS, make_config, observation_space, ref_obs_values
from .threads import limit_blas_threads

_MODE_ARR = np.array(MODE_KEYS, dtype=object)
_TERM_ARR = np.array(["", "overload", "self_lock"], dtype=object)


class WedgeClutchVectorEnv(VectorEnv):
    """``num_envs`` wedge clutches (see the module docstring and ``WedgeClutchEnv``).

    Args:
        num_envs: number of sub-envs.
        max_episode_steps: truncation [steps] (``make_vec`` passes the registered 1500);
            the episode also ends after ``episode_seconds``, as in the single env.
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
        self.config = cfg = make_config(**kwargs)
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
        steps = cfg.n_steps
        if max_episode_steps is not None:
            if int(max_episode_steps) < 1:
                raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps!r}")
            steps = min(steps, int(max_episode_steps))
        self.max_episode_steps = steps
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
        obs = self._observe()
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
        Zt = self._Zt
        Zt[6] = a * self.max_current
        skip = self._done if self.autoreset_mode == AutoresetMode.NEXT_STEP else None
        self._Zt, _, F, zeno = task.transition(
            self.kernel, Zt, self._mode, uniform=self._uniform, skip=skip
        )
        if len(self.kernel.last_slow):
            self._uniform = bool((self._mode == self._mode[0]).all())
        self._F = F
        self._k += 1
        if self._sync is not None:
            self._sync += 1
            truncated = np.full(self.num_envs, self._sync >= self.max_episode_steps)
        else:
            truncated = self._k >= self.max_episode_steps
        if zeno:
            truncated[zeno] = True  # on_zeno="truncate": the episode ends there
        f_ref = self._refs()
        cfg = self.config
        terminated = task.terminal(cfg, F)
        ended_any = bool(terminated.any())
        left = np.maximum(self._n_ref - self._k, 0) if ended_any else 0
        reward = task.reward(cfg, F, f_ref, self._inv_scale, a, self._u, terminated, left)
        self._u = a
        if cfg.encoder_counts is not None:
            q, self._enc_speed = task.encoder_reading(cfg, self._Zt[0], self._enc)
            self._enc = q
        term_code = None
        if ended_any:
            term_code = terminated * (1 + self._self_lock)
        ended = terminated | truncated
        current = self._Zt[6].copy()

        mode_ar = self.autoreset_mode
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
            self._done = ended
            obs = self._observe()
            info = self._info(current, term_code, f_ref)
        elif mode_ar == AutoresetMode.SAME_STEP:
            obs = self._observe()
            info = self._info(current, term_code, f_ref)
            done = np.flatnonzero(ended)
            if done.size:
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in done.tolist():
                    final_obs[i] = obs[i].copy()
                final_info = _masked(info, ended)
                self._reset_envs(done)
                obs = self._observe()
                reset_info = self._info(np.zeros(self.num_envs), None, self._refs())
                for key, value in reset_info.items():
                    if not key.startswith("_"):
                        info[key][done] = value[done]
                info["final_obs"], info["_final_obs"] = final_obs, ended.copy()
                info["final_info"], info["_final_info"] = final_info, ended.copy()
        else:  # DISABLED
            if self._done.any():
                bad = np.flatnonzero(self._done)[:8].tolist()
                raise RuntimeError(f"env(s) {bad} ended: reset them with options['reset_mask']")
            self._done = ended
            obs = self._observe()
            info = self._info(current, term_code, f_ref)
        if zeno:
            info["zeno"] = np.zeros(self.num_envs, dtype=bool)
            info["zeno"][zeno] = True
            info["_zeno"] = info["zeno"].copy()
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ pieces
    def _observe(self) -> np.ndarray:
        """Observations (N, d) float32 (a transposed view of a fresh (d, N) array)."""
        # the reference part, made observation entries here (not for the whole grid at reset)
        if self._sync is not None:
            refo = ref_obs_values(self._grid_t[min(self._sync, self._n_ref) + self._offsets])
        else:
            kr = np.minimum(self._k, self._n_ref)
            refo = ref_obs_values(self._grid_t[kr[None, :] + self._offsets[:, None], self._arange])
        out = np.empty((self._obs_dim, self.num_envs), np.float32).T
        F = self._F
        if self._noise_t is not None:
            if self._sync is not None:
                F = F + self._noise_t[min(self._sync, self._n_ref)]
            else:
                F = F + self._noise_t[np.minimum(self._k, self._n_ref), self._arange]
        encoder = None if self.config.encoder_counts is None else (self._enc, self._enc_speed)
        return task.observation(self.config, out, F, self._Zt[:6].T, self._u, refo.T, encoder)

    def _info(self, current: np.ndarray, term_code: np.ndarray | None, f_ref: np.ndarray):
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
