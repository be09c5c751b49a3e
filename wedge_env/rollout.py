"""The controller interface shared by every controller of the benchmark, the information
contract, and episode rollouts: :func:`run_episode` (one controller, one env) and
:func:`run_batch` (a batched policy on many episodes in lock-step), both scored on the samples
of :class:`wedge_env.metrics.PlantTrace`.

A controller (feedforward, PI, MPC, PPO, ...) implements :class:`Controller`: ``reset(seed)``
before an episode and ``act(observation, info) -> action`` each control step, where
``observation``/``info`` are what the env returned. It may expose ``last_stats`` (a dict with at
least ``status`` and ``wall_s`` of the last call).

**Information contract.** A controller declares what it may read as two attributes:

* ``observes``: ``"sensors"`` (the observation only) or ``"state"`` (also the true state
  ``info["state"]``, the true hybrid mode ``info["mode"]`` and the noise-free clamp force
  ``info["F_n"]``);
* ``knows``: ``"nominal"`` (its own model, given at construction) or ``"true"`` (also the
  episode's parameters ``info["params"]``).

Every contract may read the time ``"t"``, the reference ``"reference"`` and its preview
``"reference_preview"`` (the planned trajectory is the command, not a measurement), the applied
current ``"current"`` (also in the observation), the episode flags ``"termination"`` and
``"zeno"``, the sensor readings of every plant step of an env step ``"plant_sensors"``
(measured force with its noise, encoder angle and speed: what the sensor observation shows,
at 1 ms), and of an env step of several plant steps (``decision_steps`` > 1) the plant times
``"plant_t"`` and currents ``"plant_current"``; its noise-free plant forces ``"plant_F_n"`` are
``observes="state"`` fields. :func:`run_episode` hands ``act`` an :class:`InfoView`: a plain
dict of copies of the contract's fields of the env's info (no reference to the info dict
itself), which raises a ``KeyError`` naming the field and the contract for anything else, and
hands ``reset`` a seed derived from the episode's (:func:`controller_seed`), so that a twin env
reset with it does not replay the episode's draw. A controller that declares nothing is treated
as the strictest contract, ``sensors`` + ``nominal``.

**Interface.** A controller made for one kind of env (a policy: its training env's observation
and decision period) may declare ``env_observation_shape`` (the observation shape it reads) and
``env_decision_steps`` (plant steps per env step it was made for); :func:`check_fits` refuses an
env that differs, before the first step, naming both (``name``, if the controller has one).

**Not a sandbox.** The contract keeps an honest controller honest and makes a slip (reading
``info["params"]`` by mistake) an error. It cannot stop a controller that sets out to cheat
inside the same process: frame inspection (``sys._getframe(1).f_locals["env"]``), ``gc``
(``gc.get_objects()`` finds the env and its true parameters), or a search over the episode
seeds for the one whose derived seed it was given (the benchmark's seeds are public). Only a
controller in another process, fed observations over a pipe, would be isolated; run code you
do not trust as you would any other program.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .metrics import EpisodeMetrics, PlantTrace

#: values of a controller's ``observes`` attribute
OBSERVES = ("sensors", "state")
#: values of a controller's ``knows`` attribute
KNOWS = ("nominal", "true")
#: info fields every contract may read
PUBLIC_FIELDS = (
    "t",
    "reference",
    "reference_preview",
    "current",
    "termination",
    "zeno",
    "plant_t",
    "plant_current",
    "plant_sensors",
)
#: info fields of ``observes="state"`` (true state, true mode, noise-free forces)
STATE_FIELDS = ("state", "mode", "F_n", "plant_F_n")
#: the true friction state of a plant whose friction varies (docs/model.md, issue 24): the
#: friction in effect, the slip speed, whether the slip model is stable now, the pack
#: temperature (``wedge_env.drive.FRICTION_INFO``), ``observes="state"`` fields as well
STATE_FIELDS += ("mu_c", "slip_speed", "slip_stable", "temperature")
#: info fields of ``knows="true"`` (the episode's parameters)
TRUE_FIELDS = ("params",)
#: the contract of a controller that declares none (the strictest)
DEFAULT_CONTRACT = ("sensors", "nominal")


def contract_of(controller: Any) -> tuple[str, str]:
    """``(observes, knows)`` declared by ``controller`` (:data:`DEFAULT_CONTRACT` if absent).

    Raises ``ValueError`` naming the attribute if a declaration is not one of
    :data:`OBSERVES` / :data:`KNOWS`."""
    observes = getattr(controller, "observes", DEFAULT_CONTRACT[0])
    knows = getattr(controller, "knows", DEFAULT_CONTRACT[1])
    name = type(controller).__name__
    if observes not in OBSERVES:
        raise ValueError(f"{name}.observes must be one of {OBSERVES}, got {observes!r}")
    if knows not in KNOWS:
        raise ValueError(f"{name}.knows must be one of {KNOWS}, got {knows!r}")
    return observes, knows


def allowed_fields(observes: str, knows: str) -> tuple[str, ...]:
    """The info fields a controller with contract ``(observes, knows)`` may read."""
    if observes not in OBSERVES:
        raise ValueError(f"observes must be one of {OBSERVES}, got {observes!r}")
    if knows not in KNOWS:
        raise ValueError(f"knows must be one of {KNOWS}, got {knows!r}")
    out = PUBLIC_FIELDS
    if observes == "state":
        out += STATE_FIELDS
    if knows == "true":
        out += TRUE_FIELDS
    return out


class InfoView(dict):
    """A plain ``dict`` holding only the info fields of a contract (module docstring): copies
    of them (arrays read-only), no reference to the env's info dict.

    Reading a field outside the contract (``view[key]``, ``view.get(key)``) raises a
    ``KeyError`` naming the field and the contract; ``key in view`` is False for it."""

    __slots__ = ("observes", "knows", "_allowed")

    def __init__(self, info: Mapping[str, Any], observes: str, knows: str) -> None:
        allowed = allowed_fields(observes, knows)
        super().__init__((k, _frozen(info[k])) for k in allowed if k in info)
        self.observes, self.knows, self._allowed = observes, knows, frozenset(allowed)

    def _deny(self, key: Any) -> KeyError:
        return KeyError(
            f"info[{key!r}] is not available under the information contract "
            f"observes={self.observes!r}, knows={self.knows!r} (allowed: {sorted(self._allowed)})"
        )

    def __missing__(self, key: Any) -> Any:
        if key in self._allowed:
            raise KeyError(key)
        raise self._deny(key)

    def get(self, key: Any, default: Any = None) -> Any:
        if key not in self._allowed:
            raise self._deny(key)
        return super().get(key, default)

    def __repr__(self) -> str:
        return f"InfoView(observes={self.observes!r}, knows={self.knows!r}, keys={list(self)})"


def _frozen(value: Any) -> Any:
    """``value``, a numpy array as a read-only copy (a controller cannot write into the env)."""
    if isinstance(value, np.ndarray):
        value = value.copy()
        value.flags.writeable = False
    return value


#: the stream of :func:`controller_seed` (any fixed number: the controller's seeds are not the
#: episodes')
CONTROLLER_SEED_STREAM = 0x5EED_C7A1


def controller_seed(seed: int | None) -> int | None:
    """The seed :func:`run_episode` hands the controller for the episode seed ``seed``: derived
    by ``numpy.random.SeedSequence`` (a hash), not equal to it, so resetting a twin env with it
    does not replay the episode's plant and reference draw. Deterministic (a controller that
    draws from it is reproducible), hence no secret: see the module docstring."""
    if seed is None:
        return None
    state = np.random.SeedSequence(int(seed), spawn_key=(CONTROLLER_SEED_STREAM,))
    return int(state.generate_state(1, np.uint64)[0] >> np.uint64(1))


def restrict(info: Mapping[str, Any], controller: Any) -> InfoView:
    """``info`` as ``controller``'s contract lets it see (see :func:`contract_of`)."""
    return InfoView(info, *contract_of(controller))


