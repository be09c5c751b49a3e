"""The seed protocol (agents.seeds, issue 22): disjoint blocks, no --seed can make them overlap,
the test block opens for reports only."""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.seeds import MAX_ENVS, MAX_EPISODES, MAX_SEED, SEEDS, SeedProtocol, TestBlockError

USES = {
    "train": "train",
    "eval_cb": "validation",
    "tracking": "validation",
    "curve": "curve",
    "benchmark": "benchmark",
    "select": "validation",
    "test": "test",
}


def test_blocks_are_disjoint_ranges_with_their_uses():
    blocks = SEEDS.BLOCKS
    assert {b.name: b.use for b in blocks} == USES
    for a, b in itertools.combinations(blocks, 2):
        assert a.stop <= b.start or b.stop <= a.start, (a, b)
    assert all(b.start < b.stop for b in blocks)


def _interval(seeds: list[int]) -> tuple[int, int]:
    assert seeds == list(range(seeds[0], seeds[-1] + 1))  # consecutive
    return seeds[0], seeds[-1]


def test_every_allowed_seed_keeps_every_use_in_its_block():
    """Exhaustive over --seed 0..999 at the largest n_envs and episode counts: each use stays in
    its block, and no two runs share a training or validation seed."""
    fresh = SeedProtocol()
    owner: dict[str, list[tuple[int, int]]] = {"train": [], "eval_cb": [], "tracking": []}
    for s in range(MAX_SEED):
        uses = {
            "train": fresh.train(s, MAX_ENVS),
            "eval_cb": fresh.eval_callback(s, MAX_EPISODES),
            "tracking": fresh.tracking(s, MAX_EPISODES),
        }
        for name, seeds in uses.items():
            lo, hi = _interval(seeds)
            assert lo in fresh.blocks[name] and hi in fresh.blocks[name], (s, name)
        for name in owner:
            owner[name].append(_interval(uses[name]))
    for name, spans in owner.items():
        spans.sort()
        for (_, hi), (lo, _) in itertools.pairwise(spans):
            assert hi < lo, name  # run k's training and validation seeds are its own
    for name in ("curve", "select"):
        lo, hi = _interval(getattr(fresh, name)(MAX_EPISODES))
        assert lo in fresh.blocks[name] and hi in fresh.blocks[name]
    assert fresh.test_reads == []


