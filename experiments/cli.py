"""``wedge-env``: the project's console script.

Subcommands: ``simulate`` (an open-loop run of the exact model), ``stability`` (eigenvalues,
critical angle, verdict), ``evaluate`` (a controller on an env id over seeds), ``benchmark``
(:mod:`experiments.benchmark.main`), ``train`` (:mod:`agents.train`), ``reproduce``
(:mod:`experiments.paper.reproduce_paper`). ``wedge-env <command> --help`` for each. Bad arguments
and invalid parameters exit with code 2 and a message naming the culprit. Heavy modules
(casadi, torch) are imported only inside the subcommands that need them.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

PROG = "wedge-env"

#: subcommands handed to another module's ``main(argv)``: name -> (module, summary)
DELEGATED: dict[str, tuple[str, str]] = {
    "benchmark": ("experiments.benchmark.main", "benchmark the controllers (tables, plots)"),
    "sweep": (
        "experiments.rl.sweep",
        "train --algo over seeds x a hyperparameter grid (serial/process/ray)",
    ),
    "train": ("agents.train", "train an agent (PPO, SAC, TQC, RecurrentPPO) on an env id"),
    "reproduce": ("experiments.paper.reproduce_paper", "reproduce the paper's figures and table"),
}


# --------------------------------------------------------------------------- helpers
class _Parser(argparse.ArgumentParser):
    """Argument errors as one line ``prog: error: message (see --help)``, exit code 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see --help)\n")


def _key_value(text: str) -> tuple[str, str]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    if not k.strip():
        raise argparse.ArgumentTypeError(f"empty name in {text!r}")
    return k.strip(), v.strip()