def _env_interface(env) -> tuple[tuple[int, ...], int]:
    """(observation shape, plant steps per env step) of ``env``."""
    config = getattr(env.unwrapped, "config", None)
    return tuple(env.observation_space.shape), int(getattr(config, "decision_steps", 1))


def check_fits(env, controller: Any) -> None:
    """``ValueError`` naming the controller and the env (one line) if ``controller`` declares
    an ``env_observation_shape`` or ``env_decision_steps`` (module docstring) that ``env`` does
    not have."""
    want_shape = getattr(controller, "env_observation_shape", None)
    want_steps = getattr(controller, "env_decision_steps", None)
    if want_shape is None and want_steps is None:
        return
    shape, steps = _env_interface(env)
    want_shape = shape if want_shape is None else tuple(want_shape)
    want_steps = steps if want_steps is None else int(want_steps)
    if (want_shape, want_steps) == (shape, steps):
        return
    name = getattr(controller, "name", None) or type(controller).__name__
    spec = getattr(env, "spec", None)
    env_name = spec.id if spec is not None else type(env.unwrapped).__name__
    raise ValueError(
        f"{name} needs observation {want_shape} at {want_steps} plant step(s) per env step; "
        f"env {env_name} gives observation {shape} at {steps} plant step(s) per env step"
    )


