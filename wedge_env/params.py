"""Physical parameters of the wedge clutch (MODEL.md, Table 2 of the paper) and derived quantities.

``WedgeClutchParams`` is the single source of truth: the simulator, the Gymnasium envs, the
vectorised env and the CasADi MPC all build their equations from one instance of it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class WedgeClutchParams:
    """Parameters of the wedge clutch actuator, SI units (angles in rad except ``alpha_deg``).

    Field names are fixed by MODEL.md. Construction validates every value and raises a
    ``ValueError`` naming the offending field.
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

    _POSITIVE = ("J_m", "J_wg", "J_wb", "M_wb", "M_cp", "K_t", "k_sc", "k_wp", "n", "R_cp")
    _NONNEGATIVE = ("c_m", "c_wg", "c_wb", "c_swb", "c_wp", "S_wb0", "F_rs", "mu_c", "mu_s")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"WedgeClutchParams.{f.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"WedgeClutchParams.{f.name} must be finite, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        for name in self._POSITIVE:
            if getattr(self, name) <= 0.0:
                raise ValueError(
                    f"WedgeClutchParams.{name} must be > 0, got {getattr(self, name)!r}"
                )
        for name in self._NONNEGATIVE:
            if getattr(self, name) < 0.0:
                raise ValueError(
                    f"WedgeClutchParams.{name} must be >= 0, got {getattr(self, name)!r}"
                )
        if not 0.0 < self.alpha_deg < 90.0:
            raise ValueError(
                f"WedgeClutchParams.alpha_deg must lie in (0, 90) deg, got {self.alpha_deg!r}"
            )
        if self.mu_s < self.mu_c:
            raise ValueError(
                f"WedgeClutchParams.mu_s ({self.mu_s}) must be >= mu_c ({self.mu_c}): "
                "static friction cannot be below dynamic friction"
            )

    # ----------------------------------------------------------------- construction helpers
    def replace(self, **changes: Any) -> WedgeClutchParams:
        """A copy with some fields changed (validated); unknown names raise ``ValueError``."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown WedgeClutchParams field(s): {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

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
        return s * self.mu_c / (self.tan_alpha - s * self.mu_c)

    @property
    def slip_stable(self) -> bool:
        """Whether the reinforcing slip model (s=+1) is stable: ``tan(alpha) > mu_c``."""
        return self.tan_alpha > self.mu_c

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