def _number(name: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{name} must be a number, got {text!r}") from None
    return value


def _value(text: str) -> Any:
    """A NAME=VALUE value: number, bool, None, or string."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if low == "none":
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _add_param_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--alpha", type=float, metavar="DEG", help="wedge angle alpha_deg [deg]")
    p.add_argument(
        "--mu-c",
        type=float,
        metavar="MU",
        help="dynamic friction mu_c (mu_s is raised to mu_c if it would be below)",
    )
    p.add_argument(
        "--param",
        action="append",
        type=_key_value,
        default=[],
        metavar="NAME=VALUE",
        help="any WedgeClutchParams field, repeatable (e.g. --param k_wp=1e7)",
    )


def _params(args: argparse.Namespace):
    """``WedgeClutchParams`` from ``--alpha``, ``--mu-c`` and ``--param`` (ValueError names the
    field)."""
    from wedge_env.params import WedgeClutchParams

    changes: dict[str, float] = {}
    for k, v in args.param:
        changes[k] = _number(f"--param {k}", v)
    if args.alpha is not None:
        changes["alpha_deg"] = args.alpha
    if args.mu_c is not None:
        changes["mu_c"] = args.mu_c
    return WedgeClutchParams().with_changes(**changes)


def _current_spec(text: str):
    """``3`` (constant from t = 0) or ``0:3,0.5:1`` ((t_start, amps) steps)."""
    if ":" not in text:
        return [(0.0, _number("--current", text))]
    steps = []
    for part in text.split(","):
        if ":" not in part:
            raise ValueError(f"--current step {part!r} must be T:AMPS")
        t, a = part.split(":", 1)
        steps.append((_number("--current step time", t), _number("--current step amps", a)))
    return steps


# --------------------------------------------------------------------------- simulate
def _cmd_simulate(args: argparse.Namespace) -> int:
    from wedge_env.simulate import simulate

    p = _params(args)
    if args.plot:
        _check_output_file("--plot", args.plot, PLOT_SUFFIXES)
    traj = simulate(
        p,
        _current_spec(args.current),
        args.t_end,
        args.dt,
        args.start,
        max_current=args.max_current,
    )
    print(
        f"alpha {p.alpha_deg:g} deg, mu_c {p.mu_c:g} (critical angle "
        f"{p.critical_angle_deg:.3f} deg, slip model {'stable' if p.slip_stable else 'UNSTABLE'})"
        f", current {args.current} A, {args.t_end:g} s at dt {args.dt:g} s, start {args.start}"
    )
    print("events:")
    if not traj.events:
        print("  (none)")
    for t, kind in traj.events:
        print(f"  t = {t:.6f} s  {kind}")
    F = traj.normal_force
    print(f"final: t = {traj.t[-1]:.4f} s, mode {traj.mode[-1]}, F_n = {F[-1]:.1f} N")
    print(f"peak F_n = {F.max():.1f} N at t = {traj.t[int(F.argmax())]:.4f} s")
    if args.plot:
        _plot_trajectory(traj, args.plot)
        print(f"plot written to {args.plot}")
    return 0


#: file types ``--plot`` writes (matplotlib picks the format from the suffix)
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def _check_output_file(option: str, path: str, suffixes: Sequence[str] | None = None) -> None:
    """ValueError naming ``option`` unless ``path`` is a file name that can be written."""
    import os

    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{option} {path}: is a directory; give a file name")
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise ValueError(f"{option} {path}: the file name must end in {', '.join(suffixes)}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{option} {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ValueError(f"{option} {path}: not writable")


def _plot_trajectory(traj, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(
        2, 1, figsize=(7, 4.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.2]}
    )
    a1.plot(traj.t, traj.normal_force / 1e3, "b-", lw=1.2)
    for t, kind in traj.events:
        a1.axvline(t, color="0.6", lw=0.6, ls=":")
        a1.text(t, 1.0, kind, rotation=90, fontsize=6, va="top", transform=a1.get_xaxis_transform())
    a1.set_ylabel("clamp force F_n [kN]")
    p = traj.params
    a1.set_title(f"alpha = {p.alpha_deg:g} deg, mu_c = {p.mu_c:g}", fontsize=9)
    a1.grid(alpha=0.3)
    a2.step(traj.t, traj.current, "k-", where="post", lw=1)
    a2.set_ylabel("current [A]")
    a2.set_xlabel("time [s]")
    a2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- stability
def _stability_params(args: argparse.Namespace):
    """The parameters of ``stability``: ``--env``'s nominal ones (or the defaults), then
    ``--alpha``, ``--mu-c`` and ``--param``."""
    if args.env is None:
        return _params(args)
    from wedge_env.registration import checked_env_id, nominal_params

    base, _ = nominal_params(checked_env_id(args.env, "wedge-env stability", "--env"))
    changes: dict[str, float] = {k: _number(f"--param {k}", v) for k, v in args.param}
    if args.alpha is not None:
        changes["alpha_deg"] = args.alpha
    if args.mu_c is not None:
        changes["mu_c"] = args.mu_c
    return base.with_changes(**changes)


def _state_stability(args: argparse.Namespace, p) -> Any:
    """Stability at the state ``--slip-speed`` / ``--temperature`` (varying friction): prints
    the state's friction and critical angle, returns the plant with that friction held."""
    from wedge_env import stability

    for name, value in (("--slip-speed", args.slip_speed), ("--temperature", args.temperature)):
        if value is not None and not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")
    if args.temperature is not None and args.temperature <= 0.0:
        raise ValueError(f"--temperature is in kelvin and must be > 0, got {args.temperature!r}")
    st = stability.state_stability(p, args.slip_speed, args.temperature, args.sign)
    print(
        f"state: slip speed omega_s = {st.slip_speed:g} rad/s, pack temperature T = "
        f"{st.temperature:g} K -> mu = {st.mu:.6f}"
    )
    side = "stable" if st.margin_deg > 0 else "self-locking"
    print(
        f"alpha* = arctan(mu) = {st.critical_angle_deg:.4f} deg against alpha = "
        f"{st.alpha_deg:g} deg: margin {st.margin_deg:+.4f} deg ({side})"
    )
    return p.held(st.slip_speed, st.temperature)


def _cmd_stability(args: argparse.Namespace) -> int:
    from wedge_env import stability

    p = _stability_params(args)
    state = p.friction_varies or args.slip_speed is not None or args.temperature is not None
    if args.episode is not None:
        if args.env is None:
            raise ValueError("--episode needs --env (an id whose friction varies)")
        from experiments.paper.fade_crossing import episode_trace, plot

        trace = episode_trace(args.env, args.seed)
        plot(trace, args.episode, f"{args.env}, seed {args.seed}: alpha*(t) against alpha")
        cross = float(trace["crossing_s"])
        when = f"crosses alpha at t = {cross:.3f} s" if math.isfinite(cross) else "never crosses"
        print(f"episode (seed {args.seed}, PI baseline): alpha*(t) {when}; wrote {args.episode}")
    if state:
        p = _state_stability(args, p)
    s = args.sign
    lam = stability.slip_eigenvalues(p, s)
    routh = stability.routh_array(p, s)
    ok = stability.stable(p, s)
    try:
        crit_num = stability.critical_angle(p.mu_c, base=p)
    except ValueError as exc:
        crit_num = float("nan")
        print(f"(numeric critical angle: {exc})")
    print(f"alpha = {p.alpha_deg:g} deg, mu_c = {p.mu_c:g}, slip sign s = {s:+d}")
    print(f"tan(alpha) = {p.tan_alpha:.6f}, tan(alpha) - s mu_c = {p.e(s):.6f}")
    print(
        f"self-reinforcement ratio (eq. {3 if s > 0 else 4}) = {p.self_reinforcement_ratio(s):.4f}"
    )
    print(
        f"critical angle: arctan(mu_c) = {p.critical_angle_deg:.6f} deg, "
        f"from the eigenvalues {crit_num:.6f} deg"
    )
    print("slip-model eigenvalues [1/s]:")
    for z in lam:
        print(f"  {z.real:+.6g} {z.imag:+.6g}j")
    a = ", ".join(f"{v:.4g}" for v in routh.coefficients)
    col = ", ".join(f"{v:.4g}" for v in routh.first_column)
    print(f"characteristic polynomial a0..a4: {a}")
    print(f"Routh first column (corrected a31): {col} -> {routh.sign_changes} RHP root(s)")
    if args.modes:
        print("per-mode eigenvalues (reduced coordinates) [1/s]:")
        for key, vals in stability.mode_eigenvalues(p, reduced=True).items():
            txt = ", ".join(f"{z.real:+.4g}{z.imag:+.4g}j" for z in vals)
            print(f"  {key:6s} {txt}")
    verdict = "STABLE" if ok else "UNSTABLE (self-locking: the force runs away without control)"
    print(f"verdict: slip model {verdict}")
    return 0


# --------------------------------------------------------------------------- evaluate
def _plant(env_id: str, env_kwargs: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """``(id, kwargs)`` of the 1 ms sensors env every controller of ``evaluate`` runs on: the id
    itself for a 1 ms id; for a -v1 id its -v0 twin with the -v1 id's physics and sensors
    (:func:`wedge_env.decision.plant_env_kwargs`: the same episodes for the same seeds) as the
    kwargs that differ from the twin's, then ``env_kwargs``. ValueError for a kwarg that sets
    what an agent sees (``observation``, ``decision_steps``)."""
    import gymnasium as gym

    from wedge_env.decision import plant_env_kwargs

    for key in ("observation", "decision_steps"):
        if key in env_kwargs:
            raise ValueError(
                f"--env-kwarg {key}: evaluate runs every controller on the 1 ms sensors plant "
                f"of {env_id} (RL policies at their own decision period); leave it out"
            )
    kwargs = gym.spec(env_id).kwargs
    if kwargs.get("observation", "sensors") == "sensors" and kwargs.get("decision_steps", 1) == 1:
        return env_id, dict(env_kwargs)
    twin = env_id.replace("-v1", "-v0")
    if twin == env_id or twin not in gym.registry:
        raise ValueError(f"--env: {env_id} has no 1 ms twin id to run the controllers on")
    base = gym.spec(twin).kwargs
    missing = object()
    plant = {k: v for k, v in plant_env_kwargs(env_id).items() if base.get(k, missing) != v}
    return twin, {**plant, **env_kwargs}


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import wedge_env  # noqa: F401

    from .benchmark import main as bm
    from .controllers import build_controller, policy_name

    entry = gym.registry[args.env].entry_point if args.env in gym.registry else None
    if not (isinstance(entry, str) and entry.startswith("wedge_env")):
        ids = [k for k in gym.registry if k.startswith("WedgeClutch")]
        raise ValueError(f"--env: {args.env!r} is not a wedge-clutch env id; registered: {ids}")
    if args.controller not in bm.CONTROLLERS:
        raise ValueError(
            f"--controller: unknown controller {args.controller!r}; choose from "
            f"{', '.join(bm.CONTROLLERS)}"
        )
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    from .benchmark.presets import check_episodes

    check_episodes(args.seeds, "--seeds")  # before the list of seeds
    if args.seed0 < 0:
        raise ValueError(f"--seed0 must be >= 0, got {args.seed0}")
    if args.csv:
        _check_output_file("--csv", args.csv)
    variant = bm.CONTROLLERS[args.controller].variant
    policy = None
    if args.policy is not None:
        if variant is None:
            rl = [n for n, c in bm.CONTROLLERS.items() if c.variant is not None]
            raise ValueError(
                f"--policy: {args.controller} takes no policy (the RL controllers do: "
                f"{', '.join(rl)})"
            )
        from agents.policy import load_policy_spec

        policy = policy_name(variant, args.policy)
        try:
            load_policy_spec(policy)
        except (ValueError, FileNotFoundError) as exc:
            raise ValueError(f"--policy: {exc}") from None
    env_kwargs = {k: _value(v) for k, v in args.env_kwarg}
    model = {k: _number(f"--model {k}", v) for k, v in args.model} or None
    if model is not None:
        from wedge_env.params import WedgeClutchParams

        bm.override(WedgeClutchParams(), model)  # validate: ValueError names the field
    plant_id, plant_kwargs = _plant(args.env, env_kwargs)
    scenario = bm.Scenario("evaluate", plant_id, plant_kwargs, model, policy, "command line")
    env = scenario.make_env(bm.spec_of(args.controller).decision_steps)  # (its period)
    try:  # the controller fits the env (a policy its observation and period), else exit 2
        ctrl = build_controller(args.controller, env, scenario)
    except bm.Unavailable as exc:
        raise ValueError(f"--controller {args.controller}: {exc}") from None
    finally:
        env.close()
    used = getattr(ctrl, "policy_name", None)
    seeds = [args.seed0 + k for k in range(args.seeds)]
    notes: dict[str, str] = {}
    results = bm.run_sweep([scenario], [args.controller], seeds, False, notes)
    for key, reason in notes.items():
        print(f"{PROG} evaluate: {key}: {reason}", file=sys.stderr)
        return 1
    cols = (
        "seed",
        "alpha_deg",
        "mu_c",
        "rmse_pct",
        "rmse_n",
        "overshoot_pct",
        "settle_s",
        "effort",
        "termination",
        "compute_us_median",
        "compute_us_p99",
    )
    where = f"{args.env} {env_kwargs or ''}".rstrip()
    if plant_id != args.env:
        where += f" (its 1 ms sensors plant: {plant_id} with {plant_kwargs})"
    print(f"{args.controller}{f' (policy {used})' if used else ''} on {where}")
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in results:
        print("| " + " | ".join(_cell(r.row[c]) for c in cols) + " |")
    agg = bm.aggregate(results)[0]
    print(
        f"mean RMSE {agg['rmse_pct_mean']:.2f} % (std {agg['rmse_pct_std']:.2f}, "
        f"max {agg['rmse_pct_max']:.2f}), success {agg['success_rate']:.0%}, self-lock "
        f"{agg['self_lock_rate']:.0%}, overload {agg['overload_rate']:.0%}, compute "
        f"{agg['compute_us_median']:.1f} / {agg['compute_us_p99']:.1f} us (median / p99)"
    )
    if args.csv:
        bm.write_csv(Path(args.csv), [r.row for r in results])
        print(f"rows written to {args.csv}")
    return 0


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.4g}"
    return str(v)


# --------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog=PROG,
        description="Self-reinforcing wedge clutch: exact simulation, stability, Gymnasium "
        "envs, MPC and PPO.",
    )
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser(
        "simulate",
        help="open-loop run of the exact hybrid model",
        description="Simulate the clutch for a current profile; print the events and the force.",
    )
    _add_param_args(s)
    s.add_argument(
        "--current",
        default="3",
        help="constant current [A] (e.g. 3) or steps T:AMPS,... (e.g. 0:3,0.5:1); default 3",
    )
    s.add_argument(
        "--max-current",
        type=float,
        default=1e3,
        metavar="A",
        help="bound of |current| [A], as the envs' max_current (default and largest: 1000)",
    )
    s.add_argument(
        "--t-end", type=float, default=1.0, help="simulated time [s] (default 1, t-end/dt <= 1e6)"
    )
    s.add_argument("--dt", type=float, default=1e-3, help="output step [s] (default 1e-3)")
    s.add_argument("--start", choices=("home", "contact"), default="home")
    s.add_argument("--plot", metavar="PNG", help="write a plot of force and current")
    s.set_defaults(func=_cmd_simulate)

    s = sub.add_parser(
        "stability",
        help="slip-model eigenvalues, critical angle and verdict",
        description="Stability analysis of the slipping clutch (paper Section 4, corrected).",
    )
    _add_param_args(s)
    s.add_argument("--sign", type=int, choices=(1, -1), default=1, help="slip sign s (+1)")
    s.add_argument("--modes", action="store_true", help="also every mode's eigenvalues")
    s.add_argument("--env", metavar="ID", help="start from a registered id's nominal parameters")
    s.add_argument(
        "--slip-speed",
        type=float,
        metavar="RAD_S",
        help="the state's slip speed (varying friction: mu(omega_s, T); default slip_speed)",
    )
    s.add_argument(
        "--temperature", type=float, metavar="K", help="the state's pack temperature (T_0)"
    )
    s.add_argument(
        "--episode",
        metavar="PNG",
        help="plot alpha*(t) against alpha over an episode of --env (PI baseline)",
    )
    s.add_argument("--seed", type=int, default=0, help="the --episode seed (0)")
    s.set_defaults(func=_cmd_stability)

    s = sub.add_parser(
        "evaluate",
        help="a controller on an env id over seeds -> metrics table",
        description="Run one benchmark controller on seeded episodes of an env id.",
    )
    from .controllers import CONTROLLERS

    rl = [n for n, c in CONTROLLERS.items() if c.variant is not None]
    s.add_argument(
        "--controller",
        required=True,
        help=f"a controller of the benchmark's registry: {', '.join(CONTROLLERS)} (wedge-env "
        f"benchmark --list describes them; the RL ones, {', '.join(rl)}, take --policy)",
    )
    s.add_argument(
        "--env",
        default="WedgeClutch-v0",
        help="registered env id (-v0 or -v1: every controller runs on the id's 1 ms sensors "
        "plant, RL policies at their own decision period)",
    )
    s.add_argument("--seeds", type=int, default=5, help="number of episodes (default 5)")
    s.add_argument("--seed0", type=int, default=4_000_000, help="first seed (default 4000000)")
    s.add_argument(
        "--env-kwarg",
        action="append",
        type=_key_value,
        default=[],
        metavar="NAME=VALUE",
        help="env kwarg, repeatable (e.g. --env-kwarg alpha_deg=7.3)",
    )
    s.add_argument(
        "--model",
        action="append",
        type=_key_value,
        default=[],
        metavar="NAME=VALUE",
        help="model mismatch: fields of the model-based controllers' parameters that differ "
        "from the episode's true ones, repeatable (e.g. --model mu_c=0.12)",
    )
    s.add_argument(
        "--policy",
        help="policy of an RL controller: a shipped <variant>/<env-id> (plain/WedgeClutch-v1, "
        "sac/WedgeClutch-v1, residual/WedgeClutch-v0, ...), a bare env id (the controller's own "
        "variant) or a policy folder (default: the env's own if shipped and the angle is not "
        "overridden, else the randomised one); a policy that does not fit the env is refused",
    )
    s.add_argument("--csv", help="write the per-episode rows to this CSV")
    s.set_defaults(func=_cmd_evaluate)

    for name, (_module, summary) in DELEGATED.items():
        sub.add_parser(name, help=summary, add_help=False)
    return ap


