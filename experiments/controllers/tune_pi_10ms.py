"""Tune the PI's gains for 10 ms decisions (:data:`~.sampled.GAINS_10MS`) on validation seeds.

``python -m experiments.controllers.tune_pi_10ms`` runs a small grid (``kp``, ``ki``, ``kd`` as
multiples of the 1 ms gains, ``lead``) of :class:`~.sampled.SampledPI` over every benchmark
scenario (with the benchmark's sensors) on seeds of the ``select`` block of :mod:`agents.seeds`
(validation, shared: never the benchmark's own seeds) and prints the mean RMSE per setting, best
first (a terminated episode counts its RMSE as the metric scores it). The fill's settings are
those of :data:`~.sampled.GAINS_10MS` (chosen after the gains, on a grid of their own).
"""

from __future__ import annotations

import argparse
import itertools
import sys

import numpy as np

from wedge_env.baselines import PIController
from wedge_env.rollout import run_episode

from ..benchmark.scenarios import SCENARIOS, SENSORS, with_sensors
from .sampled import FILL_KEYS, GAINS_10MS, SampledPI

#: first seed of the ``select`` block (agents.seeds: validation, 5,000,000 .. 5,999,999)
SELECT_SEED0 = 5_000_000
KP_X = (0.5, 1.0, 1.5)
KI_X = (0.5, 1.0, 2.0)
KD_X = (0.5, 1.0)
LEADS = (5, 10)


def score(gains: dict[str, float], seeds: list[int], steps: int = 10) -> float:
    """Mean RMSE [%] of the sampled PI with ``gains`` over every scenario and ``seeds``."""
    out = []
    for sc in SCENARIOS.values():
        sc = with_sensors(sc, SENSORS)
        env = sc.make_env(steps)
        p = sc.nominal_params()
        g = {**{k: GAINS_10MS[k] for k in FILL_KEYS}, **gains}  # (the fill: GAINS_10MS's)
        lead = int(g.pop("lead"))
        ctrl = SampledPI(p, 5.0, dt=steps * 1e-3, steps=steps, lead=lead, **g)
        for seed in seeds:
            out.append(run_episode(env, ctrl, seed).metrics.rmse_pct)
        env.close()
    return float(np.mean(out))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.controllers.tune_pi_10ms")
    ap.add_argument("--seeds", type=int, default=2, help="validation seeds per scenario")
    args = ap.parse_args(argv)
    if not 1 <= args.seeds <= 100:
        print(f"{ap.prog}: error: --seeds must lie in 1..100, got {args.seeds}", file=sys.stderr)
        return 2
    seeds = [SELECT_SEED0 + k for k in range(args.seeds)]
    rows = []
    for kx, ix, dx, lead in itertools.product(KP_X, KI_X, KD_X, LEADS):
        g = {
            "kp": PIController.KP * kx,
            "ki": PIController.KI * ix,
            "kd": PIController.KD * dx,
            "lead": lead,
        }
        rows.append((score(g, seeds), g))
    for rmse, g in sorted(rows, key=lambda r: r[0]):
        print(f"{rmse:8.3f} %  kp={g['kp']:.4g} ki={g['ki']:.4g} kd={g['kd']:.4g} lead={g['lead']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
