"""The physical system: a block on a spring pressed onto a harmonically moving rough plate.

All quantities are SI. The dimensionless groups of the paper (section 3) are derived
properties, so a `Scenario` can be built either way and compared by value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Scenario"]

#: The wiper-blade cross-section of the paper, section 5 (after Bodai and Goda).
WIPER = {"mass": 4.7e-4, "stiffness": 200.0, "mu_s": 0.6, "load": 0.7, "gravity": 9.81}
WIPER_ETA = 2.0 / 3.0
WIPER_ALPHA = 111.4
WIPER_OMEGA = 0.007


def _require(name: str, value: float, ok: bool, expected: str) -> None:
    if not ok:
        raise ValueError(f"{name} must be {expected}, got {value!r}")


@dataclass(frozen=True)
class Scenario:
    """One stick-slip system, in SI units (paper, section 2 and Fig. 2).

    The block (``mass``) is tied to a fixed point by a spring (``stiffness``) and pressed
    onto the plate by gravity and the ``load`` P, so the normal force is N = m g + P. The
    plate moves as x_b(t) = A sin(omega_b t) with A = ``amplitude``. Static friction bound
    F_s = mu_s N, kinetic friction F_k = mu_k N.

    Parameters
    ----------
    mass, stiffness : float
        Block mass m [kg] and spring constant k [N/m]; finite and positive.
    mu_s, mu_k : float
        Static and kinetic friction coefficients, 0 <= mu_k <= mu_s, mu_s > 0.
    load : float
        Extra normal load P [N]; the normal force m g + P must be positive.
    amplitude : float
        Plate amplitude A [m], >= 0 (0 leaves the plate at rest).
    omega_b : float
        Plate angular frequency [rad/s], > 0.
    gravity : float
        Gravitational acceleration g [m/s^2], >= 0.

    Examples
    --------
    >>> s = Scenario.wiper()
    >>> round(s.alpha, 6), round(s.Omega, 6), round(s.eta, 6)
    (111.4, 0.007, 0.666667)
    >>> round(Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3).mu_k, 12)
    0.4
    """

    mass: float
    stiffness: float
    mu_s: float
    mu_k: float
    load: float
    amplitude: float
    omega_b: float
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{f.name} must be a real number, got {value!r}")
            _require(f.name, value, math.isfinite(value), "finite")
        _require("mass", self.mass, self.mass > 0, "> 0 kg")
        _require("stiffness", self.stiffness, self.stiffness > 0, "> 0 N/m")
        _require("mu_s", self.mu_s, self.mu_s > 0, "> 0")
        _require("mu_k", self.mu_k, self.mu_k >= 0, ">= 0")
        _require("mu_k", self.mu_k, self.mu_k <= self.mu_s, f"<= mu_s = {self.mu_s!r}")
        _require("amplitude", self.amplitude, self.amplitude >= 0, ">= 0 m")
        _require("omega_b", self.omega_b, self.omega_b > 0, "> 0 rad/s")
        _require("gravity", self.gravity, self.gravity >= 0, ">= 0 m/s^2")
        n = self.normal_force
        if not n > 0:
            raise ValueError(
                f"normal_force = mass*gravity + load must be > 0 N, got {n!r} "
                f"(mass={self.mass!r}, gravity={self.gravity!r}, load={self.load!r})"
            )

    # --- constructors -------------------------------------------------------------------

    @classmethod
    def from_dimensionless(
        cls,
        *,
        alpha: float,
        Omega: float,
        eta: float,
        mass: float = WIPER["mass"],
        stiffness: float = WIPER["stiffness"],
        mu_s: float = WIPER["mu_s"],
        load: float = WIPER["load"],
        gravity: float = WIPER["gravity"],
    ) -> Scenario:
        """Build the scenario with the paper's dimensionless groups (section 3).

        alpha = A / x_s, Omega = omega_b / omega_n, eta = mu_k / mu_s; the block, spring
        and load default to the paper's wiper blade (section 5).
        """
        for name, value in (("alpha", alpha), ("Omega", Omega), ("eta", eta)):
            _require(
                name,
                value,
                isinstance(value, int | float) and math.isfinite(value),
                "a finite number",
            )
        _require("alpha", alpha, alpha >= 0, ">= 0")
        _require("Omega", Omega, Omega > 0, "> 0")
        _require("eta", eta, 0 <= eta <= 1, "in [0, 1]")
        base = cls(mass, stiffness, mu_s, eta * mu_s, load, 0.0, 1.0, gravity)
        return replace(base, amplitude=alpha * base.x_s, omega_b=Omega * base.omega_n)

    @classmethod
    def wiper(cls) -> Scenario:
        """The paper's wiper-blade example (section 5): alpha = 111.4, Omega = 0.007."""
        return cls.from_dimensionless(alpha=WIPER_ALPHA, Omega=WIPER_OMEGA, eta=WIPER_ETA)

    def replace(self, **changes: float) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def initial_state(
        self, x0: float | None = None, v0: float | None = None, t0: float = 0.0
    ) -> tuple[float, float]:
        """The block's state at ``t0``; a missing part is taken from the plate.

        With both left out the block starts at relative rest on the plate point beneath
        it, x = x_b(t0), v = x_b'(t0) (stick offset lambda = 0).
        """
        for name, value in (("x0", x0), ("v0", v0), ("t0", t0)):
            if value is not None:
                _require(name, value, math.isfinite(value), "finite")
        x = float(self.plate_position(t0)) if x0 is None else float(x0)
        v = float(self.plate_velocity(t0)) if v0 is None else float(v0)
        return x, v

    # --- derived quantities -------------------------------------------------------------

    @property
    def normal_force(self) -> float:
        """N = m g + P [N]."""
        return self.mass * self.gravity + self.load

    @property
    def F_s(self) -> float:
        """Static friction bound F_s = mu_s N [N]."""
        return self.mu_s * self.normal_force

    @property
    def F_k(self) -> float:
        """Kinetic friction force F_k = mu_k N [N]."""
        return self.mu_k * self.normal_force

    @property
    def omega_n(self) -> float:
        """Natural angular frequency omega = sqrt(k/m) [rad/s]."""
        return math.sqrt(self.stiffness / self.mass)

    @property
    def period_n(self) -> float:
        """Natural period 2 pi / omega [s]."""
        return 2.0 * math.pi / self.omega_n

    @property
    def Omega(self) -> float:
        """Frequency ratio Omega = omega_b / omega."""
        return self.omega_b / self.omega_n

    @property
    def eta(self) -> float:
        """Friction ratio eta = mu_k / mu_s."""
        return self.mu_k / self.mu_s

    @property
    def x_s(self) -> float:
        """Static friction length x_s = F_s / k [m]: the unit of every position."""
        return self.F_s / self.stiffness

    @property
    def x_k(self) -> float:
        """Kinetic friction length x_k = eta x_s = F_k / k [m]."""
        return self.F_k / self.stiffness

    @property
    def alpha(self) -> float:
        """Dimensionless plate amplitude alpha = A / x_s."""
        return self.amplitude / self.x_s

    @property
    def period_b(self) -> float:
        """Plate period T_b = 2 pi / omega_b [s]."""
        return 2.0 * math.pi / self.omega_b

    def plate_position(self, t: ArrayLike) -> NDArray[np.float64]:
        """x_b(t) = A sin(omega_b t) [m]."""
        return self.amplitude * np.sin(self.omega_b * np.asarray(t, dtype=float))

    def plate_velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """x_b'(t) = A omega_b cos(omega_b t) [m/s]."""
        return self.amplitude * self.omega_b * np.cos(self.omega_b * np.asarray(t, dtype=float))
