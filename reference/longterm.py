"""Long-term response: follow the motion at the surface period and find its limit cycle.

The state is sampled once per surface period T_b (a Poincare section). When the section
repeats with some period multiple p, the motion has settled onto a periodic orbit, and the
phases inside the last p periods name the regime: continuous stick, continuous slide or
stick-slip (paper, section 4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import _kernel
from .scenario import Scenario
from .solver import initial_phase

__all__ = ["REGIMES", "LongTerm", "long_term"]

#: The regimes `long_term` can return.
REGIMES = ("stick", "slide", "stick-slip", "not settled")


@dataclass(frozen=True)
class LongTerm:
    """The long-term response of one initial state.

    Attributes
    ----------
    regime : {"stick", "slide", "stick-slip", "not settled"}
    period_multiple : int
        Period of the orbit in surface periods (0 when not settled).
    settled_after : int
        Number of surface periods of transient before the orbit (-1 when not settled).
    stick_fraction : float
        Fraction of the orbit spent sticking (of the last period when not settled).
    sections : ndarray, shape (n + 1, 2)
        Dimensionless state (x / x_s, x' / (x_s omega)) at t0 + n T_b.
    """

    regime: str
    period_multiple: int
    settled_after: int
    stick_fraction: float
    sections: NDArray[np.float64]


def long_term(
    scenario: Scenario,
    *,
    x0: float | None = None,
    v0: float | None = None,
    t0: float = 0.0,
    max_periods: int = 50,
    max_multiple: int = 8,
    tol: float = 1e-9,
) -> LongTerm:
    """Classify the long-term response from one initial state.

    Parameters
    ----------
    scenario : Scenario
    x0, v0, t0 : float, optional
        Initial state, as for `reference.solve` (default: relative rest at x_b(t0)).
    max_periods : int
        Surface periods to follow at most (transient included).
    max_multiple : int
        Largest period multiple p searched.
    tol : float
        Two sections are the same state when |dxi| + |dxi'| <= tol (1 + alpha); the
        orbit must repeat over p consecutive sections.

    Examples
    --------
    >>> long_term(Scenario.from_dimensionless(1.2, 0.8, 2 / 3)).regime
    'stick'
    >>> long_term(Scenario.from_dimensionless(3.0, 0.5, 2 / 3)).regime
    'stick-slip'
    """
    if not (isinstance(max_periods, int) and max_periods >= 1):
        raise ValueError(f"max_periods must be an integer >= 1, got {max_periods!r}")
    if not (isinstance(max_multiple, int) and max_multiple >= 1):
        raise ValueError(f"max_multiple must be an integer >= 1, got {max_multiple!r}")
    x, v = scenario.initial_state(x0, v0, t0)
    kind, xi, vi, lam, from_rest = initial_phase(scenario, x, v, t0, v0 is None)
    n = min(max_periods, 2 * max_multiple + 2)
    while True:
        sections = np.empty((n + 1, 2))
        stick_time = np.zeros(n)
        stick_starts = np.zeros(n, dtype=np.int64)
        status = _kernel.poincare(
            scenario.alpha,
            scenario.Omega,
            scenario.eta,
            t0 * scenario.omega_n,
            kind,
            xi,
            vi,
            lam,
            from_rest,
            sections,
            stick_time,
            stick_starts,
        )
        if status != 0:
            raise RuntimeError(f"slide end not found while following {scenario!r}")
        found = _orbit(sections, max_multiple, tol * (1.0 + scenario.alpha))
        if found or n >= max_periods:
            break
        n = min(2 * n, max_periods)
    period_time = 2.0 * np.pi / scenario.Omega
    if not found:
        frac = float(stick_time[-1] / period_time)
        return LongTerm("not settled", 0, -1, frac, sections)
    p, start = found
    frac = float(stick_time[n - p :].sum() / (p * period_time))
    if frac >= 1.0 - 1e-12 and not stick_starts[n - p :].any():
        regime = "stick"
    elif frac == 0.0:
        regime = "slide"
    else:
        regime = "stick-slip"
    return LongTerm(regime, p, start, frac, sections)


def _orbit(sections: NDArray[np.float64], max_multiple: int, tol: float) -> tuple[int, int] | None:
    """Smallest p such that the last p sections each repeat p periods earlier, and the
    first section index of that periodic tail; None when no p <= max_multiple fits."""
    n = len(sections) - 1

    def dist(i: int, j: int) -> float:
        return float(np.abs(sections[i] - sections[j]).sum())

    for p in range(1, max_multiple + 1):
        if n - 2 * p + 1 < 0:
            break
        if all(dist(n - j, n - j - p) <= tol for j in range(p)):
            start = n - p
            while start - p >= 0 and dist(start, start - p) <= tol:
                start -= 1
            return p, max(start - p + 1, 0)
    return None
