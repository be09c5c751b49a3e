"""Shipped PPO policies as plain numpy: safe loading and a :class:`PolicyController`.

A policy directory holds two files:

- ``policy.json``: metadata (env id and kwargs, architecture, activation, observation
  normalisation, frame-stack size, action mode, training command, seed, timesteps, wall time,
  evaluation numbers);
- ``policy.npz``: the actor's weights as plain float arrays (``W0, b0, W1, b1, ...``; the last
  pair is the action head) and the normalisation arrays ``obs_mean``, ``obs_var``.

What the loader trusts: nothing but JSON text and the expected ``.npz`` members read with
``allow_pickle=False`` (:mod:`wedge_env.files`); no pickle, no code. File, array and nesting
sizes are bounded before anything is decompressed or allocated, the env id must be one
:mod:`wedge_env` registers (no ``module:`` part), every field's type and range, every array's
shape, dtype and values and the prior's numbers are checked, weights whose pre-activations
could overflow (:data:`MAX_PREACTIVATION`) are refused, and a missing or malformed file raises
``FileNotFoundError`` / ``ValueError`` naming the file and the field. SB3
``.zip`` checkpoints (which unpickle) are only read by :mod:`agents.export` from a training run
of the user's own.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from wedge_env import files
from wedge_env.registration import checked_env_id

#: where the shipped policies live (one sub-directory per env id)
POLICY_ROOT = Path(__file__).with_name("policies")
JSON_NAME = "policy.json"
NPZ_NAME = "policy.npz"
FORMAT_VERSION = 1
ACTIVATION_FUNCS = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
    "elu": lambda x: np.where(x > 0.0, x, np.expm1(np.minimum(x, 0.0))),
    "leaky_relu": lambda x: np.where(x > 0.0, x, 0.01 * x),
}
#: action modes: "direct" (current = max_current * action), "residual_prior" (action added to
#: the physics prior of :mod:`agents.prior`, whose numbers are in the metadata)
ACTION_MODES = ("direct", "residual_prior")


@dataclass
class PolicySpec:
    """A loaded policy: metadata and arrays (float64)."""

    meta: dict[str, Any]
    weights: list[np.ndarray]
    biases: list[np.ndarray]
    obs_mean: np.ndarray
    obs_var: np.ndarray
    clip_obs: float
    epsilon: float
    frame_stack: int
    activation: str
    prior: Any = None
    source: str = ""
    #: ``"identity"`` (Gaussian mean, PPO) or ``"tanh"`` (squashed mean, SAC / TQC)
    output: str = "identity"
    #: RecurrentPPO's actor LSTM ``(W_ih, W_hh, b_ih, b_hh)`` (gate order i, f, g, o) or None
    lstm: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def obs_dim(self) -> int:
        """Dimension of one raw observation."""
        return int(self.obs_mean.shape[0])

    @property
    def env_id(self) -> str:
        return str(self.meta["env_id"])

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return dict(self.meta.get("env_kwargs") or {})

    @property
    def name(self) -> str:
        """``"<variant>/<env-id>"`` of a shipped policy, else its folder."""
        d = Path(self.source)
        try:
            return d.resolve().relative_to(POLICY_ROOT.resolve()).as_posix()
        except ValueError:
            return str(d)

    def training_config(self):
        """The :class:`wedge_env.task.TaskConfig` of the env the policy was trained on (its id's
        kwargs, then ``env_kwargs``), or None if that id is not registered or the kwargs are
        invalid."""
        import gymnasium as gym

        import wedge_env  # noqa: F401
        from wedge_env.task import make_config

        if self.env_id not in gym.registry:
            return None
        try:
            return make_config(**{**gym.spec(self.env_id).kwargs, **self.env_kwargs})
        except (TypeError, ValueError):
            return None


@dataclass
class PolicyController:
    """The :class:`wedge_env.rollout.Controller` of a shipped policy (numpy forward pass).

    ``act`` normalises the observation with the training statistics, stacks the last
    ``frame_stack`` normalised observations (zeros before the first one of the episode) and
    returns the deterministic mean action clipped to ``[-1, 1]`` (shape ``(1,)``, float32);
    for ``action_mode == "residual_prior"`` it is added to the prior's action and clipped again.
    """

    spec: PolicySpec
    _stack: np.ndarray = field(init=False, repr=False)
    #: information contract (:mod:`wedge_env.rollout`): the observation and nominal knowledge
    observes: ClassVar[str] = "sensors"
    knows: ClassVar[str] = "nominal"
    _fresh: bool = field(init=False, default=True, repr=False)

    def __post_init__(self) -> None:
        self._std_inv = 1.0 / np.sqrt(self.spec.obs_var + self.spec.epsilon)
        self._act = ACTIVATION_FUNCS[self.spec.activation]
        self._stack = np.zeros(self.spec.frame_stack * self.spec.obs_dim)
        self.last_stats: dict[str, Any] = {}
        self.reset()

    @property
    def env_id(self) -> str:
        return self.spec.env_id

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def observation_kind(self) -> str | None:
        """The training env's observation (``"sensors"``, ``"features"``, ...), or None."""
        cfg = self.spec.training_config()
        return None if cfg is None else cfg.observation

    @property
    def env_observation_shape(self) -> tuple[int]:
        """The observation shape the policy reads (:func:`wedge_env.rollout.check_fits`)."""
        return (self.spec.obs_dim,)

    @property
    def env_decision_steps(self) -> int | None:
        """Plant steps per env step of the training env (None if unknown)."""
        cfg = self.spec.training_config()
        return None if cfg is None else cfg.decision_steps

    def reset(self, seed: int | None = None) -> None:
        self._stack[:] = 0.0
        self._fresh = True
        if self.spec.lstm is not None:
            hidden = self.spec.lstm[1].shape[1]
            self._h = np.zeros(hidden)
            self._c = np.zeros(hidden)

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        """The observation normalised and clipped as ``VecNormalize`` does (float64)."""
        z = (np.asarray(observation, dtype=np.float64) - self.spec.obs_mean) * self._std_inv
        c = self.spec.clip_obs
        return np.clip(z, -c, c)

    def forward(self, x: np.ndarray) -> np.ndarray:
        """Mean action (unclipped; tanh-squashed for SAC / TQC) of normalised, stacked
        observations ``(..., in_dim)`` (after the LSTM for a recurrent policy, whose state
        :meth:`act` carries)."""
        h = x
        n = len(self.spec.weights)
        for i, (w, b) in enumerate(zip(self.spec.weights, self.spec.biases, strict=True)):
            h = h @ w.T + b
            if i < n - 1:
                h = self._act(h)
        return np.tanh(h) if self.spec.output == "tanh" else h

    def _lstm_step(self, x: np.ndarray) -> np.ndarray:
        """One step of the actor LSTM (PyTorch's equations); returns the new hidden state."""
        w_ih, w_hh, b_ih, b_hh = self.spec.lstm
        g = w_ih @ x + b_ih + w_hh @ self._h + b_hh
        i, f, c, o = np.split(g, 4)
        sig = lambda v: 0.5 * (1.0 + np.tanh(0.5 * v))  # noqa: E731  (the logistic function)
        self._c = sig(f) * self._c + sig(i) * np.tanh(c)
        self._h = sig(o) * np.tanh(self._c)
        return self._h

    def act(self, observation: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        z = self.normalize(observation)
        d = self.spec.obs_dim
        if z.shape != (d,):
            raise ValueError(f"observation must have shape ({d},), got {np.shape(observation)}")
        if self.spec.frame_stack > 1:
            self._stack[:-d] = self._stack[d:]
            self._stack[-d:] = z
            x = self._stack
        else:
            x = z
        self._fresh = False
        if self.spec.lstm is not None:
            x = self._lstm_step(x)
        a = np.clip(self.forward(x), -1.0, 1.0)
        if self.spec.prior is not None:
            from .prior import residual_action

            return residual_action(self.spec.prior, observation, a)
        return a.astype(np.float32)


#: shipped policy variants: sub-directories of :data:`POLICY_ROOT` holding one directory per
#: env id. From scratch (nothing but the env's observation): ``plain`` (PPO), ``sac``, ``tqc``,
#: ``recurrentppo``, ``ppo-1ms`` (PPO on the 1 ms -v0 design, which does not learn the task);
#: ``residual``: PPO residual on a physics prior (:mod:`agents.prior`; NOT from scratch)
VARIANTS = ("plain", "sac", "tqc", "recurrentppo", "ppo-1ms", "residual")
#: the variant of a bare env id (``load_policy("WedgeClutch-v1")``)
DEFAULT_VARIANT = "plain"


def resolve_policy_dir(path_or_env_id: str | Path, variant: str | None = None) -> Path:
    """A shipped ``"<variant>/<env-id>"`` (``"plain/WedgeClutch-v1"``, ``"sac/WedgeClutch-v1"``,
    ...), a bare env id (the ``plain`` variant), an env id with ``variant=...``, a policy
    directory or a ``policy.json`` path."""
    if variant is not None:
        _check_variant(variant)
        path_or_env_id = f"{variant}/{path_or_env_id}"
    p = Path(path_or_env_id)
    if p.name == JSON_NAME or p.name == NPZ_NAME:
        return p.parent
    if p.is_dir() and variant is None:
        return p
    name = str(path_or_env_id)
    head, sep, tail = name.partition("/")
    if not sep:
        head, tail = DEFAULT_VARIANT, name
    shipped = POLICY_ROOT / head / tail
    if head in VARIANTS and tail and "/" not in tail and shipped.is_dir():
        return shipped
    listing = "; ".join(f"{v}: {shipped_policies(v)}" for v in VARIANTS if shipped_policies(v))
    raise FileNotFoundError(
        f"no policy at {name!r} (not a directory, policy.json, or shipped '<variant>/<env-id>'; "
        f"shipped: {listing})"
    )


def _check_variant(variant: str) -> None:
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS} or None, got {variant!r}")


