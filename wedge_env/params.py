"""Physical parameters of the wedge clutch (docs/model.md, the paper's Table 2), derived quantities.

``WedgeClutchParams`` is the single source of truth: the simulator, the Gymnasium envs, the
vectorised env and the CasADi MPC all build their equations from one instance of it. Every
quantity derived from the parameters (wedge-side inertia and damping, contact angle, static
balance, equilibrium, self-reinforcement ratio, critical angle, slip-model coefficients, force
per motor radian, home release guard) is a method or property here, written once.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

#: Accepted range ``(low, high)`` of every field, both ends included, SI units (read-only).
#: Generous (about two to four decades around the defaults) but finite, so that no accepted
#: parameter set overflows a derived quantity and every mode's rates stay finite. They do not
#: make every corner cheap to simulate: the stiffest corners of this box have modes near 2e6
#: 1/s (the integrator bounds its own work per step). See the table in :class:`WedgeClutchParams`.
RANGES: Mapping[str, tuple[float, float]] = MappingProxyType(
    {
        "J_m": (1e-5, 1e-1),
        "J_wg": (1e-4, 1.0),
        "J_wb": (1e-4, 1.0),
        "M_wb": (1e-2, 100.0),
        "M_cp": (1e-2, 100.0),
        "K_t": (1e-3, 10.0),
        "c_m": (0.0, 1.0),
        "c_wg": (0.0, 1e3),
        "c_wb": (0.0, 1e3),
        "c_swb": (0.0, 1e4),
        "c_wp": (0.0, 1e4),
        "k_sc": (1e-1, 1e3),
        "k_wp": (1e4, 1e9),
        "n": (1.0, 1e3),
        "R_cp": (1e-2, 1.0),
        "S_wb0": (0.0, 5e-2),
        "F_rs": (0.0, 1e4),
        "alpha_deg": (0.05, 89.0),
        "mu_c": (0.0, 1.0),
        "mu_s": (0.0, 1.0),
        "slip_speed": (-1e4, 1e4),
        # the driveline, mu-v curve and pack temperature (docs/model.md, "Friction that
        # changes during an engagement"); the defaults switch them off
        "J_d": (0.0, 1e3),
        "c_d": (0.0, 1e3),
        "n_faces": (1.0, 32.0),
        "dmu_v": (-0.5, 0.5),
        "omega_v": (0.1, 1e4),
        "dmu_dT": (-1e-2, 1e-2),
        "C_th": (1.0, 1e6),
        "h_th": (0.0, 1e5),
        "T_amb": (200.0, 700.0),
        "T_0": (200.0, 1000.0),
    }
)

#: fields of the varying-friction model (docs/model.md): all but these are the paper's
FRICTION_MODEL_FIELDS = (
    "J_d",
    "c_d",
    "n_faces",
    "dmu_v",
    "omega_v",
    "dmu_dT",
    "C_th",
    "h_th",
    "T_amb",
    "T_0",
)

#: smallest accepted slip inertia ``J_w + e t R^2 M_cp`` as a share of ``J_w`` (both slip signs)
MIN_SLIP_INERTIA = 0.1

#: largest current magnitude [A] that :func:`check_current` accepts (the motors here run at 5 A)
CURRENT_LIMIT = 1e3


def _real(value: Any, name: str) -> float:
    """``value`` as a finite float, or ``ValueError`` naming ``name`` (bools and strings are
    refused; numpy scalars such as ``np.float32`` and other real numbers are accepted)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out


def check_current(value: Any, name: str = "max_current", limit: float = CURRENT_LIMIT) -> float:
    """A current limit [A] as a float in ``(0, limit]``, or ``ValueError`` naming ``name``.

    For user-facing current limits such as the envs' ``max_current``: a huge value such as 1e300
    would otherwise overflow the scaled actions and flip signs silently.
    """
    out = _real(value, name)
    if not 0.0 < out <= limit:
        raise ValueError(f"{name} must lie in (0, {limit:g}] A, got {value!r}")
    return out


def _ratio(tan_alpha: Any, mu_c: Any, s: int) -> Any:
    return s * mu_c / (tan_alpha - s * mu_c)


