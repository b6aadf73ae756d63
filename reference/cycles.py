"""Limit cycles of the surface's period in closed form (paper, section 4).

Sticking cycles (eqs. 16, 17): the block rides the plate with a constant offset lambda.
The symmetric sliding cycle (eqs. 18-21): the block never sticks; its friction flips at
every half period, where the relative velocity vanishes without a stick being possible.

Examples
--------
>>> c = SlidingCycle.of(Scenario.from_dimensionless(alpha=8.0, Omega=0.6, eta=0.5))
>>> c.exists
True
>>> round(c.phi, 6)
-1.510619
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .maps import g0
from .scenario import Scenario

__all__ = ["SlidingCycle", "sticking_offset_bound"]


def sticking_offset_bound(*, alpha: ArrayLike, Omega: ArrayLike) -> NDArray[np.float64]:
    """Largest |lambda| of a sticking cycle x / x_s = alpha sin(Omega tau) + lambda (eq. 17).

    The cycles (eq. 16) exist for |lambda| <= 1 - alpha |1 - Omega^2|; a negative bound
    means there is none (alpha above f0, eq. 9).
    """
    Omega, alpha = np.asarray(Omega, float), np.asarray(alpha, float)
    return 1.0 - alpha * np.abs(1.0 - Omega**2)


@dataclass(frozen=True)
class SlidingCycle:
    """The symmetric sliding limit cycle of one surface period (eqs. 18-21).

    In the cycle's own time tau' (tau' = 0 where x = 0 at relative rest) the plate is at
    alpha sin(Omega tau' + phi) and, over the first half period, the block follows eq. 19,

        xi(tau') = eta (1 - cos tau') - eta K sin tau',  K = sin(pi/Omega) / (1 + cos(pi/Omega)),

    with friction +F_k (negative relative velocity); the second half mirrors it,
    xi(tau' + pi/Omega) = -xi(tau'). The phase satisfies eq. 20,
    cos phi = -eta K / (alpha Omega), with sin phi < 0 so that the relative velocity
    leaves zero downward, and the cycle is possible when eq. 21 holds,
    |sin phi| >= eta / (alpha Omega^2), i.e. alpha >= g0(Omega, eta) (eq. 22).

    Attributes
    ----------
    alpha, Omega, eta : float
        The dimensionless groups.
    phi : float
        Phase of the plate at the cycle's start [rad] (NaN when eq. 20 has no solution).
    exists : bool
        Eqs. 20 and 21 hold (1/Omega not an odd integer, alpha >= g0).
    """

    alpha: float
    Omega: float
    eta: float
    phi: float
    exists: bool

    @classmethod
    def of(cls, scenario: Scenario) -> SlidingCycle:
        """The cycle of ``scenario``'s dimensionless groups."""
        return cls.from_groups(alpha=scenario.alpha, Omega=scenario.Omega, eta=scenario.eta)

    @classmethod
    def from_groups(cls, *, alpha: float, Omega: float, eta: float) -> SlidingCycle:
        """The cycle of the dimensionless groups alpha, Omega, eta."""
        Om = Omega
        k = _k(Om)
        cos_phi = -eta * k / (alpha * Om) if alpha > 0 else math.inf
        if not abs(cos_phi) <= 1.0:
            return cls(alpha, Om, eta, math.nan, False)
        phi = -math.acos(cos_phi)  # sin(phi) <= 0
        holds = bool(alpha >= g0(Omega=Om, eta=eta)) and abs(math.sin(phi)) >= eta / (alpha * Om**2)
        return cls(alpha, Om, eta, phi, holds)

    @property
    def half_period(self) -> float:
        """Half the surface period in tau units, pi / Omega."""
        return math.pi / self.Omega

    def start(self, scenario: Scenario) -> float:
        """The first time t >= 0 [s] at which the scenario's plate is at the cycle's start."""
        tau = (self.phi % (2.0 * math.pi)) / self.Omega
        return tau / scenario.omega_n

    def state(self, tau_cycle: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Dimensionless (xi, xi') on the cycle at cycle times ``tau_cycle`` (eq. 19 and its
        mirror image)."""
        tau = np.asarray(tau_cycle, float)
        h = self.half_period
        n = np.floor(tau / h)
        th = tau - n * h
        sign = np.where(n % 2 == 0, 1.0, -1.0)
        k = _k(self.Omega)
        xi = self.eta * (1.0 - np.cos(th)) - self.eta * k * np.sin(th)
        v = self.eta * np.sin(th) - self.eta * k * np.cos(th)
        return sign * xi, sign * v

    def initial_state(self, scenario: Scenario, t: float) -> tuple[float, float]:
        """SI state (x, v) on the cycle at the scenario's time ``t`` [s]."""
        tau_cycle = (t - self.start(scenario)) * scenario.omega_n
        xi, v = self.state(tau_cycle)
        return float(xi) * scenario.x_s, float(v) * scenario.x_s * scenario.omega_n


def _k(Omega: float) -> float:
    """K = sin(pi/Omega) / (1 + cos(pi/Omega)) = tan(pi / (2 Omega)) of eqs. 19-20."""
    c = math.cos(math.pi / Omega)
    return math.sin(math.pi / Omega) / (1.0 + c) if 1.0 + c > 0.0 else math.inf
