"""Reproduce the paper's figures with the corrected model of docs/model.md and set our numbers
beside the published ones.

Run: ``python -m experiments.paper.reproduce_paper --out results/paper [--quick]``.

Writes PNGs (Fig. 2, 4, 6, 9, 10, 11, 12 of the paper) and ``paper_comparison.md`` (a table of
the paper's numbers, ours, and why they differ) plus ``numbers.json`` into ``--out``.
``--quick`` uses coarser grids and shorter runs (for the tests); the numbers in the table that
come from simulations are then marked as quick.

Current profiles. Fig. 6: a 3 A step from rest at home. Fig. 9/10 and 11: "a step current of
3 A ... After 3.5 s, the command current reduces back to zero" (Section 5.3.1), i.e. 3 A on
[0, 3.5) s then 0 A, from rest at home, runs of 5 s. Fig. 12: from the contact position, 1 A
until 0.3 s, then the holding current ``I* = -0.660419 A`` (docs/model.md), and ``I* +- 1e-3 A``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wedge_env import WedgeClutchParams, simulate
from wedge_env import stability as st
from wedge_env.params import self_reinforcement_ratio, slip_stable
from wedge_env.simulate import Trajectory

P = WedgeClutchParams()
I_STAR = -0.660419  # A, holds 21,617 N at 6.5 deg (docs/model.md)
OVERLOAD = 25e3  # N, the envs' force limit, used to time the runaway
#: published numbers quoted in the table
PAPER = {"case_I_force": 1834.0, "fig9_force": 20000.0}


def _profile_step(t_off: float = 3.5, amps: float = 3.0) -> list[tuple[float, float]]:
    return [(0.0, amps), (t_off, 0.0)]


def _fmt(v: float, digits: int = 0) -> str:
    return f"{v:,.{digits}f}"


# ------------------------------------------------------------------------------- figures
def fig2(out: Path, plt: Any) -> dict[str, float]:
    """Self-reinforcement ratio vs wedge angle, eq. (3) (reinforcing) and eq. (4)."""
    alpha = np.linspace(1.0, 30.0, 2000)
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.2))
    for ax, ylim in zip(axes, ((-40.0, 40.0), (-1.5, 5.0)), strict=True):
        for mu, ls in ((0.10, ":"), (0.12, "-"), (0.14, "--")):
            t = np.tan(np.radians(alpha))
            r3 = self_reinforcement_ratio(alpha, mu, 1)
            r3[np.abs(t - mu) < 2e-3] = np.nan  # break the line at the pole
            ax.plot(alpha, r3, "C0", ls=ls, label=f"eq. (3), mu_c = {mu}")
            r4 = self_reinforcement_ratio(alpha, mu, -1)
            ax.plot(alpha, r4, "C1", ls=ls, label=f"eq. (4), mu_c = {mu}")
        ax.axvline(P.critical_angle_deg, color="k", lw=0.8)
        ax.set_ylim(*ylim)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel("wedge angle alpha [deg]")
        ax.grid(alpha=0.3)
    axes[0].text(P.critical_angle_deg + 0.4, 30, f"alpha* = {P.critical_angle_deg:.2f} deg")
    axes[0].set_ylabel("self-reinforcement ratio F_f / F_a [-]")
    axes[0].set_title("Fig. 2: self-reinforcement ratio")
    axes[1].set_title("zoom: eq. (4) (friction against the actuator)")
    axes[1].legend(fontsize=7, ncol=2, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "fig2_self_reinforcement.png", dpi=110)
    plt.close(fig)
    return {
        f"ratio_{a}".replace(".", "p"): P.replace(alpha_deg=a).self_reinforcement_ratio(1)
        for a in (10.0, 7.3, 6.5)
    } | {"ratio_eq4_10": P.self_reinforcement_ratio(-1)}


def fig4(out: Path, plt: Any, quick: bool) -> dict[str, float]:
    """Stable region in (alpha, mu_c) from the eigenvalues of the slip model."""
    n = 30 if quick else 121
    alpha = np.linspace(1.0, 20.0, n)
    mu = np.linspace(0.02, 0.35, n)
    grid = st.stability_map(alpha, mu)
    fig, ax = plt.subplots(figsize=(6.0, 4.6))
    ax.pcolormesh(
        alpha, mu, grid.astype(float), cmap="RdYlGn", vmin=-0.3, vmax=1.3, shading="nearest"
    )
    a = np.linspace(1.0, 20.0, 200)
    ax.plot(a, np.tan(np.radians(a)), "k", lw=1.5, label="mu_c = tan(alpha)")
    crossings = {mu_c: st.critical_angle(mu_c) for mu_c in (0.05, 0.12, 0.2, 0.3)}
    ax.plot(list(crossings.values()), list(crossings), "wo", mec="k", label="eigenvalue crossing")
    ax.text(14, 0.07, "stable", fontsize=12)
    ax.text(3, 0.27, "unstable (self-lock)", fontsize=12)
    ax.set_xlabel("wedge angle alpha [deg]")
    ax.set_ylabel("dynamic friction mu_c [-]")
    ax.set_title("Fig. 4: stable region of the slipping clutch (eigenvalues)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig4_stability_region.png", dpi=110)
    plt.close(fig)
    mismatch = int(np.sum(grid != slip_stable(alpha[None, :], mu[:, None])))
    err = max(abs(v - P.with_changes(mu_c=k).critical_angle_deg) for k, v in crossings.items())
    return {"fig4_grid_mismatch": mismatch, "crossing_max_error_deg": err}


def _mark_events(ax: Any, traj: Trajectory, kinds: Sequence[str] = ("contact", "separate")) -> None:
    for t, k in traj.events:
        if k in kinds:
            ax.axvline(t, color="0.5", lw=0.7, ls=":")


def fig6(out: Path, plt: Any) -> dict[str, float]:
    """Case I: 3 A step at 10 deg: motor speed, motor angle, clamp force."""
    traj = simulate(P, [(0.0, 3.0)], 1.0)
    fig, axes = plt.subplots(4, 1, figsize=(6.4, 8.0), sharex=True)
    axes[0].plot(traj.t, traj.current, "C3")
    axes[0].set_ylabel("current [A]")
    axes[1].plot(traj.t, traj.state[:, 1], "C0")
    axes[1].set_ylabel("motor speed [rad/s]")
    axes[2].plot(traj.t, traj.state[:, 0], "C0")
    axes[2].set_ylabel("motor angle [rad]")
    axes[3].plot(traj.t, traj.normal_force / 1e3, "C2", label="ours (docs/model.md)")
    axes[3].axhline(
        P.static_force(3.0) / 1e3,
        color="C2",
        ls="--",
        lw=0.8,
        label=f"static {_fmt(P.static_force(3.0))} N",
    )
    axes[3].plot(0.45, PAPER["case_I_force"] / 1e3, "kx", ms=9, label="paper: 1,834 N at 0.45 s")
    axes[3].set_ylabel("F_n [kN]")
    axes[3].set_xlabel("time [s]")
    axes[3].legend(fontsize=8)
    for ax in axes:
        _mark_events(ax, traj)
        ax.grid(alpha=0.3)
    axes[0].set_title("Fig. 6: 3 A step at 10 deg (dotted: contact / separation)")
    fig.tight_layout()
    fig.savefig(out / "fig6_step_3A.png", dpi=110)
    plt.close(fig)
    ev = {k: traj.event_times(k) for k in ("release", "contact", "separate")}
    return {
        "case_I_release_s": ev["release"][0],
        "case_I_contact_s": ev["contact"][0],
        "case_I_F_0p3": traj.force_at(0.3),
        "case_I_F_0p45": traj.force_at(0.45),
        "case_I_peak": float(traj.normal_force.max()),
        "case_I_separate_s": ev["separate"][0],
        "case_I_recontact_s": ev["contact"][1],
        "case_I_static": P.static_force(3.0),
        "current_for_1834N": P.equilibrium_current(PAPER["case_I_force"]),
    }


def fig9_10(out: Path, plt: Any, quick: bool) -> dict[str, float]:
    """Stable region: 3 A for 3.5 s then 0 A, at 7.3 deg (Fig. 9) and 7..10 deg (Fig. 10)."""
    t_end = 7.0
    dt = 2e-3 if quick else 1e-3
    angles = (7.0, 7.3, 8.0, 9.0, 10.0)
    runs = {a: simulate(P.replace(alpha_deg=a), _profile_step(), t_end, dt=dt) for a in angles}
    r = runs[7.3]
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True)
    axes[0].plot(r.t, r.current, "C3")
    axes[0].set_ylabel("current [A]")
    axes[1].plot(r.t, r.normal_force / 1e3, "C2", label="ours")
    static = P.replace(alpha_deg=7.3).static_force(3.0)
    axes[1].axhline(static / 1e3, color="C2", ls="--", lw=0.8, label=f"static {_fmt(static)} N")
    axes[1].axhline(PAPER["fig9_force"] / 1e3, color="k", ls=":", label="paper: about 20 kN")
    axes[1].set_ylabel("F_n [kN]")
    axes[1].set_xlabel("time [s]")
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].set_title("Fig. 9: alpha = 7.3 deg, mu_c = 0.12: 3 A, then 0 A after 3.5 s")
    fig.tight_layout()
    fig.savefig(out / "fig9_stable_7p3deg.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for i, a in enumerate(angles):
        ax.plot(runs[a].t, runs[a].normal_force / 1e3, f"C{i}", label=f"{a} deg")
        s = P.replace(alpha_deg=a).static_force(3.0)
        ax.axhline(s / 1e3, color=f"C{i}", ls="--", lw=0.6)
    ax.set_yscale("log")
    ax.set_ylim(1.0, 400.0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("F_n [kN] (log; dashed: static balance at 3 A)")
    ax.set_title("Fig. 10: stable angles 7 to 10 deg, same current")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / "fig10_angle_sweep.png", dpi=110)
    plt.close(fig)
    res: dict[str, float] = {}
    for a, traj in runs.items():
        key = str(a).replace(".", "p")
        res[f"sweep_F_3p4_{key}"] = traj.force_at(3.4)
        res[f"sweep_static_{key}"] = P.replace(alpha_deg=a).static_force(3.0)
        res[f"sweep_F_end_{key}"] = float(traj.normal_force[-1])
        t_sep = min((t for t, k in traj.events if k == "separate" and t > 3.5), default=t_end)
        res[f"sweep_F_max_after_off_{key}"] = float(traj.normal_force[traj.t > t_sep].max())
    return res


def fig11(out: Path, plt: Any, quick: bool) -> dict[str, float]:
    """Unstable region 6 to 6.8 deg: the force runs away (self-lock), also at 0 A."""
    angles = (6.0, 6.4, 6.8) if quick else (6.0, 6.2, 6.4, 6.6, 6.8)
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.4), sharey=True)
    res: dict[str, float] = {}
    for i, a in enumerate(angles):
        q = P.replace(alpha_deg=a)
        key = str(a).replace(".", "p")
        for ax, t_off, tag in ((axes[0], 3.5, "paper"), (axes[1], 0.35, "short")):
            traj = simulate(q, _profile_step(t_off), 5.0, stop_force=1e6)
            ax.plot(traj.t, traj.normal_force / 1e3, f"C{i}", label=f"{a} deg")
            above = np.flatnonzero(traj.normal_force > OVERLOAD)
            res[f"selflock_{tag}_t25k_{key}"] = float(traj.t[above[0]]) if above.size else math.nan
            res[f"selflock_{tag}_F_end_{key}"] = float(traj.normal_force[-1])
        res[f"selflock_lambda_{key}"] = st.max_real_part(q)
    for ax, t_off in zip(axes, (3.5, 0.35), strict=True):
        ax.axhline(OVERLOAD / 1e3, color="k", lw=0.7, ls=":", label="25 kN (env force limit)")
        ax.axvline(t_off, color="C3", lw=0.7, ls="--", label=f"current to 0 at {t_off} s")
        ax.set_yscale("log")
        ax.set_ylim(0.1, 1e3)
        ax.set_xlim(0.0, 5.0)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="lower right")
    axes[0].set_ylabel("F_n [kN] (log; runs stop at 1,000 kN)")
    axes[0].set_title("Fig. 11: 3 A, 0 A after 3.5 s (paper's profile)")
    axes[1].set_title("3 A, 0 A after 0.35 s: it keeps engaging at 0 A")
    fig.suptitle(f"self-lock below alpha* = {P.critical_angle_deg:.2f} deg", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "fig11_self_lock.png", dpi=110)
    plt.close(fig)
    return res


def fig12(out: Path, plt: Any, quick: bool) -> dict[str, float]:
    """Knife-edge holding current at 6.5 deg: I* and I* +- 1e-3 A after 1 A until 0.3 s."""
    q = P.replace(alpha_deg=6.5)
    t_end = 4.0 if quick else 6.0
    runs = {
        d: simulate(q, [(0.0, 1.0), (0.3, I_STAR + d)], t_end, start="contact", stop_force=1e5)
        for d in (0.0, 1e-3, -1e-3)
    }
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True)
    labels = {0.0: "I* = -0.660419 A", 1e-3: "I* + 1e-3 A", -1e-3: "I* - 1e-3 A"}
    for i, (d, traj) in enumerate(runs.items()):
        axes[0].plot(traj.t, traj.current, f"C{i}", label=labels[d])
        axes[1].plot(traj.t, traj.normal_force / 1e3, f"C{i}", label=labels[d])
    axes[1].axhline(21.617, color="k", lw=0.7, ls=":", label="equilibrium 21,617 N")
    axes[1].set_ylim(0.0, 40.0)
    axes[0].set_ylabel("current [A]")
    axes[1].set_ylabel("F_n [kN]")
    axes[1].set_xlabel("time [s]")
    axes[0].text(1.0, 0.3, "after 0.3 s the three currents differ by 1 mA", fontsize=8)
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].set_title("Fig. 12: unstable equilibrium at 6.5 deg (from contact)")
    fig.tight_layout()
    fig.savefig(out / "fig12_knife_edge.png", dpi=110)
    plt.close(fig)
    up, down = runs[1e-3], runs[-1e-3]
    above = np.flatnonzero(up.normal_force > OVERLOAD)
    zero = np.flatnonzero((down.normal_force == 0.0) & (down.t > 0.5))
    # the same run with Table 2's printed k_wp = 1.3e6 reaches far less force by 0.3 s
    low = simulate(q.replace(k_wp=1.3e6), [(0.0, 1.0)], 0.3, start="contact")
    return {
        "fig12_F_0p3": runs[0.0].force_at(0.3),
        "fig12_F_1": runs[0.0].force_at(1.0),
        "fig12_F_2": runs[0.0].force_at(2.0),
        "fig12_equilibrium_current_21617": q.equilibrium_current(21617.0),
        "fig12_up_t25k": float(up.t[above[0]]) if above.size else math.nan,
        "fig12_down_t0": float(down.t[zero[0]]) if zero.size else math.nan,
        "fig12_kwp_1p3e6_F_0p3": float(low.normal_force[-1]),
        "fig12_kwp_1p3e6_hold_current": q.equilibrium_current(float(low.normal_force[-1])),
        "fig12_lambda": st.max_real_part(q),
    }


# ------------------------------------------------------------------------------- table
def stability_numbers() -> dict[str, float]:
    lam10 = st.slip_eigenvalues(P)
    r10 = st.routh_array(P)
    t = P.tan_alpha
    # the paper's printed (14)-(16) and (26), kept to show the errors
    J_paper = P.J_wg + (1 + t**2) * P.J_wb - (P.mu_c - t) * t * P.R_cp**2 * P.M_cp
    return {
        "alpha_star_numeric": st.critical_angle(),
        "alpha_star_closed": P.critical_angle_deg,
        "lam10_fast_re": float(lam10[np.argmax(np.abs(lam10.imag))].real),
        "lam10_fast_im": float(np.abs(lam10.imag).max()),
        "lam10_slow_re": float(lam10[np.argmin(np.abs(lam10))].real),
        "lam10_slow_im": float(abs(lam10[np.argmin(np.abs(lam10))].imag)),
        "lam6p5": st.max_real_part(P.replace(alpha_deg=6.5)),
        "a31_corrected_10": r10.a31,
        "a31_paper_10": r10.a31_paper,
        "J_paper": J_paper,
        "J_ours": P.slip_inertia(1),
        "c_paper": P.c_wg + P.c_wb + t * P.R_cp * P.c_swb,
        "c_ours": P.slip_damping(1),
    }


def _model_rows(n: dict[str, float]) -> list[tuple[str, str, str, str]]:
    """Rows of the closed-form and linear-model quantities."""
    return [
        (
            "Critical angle alpha* (mu_c 0.12)",
            "arctan(mu_c) (Fig. 4 line, Sec. 4)",
            f"{n['alpha_star_numeric']:.7f} deg from the eigenvalues; "
            f"arctan: {n['alpha_star_closed']:.7f} deg",
            "Agrees: a4 is proportional to tan(alpha) - mu_c. Crossings for mu_c 0.05..0.3 "
            f"within {n['crossing_max_error_deg']:.1e} deg; Fig. 4 grid vs the line: "
            f"{n['fig4_grid_mismatch']} mismatches.",
        ),
        (
            "Self-reinforcement ratio (3) at 10 / 7.3 / 6.5 deg",
            "Fig. 2 (curve only)",
            f"{n['ratio_10p0']:.4f} / {n['ratio_7p3']:.3f} / {n['ratio_6p5']:.3f}; "
            f"eq. (4) at 10 deg: {n['ratio_eq4_10']:.4f}",
            "Same formulas (3)/(4).",
        ),
        (
            "Routh a31 at 10 deg",
            f"printed (29): {n['a31_paper_10']:.6e}",
            f"{n['a31_corrected_10']:.6e} = a3 - a1 a4 / a21",
            "Known paper error: (29) adds a1 a4/a21 instead of subtracting it (sign error). "
            "With our parameters both are positive, so the stability conclusion is unchanged.",
        ),
        (
            "Slip inertia J and damping of (26) at 10 deg",
            f"J = {n['J_paper']:.5f} kg m^2, c = {n['c_paper']:.3f} (units mixed)",
            f"J = {n['J_ours']:.5f} kg m^2, c = {n['c_ours']:.3f} N m s/rad",
            "Known paper errors (14)-(16): (1+tan^2) J_wb should be J_wb + M_wb R^2 tan^2 and "
            "c_swb needs R^2 tan^2 (not R tan); (24) has k_sc where k_wp is meant.",
        ),
        (
            "Slip eigenvalues at 10 / 6.5 deg",
            "not given",
            f"{n['lam10_fast_re']:.2f} +- {n['lam10_fast_im']:.2f}i, "
            f"{n['lam10_slow_re']:.5f} +- {n['lam10_slow_im']:.4f}i / "
            f"one real +{n['lam6p5']:.5f} 1/s",
            "docs/model.md acceptance values.",
        ),
    ]


def _case_i_rows(n: dict[str, float]) -> list[tuple[str, str, str, str]]:
    """Rows of Case I (Fig. 6): the 3 A step at 10 deg."""
    return [
        (
            "Case I (Fig. 6): F_n at 0.45 s after a 3 A step, 10 deg",
            "1,834 N",
            f"{_fmt(n['case_I_F_0p45'])} N (peak {_fmt(n['case_I_peak'])} N); "
            f"static balance at 3 A: {_fmt(n['case_I_static'])} N",
            "The published value contradicts the paper's own static balance "
            "n K_t I = R t F_rs + (t - mu_c) R F_n, which gives "
            f"{_fmt(n['case_I_static'])} N at 3 A for any k_wp; "
            f"1,834 N would need {n['current_for_1834N']:.3f} A. Our run overshoots the "
            "balance (motor inertia behind the soft shaft, slow mode "
            f"{n['lam10_slow_re']:.1f} +- {n['lam10_slow_im']:.1f}i) and settles to it.",
        ),
        (
            "Case I events",
            "filling phase, then contact (no times given)",
            f"release {n['case_I_release_s'] * 1e3:.2f} ms, contact {n['case_I_contact_s']:.5f} s,"
            f" separation {n['case_I_separate_s']:.4f} s, re-contact "
            f"{n['case_I_recontact_s']:.4f} s; F_n(0.3 s) = {_fmt(n['case_I_F_0p3'])} N",
            "Home mode and separation are not in the paper (docs/model.md modes).",
        ),
    ]


def _stable_region_rows(n: dict[str, float], q: str) -> list[tuple[str, str, str, str]]:
    """Rows of Fig. 9 and 10 (stable angles); ``q`` marks a quick run."""
    return [
        (
            "Fig. 9: plateau at 7.3 deg, 3 A",
            "about 20,000 N",
            f"{_fmt(n['sweep_F_3p4_7p3'])} N at 3.4 s{q}; static "
            f"{_fmt(n['sweep_static_7p3'])} N; after 0 A: {_fmt(n['sweep_F_end_7p3'])} N at "
            f"7 s (one brief re-contact, at most {_fmt(n['sweep_F_max_after_off_7p3'])} N)",
            "Same contradiction as Case I: the static balance gives "
            f"{_fmt(n['sweep_static_7p3'])} N at 3 A (the ratio to the paper's about 20 kN, "
            f"{n['sweep_static_7p3'] / PAPER['fig9_force']:.1f}, is not the "
            f"{n['case_I_static'] / PAPER['case_I_force']:.1f} of Case I, so no "
            "single unit slip explains both). Back at 0 A the clutch releases: stable. The "
            "brief re-contact comes from the nearly undamped motor rotor (c_m) swinging on "
            "the shaft connector after the current is cut.",
        ),
        (
            "Fig. 10: plateau vs angle (3 A, at 3.4 s)",
            "larger force at smaller angle",
            "; ".join(
                f"{a} deg: {_fmt(n['sweep_F_3p4_' + k])} N"
                for a, k in (("7", "7p0"), ("8", "8p0"), ("9", "9p0"), ("10", "10p0"))
            )
            + q,
            "Same trend (the ratio (3) grows towards alpha*); every run oscillates about its "
            f"static balance (dashed), e.g. 7 deg: {_fmt(n['sweep_static_7p0'])} N, and "
            "releases at 0 A.",
        ),
    ]


def _self_lock_rows(n: dict[str, float], q: str) -> list[tuple[str, str, str, str]]:
    """Rows of Fig. 11 and 12 (below the critical angle)."""
    return [
        (
            "Fig. 11: self-lock 6 to 6.8 deg, 3 A",
            "F_n grows without bound, also after the current returns to 0 at 3.5 s",
            "3 A, 0 A after 3.5 s: 25 kN at "
            + ", ".join(
                f"{v:.2f} s ({k.split('_')[-1].replace('p', '.')} deg)"
                for k, v in n.items()
                if k.startswith("selflock_paper_t25k_")
            )
            + "; 0 A after 0.35 s: F_n at 5 s "
            + ", ".join(
                f"{_fmt(v / 1e3)} kN ({k.split('_')[-1].replace('p', '.')} deg)"
                for k, v in n.items()
                if k.startswith("selflock_short_F_end_")
            ),
            "Same behaviour: one real unstable eigenvalue (e.g. "
            f"+{n['selflock_lambda_6p0']:.2f} 1/s at 6 deg). With the corrected plate "
            "stiffness the force passes 25 kN long before 3.5 s, so the second panel cuts the "
            "current at 0.35 s: the wedge keeps engaging with no current (1,000 kN = run "
            "stopped).",
        ),
        (
            "Fig. 12: knife-edge current at 6.5 deg",
            "a negative current holds a steady force; a small change runs away or drops to 0",
            f"I* = {I_STAR} A holds {_fmt(21617)} N (balance: "
            f"{n['fig12_equilibrium_current_21617']:.6f} A); F_n {_fmt(n['fig12_F_0p3'])} N at "
            f"0.3 s, {_fmt(n['fig12_F_1'])} N at 1 s, {_fmt(n['fig12_F_2'])} N at 2 s; "
            f"I*+1e-3 A: 25 kN at {n['fig12_up_t25k']:.2f} s; I*-1e-3 A: 0 N at "
            f"{n['fig12_down_t0']:.2f} s{q}",
            "Same behaviour (unstable eigenvalue "
            f"+{n['fig12_lambda']:.3f} 1/s). Table 2's printed k_wp = 1.3 x 10e6 read as "
            f"1.3e6 gives only {_fmt(n['fig12_kwp_1p3e6_F_0p3'])} N at 0.3 s, held by a "
            f"positive {n['fig12_kwp_1p3e6_hold_current']:.3f} A: the negative holding current "
            "of Fig. 12 needs k_wp = 1.3e7 (docs/model.md). A more negative current (more pull) "
            "drops the force, a less negative one runs away.",
        ),
    ]


def _units_rows() -> list[tuple[str, str, str, str]]:
    """Rows of the paper's unit and notation errors."""
    return [
        (
            "Units in Table 2",
            "F_rs = 200 Nm; k_wp = 1.3 x 10e6 N/m",
            "F_rs = 200 N (a force); k_wp = 1.3e7 N/m",
            "Known paper errors (units, notation); eq. (8) theta_wp means theta_wg; (22) "
            "S_cp = S_wb contradicts (18)/(26): S_cp = S_wb - S_wb0.",
        ),
    ]