def self_reinforcement_ratio(alpha_deg: Any, mu_c: Any, s: int = 1) -> Any:
    """Ratio of friction to actuation force ``s mu_c / (tan(alpha) - s mu_c)`` [-], eq. (3) for
    ``s = +1``, eq. (4) for ``s = -1``; elementwise over numpy arrays of ``alpha_deg`` [deg] and
    ``mu_c`` (a pole at ``alpha*``). :meth:`WedgeClutchParams.self_reinforcement_ratio` is the
    same formula for one parameter set."""
    return _ratio(np.tan(np.radians(alpha_deg)), mu_c, s)


def slip_stable(alpha_deg: Any, mu_c: Any) -> Any:
    """Whether the reinforcing slip model (s = +1) is stable, ``tan(alpha) > mu_c``,
    elementwise over numpy arrays (the line of the paper's Fig. 4);
    :attr:`WedgeClutchParams.slip_stable` for one parameter set."""
    return np.tan(np.radians(alpha_deg)) > mu_c


@dataclass(frozen=True)
class WedgeClutchParams:
    """Parameters of the wedge clutch actuator, SI units (angles in rad except ``alpha_deg``).

    Field names are fixed by docs/model.md. Construction validates every value and raises a
    ``ValueError`` naming the offending field and its range; any real number is accepted
    (``int``, ``np.float32``, ...) and stored as a ``float``. Accepted ranges (:data:`RANGES`,
    both ends included):

    ============  =========  ===============  ===================================
    field         default    range            unit
    ============  =========  ===============  ===================================
    J_m           4e-4       [1e-5, 0.1]      kg m^2
    J_wg          3.6e-3     [1e-4, 1]        kg m^2
    J_wb          8.2e-3     [1e-4, 1]        kg m^2
    M_wb          0.87       [1e-2, 100]      kg
    M_cp          0.75       [1e-2, 100]      kg
    K_t           0.105      [1e-3, 10]       N m/A
    c_m           8e-5       [0, 1]           N m s/rad
    c_wg          9.5        [0, 1e3]         N m s/rad
    c_wb          10         [0, 1e3]         N m s/rad
    c_swb         120        [0, 1e4]         N s/m
    c_wp          100        [0, 1e4]         N s/m
    k_sc          20         [0.1, 1e3]       N m/rad
    k_wp          1.3e7      [1e4, 1e9]       N/m
    n             164        [1, 1e3]         -
    R_cp          0.105      [1e-2, 1]        m
    S_wb0         2e-3       [0, 0.05]        m
    F_rs          200        [0, 1e4]         N
    alpha_deg     10         [0.05, 89]       deg
    mu_c          0.12       [0, 1]           -
    mu_s          0.15       [0, 1], >= mu_c  -
    slip_speed    100        [-1e4, 1e4]      rad/s
    J_d           0 (off)    [0, 1e3]         kg m^2
    c_d           0          [0, 1e3]         N m s/rad
    n_faces       1          [1, 32]          -
    dmu_v         0 (off)    [-0.5, 0.5]      -
    omega_v       50         [0.1, 1e4]       rad/s
    dmu_dT        0 (off)    [-1e-2, 1e-2]    1/K
    C_th          500        [1, 1e6]         J/K
    h_th          10         [0, 1e5]         W/K
    T_amb         353.15     [200, 700]       K
    T_0           353.15     [200, 1000]      K
    ============  =========  ===============  ===================================

    The last ten fields are the varying-friction model of docs/model.md (a driveline the clutch
    decelerates, a mu-v curve, a pack temperature); it is on when :attr:`friction_varies`
    (``J_d``, ``dmu_v`` or ``dmu_dT`` non-zero), else the plant is the paper's, bit for bit.

    Beyond the fields, the slip inertia :meth:`slip_inertia` must stay at least
    :data:`MIN_SLIP_INERTIA` times ``J_w`` for both slip signs.
    """

    J_m: float = 4e-4  #: motor rotor inertia [kg m^2]
    J_wg: float = 3.6e-3  #: worm shaft + worm gear inertia, referred to the gear [kg m^2]
    J_wb: float = 8.2e-3  #: wedge block inertia [kg m^2]
    M_wb: float = 0.87  #: wedge block mass [kg]
    M_cp: float = 0.75  #: clutch plates mass [kg]
    K_t: float = 0.105  #: motor torque constant [N m/A]
    c_m: float = 8e-5  #: motor damping [N m s/rad]
    c_wg: float = 9.5  #: worm gear damping [N m s/rad]
    c_wb: float = 10.0  #: wedge rotational damping [N m s/rad]
    c_swb: float = 120.0  #: wedge axial damping [N s/m]
    c_wp: float = 100.0  #: plate axial damping [N s/m]
    k_sc: float = 20.0  #: shaft connector stiffness [N m/rad]
    k_wp: float = 1.3e7  #: wave plate stiffness [N/m]
    n: float = 164.0  #: worm ratio [-]
    R_cp: float = 0.105  #: equivalent plate radius [m]
    S_wb0: float = 2e-3  #: clearance [m]
    F_rs: float = 200.0  #: return spring force, constant [N]
    alpha_deg: float = 10.0  #: wedge angle [deg]
    mu_c: float = 0.12  #: dynamic (Coulomb) friction coefficient [-]
    mu_s: float = 0.15  #: static friction coefficient [-]
    slip_speed: float = 100.0  #: friction plate speed relative to the housing [rad/s]
    #: driveline inertia on the friction plate's side [kg m^2]; 0 = off (slip speed held)
    J_d: float = 0.0
    c_d: float = 0.0  #: driveline drag [N m s/rad]
    n_faces: float = 1.0  #: friction faces of the pack that brake the driveline [-]
    dmu_v: float = 0.0  #: mu at zero slip minus mu at high slip (mu-v curve) [-]
    omega_v: float = 50.0  #: decay speed of the mu-v curve [rad/s]
    dmu_dT: float = 0.0  #: friction change per kelvin of pack temperature [1/K]
    C_th: float = 500.0  #: heat capacity of the clutch pack [J/K]
    h_th: float = 10.0  #: cooling conductance, pack to oil [W/K]
    T_amb: float = 353.15  #: oil (ambient) temperature [K]
    T_0: float = 353.15  #: pack temperature at the episode start [K]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            name = f"WedgeClutchParams.{f.name}"
            value = _real(getattr(self, f.name), name)
            lo, hi = RANGES[f.name]
            if not lo <= value <= hi:
                raise ValueError(f"{name} must lie in [{lo:g}, {hi:g}], got {value!r}")
            object.__setattr__(self, f.name, value)
        if self.mu_s < self.mu_c:
            raise ValueError(
                f"WedgeClutchParams.mu_s ({self.mu_s}) must be >= mu_c ({self.mu_c}): "
                "static friction cannot be below dynamic friction"
            )
        # with varying friction mu sweeps [0, 1] (clipped): the slip inertia must hold for all
        mus = (self.mu_c, 0.0, 1.0) if self.friction_varies else (self.mu_c,)
        for s, mu in ((s, mu) for s in (1, -1) for mu in mus):
            if not self._slip_inertia(s, mu) >= MIN_SLIP_INERTIA * self.J_w:
                raise ValueError(
                    f"WedgeClutchParams: the slip inertia J_w + e t R^2 M_cp (s={s:+d}, "
                    f"mu={mu:g}) is {self._slip_inertia(s, mu):.3g} kg m^2, below "
                    f"{MIN_SLIP_INERTIA:g} J_w: M_cp, R_cp, mu_c and alpha_deg make the plate's "
                    "reflected mass cancel the wedge's inertia (the contact problem is ill-posed)"
                )

    # ----------------------------------------------------------------- construction helpers
    def replace(self, **changes: Any) -> WedgeClutchParams:
        """A copy with some fields changed (validated); unknown names raise ``ValueError``."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown WedgeClutchParams field(s): {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def with_changes(self, **changes: Any) -> WedgeClutchParams:
        """:meth:`replace` with the friction rule: a new ``mu_c`` raises ``mu_s`` to
        ``max(mu_s, mu_c)`` unless ``mu_s`` is given (static friction is never below sliding)."""
        if "mu_c" in changes and "mu_s" not in changes:
            changes["mu_s"] = max(self.mu_s, changes["mu_c"])
        return self.replace(**changes)

    def to_dict(self) -> dict[str, float]:
        """All fields as a plain dict."""
        return dataclasses.asdict(self)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    # ----------------------------------------------------------------- derived quantities
    @property
    def alpha(self) -> float:
        """Wedge angle [rad]."""
        return math.radians(self.alpha_deg)

    @property
    def tan_alpha(self) -> float:
        return math.tan(self.alpha)

    @property
    def critical_angle(self) -> float:
        """Critical wedge angle ``alpha* = arctan(mu_c)`` [rad]: slip model unstable below it."""
        return math.atan(self.mu_c)

    @property
    def critical_angle_deg(self) -> float:
        """Critical wedge angle [deg]."""
        return math.degrees(self.critical_angle)

    @property
    def J_w(self) -> float:
        """Wedge-side inertia ``J_wg + J_wb + M_wb R^2 t^2`` [kg m^2]."""
        t = self.tan_alpha
        return self.J_wg + self.J_wb + self.M_wb * self.R_cp**2 * t**2

    @property
    def c_w(self) -> float:
        """Wedge-side damping ``c_wg + c_wb + c_swb R^2 t^2`` [N m s/rad]."""
        t = self.tan_alpha
        return self.c_wg + self.c_wb + self.c_swb * self.R_cp**2 * t**2

    @property
    def theta_contact(self) -> float:
        """Wedge angle at which the clearance closes ``S_wb0 / (R t)`` [rad]."""
        return self.S_wb0 / (self.R_cp * self.tan_alpha)

    def e(self, s: int = 1) -> float:
        """Effective wedge factor ``tan(alpha) - s mu_c`` for slip sign ``s`` [-]."""
        return self.tan_alpha - s * self.mu_c

    def self_reinforcement_ratio(self, s: int = 1) -> float:
        """Ratio of friction to actuation force, eq. (3) for ``s=+1``, eq. (4) for ``s=-1`` [-]."""
        return _ratio(self.tan_alpha, self.mu_c, s)

    @property
    def slip_stable(self) -> bool:
        """Whether the reinforcing slip model (s=+1) is stable: ``tan(alpha) > mu_c``."""
        return self.tan_alpha > self.mu_c

    def slip_inertia(self, s: int = 1) -> float:
        """Inertia ``J = J_w + e t R^2 M_cp`` of the slip model with the plate eliminated
        (docs/model.md; the paper's (26) with (14) corrected) [kg m^2]."""
        return self.J_w + self.e(s) * self.tan_alpha * self.R_cp**2 * self.M_cp

    def _slip_inertia(self, s: int, mu: float) -> float:
        t = self.tan_alpha
        return self.J_w + (t - s * mu) * t * self.R_cp**2 * self.M_cp

    # ----------------------------------------------------------------- varying friction
    @property
    def friction_varies(self) -> bool:
        """Whether the varying-friction model of docs/model.md is on: a driveline (``J_d``
        > 0), a mu-v curve (``dmu_v``) or a temperature term (``dmu_dT``)."""
        return self.J_d > 0.0 or self.dmu_v != 0.0 or self.dmu_dT != 0.0

    def friction(self, slip_speed: Any, temperature: Any) -> Any:
        """Dynamic friction ``mu(omega_s, T) = mu_c + dmu_v exp(-|omega_s| / omega_v) +
        dmu_dT (T - T_amb)``, clipped to [0, 1] [-] (docs/model.md); elementwise."""
        mu = (
            self.mu_c
            + self.dmu_v * np.exp(-np.abs(slip_speed) / self.omega_v)
            + self.dmu_dT * (np.asarray(temperature, dtype=float) - self.T_amb)
        )
        out = np.clip(mu, 0.0, 1.0)
        return float(out) if out.ndim == 0 else out

    def critical_angle_deg_at(self, slip_speed: Any, temperature: Any) -> Any:
        """``alpha* = arctan(mu(omega_s, T))`` [deg] at a slip speed [rad/s] and pack
        temperature [K]; elementwise."""
        out = np.degrees(np.arctan(self.friction(slip_speed, temperature)))
        return float(out) if np.ndim(out) == 0 else out

    def slip_stable_at(self, slip_speed: Any, temperature: Any) -> Any:
        """Whether the reinforcing slip model is stable at that slip speed and temperature,
        ``tan(alpha) > mu(omega_s, T)``; elementwise."""
        out = self.tan_alpha > self.friction(slip_speed, temperature)
        return bool(out) if np.ndim(out) == 0 else out

    def held(
        self, slip_speed: float, temperature: float, plate_speed: float | None = None
    ) -> WedgeClutchParams:
        """The paper's plant over one step with the friction held (docs/model.md): ``mu_c`` =
        ``mu(slip_speed, temperature)``, ``mu_s`` raised to at least that, ``slip_speed`` =
        ``plate_speed`` (default ``slip_speed``), the varying-friction model off. Itself when
        the model is off."""
        if not self.friction_varies:
            return self
        mu = self.friction(slip_speed, temperature)
        return dataclasses.replace(
            self,
            mu_c=mu,
            mu_s=max(self.mu_s, mu),
            slip_speed=float(slip_speed if plate_speed is None else plate_speed),
            J_d=0.0,
            dmu_v=0.0,
            dmu_dT=0.0,
        )

    def slip_damping(self, s: int = 1) -> float:
        """Damping ``c_w + e t R^2 c_wp`` of the slip model [N m s/rad]."""
        return self.c_w + self.e(s) * self.tan_alpha * self.R_cp**2 * self.c_wp

    def slip_stiffness(self, s: int = 1) -> float:
        """Stiffness ``n^2 k_sc + e t R^2 k_wp`` of the slip model [N m/rad]."""
        return self.n**2 * self.k_sc + self.e(s) * self.tan_alpha * self.R_cp**2 * self.k_wp

    @property
    def force_per_wedge_rad(self) -> float:
        """Clamp force per wedge radian in contact, plate quasi-static: ``k_wp R t`` [N/rad]."""
        return self.k_wp * self.R_cp * self.tan_alpha

    @property
    def force_per_motor_rad(self) -> float:
        """Clamp force per motor radian near contact ``dF/dtheta_m = k_wp R t / n`` [N/rad]
        (docs/task.md: about 1.5 kN/rad at 10 deg; the shaft twist is neglected)."""
        return self.force_per_wedge_rad / self.n

    def wedge_angle_at_force(self, force: float) -> float:
        """Wedge angle [rad] at which the quasi-static plate holds ``force`` [N]:
        ``theta_contact + F / (k_wp R t)``."""
        return self.theta_contact + force / self.force_per_wedge_rad

    @property
    def release_torque(self) -> float:
        """Return-spring torque ``R t F_rs`` [N m] that the shaft must exceed to lift the wedge
        off its home stop."""
        return self.R_cp * self.tan_alpha * self.F_rs

    def release_margin(self, theta_m: float, theta_wb: float) -> float:
        """Net wedge torque at home ``n k_sc (theta_m - n theta_wb) - R t F_rs`` [N m]: the
        home mode's release guard (the wedge leaves its stop when it rises through 0)."""
        return self.n * self.k_sc * (theta_m - self.n * theta_wb) - self.release_torque

    @property
    def slip_sign(self) -> int:
        """Slip sign in steady engagement (wedge at rest): ``sign(slip_speed)``, +1 for 0."""
        return 1 if self.slip_speed >= 0.0 else -1

    def static_force(self, current: float, s: int = 1) -> float:
        """Static clamp force [N] in slip for a constant current [A]:
        ``n K_t I = R t F_rs + (t - s mu_c) R F_n`` (independent of ``k_wp``)."""
        t, R = self.tan_alpha, self.R_cp
        return (self.n * self.K_t * current - R * t * self.F_rs) / (self.e(s) * R)

    def equilibrium_current(self, force: float, s: int = 1) -> float:
        """Current [A] that holds clamp force ``force`` [N] in slip at rest (static balance)."""
        t, R = self.tan_alpha, self.R_cp
        return (R * t * self.F_rs + self.e(s) * R * force) / (self.n * self.K_t)

    def equilibrium_state(self, force: float, s: int = 1) -> tuple[list[float], float]:
        """State ``x`` [SI] and current [A] of the slip equilibrium holding ``force`` [N]."""
        t, R = self.tan_alpha, self.R_cp
        S_cp = force / self.k_wp
        theta_wb = (S_cp + self.S_wb0) / (R * t)
        current = self.equilibrium_current(force, s)
        theta_m = self.n * theta_wb + self.K_t * current / self.k_sc
        return [theta_m, 0.0, theta_wb, 0.0, S_cp, 0.0], current