def shipped_policies(variant: str | None = None) -> list[str]:
    """Env ids with a shipped policy of ``variant`` (``None``: :data:`DEFAULT_VARIANT`, the
    from-scratch PPO ones under ``policies/plain/``)."""
    variant = DEFAULT_VARIANT if variant is None else variant
    _check_variant(variant)
    root = POLICY_ROOT / variant
    if not root.is_dir():
        return []
    return sorted(d.name for d in root.iterdir() if (d / JSON_NAME).is_file())


#: size bounds checked before anything is decompressed or parsed (shipped files: < 50 kB)
MAX_JSON_BYTES = 4 << 20
MAX_NPZ_BYTES = files.MAX_NPZ_BYTES
MAX_ARRAY_BYTES = files.MAX_ARRAY_BYTES
MAX_LAYERS = 64
MAX_FRAME_STACK = 64
MAX_LSTM_HIDDEN = 4096
#: largest bound of the network's pre-activations accepted at load (interval arithmetic over
#: the clipped normalised inputs, :func:`_output_bound`): weights that could overflow to
#: inf / nan in ``act`` are refused when the policy is read
MAX_PREACTIVATION = 1e100
#: policy outputs: the Gaussian mean (PPO, RecurrentPPO) or its tanh (SAC, TQC)
OUTPUTS = ("identity", "tanh")
#: the LSTM arrays of a recurrent policy (``lstm_<name>`` in the npz; PyTorch's names)
LSTM_ARRAYS = ("weight_ih", "weight_hh", "bias_ih", "bias_hh")