def _delegate(name: str, argv: Sequence[str]) -> int:
    module, _ = DELEGATED[name]
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        hint = ': pip install "wedge-env[rl]"' if name == "train" else ""
        print(f"{PROG} {name}: {module} is not available ({exc}){hint}", file=sys.stderr)
        return 2 if hint else 1
    func: Callable = mod.main
    kwargs = {"prog": f"{PROG} {name}"}
    try:
        ret = func(list(argv), **kwargs)
    except SystemExit as exc:  # argparse inside the delegate
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return ret if isinstance(ret, int) else 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in DELEGATED:
        return _delegate(argv[0], argv[1:])
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.command is None:
        ap.print_help()
        return 2
    sub = next(a for a in ap._subparsers._group_actions if a.dest == "command")
    try:
        return args.func(args)
    except ValueError as exc:
        sub.choices[args.command].error(str(exc))
    except OverflowError as exc:  # a finite but absurd parameter (e.g. --param n=1e300)
        given = " ".join(
            [f"--param {k}={v}" for k, v in getattr(args, "param", [])]
            + [
                f"--{k.replace('_', '-')} {getattr(args, k)}"
                for k in ("alpha", "mu_c")
                if getattr(args, k, None) is not None
            ]
        )
        sub.choices[args.command].error(f"numerical overflow ({exc}) with {given or 'defaults'}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