@runtime_checkable
class Controller(Protocol):
    """What the benchmark needs of a controller (plus, optionally, the contract attributes
    ``observes`` and ``knows``; see the module docstring)."""

    def reset(self, seed: int | None = None) -> None:
        """Prepare for a new episode (clear estimator and integrator state)."""

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The action in ``[-1, 1]`` (shape ``(1,)``, current = action * max_current)."""


@dataclass
class EpisodeRecord:
    """One closed-loop episode: samples after each env step, and its metrics. An env of several
    plant steps per env step (info ``"plant_t"``) also gives the plant (1 ms) samples
    ``plant_t``, ``plant_force``, ``plant_current`` (else None); the metrics come from these."""

    t: np.ndarray  # [s]
    force: np.ndarray  # F_n [N]
    reference: np.ndarray  # F_ref [N]
    current: np.ndarray  # [A]
    mode: list[str]
    state: np.ndarray  # (n, 6)
    compute_s: np.ndarray  # wall time per act call [s]
    termination: str
    reward: float
    stats: list[dict]
    metrics: EpisodeMetrics
    plant_t: np.ndarray | None = None  # [s]
    plant_force: np.ndarray | None = None  # F_n [N]
    plant_current: np.ndarray | None = None  # [A]


def run_episode(
    env,
    controller: Controller,
    seed: int | None = None,
    on_step: Callable[[Mapping[str, Any], Mapping[str, Any] | None], None] | None = None,
) -> EpisodeRecord:
    """Run ``controller`` on ``env`` (a ``WedgeClutchEnv``, possibly wrapped) for one episode.

    ``act`` gets the observation and the info restricted to the controller's contract
    (:func:`restrict`); reading a field outside it raises ``KeyError``. The metrics are those
    of docs/task.md at the plant step (1 ms): from the plant samples of the info
    (``"plant_t"``, ``"plant_F_n"``, ``"plant_current"``) when the env has them. A controller
    that does not fit the env (:func:`check_fits`) raises ``ValueError`` before the reset.

    ``on_step(info, stats)``, if given, records the episode (the caller's hook, not the
    controller's: it sees the env's whole info): called after the reset with ``stats`` None and
    after each step with the controller's ``last_stats`` of the decision that led to it (None
    if it has none); it changes nothing of the episode."""
    contract = contract_of(controller)
    check_fits(env, controller)
    obs, info = env.reset(seed=seed)
    controller.reset(controller_seed(seed))
    if on_step is not None:
        on_step(info, None)
    base = env.unwrapped
    ts, fs, refs, cur, modes, states, comp, stats = [], [], [], [], [], [], [], []
    trace = PlantTrace()
    total = 0.0
    termination = ""
    while True:
        view = InfoView(info, *contract)
        t0 = time.perf_counter()
        action = controller.act(obs, view)
        comp.append(time.perf_counter() - t0)
        st = getattr(controller, "last_stats", None)
        if st is not None:
            stats.append(dict(st))
        obs, reward, terminated, truncated, info = env.step(action)
        if on_step is not None:
            on_step(info, None if st is None else stats[-1])
        total += float(reward)
        ts.append(info["t"])
        fs.append(info["F_n"])
        refs.append(info["reference"])
        cur.append(info["current"])
        modes.append(info["mode"])
        states.append(info["state"])
        trace.add(info)
        if terminated or truncated:
            termination = info.get("termination", "") if terminated else ""
            break
    metrics = trace.metrics(base.reference, base.episode_seconds, termination, np.asarray(comp))
    pt, pf, pc = trace.samples() if trace.plant else (None, None, None)
    return EpisodeRecord(
        np.asarray(ts),
        np.asarray(fs),
        np.asarray(refs),
        np.asarray(cur),
        modes,
        np.asarray(states),
        np.asarray(comp),
        termination,
        total,
        stats,
        metrics,
        pt,
        pf,
        pc,
    )


def run_batch(
    env_id: str,
    seeds: Sequence[int],
    act: Callable[[np.ndarray, np.ndarray], np.ndarray],
    env_kwargs: Mapping[str, Any] | None = None,
    native: bool = True,
) -> list[EpisodeMetrics]:
    """One episode of ``env_id`` per seed in lock-step, scored as :func:`run_episode` scores.

    ``act(obs, idx)`` maps the observations ``(k, d)`` of the episodes still running (``idx``,
    indices into ``seeds``) to their actions ``(k, 1)``; it sees no info (a batched policy that
    reads the observation only). ``native``: one batched step of the native vector env
    (``gymnasium.make_vec``; ``blas_threads=None`` unless ``env_kwargs`` sets it, so the caller's
    thread limits stand), which agrees with the single env to rounding; else one single env
    (``gymnasium.make``) per seed, stepped in turn: the episodes of :func:`run_episode`, bit for
    bit. Each env's first episode is scored; a vector env's steps after its end are ignored."""
    import gymnasium as gym

    k = len(seeds)
    traces = [PlantTrace() for _ in range(k)]
    term = [""] * k
    alive = np.ones(k, dtype=bool)
    if native:
        kwargs = {"blas_threads": None, **(env_kwargs or {})}
        venv = gym.make_vec(env_id, num_envs=k, vectorization_mode="vector_entry_point", **kwargs)
        base = venv.unwrapped
        obs, _ = venv.reset(seed=[int(s) for s in seeds])
        refs = list(base.references)
        actions = np.zeros((k, 1), np.float32)
        while alive.any():
            idx = np.flatnonzero(alive)
            actions[:] = 0.0
            actions[idx] = act(obs[idx], idx)
            obs, _, terminated, truncated, info = venv.step(actions)
            for i in idx.tolist():
                traces[i].add(info, i)
                if terminated[i]:
                    term[i] = str(info["termination"][i])
            alive &= ~(terminated | truncated)
        t_end = base.episode_seconds
        venv.close()
        return [tr.metrics(refs[i], t_end, term[i]) for i, tr in enumerate(traces)]
    envs = [gym.make(env_id, **(env_kwargs or {})) for _ in seeds]
    obs = np.stack([e.reset(seed=int(s))[0] for e, s in zip(envs, seeds, strict=True)])
    while alive.any():
        idx = np.flatnonzero(alive)
        a = act(obs[idx], idx)
        for j, i in enumerate(idx.tolist()):
            obs[i], _, terminated, truncated, info = envs[i].step(a[j])
            traces[i].add(info)
            if terminated:
                term[i] = info.get("termination", "")
            alive[i] = not (terminated or truncated)
    out = []
    for tr, e, s in zip(traces, envs, term, strict=True):
        out.append(tr.metrics(e.unwrapped.reference, e.unwrapped.episode_seconds, s))
        e.close()
    return out
