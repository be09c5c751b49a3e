"""Benchmark configurations: what to run (controllers, scenarios, seeds, success-map grid) and
the ``tiny`` / ``quick`` / ``full`` presets."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..controllers import CONTROLLERS, DEFAULT_CONTROLLERS
from .scenarios import SCENARIOS, SENSORS

#: most episodes of one run (the tables plus the map; also ``wedge-env evaluate --seeds``): a
#: run keeps every episode's results in memory, about :data:`EPISODE_BYTES` each (its CSV row,
#: 1500 compute times, an MPC's 1500 solver times), so 1.5 GB; the full preset has ~3000
MAX_EPISODES = 50_000
EPISODE_BYTES = 30_000


def episode_count(cfg: BenchmarkConfig) -> int:
    """Episodes of a run of ``cfg``: seeds x scenarios x controllers, plus the map's."""
    main = cfg.n_seeds * len(cfg.scenarios) * len(cfg.controllers)
    return main + cfg.map_seeds * len(cfg.map_grid) * len(cfg.map_names)


def check_episodes(n: int, what: str) -> None:
    """ValueError naming ``what`` if ``n`` episodes exceed :data:`MAX_EPISODES`."""
    if n > MAX_EPISODES:
        raise ValueError(
            f"{what} = {n} episodes, more than {MAX_EPISODES} (about {EPISODE_BYTES // 1000} kB "
            f"of results each in memory: {MAX_EPISODES * EPISODE_BYTES / 1e9:g} GB)"
        )


@dataclass(frozen=True)
class BenchmarkConfig:
    """What to run. Seeds are ``seed0, seed0 + 1, ...``; the map uses the first ``map_seeds``.
    ``sensors``: env kwargs of every episode (:data:`experiments.benchmark.scenarios.SENSORS`);
    ``map_controllers`` ``None``: every sensors + nominal controller of ``controllers``."""

    name: str = "quick"
    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    scenarios: tuple[str, ...] = tuple(SCENARIOS)
    n_seeds: int = 3
    seed0: int = 4_000_000  #: the benchmark block of agents.seeds
    map_alpha_deg: tuple[float, ...] = (3.0, 4.5, 6.0, 7.0, 8.0, 10.0)
    map_mu_c: tuple[float, ...] = (0.08, 0.10, 0.12, 0.14, 0.16)
    map_seeds: int = 1
    map_controllers: tuple[str, ...] | None = None
    sensors: dict[str, Any] = field(default_factory=lambda: dict(SENSORS))
    plots: bool = True
    progress: bool = True

    def __post_init__(self) -> None:
        for name in self.controllers:
            if name not in CONTROLLERS:
                raise ValueError(f"unknown controller {name!r}; choose from {list(CONTROLLERS)}")
        for name in self.map_controllers or ():
            if name not in CONTROLLERS:
                raise ValueError(
                    f"unknown map controller {name!r}; choose from {list(CONTROLLERS)}"
                )
        for name in self.scenarios:
            if name not in SCENARIOS:
                raise ValueError(f"unknown scenario {name!r}; choose from {list(SCENARIOS)}")
        if isinstance(self.seed0, bool) or not isinstance(self.seed0, int) or self.seed0 < 0:
            raise ValueError(f"seed0 must be an integer >= 0, got {self.seed0!r}")
        if self.n_seeds < 1:
            raise ValueError(f"n_seeds must be >= 1, got {self.n_seeds}")
        check_episodes(self.n_seeds, "n_seeds")  # before the counts below multiply it
        if not 0 <= self.map_seeds <= self.n_seeds:
            raise ValueError(f"map_seeds must lie in 0..n_seeds, got {self.map_seeds}")
        for a in self.map_alpha_deg:
            if not 0.0 < a < 90.0:
                raise ValueError(f"map_alpha_deg entries must lie in (0, 90), got {a}")
        for mu in self.map_mu_c:
            if not 0.0 <= mu:
                raise ValueError(f"map_mu_c entries must be >= 0, got {mu}")
        n_main = f"n_seeds (--seeds) {self.n_seeds} x {len(self.scenarios)} scenarios x "
        check_episodes(episode_count(self), f"{n_main}{len(self.controllers)} controllers + map")

    @property
    def seeds(self) -> list[int]:
        return [self.seed0 + k for k in range(self.n_seeds)]

    @property
    def map_grid(self) -> list[tuple[float, float]]:
        return [(a, mu) for mu in self.map_mu_c for a in self.map_alpha_deg]

    @property
    def map_names(self) -> tuple[str, ...]:
        if not self.map_seeds:
            return ()
        if self.map_controllers is None:
            return tuple(n for n in self.controllers if not CONTROLLERS[n].oracle)
        return tuple(n for n in self.map_controllers if n in self.controllers)


PRESETS: dict[str, BenchmarkConfig] = {
    "tiny": BenchmarkConfig(
        name="tiny",
        scenarios=("alpha=10", "alpha=6.5"),
        n_seeds=1,
        map_alpha_deg=(3.0, 10.0),
        map_mu_c=(0.12,),
        map_controllers=("pi", "mpc-1ms", "ppo-residual-1ms"),
        progress=False,
    ),
    "quick": BenchmarkConfig(
        name="quick",
        n_seeds=5,
        map_alpha_deg=(3.0, 4.5, 6.0, 7.0, 8.0, 10.0),
        map_mu_c=(0.08, 0.10, 0.12, 0.14, 0.16),
        map_seeds=2,
        map_controllers=(
            "feedforward",
            "pi",
            "gs-pi",
            "mpc",
            "mpc-1ms",
            "ppo",
            "sac",
            "tqc",
            "recurrentppo",
            "ppo-residual-1ms",
        ),
    ),
    "full": BenchmarkConfig(
        name="full",
        n_seeds=20,
        map_alpha_deg=(3.0, 4.0, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 8.0, 9.0, 10.0),
        map_mu_c=(0.06, 0.08, 0.10, 0.11, 0.12, 0.13, 0.14, 0.16),
        map_seeds=3,
    ),
}