def _read_json(path: Path) -> dict[str, Any]:
    """``policy.json`` through the project's one loader (:func:`wedge_env.files.read_json`)."""
    return files.read_json(path, "policy metadata file", MAX_JSON_BYTES)


def _read_npz(path: Path, names: Sequence[str]) -> dict[str, np.ndarray]:
    """The arrays ``names`` of ``path`` (:func:`wedge_env.files.read_npz`: sizes checked in the zip
    directory and the ``.npy`` headers before anything is read; finite floats only)."""
    return files.read_npz(path, names, "policy weights file", MAX_NPZ_BYTES, MAX_ARRAY_BYTES)


def _need(meta: dict[str, Any], key: str, path: Path) -> Any:
    if key not in meta:
        raise ValueError(f"corrupt policy metadata file {path}: missing key {key!r}")
    return meta[key]


def _int_field(meta: dict[str, Any], key: str, path: Path, hi: int) -> int:
    v = _need(meta, key, path)
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= hi:
        raise ValueError(f"{path}: field {key!r} must be an integer in [1, {hi}], got {v!r}")
    return v


def _positive_field(norm: dict[str, Any], key: str, default: float, path: Path) -> float:
    v = norm.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise ValueError(
            f"{path}: field 'obs_normalization.{key}' must be a finite number > 0, got {v!r}"
        )
    return float(v)


