"""Periodic orbits found by shooting: Newton's method on the Poincare map, P^p(s) = s.

The Poincare map P advances a section state s -- the motion at t0 + n T_b, one surface
period T_b apart -- by one period with the exact solver's kernel. A periodic orbit of p
surface periods is a fixed point of P^p; `find_orbit` finds it by Newton's method from a
candidate section (a section of a transient, a closed-form cycle), with the Jacobian by
central differences on the exact map (`reference._shooting_kernel`), and validates it by
re-solving the orbit exactly: it repeats to ``tol``. Its Floquet multipliers (the
eigenvalues of the Jacobian of P^p) say whether it is stable.

A stick forgets the velocity (the block rides the plate, eq. 5): a section inside a stick
is one number (the stick's offset lam, eq. 7) and Newton runs on it; an orbit that sticks
somewhere has a multiplier 0.

Examples
--------
The stick-slip cycle of alpha = 3, Omega = 0.5, eta = 2/3 (one stick per period):

>>> s = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)
>>> orbit = find_orbit(s)
>>> orbit.period_multiple, orbit.events, orbit.regime, orbit.stable
(1, {'slip': 1, 'stick': 1, 'reversal': 1}, 'stick-slip', True)
>>> float(abs(orbit.multipliers[1]))  # the stick forgets the velocity
0.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import _shooting_kernel
from .scenario import Scenario
from .solver import initial_phase
from .trajectory import STICK

__all__ = ["Orbit", "continue_orbit", "find_orbit"]

#: Event kinds per orbit, in the order of the kernel's counters.
EVENT_KINDS = ("slip", "stick", "reversal")


@dataclass(frozen=True)
class Orbit:
    """A periodic orbit of the exact motion, through a section at ``t0`` (mod T_b).

    Attributes
    ----------
    scenario : Scenario
    t0 : float
        Time of the section [s]; the orbit passes through the state below at t0 + n p T_b.
    stuck : bool
        The block sticks at the section (then ``v`` is the plate's velocity).
    xi, v : float
        Dimensionless section state, x / x_s and x' / (x_s omega).
    period_multiple : int
        The orbit's smallest period in surface periods, p.
    events : dict
        Events per orbit (p periods) by kind: ``slip``, ``stick``, ``reversal``.
    multipliers : ndarray of complex, shape (2,)
        Floquet multipliers (eigenvalues of the Jacobian of P^p), largest modulus first;
        the second is 0 for an orbit that sticks (a stick forgets the velocity).
    stable : bool
        Every multiplier lies inside the unit circle -- or, for a continuous stick, on it
        along lam only: its neighbours are sticking cycles too (eq. 16), neutrally stable.
    residual : float
        |P^p(s) - s| (|dxi| + |dxi'|) of the exact re-solve.
    stick_fraction : float
        Share of the orbit spent sticking.
    margin : float
        Smallest | |f| - eta | at the orbit's zeros of the relative velocity (f the
        friction needed to stick there, eq. 15): how far its stick-or-reverse decisions
        are from going the other way (inf without one).
    """

    scenario: Scenario
    t0: float
    stuck: bool
    xi: float
    v: float
    period_multiple: int
    events: dict[str, int]
    multipliers: NDArray[np.complex128]
    stable: bool
    residual: float
    stick_fraction: float
    margin: float

    @classmethod
    def from_kernel(cls, scenario: Scenario, t0: float, out: NDArray[np.float64]) -> Orbit:
        """The orbit `reference._shooting_kernel.shoot` wrote into ``out``."""
        p = int(out[3])
        mu = np.array([complex(out[4], out[5]), complex(out[6], out[7])])
        events = {kind: int(out[9 + k]) for k, kind in enumerate(EVENT_KINDS)}
        stuck = bool(out[0])
        sticking = stuck and not any(events.values())
        stable = bool(np.abs(mu).max() < 1.0 or sticking)
        frac = float(out[12] / (p * 2.0 * math.pi / scenario.Omega))
        return cls(scenario, t0, stuck, float(out[1]), float(out[2]), p, events, mu, stable,
                   float(out[8]), frac, float(out[13]))  # fmt: skip

    @property
    def regime(self) -> str:
        """``stick`` (stuck throughout), ``slide`` (never stuck) or ``stick-slip``."""
        if self.stuck and not any(self.events.values()):
            return "stick"
        return "slide" if self.events["stick"] == 0 else "stick-slip"

    @property
    def reversals_per_period(self) -> float:
        """Reversals per surface period (2 on the symmetric sliding cycle, eqs. 18-21)."""
        return self.events["reversal"] / self.period_multiple

    def initial_state(self) -> tuple[float, float | None]:
        """The section state in SI units as `reference.solve` takes it at ``t0``:
        (x0, v0), with v0 None (relative rest, a stick) where the block sticks."""
        s = self.scenario
        x0 = self.xi * s.x_s
        return x0, (None if self.stuck else self.v * s.x_s * s.omega_n)


def find_orbit(
    scenario: Scenario,
    *,
    x0: float | None = None,
    v0: float | None = None,
    t0: float = 0.0,
    multiple: int | None = None,
    max_multiple: int = 8,
    tol: float = 1e-10,
) -> Orbit | None:
    """The periodic orbit that Newton's method finds from the section state (x0, v0) at t0.

    Tries the period multiples p = 1, 2, ..., ``max_multiple`` in turn (or ``multiple``
    only) and returns the first orbit found, reduced to its smallest period.

    Parameters
    ----------
    scenario : Scenario
    x0, v0, t0 : float, optional
        The candidate section state, as for `reference.solve` (default: relative rest at
        x_b(t0); v0 None is relative rest, a stick where the static bound holds).
    multiple : int, optional
        The one period multiple to shoot for.
    max_multiple : int
        Largest multiple tried when ``multiple`` is not given.
    tol : float
        The orbit must repeat to ``tol (1 + alpha)`` (|dxi| + |dxi'|) when re-solved.

    Returns
    -------
    Orbit or None
        None when Newton's method converges to no orbit of those multiples.
    """
    for name, value in (("multiple", multiple), ("max_multiple", max_multiple)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                  or value < 1):  # fmt: skip
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a finite number > 0, got {tol!r}")
    x, v = scenario.initial_state(x0, v0, t0)
    kind, xi, vi, _, _ = initial_phase(scenario, x, v, t0, v0 is None)
    tau0 = t0 * scenario.omega_n
    out = np.zeros(_shooting_kernel.OUT_SIZE)
    for p in [multiple] if multiple is not None else range(1, max_multiple + 1):
        found = _shooting_kernel.shoot(
            scenario.alpha, scenario.Omega, scenario.eta, tau0, p, kind == STICK, xi, vi,
            tol * (1.0 + scenario.alpha), out,
        )  # fmt: skip
        if found == _shooting_kernel.FOUND:
            return Orbit.from_kernel(scenario, t0, out)
    return None


def continue_orbit(orbit: Orbit, scenario: Scenario, *, tol: float = 1e-10) -> Orbit | None:
    """The periodic orbit of ``scenario`` that Newton's method finds from ``orbit``, an
    orbit of a neighbouring system: natural-parameter continuation.

    The candidate is ``orbit``'s dimensionless section state (xi, xi', or the stick's
    offset where it sticks there) at the same phase of the surface period, and Newton
    shoots for ``orbit``'s period multiple only (`find_orbit`). Close enough in (Omega,
    alpha, eta), the orbit moves little and Newton converges to it; where the orbit ends
    (an event appears or vanishes on it, e.g. a reversal whose margin |f| - eta reaches
    zero) none is found.

    Parameters
    ----------
    orbit : Orbit
        An orbit of another scenario (`find_orbit`, `LongTerm.orbit`).
    scenario : Scenario
    tol : float
        As `find_orbit`'s: the orbit must repeat to ``tol (1 + alpha)`` when re-solved.

    Returns
    -------
    Orbit or None

    Examples
    --------
    The stick-slip cycle of alpha = 3, Omega = 0.5, eta = 2/3, continued to alpha = 3.1:

    >>> near = find_orbit(Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3))
    >>> s = Scenario.from_dimensionless(alpha=3.1, Omega=0.5, eta=2 / 3)
    >>> continue_orbit(near, s).regime
    'stick-slip'
    """
    old = orbit.scenario
    phase = math.fmod(orbit.t0 / old.period_b, 1.0)
    v0 = None if orbit.stuck else orbit.v * scenario.x_s * scenario.omega_n
    return find_orbit(
        scenario,
        x0=orbit.xi * scenario.x_s,
        v0=v0,
        t0=phase * scenario.period_b,
        multiple=orbit.period_multiple,
        tol=tol,
    )