def table(num: dict[str, float], quick: bool) -> str:
    """The markdown comparison table of the numbers from :func:`main`."""
    q = " (quick run)" if quick else ""
    n = num
    rows = (
        _model_rows(n)
        + _case_i_rows(n)
        + _stable_region_rows(n, q)
        + _self_lock_rows(n, q)
        + _units_rows()
    )
    head = "| quantity | paper | ours | why they differ |\n|---|---|---|---|\n"
    body = "".join(f"| {a} | {b} | {c} | {d} |\n" for a, b, c, d in rows)
    intro = (
        "# Paper reproduction: our numbers beside the paper's\n\n"
        "Model: docs/model.md (the paper's Sections 3-4 with its errors corrected), parameters of "
        "Table 2 with k_wp = 1.3e7 N/m, exact hybrid simulation (`wedge_env.simulate`, "
        "1 ms grid). Current profiles: Fig. 6 a 3 A step from home; Fig. 9-11 3 A until 3.5 s "
        "then 0 A (Section 5.3.1), from home; Fig. 12 from the contact position, 1 A until "
        "0.3 s then I* (or I* +- 1e-3 A).\n\n"
    )
    return intro + head + body


def main(argv: Sequence[str] | None = None, prog: str = "reproduce_paper") -> int:
    ap = argparse.ArgumentParser(
        prog=prog, description="Reproduce the paper's figures (docs/model.md model)"
    )
    ap.add_argument("--out", type=Path, default=Path("results/paper"), help="output folder")
    ap.add_argument("--quick", action="store_true", help="coarse grids and short runs")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from tqdm import tqdm

    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a file in the way, or a place that cannot hold a folder
        print(f"{prog}: error: --out {out}: cannot create ({exc.strerror or exc})", file=sys.stderr)
        return 2
    steps = [
        ("Fig. 2", lambda: fig2(out, plt)),
        ("Fig. 4", lambda: fig4(out, plt, args.quick)),
        ("Fig. 6", lambda: fig6(out, plt)),
        ("Fig. 9/10", lambda: fig9_10(out, plt, args.quick)),
        ("Fig. 11", lambda: fig11(out, plt, args.quick)),
        ("Fig. 12", lambda: fig12(out, plt, args.quick)),
        ("stability", stability_numbers),
    ]
    numbers: dict[str, float] = {}
    for _name, fn in tqdm(steps, desc="reproduce_paper", unit="fig"):
        numbers |= fn()
    (out / "numbers.json").write_text(json.dumps(numbers, indent=1, sort_keys=True))
    text = table(numbers, args.quick)
    (out / "paper_comparison.md").write_text(text)
    print(text)
    print(f"wrote {len(list(out.glob('*.png')))} PNGs, paper_comparison.md, numbers.json to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