def _check_meta(meta: dict[str, Any], jpath: Path) -> tuple[int, int, str, str]:
    """(frame_stack, n_layers, activation, action mode) after checking every field's type."""
    version = _need(meta, "format_version", jpath)
    if isinstance(version, bool) or version != FORMAT_VERSION:
        raise ValueError(f"{jpath}: unsupported format_version {version!r}")
    checked_env_id(_need(meta, "env_id", jpath), str(jpath))
    kwargs = meta.get("env_kwargs")
    if kwargs is not None and (
        not isinstance(kwargs, dict) or not all(isinstance(k, str) for k in kwargs)
    ):
        raise ValueError(f"{jpath}: field 'env_kwargs' must be an object or null")
    activation = _need(meta, "activation", jpath)
    if not isinstance(activation, str) or activation not in ACTIVATION_FUNCS:
        raise ValueError(f"{jpath}: unknown activation {activation!r}")
    mode = meta.get("action_mode", "direct")
    if not isinstance(mode, str) or mode not in ACTION_MODES:
        raise ValueError(f"{jpath}: unknown action_mode {mode!r}")
    frame_stack = _int_field(meta, "frame_stack", jpath, MAX_FRAME_STACK)
    n_layers = _int_field(meta, "n_layers", jpath, MAX_LAYERS)
    output = meta.get("output", "identity")
    if not isinstance(output, str) or output not in OUTPUTS:
        raise ValueError(f"{jpath}: field 'output' must be one of {OUTPUTS}, got {output!r}")
    if meta.get("lstm_hidden") is not None:
        _int_field(meta, "lstm_hidden", jpath, MAX_LSTM_HIDDEN)
    return frame_stack, n_layers, activation, mode


def _output_bound(
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    lstm: tuple[np.ndarray, ...] | None,
    activation: str,
    clip_obs: float,
    width: int,
) -> float:
    """Largest magnitude any pre-activation of :meth:`PolicyController.forward` (and of the LSTM
    gates) can take for inputs in ``[-clip_obs, clip_obs]``: interval arithmetic
    ``|W| u + |b|`` layer by layer (tanh and the LSTM state are bounded by 1; relu, elu and
    leaky relu by their input). ``inf`` if it overflows."""
    with np.errstate(over="ignore", invalid="ignore"):
        u = np.full(width, clip_obs)
        worst = 0.0
        if lstm is not None:
            w_ih, w_hh, b_ih, b_hh = lstm
            g = np.abs(w_ih) @ u + np.abs(b_ih) + np.abs(w_hh).sum(axis=1) + np.abs(b_hh)
            if not np.all(np.isfinite(g)):
                return float("inf")
            worst = float(np.max(g))
            u = np.ones(w_hh.shape[1])
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            u = np.abs(w) @ u + np.abs(b)
            if not np.all(np.isfinite(u)):
                return float("inf")
            worst = max(worst, float(np.max(u)))
            if activation == "tanh" and i < len(weights) - 1:
                u = np.minimum(u, 1.0)
    return worst


