"""The controller interface shared by every controller of the benchmark, the information
contract, and episode rollouts.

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
``"zeno"``, and of an env step of several plant steps (``decision_steps`` > 1) the plant times
``"plant_t"`` and currents ``"plant_current"``; its noise-free plant forces ``"plant_F_n"`` are
``observes="state"`` fields. :func:`run_episode` hands ``act`` an :class:`InfoView` of the env's
info dict that raises a ``KeyError`` naming the field and the contract for anything else. A
controller that declares nothing is treated as the strictest contract, ``sensors`` +
``nominal``.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .metrics import EpisodeMetrics, episode_metrics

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
)
#: info fields of ``observes="state"`` (true state, true mode, noise-free forces)
STATE_FIELDS = ("state", "mode", "F_n", "plant_F_n")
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


class InfoView(Mapping):
    """Read-only view of an env's info dict restricted to a contract (module docstring).

    Reading a field outside the contract (``view[key]``, ``view.get(key)``) raises a
    ``KeyError`` naming the field and the contract; ``key in view`` is False for it."""

    __slots__ = ("_info", "_allowed", "observes", "knows")

    def __init__(self, info: Mapping[str, Any], observes: str, knows: str) -> None:
        self._allowed = frozenset(allowed_fields(observes, knows))
        self._info = info
        self.observes, self.knows = observes, knows

    def _deny(self, key: Any) -> KeyError:
        return KeyError(
            f"info[{key!r}] is not available under the information contract "
            f"observes={self.observes!r}, knows={self.knows!r} (allowed: {sorted(self._allowed)})"
        )

    def __getitem__(self, key: Any) -> Any:
        if key not in self._allowed:
            raise self._deny(key)
        return self._info[key]

    def get(self, key: Any, default: Any = None) -> Any:
        if key not in self._allowed:
            raise self._deny(key)
        return self._info.get(key, default)

    def __contains__(self, key: object) -> bool:
        return key in self._allowed and key in self._info

    def __iter__(self) -> Iterator[str]:
        return (k for k in self._info if k in self._allowed)

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def __repr__(self) -> str:
        return f"InfoView(observes={self.observes!r}, knows={self.knows!r}, keys={list(self)})"


def restrict(info: Mapping[str, Any], controller: Any) -> InfoView:
    """``info`` as ``controller``'s contract lets it see (see :func:`contract_of`)."""
    return InfoView(info, *contract_of(controller))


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


def run_episode(env, controller: Controller, seed: int | None = None) -> EpisodeRecord:
    """Run ``controller`` on ``env`` (a ``WedgeClutchEnv``, possibly wrapped) for one episode.

    ``act`` gets the observation and the info restricted to the controller's contract
    (:func:`restrict`); reading a field outside it raises ``KeyError``. The metrics are those
    of docs/task.md at the plant step (1 ms): from the plant samples of the info
    (``"plant_t"``, ``"plant_F_n"``, ``"plant_current"``) when the env has them."""
    contract = contract_of(controller)
    obs, info = env.reset(seed=seed)
    controller.reset(seed)
    base = env.unwrapped
    ts, fs, refs, cur, modes, states, comp, stats = [], [], [], [], [], [], [], []
    plant: list[tuple] = []
    total = 0.0
    termination = ""
    while True:
        t0 = time.perf_counter()
        action = controller.act(obs, InfoView(info, *contract))
        comp.append(time.perf_counter() - t0)
        st = getattr(controller, "last_stats", None)
        if st is not None:
            stats.append(dict(st))
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        ts.append(info["t"])
        fs.append(info["F_n"])
        refs.append(info["reference"])
        cur.append(info["current"])
        modes.append(info["mode"])
        states.append(info["state"])
        if "plant_t" in info:  # (NaN after the last plant step of an env step that ended early)
            made = np.isfinite(info["plant_t"])
            plant.append(tuple(info[k][made] for k in ("plant_t", "plant_F_n", "plant_current")))
        if terminated or truncated:
            termination = info.get("termination", "") if terminated else ""
            break
    t = np.asarray(ts)
    force = np.asarray(fs)
    current = np.asarray(cur)
    pt = pf = pc = None
    if plant:
        pt, pf, pc = (np.concatenate(x) for x in zip(*plant, strict=True))
    metrics = episode_metrics(
        t if pt is None else pt,
        force if pf is None else pf,
        current if pc is None else pc,
        base.reference,
        base.episode_seconds,
        termination,
        np.asarray(comp),
    )
    return EpisodeRecord(
        t,
        force,
        np.asarray(refs),
        current,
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
