"""``MPCConfig``: the options of :class:`mpc.controller.MPCController` and their checks."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from wedge_env.params import WedgeClutchParams, check_current

from .model import NX
from .qp import NLP_SOLVERS, QP_SOLVERS

#: every ``MPCConfig.solver``: the QP path, IPOPT on the same QP, and the smoothed-contact NLP
SOLVERS = QP_SOLVERS + NLP_SOLVERS + ("ipopt-nlp",)

INFORMATION = ("oracle", "sensors")


@dataclass(frozen=True)
class MPCConfig:
    """Options of :class:`MPCController` (SI units; forces [N], currents [A], times [s])."""

    information: str = "oracle"  #: "oracle" (info["state"]) or "sensors" (observation + KF)
    #: "daqp", "qrqp", "osqp" (QP path), "ipopt" (the same QP via IPOPT) or "ipopt-nlp" (the
    #: smoothed-contact NLP of :mod:`mpc.nmpc` near and in contact, fill QP via IPOPT)
    solver: str = "daqp"
    params: WedgeClutchParams | None = None  #: model parameters; None: the episode's (info)
    horizon: int = 30  #: engaged horizon [steps of control_dt], at most the 50-step preview
    control_dt: float = 1e-3
    max_current: float = 5.0
    force_limit: float = 25e3
    force_margin: float = 0.9  #: soft upper force bound = force_margin * force_limit
    preload: float = 50.0  #: force held while the reference is below it [N]
    force_scale: float = 1e3  #: force unit of the QP [N]
    q_force: float = 100.0  #: weight of the force error [per force_scale^2]
    q_state: tuple[float, float, float, float] = (0.0, 1e-6, 0.0, 0.0)  #: state regularisation
    r_current: float = 0.01  #: weight of I - I_ss [1/A^2]
    r_rate: float = 0.0  #: weight of current moves [1/A^2]
    slack_weight: float = 1e4  #: quadratic penalty of the soft bounds (linear: 1/100 of it)
    con_steps: tuple[int, ...] | None = None  #: steps with force bounds (default 1,2,4,..,N)
    fill_dt: float = 0.01  #: step of the fill model [s]
    fill_horizon: int = 20  #: fill horizon [steps of fill_dt] (0.2 s: the whole braking)
    fill_overtravel: float = 0.1  #: fill target beyond contact, in motor angle [rad]
    q_fill: float = 100.0  #: weight of the wedge-angle error [per theta_contact^2]
    q_fill_state: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    r_fill: float = 1e-3  #: weight of the fill current [1/A^2]
    disturbance_gain: float = 0.05  #: per-step gain of the oracle disturbance filter (0: off)
    kf_q_std: tuple[float, ...] = (1e-6, 1e-3, 1e-7, 1e-4, 2e-3, 2.0)
    kf_r_std: tuple[float, float, float] = (2.0, 1e-4, 1e-2)
    max_iter: int | None = None  #: solver iteration limit (tiny values force failures)
    contact_smoothing: float = 50.0  #: smoothing width of the contact in "ipopt-nlp" [N]
    #: re-anchor the model's contact angle where the plate is first met (unknown geometry)
    adapt_contact: bool = True
    #: motor speed [rad/s] at which the fill target creeps on when it is reached without contact
    fill_creep_speed: float = 20.0
    #: in stick: the reference move [N] over the horizon that breaks the stick away
    stick_band: float = 20.0
    #: hysteresis [rad/s] of the relative wedge speed in the sensors' contact-mode estimate
    speed_band: float = 5e-3
    #: keep the tracking plan inside its slip (soft: the wedge does not pass the plate's speed)
    #: when the plate turns slower than guard_speed [rad/s] (else the wedge, engaged, cannot
    #: reach its speed: a turning plate leaves the QP as it was)
    mode_guard: bool = True
    guard_speed: float = 10.0
    #: soft bound [N] of the plan's overshoot past the reference in a slip that cannot return
    overshoot: float = 2.0
    #: a stick holds the current at least this fraction of the static cone's width inside it
    stick_margin: float = 0.1
    #: run the per-step CasADi functions (the QP step: vectors, daqp solve, bound check; the
    #: parameter EKF's step; the Kalman filter's update) as compiled C where a C compiler is
    #: at hand (:mod:`mpc.compiled`); False: through CasADi (the same actions)
    compile: bool = True
    #: sensors setting with a nominal model: hand over to the PI baseline for the rest of the
    #: episode when the loop has lost track (:data:`LOST_TRACK`), flagged in last_stats
    rescue: bool = True
    #: plant steps (of ``control_dt``) per call: the env's ``decision_steps``. 1: a decision
    #: every plant step. d > 1 (QP solvers): the plan holds its current over
    #: blocks of d steps (move blocking on the ``control_dt`` model), the filters run at
    #: ``control_dt`` on the decision's readings ``info["plant_sensors"]``; oracle setting:
    #: the true state at each decision, the disturbance observer over the d-step prediction
    decision_steps: int = 1

    def __post_init__(self) -> None:
        if self.information not in INFORMATION:
            raise ValueError(f"information must be one of {INFORMATION}, got {self.information!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.params is not None and not isinstance(self.params, WedgeClutchParams):
            raise ValueError("MPCConfig.params must be a WedgeClutchParams or None")
        _check_int("horizon", self.horizon, 1, 50)
        _check_int("fill_horizon", self.fill_horizon, 1, 1000)
        _check_int("decision_steps", self.decision_steps, 1, self.horizon)
        if self.decision_steps > 1 and self.solver == "ipopt-nlp":
            raise ValueError("MPCConfig.decision_steps > 1 needs a QP solver, not 'ipopt-nlp'")
        if self.max_iter is not None:
            _check_int("max_iter", self.max_iter, 1, 10**9)
        if self.con_steps is not None:
            if not isinstance(self.con_steps, tuple | list) or not self.con_steps:
                raise ValueError(
                    f"MPCConfig.con_steps must be a non-empty tuple or None, got {self.con_steps!r}"
                )
            for k in self.con_steps:
                _check_int("con_steps", k, 1, self.horizon)
        check_current(self.max_current, "MPCConfig.max_current")
        for name, lo, hi, closed in _REAL_FIELDS:
            _check_real(name, getattr(self, name), lo, hi, closed)
        for name, size in (("q_state", NX), ("q_fill_state", NX), ("kf_q_std", NX + 2)):
            _check_vector(name, getattr(self, name), size, positive=False)
        _check_vector("kf_r_std", self.kf_r_std, 3, positive=True)
        if not self.preload < self.force_margin * self.force_limit:
            raise ValueError(
                f"MPCConfig.preload ({self.preload} N) must be below force_margin * force_limit"
            )
        for name in ("adapt_contact", "mode_guard", "compile", "rescue"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise ValueError(f"MPCConfig.{name} must be a bool, got {getattr(self, name)!r}")


#: real fields of MPCConfig: (name, low, high, closed at low); high is always included
_REAL_FIELDS = (
    ("control_dt", 0.0, 0.1, False),
    ("fill_dt", 0.0, 1.0, False),
    ("force_limit", 0.0, 1e7, False),
    ("force_margin", 0.0, 1.0, False),
    ("preload", 0.0, 1e7, True),
    ("force_scale", 0.0, 1e7, False),
    ("q_force", 0.0, 1e12, False),
    ("r_current", 0.0, 1e12, False),
    ("r_rate", 0.0, 1e12, True),
    ("slack_weight", 0.0, 1e12, False),
    ("fill_overtravel", 0.0, 1e3, True),
    ("q_fill", 0.0, 1e12, False),
    ("r_fill", 0.0, 1e12, False),
    ("disturbance_gain", 0.0, 1.0, True),
    ("contact_smoothing", 0.0, 1e6, False),
    ("fill_creep_speed", 0.0, 1e4, True),
    ("stick_band", 0.0, 1e7, True),
    ("speed_band", 0.0, 1e4, True),
    ("overshoot", 0.0, 1e7, True),
    ("stick_margin", 0.0, 0.5, True),
    ("guard_speed", 0.0, 1e4, True),
)


def _check_real(name: str, value: Any, lo: float, hi: float, closed: bool) -> None:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
    ok = ok and math.isfinite(value) and (lo <= value if closed else lo < value) and value <= hi
    if not ok:
        left = "[" if closed else "("
        raise ValueError(
            f"MPCConfig.{name} must be a finite number in {left}{lo:g}, {hi:g}], got {value!r}"
        )


def _check_int(name: str, value: Any, lo: int, hi: int) -> None:
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise ValueError(f"MPCConfig.{name} must be an integer in {lo}..{hi}, got {value!r}")
    if not lo <= value <= hi:
        raise ValueError(f"MPCConfig.{name} must lie in {lo}..{hi}, got {value!r}")


def _check_vector(name: str, value: Any, size: int, positive: bool) -> None:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"MPCConfig.{name} must be {size} numbers, got {value!r}") from exc
    bad = v.shape != (size,) or not np.all(np.isfinite(v))
    bad = bad or (np.any(v <= 0) if positive else np.any(v < 0))
    if bad:
        sign = "> 0" if positive else ">= 0"
        raise ValueError(f"MPCConfig.{name} must be {size} finite numbers {sign}, got {value!r}")