def load_policy_spec(path_or_env_id: str | Path, variant: str | None = None) -> PolicySpec:
    """Read and check a policy directory (see the module docstring for what is trusted);
    ``variant`` as in :func:`resolve_policy_dir`."""
    d = resolve_policy_dir(path_or_env_id, variant)
    jpath, npath = d / JSON_NAME, d / NPZ_NAME
    meta = _read_json(jpath)
    frame_stack, n_layers, activation, mode = _check_meta(meta, jpath)
    norm = _need(meta, "obs_normalization", jpath)
    if not isinstance(norm, dict):
        raise ValueError(f"{jpath}: field 'obs_normalization' must be an object")
    clip_obs = _positive_field(norm, "clip_obs", 10.0, jpath)
    epsilon = _positive_field(norm, "epsilon", 1e-8, jpath)
    prior = None
    if mode == "residual_prior":
        from .prior import PriorSpec

        if not isinstance(meta.get("prior"), dict):
            raise ValueError(f"{jpath}: action_mode residual_prior needs a 'prior' object")
        try:
            prior = PriorSpec.from_dict(meta["prior"])
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{jpath}: field 'prior': {exc}") from exc
    names = [f"{p}{i}" for i in range(n_layers) for p in ("W", "b")] + ["obs_mean", "obs_var"]
    hidden = meta.get("lstm_hidden")
    if hidden is not None:
        names += [f"lstm_{k}" for k in LSTM_ARRAYS]
    arrays = {k: a.astype(np.float64) for k, a in _read_npz(npath, names).items()}
    weights = [arrays[f"W{i}"] for i in range(n_layers)]
    biases = [arrays[f"b{i}"] for i in range(n_layers)]
    mean, var = arrays["obs_mean"], arrays["obs_var"]
    if mean.ndim != 1 or mean.shape[0] < 1 or var.shape != mean.shape or np.any(var < 0):
        raise ValueError(f"corrupt policy weights file {npath}: bad obs_mean/obs_var")
    width = frame_stack * mean.shape[0]
    lstm = None
    if hidden is not None:
        lstm = tuple(arrays[f"lstm_{k}"] for k in LSTM_ARRAYS)
        shapes = ((4 * hidden, width), (4 * hidden, hidden), (4 * hidden,), (4 * hidden,))
        if tuple(a.shape for a in lstm) != shapes:
            raise ValueError(f"corrupt policy weights file {npath}: LSTM arrays shape mismatch")
        width = hidden
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        if w.ndim != 2 or b.shape != (w.shape[0],) or w.shape[1] != width:
            raise ValueError(f"corrupt policy weights file {npath}: layer {i} shape mismatch")
        width = w.shape[0]
    if width != 1:
        raise ValueError(f"corrupt policy weights file {npath}: action head has {width} outputs")
    bound = _output_bound(weights, biases, lstm, activation, clip_obs, frame_stack * mean.shape[0])
    if not bound <= MAX_PREACTIVATION:
        raise ValueError(
            f"corrupt policy weights file {npath}: weights too large (a pre-activation could "
            f"reach {bound:.3g} > {MAX_PREACTIVATION:g}: act() would overflow to inf / nan)"
        )
    return PolicySpec(
        meta=meta,
        weights=weights,
        biases=biases,
        obs_mean=mean,
        obs_var=var,
        clip_obs=clip_obs,
        epsilon=epsilon,
        frame_stack=frame_stack,
        activation=activation,
        prior=prior,
        source=str(d),
        output=meta.get("output", "identity"),
        lstm=lstm,
    )


def load_policy(path_or_env_id: str | Path, variant: str | None = None) -> PolicyController:
    """A :class:`PolicyController` from a policy directory, ``policy.json`` or shipped env id.

    ``load_policy("plain/WedgeClutch-v1")`` (or ``load_policy("WedgeClutch-v1")``) is the
    shipped from-scratch PPO policy of that id, ``load_policy("sac/WedgeClutch-v1")`` the SAC
    one (see :data:`VARIANTS`), ``load_policy("residual/WedgeClutch-v0")`` the PPO residual on a
    physics prior."""
    return PolicyController(load_policy_spec(path_or_env_id, variant))


def make_env(spec_or_controller: PolicySpec | PolicyController, **overrides: Any):
    """``gymnasium.make`` of the env the policy was trained on (its kwargs, then overrides)."""
    import gymnasium as gym

    import wedge_env  # noqa: F401

    spec = getattr(spec_or_controller, "spec", spec_or_controller)
    env_id = checked_env_id(spec.env_id, f"policy {spec.source or '(in memory)'}")
    return gym.make(env_id, **{**spec.env_kwargs, **overrides})
