"""Learning curves of :mod:`agents.learnable_train` runs: held-out ``rmse_pct`` (mean and max over
the 20 held-out seeds) against env-steps (1 ms plant steps) and against wall time, one PNG.

``python -m agents.learnable_plot runs/l_wc0/log.csv --title WedgeClutch-v0 --out results/rl/x.png``
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


def read_log(path: str | Path) -> dict[str, list[float]]:
    """The columns of a ``log.csv`` as float lists."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no rows")
    return {k: [float(r[k]) for r in rows] for k in rows[0]}


def first_below(log: dict[str, list[float]], level: float = 5.0, key: str = "test_mean"):
    """(env_steps, wall_s) of the first evaluation with ``key`` <= ``level`` (None if never)."""
    for steps, wall, v in zip(log["env_steps"], log["wall_s"], log[key], strict=True):
        if v <= level:
            return int(steps), float(wall)
    return None


def plot(log: dict[str, list[float]], title: str, out: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, key, label in (
        (axes[0], "env_steps", "env-steps (1 ms plant steps)"),
        (axes[1], "wall_s", "wall time [s] (2 shared cores)"),
    ):
        x = log[key]
        ax.semilogy(x, log["test_mean"], "C0-", label="PPO from scratch: held-out mean")
        ax.semilogy(x, log["test_max"], "C0:", label="held-out max")
        ax.semilogy(x, log["val_mean"], "C1-", lw=0.8, label="validation mean (selects)")
        for lvl, ls in ((5.0, "--"), (2.0, "-.")):
            ax.axhline(lvl, color="k", ls=ls, lw=0.7)
        ax.set_xlabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("rmse_pct (TASK.md), 20 held-out seeds")
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("log")
    ap.add_argument("--title", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    log = read_log(args.log)
    print(plot(log, args.title, args.out), "first <= 5 %:", first_below(log))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
