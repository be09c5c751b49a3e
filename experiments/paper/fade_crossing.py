"""The critical angle along an episode of a fade id (issue 24): ``alpha*(t) = arctan(mu(t))``
against the wedge angle, with the moment of crossing marked, the clamp force against its
reference, and the slip speed and friction.

``python -m experiments.paper.fade_crossing --out docs/results/fade_crossing.png`` (the
committed figure: ``WedgeClutchFade-v1``'s 1 ms plant, seed 0, the fixed-gain PI baseline with
the id's nominal model); also ``wedge-env stability --env ID --episode PNG``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from wedge_env import stability
from wedge_env.baselines import PIController
from wedge_env.decision import plant_env
from wedge_env.registration import nominal_params


def episode_trace(env_id: str = "WedgeClutchFade-v1", seed: int = 0) -> dict[str, np.ndarray]:
    """One episode of the PI baseline (nominal model) on ``env_id``'s 1 ms plant: time [s],
    force and reference [N], slip speed [rad/s], temperature [K], friction, ``alpha*`` [deg],
    stability, and the crossing time [s] (NaN if none)."""
    p, max_current = nominal_params(env_id)
    env = plant_env(env_id)
    if not p.friction_varies:
        raise ValueError(f"{env_id} has constant friction: alpha* does not move in an episode")
    ctrl = PIController(p, max_current)
    ctrl.reset(seed)
    obs, info = env.reset(seed=seed)
    rows = []
    while True:
        rows.append(
            (info["t"], info["F_n"], info["reference"], info["slip_speed"], info["temperature"])
        )
        obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
        if term or trunc:
            rows.append(
                (info["t"], info["F_n"], info["reference"], info["slip_speed"], info["temperature"])
            )
            break
    t, F, ref, w, T = (np.array(c) for c in zip(*rows, strict=True))
    params = info["params"]
    crit, ok = stability.along_trajectory(params, w, T)
    cross = stability.first_crossing(t, crit, params.alpha_deg)
    return {
        "t": t,
        "F_n": F,
        "reference": ref,
        "slip_speed": w,
        "temperature": T,
        "mu": params.friction(w, T),
        "alpha_star_deg": crit,
        "slip_stable": ok,
        "alpha_deg": np.float64(params.alpha_deg),
        "crossing_s": np.float64(np.nan if cross is None else cross),
        "termination": np.array(info["termination"]),
    }


def plot(trace: dict[str, np.ndarray], path: str, title: str = "") -> None:
    """Three panels over time: alpha*(t) and alpha with the crossing marked; F_n and F_ref;
    slip speed and mu."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, cross = trace["t"], float(trace["crossing_s"])
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7.5, 7.5), sharex=True)
    a1.plot(t, trace["alpha_star_deg"], label="alpha*(t) = arctan(mu(omega_s, T))")
    a1.axhline(float(trace["alpha_deg"]), color="k", ls="--", label="wedge angle alpha")
    a1.fill_between(
        t,
        float(trace["alpha_deg"]),
        trace["alpha_star_deg"],
        where=~trace["slip_stable"],
        color="tab:red",
        alpha=0.25,
        label="slip model unstable",
    )
    for ax in (a1, a2, a3):
        if np.isfinite(cross):
            ax.axvline(cross, color="tab:red", lw=1)
    if np.isfinite(cross):
        a1.annotate(
            f"crossing t = {cross:.3f} s",
            (cross, float(trace["alpha_deg"])),
            xytext=(-150, 25),
            textcoords="offset points",
            arrowprops={"arrowstyle": "->"},
        )
    a1.set_ylabel("angle [deg]")
    a1.legend(loc="upper left", fontsize=8)
    a1.set_title(title or "critical angle along an episode")
    a2.plot(t, trace["reference"] / 1e3, "k--", lw=1, label="F_ref")
    a2.plot(t, trace["F_n"] / 1e3, label="F_n (PI baseline)")
    a2.set_ylabel("clamp force [kN]")
    a2.legend(loc="upper left", fontsize=8)
    a3.plot(t, trace["slip_speed"], label="slip speed omega_s [rad/s]")
    a3.set_ylabel("slip speed [rad/s]")
    b3 = a3.twinx()
    b3.plot(t, trace["mu"], color="tab:orange", label="mu")
    b3.set_ylabel("mu [-]")
    a3.set_xlabel("time [s]")
    a3.legend(loc="upper right", fontsize=8)
    for ax in (a1, a2, a3):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="alpha*(t) against alpha over a fade-id episode")
    ap.add_argument("--env", default="WedgeClutchFade-v1")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="docs/results/fade_crossing.png")
    args = ap.parse_args(argv)
    trace = episode_trace(args.env, args.seed)
    plot(trace, args.out, f"{args.env}, seed {args.seed}: alpha*(t) against alpha")
    cross = float(trace["crossing_s"])
    print(f"crossing at t = {cross:.3f} s; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
