"""The seed protocol: disjoint seed blocks for training, validation, learning curves and the test.

Every episode seed a training, a callback, a shipping rule or a report uses comes from one block
of :data:`SEEDS` (a :class:`SeedProtocol`); the blocks are disjoint ranges and no argument can
move a seed out of its block (:meth:`SeedProtocol.train` and the per-run blocks check ``--seed``
< :data:`MAX_SEED`, the episode counts <= :data:`MAX_EPISODES`, ``n_envs`` <= :data:`MAX_ENVS`).

- ``train`` 0 .. 999,999 (train): the training envs of ``--seed S``, 1000 S + i (i < n_envs):
  every run its own 1000 (until issue 22 run S used S .. S+n_envs-1, so runs S and S+1 shared
  n_envs-1 of their env streams; seed 0 is unchanged).
- ``eval_cb`` 1,000,000 .. 1,999,999 (validation): SB3 EvalCallback of run S, 1,000,000+1000 S+i.
- ``tracking`` 2,000,000 .. 2,999,999 (validation): run S's best_rmse choice, 2,000,000+1000 S+i.
- ``curve`` 3,000,000 .. 3,999,999 (curve): learning curves only, never a choice. Until issue 22
  this was the "held-out"/"test" block and the shipping rule read it: results on it are labelled
  ``curve block (old held-out)``.
- ``benchmark`` 4,000,000 .. 4,999,999: ``wedge-env benchmark`` episodes (every controller).
- ``select`` 5,000,000 .. 5,999,999 (validation, shared by all runs): which run to ship
  (``rl_results collect --ship``), ``wedge-env sweep``'s hyperparameter comparison.
- ``test`` 6,000,000 .. 6,999,999 (test): the final report only (``rl_results report``).

The test block is guarded: :meth:`SeedProtocol.test` raises :class:`TestBlockError` unless the
caller opened it with ``with SEEDS.open_test("reason"):``; only report commands do (tests check
that training, the callbacks and the shipping rule never do, :attr:`SeedProtocol.test_reads`).
This module imports only the standard library (the benchmark and the docs read it too).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass

#: ``--seed`` of a training must lie in [0, MAX_SEED): each run owns 1000 seeds of the per-run
#: validation blocks
MAX_SEED = 1000
#: most episodes of one per-run validation use (EvalCallback, tracking) and of the shared ones
MAX_EPISODES = 1000
#: most training envs of a run (``n_envs``)
MAX_ENVS = 1000


class TestBlockError(RuntimeError):
    """The test block was asked for outside a report (``SeedProtocol.open_test``)."""

    __test__ = False  # (not a pytest class)


@dataclass(frozen=True)
class Block:
    """One seed block: ``start <= seed < stop``, used for ``use``."""

    name: str
    start: int
    stop: int
    use: str  # train | validation | curve | benchmark | test
    note: str

    def __contains__(self, seed: object) -> bool:
        return isinstance(seed, int) and self.start <= seed < self.stop


class SeedProtocol:
    """The seed blocks (module docstring) and the only functions that hand out their seeds."""

    BLOCKS = (
        Block("train", 0, 1_000_000, "train", "training envs, 1000 per run"),
        Block("eval_cb", 1_000_000, 2_000_000, "validation", "EvalCallback, 1000 per run"),
        Block("tracking", 2_000_000, 3_000_000, "validation", "best_rmse choice, 1000 per run"),
        Block("curve", 3_000_000, 4_000_000, "curve", "learning curves (the old held-out block)"),
        Block("benchmark", 4_000_000, 5_000_000, "benchmark", "wedge-env benchmark episodes"),
        Block("select", 5_000_000, 6_000_000, "validation", "which run to ship; sweeps"),
        Block("test", 6_000_000, 7_000_000, "test", "final report only (rl_results report)"),
    )

    def __init__(self) -> None:
        self.blocks = {b.name: b for b in self.BLOCKS}
        self._open: list[str] = []
        #: every opening of the test block (reason, number of seeds), for the guard tests
        self.test_reads: list[tuple[str, int]] = []

    # ------------------------------------------------------------------ checks
    @staticmethod
    def _check_int(name: str, value: object, lo: int, hi: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value < hi:
            raise ValueError(f"{name} must be an integer in [{lo}, {hi}), got {value!r}")
        return value

    def check_seed(self, seed: object) -> int:
        """``seed`` if it is a valid run seed (``--seed``), else ValueError naming it."""
        return self._check_int("--seed", seed, 0, MAX_SEED)

    def block_of(self, seed: int) -> Block:
        """The block holding ``seed`` (ValueError for a seed in none)."""
        for b in self.BLOCKS:
            if seed in b:
                return b
        raise ValueError(f"seed {seed} lies in no seed block")

    def _take(self, block: str, first: int, n: int, what: str) -> list[int]:
        self._check_int(what, n, 0, MAX_EPISODES + 1)
        b = self.blocks[block]
        seeds = list(range(first, first + n))
        if seeds and not (seeds[0] in b and seeds[-1] in b):  # unreachable with the checks
            raise ValueError(f"{what}: seeds {seeds[0]}-{seeds[-1]} leave the {block} block")
        return seeds

    # ------------------------------------------------------------------ per run
    def train(self, seed: int, n_envs: int) -> list[int]:
        """The first-reset seeds of run ``seed``'s ``n_envs`` training envs (its own 1000)."""
        self.check_seed(seed)
        self._check_int("n_envs", n_envs, 1, MAX_ENVS + 1)
        return list(range(1000 * seed, 1000 * seed + n_envs))

    def eval_callback(self, seed: int, n: int) -> list[int]:
        """Run ``seed``'s SB3 EvalCallback episodes (validation)."""
        self.check_seed(seed)
        return self._take("eval_cb", 1_000_000 + 1000 * seed, n, "--eval-episodes")

    def tracking(self, seed: int, n: int) -> list[int]:
        """Run ``seed``'s tracking episodes: they choose the best_rmse checkpoint (validation)."""
        self.check_seed(seed)
        return self._take("tracking", 2_000_000 + 1000 * seed, n, "--track-episodes")

    # ------------------------------------------------------------------ shared
    def curve(self, n: int) -> list[int]:
        """The learning-curve episodes (every run the same; never choose anything)."""
        return self._take("curve", self.blocks["curve"].start, n, "--curve-episodes")

    def select(self, n: int) -> list[int]:
        """The shared validation episodes that choose which run to ship (and sweeps)."""
        return self._take("select", self.blocks["select"].start, n, "validation episodes")

    def benchmark(self, n: int, first: int | None = None) -> list[int]:
        """Benchmark episodes from ``first`` (default the block's start)."""
        start = self.blocks["benchmark"].start if first is None else first
        return self._take("benchmark", start, n, "benchmark episodes")

    @contextlib.contextmanager
    def open_test(self, reason: str) -> Iterator[None]:
        """Allow :meth:`test` inside the block (only report commands and tests use this)."""
        if not reason:
            raise ValueError("open_test needs a reason (the report reading the test block)")
        self._open.append(reason)
        try:
            yield
        finally:
            self._open.pop()

    def test(self, n: int) -> list[int]:
        """The test episodes: only inside :meth:`open_test` (else :class:`TestBlockError`)."""
        if not self._open:
            raise TestBlockError(
                "the test seed block is read by the final report only "
                "(python -m experiments.rl.rl_results report); open it with SEEDS.open_test()"
            )
        self.test_reads.append((self._open[-1], n))
        return self._take("test", self.blocks["test"].start, n, "test episodes")

    def label(self, seeds: list[int]) -> str:
        """The block and range of consecutive ``seeds``, e.g. ``"select block 5000000-5000099"``;
        the curve block is named as what it was (``"curve block (old held-out) ..."``)."""
        b = self.block_of(seeds[0])
        if seeds[-1] not in b:
            raise ValueError(f"seeds {seeds[0]}-{seeds[-1]} span more than one block")
        name = "curve block (old held-out)" if b.name == "curve" else f"{b.name} block"
        return f"{name} {seeds[0]}-{seeds[-1]}"


#: the project's seed protocol
SEEDS = SeedProtocol()