@given(
    seed=st.integers(0, MAX_SEED - 1),
    n_envs=st.integers(1, MAX_ENVS),
    n=st.integers(0, MAX_EPISODES),
)
def test_no_seed_of_a_training_lies_in_the_test_block(seed, n_envs, n):
    test = SEEDS.blocks["test"]
    used = [
        *SEEDS.train(seed, n_envs),
        *SEEDS.eval_callback(seed, n),
        *SEEDS.tracking(seed, n),
        *SEEDS.curve(n),
        *SEEDS.select(n),
    ]
    assert not any(x in test for x in (min(used), max(used)))
    assert all(SEEDS.block_of(x).use != "test" for x in (min(used), max(used)))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: SEEDS.train(MAX_SEED, 1), "--seed"),
        (lambda: SEEDS.train(-1, 1), "--seed"),
        (lambda: SEEDS.train(True, 1), "--seed"),
        (lambda: SEEDS.train(1.0, 1), "--seed"),
        (lambda: SEEDS.train(0, MAX_ENVS + 1), "n_envs"),
        (lambda: SEEDS.train(0, 0), "n_envs"),
        (lambda: SEEDS.tracking(0, MAX_EPISODES + 1), "--track-episodes"),
        (lambda: SEEDS.eval_callback(0, -1), "--eval-episodes"),
        (lambda: SEEDS.curve(MAX_EPISODES + 1), "--curve-episodes"),
        (lambda: SEEDS.block_of(10**9), "no seed block"),
    ],
)
def test_out_of_range_arguments_are_refused(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_the_test_block_opens_for_a_named_report_only():
    fresh = SeedProtocol()
    with pytest.raises(TestBlockError, match="rl_results report"):
        fresh.test(5)
    with pytest.raises(ValueError, match="reason"), fresh.open_test(""):
        pass
    with fresh.open_test("the report"):
        seeds = fresh.test(5)
    assert seeds == list(range(6_000_000, 6_000_005))
    assert fresh.test_reads == [("the report", 5)]
    with pytest.raises(TestBlockError):  # closed again
        fresh.test(5)


@pytest.mark.parametrize(
    ("seeds", "label"),
    [
        ([3_000_000, 3_000_019], "curve block (old held-out) 3000000-3000019"),
        ([5_000_000, 5_000_099], "select block 5000000-5000099"),
        ([6_000_000, 6_000_099], "test block 6000000-6000099"),
        ([2_000_000, 2_000_009], "tracking block 2000000-2000009"),
    ],
)
def test_labels_name_the_block(seeds, label):
    assert SEEDS.label(seeds) == label


def test_a_label_never_spans_two_blocks():
    with pytest.raises(ValueError, match="more than one block"):
        SEEDS.label([5_999_999, 6_000_000])


@pytest.mark.parametrize("seed", ["1000", "5000", "899999"])
def test_train_refuses_a_seed_beyond_the_protocol(seed, tmp_path, capsys):
    """--seed 1000 used to map run 1000's tracking seeds onto the old held-out block."""
    pytest.importorskip("stable_baselines3")
    from agents.train import main

    argv = ["--env", "WedgeClutch-v1", "--seed", seed, "--timesteps", "1", "--no-progress"]
    argv += ["--out", str(tmp_path / "r")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--seed" in err[0] and "1000" in err[0]
    assert not (tmp_path / "r").exists()


ROOT = Path(__file__).resolve().parents[1]


def _test_block_readers() -> set[tuple[str, str]]:
    """(file, function) of every ``SEEDS.test(...)`` / ``SEEDS.open_test(...)`` call and every
    integer literal inside the test block, in the packages' source."""
    lo, hi = SEEDS.blocks["test"].start, SEEDS.blocks["test"].stop
    found = set()
    for pkg in ("agents", "experiments", "mpc", "wedge_env"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = str(path.relative_to(ROOT))
            if rel == "agents/seeds.py":
                continue
            tree = ast.parse(path.read_text())
            for fn in [tree, *(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef))]:
                name = getattr(fn, "name", "<module>")
                for node in ast.walk(fn):
                    call = (
                        isinstance(node, ast.Call)
                        and isinstance(node.func, ast.Attribute)
                        and node.func.attr in ("test", "open_test")
                        and isinstance(node.func.value, ast.Name)
                        and node.func.value.id == "SEEDS"
                    )
                    literal = (
                        isinstance(node, ast.Constant)
                        and type(node.value) is int
                        and lo <= node.value < hi
                    )
                    if call or literal:
                        found.add((rel, name))
    return found


def test_only_the_report_command_reads_the_test_block():
    """A static guard beside the run-time one (test_rl_results): no training, callback, sweep,
    export or shipping code names the test block; the final reports do (rl_results.report and
    report_shipped, and cells.cell after its shipping rule has run)."""
    readers = {(f, n) for f, n in _test_block_readers() if n != "<module>"}
    assert readers == {
        ("experiments/rl/rl_results.py", "report"),
        ("experiments/rl/rl_results.py", "report_shipped"),
        ("experiments/rl/cells.py", "cell"),
    }


def test_a_training_resets_its_envs_with_its_own_train_seeds(tmp_path, reset_seeds):
    """The first reset of run S's training envs uses 1000 S + i (agents.seeds), not SB3's model
    seed S + i (which runs S and S + 1 would share): the spy sees every seeded reset."""
    pytest.importorskip("stable_baselines3")
    from agents.seeds import SEEDS
    from agents.train import train

    seen = reset_seeds
    run = train(
        env="WedgeClutch-v1",
        out=str(tmp_path / "run"),
        seed=3,
        timesteps=256,
        eval_freq=10_000,
        curve_episodes=0,
        no_progress=True,
        hyperparams={"n_envs": 4, "n_steps": 64, "batch_size": 64},
    )
    train_seeds = sorted(s for s in seen if s in SEEDS.blocks["train"])
    # 3: SB3 seeds the action space with the model seed (no env stream); the envs 3000 + i
    assert train_seeds == [3, 3000, 3001, 3002, 3003], train_seeds
    assert run.record["train_seeds"] == [3000, 3003]
