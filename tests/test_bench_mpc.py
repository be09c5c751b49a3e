"""experiments.speed.bench_mpc: its summary rows, the adaptive targets' verdict and the speed-table
rows it writes (the README's speed table is made from them)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from experiments.speed import bench_mpc


def _episode(solve_us: float, n: int = 100) -> dict:
    t = np.full(n, solve_us * 1e-6)
    t[-2:] *= 10  # two slow steps in 100: the p99 and max see them, the median not
    return {
        "solve": t,
        "cpu": t.copy(),
        "act": 2 * t,
        "act_cpu": 2 * t,
        "phase": np.array(["fill"] * 10 + ["track"] * (n - 10)),
        "iters": np.full(n, -1),
        "fallbacks": 0,
        "rmse_pct": 0.2,
        "termination": "",
        "build_s": 0.1,
    }


def test_speed_rows_replace_their_own_rows_only(tmp_path):
    rows = [
        bench_mpc.summarise("daqp", [_episode(150.0)]),
        bench_mpc.summarise("ipopt", [_episode(6000.0)]),
        bench_mpc.summarise("adaptive", [_episode(320.0)]),
        bench_mpc.summarise("adaptive-ipopt", [_episode(6400.0)]),
    ]
    assert rows[0]["med"] == pytest.approx(150.0) and rows[0]["p99"] == pytest.approx(1500.0)
    new = bench_mpc.speed_rows(rows, (0.5, 0.7), "python -m experiments.speed.bench_mpc --seeds 1")
    assert [r["what"] for r in new] == [
        bench_mpc.SPEED_ROWS["daqp"],
        bench_mpc.SPEED_ROWS["adaptive"],
    ]
    assert new[0]["ours"].startswith("150 us median wall") and new[0]["ratio"] == "40.0x faster"
    assert new[1]["ratio"] == (
        "solve 20.0x faster (act targets 100 us: missed / 300 us: missed / 1000 us: missed)"
    )
    # the adaptive row reports the whole act (CPU) and its deadline misses beside the solve
    assert new[1]["ours"].startswith("act CPU 640 / 6400 / 6400 us median / p99 / max")
    assert "misses 2 at 1 ms and 0 at 10 ms (100 steps)" in new[1]["ours"]
    assert "(load 0.5-0.7)" in new[1]["measured"]
    assert [r["key"] for r in new] == ["bench_mpc:daqp", "bench_mpc:adaptive"]
    path = tmp_path / "speed.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["what", "ours", "reference", "ratio", "measured", "key"])
        w.writerow(["other bench", "1 s", "2 s", "2x", "then", "bench_other:x"])
        w.writerow([bench_mpc.SPEED_ROWS["daqp"], "old", "old", "old", "old", "bench_mpc:daqp"])
    bench_mpc.update_speed_csv(path, new)
    got = list(csv.DictReader(path.open(newline="")))
    assert [r["what"] for r in got] == ["other bench", *(r["what"] for r in new)]
    assert got[0]["ours"] == "1 s" and got[1] == new[0] and got[2] == new[1]
    text = bench_mpc.report(rows, 1, (0.5, 0.7), 3.0)
    assert "act CPU median 640 us (target <= 100: missed)" in text
    assert "act CPU max 6400 us (target <= 1000: missed)" in text
    assert "deadline misses 2 at 1 ms and 0 at 10 ms" in text
    assert "| adaptive | 1 | 100 | 640 | 6400 | 6400 | 320 / 3200 |" in text
