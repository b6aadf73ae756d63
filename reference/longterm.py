"""Long-term response: follow the motion at the surface period and find its limit cycle.

The state is sampled once per surface period T_b (a Poincare section). When the section
repeats with some period multiple p -- or, once the transient has shaped up, Newton's
method from the current section finds a stable periodic orbit that the motion approaches
(`reference.orbits`) -- the motion has settled onto it, and the phases inside its p
periods name the regime: continuous stick, continuous slide or stick-slip (paper,
section 4).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _orbit_kernel, _shooting_kernel
from .orbits import Orbit
from .scenario import Scenario
from .solver import initial_phase

__all__ = ["REASONS", "REGIMES", "SETTLED_BY", "LongTerm", "classify_sections", "long_term"]

#: The regimes `long_term` can return.
REGIMES = ("stick", "slide", "stick-slip", "not settled")


#: How the orbit was established: sections repeating, contracting onto it, or shooting.
SETTLED_BY = ("repeat", "contraction", "shooting", "")
_SETTLED_BY = {
    _orbit_kernel.REPEATED: "repeat",
    _orbit_kernel.CONTRACTING: "contraction",
    _orbit_kernel.SHOT: "shooting",
    _orbit_kernel.NOT_SETTLED: "",
}
#: Why a motion is "not settled", by `_orbit_kernel.settle`'s reason code.
REASONS = {
    _orbit_kernel.NO_ORBIT: "no convergent orbit: Newton's method from the sections found "
    "no periodic orbit of the period multiples their events repeat at",
    _orbit_kernel.UNSTABLE: "only unstable orbits: the periodic orbits shooting found have "
    "a Floquet multiplier outside the unit circle",
    _orbit_kernel.NOT_APPROACHING: "not approaching: the stable orbit shooting found has "
    "other events than the motion's last periods, or the motion is not closing in on it",
    _orbit_kernel.NO_PATTERN: "chaos-like, or too short a run: the events per period never "
    "repeated at a period multiple up to max_multiple",
}


@dataclass(frozen=True)
class LongTerm:
    """The long-term response of one initial state.

    Attributes
    ----------
    regime : {"stick", "slide", "stick-slip", "not settled"}
    period_multiple : int
        Period of the orbit in surface periods (0 when not settled).
    settled_after : int
        Surface periods of transient before the orbit: the first period of the repeating
        tail, or the period at which contraction was established (-1 when not settled).
    stick_fraction : float
        Fraction of the orbit spent sticking (of the last period when not settled).
    settled_by : {"repeat", "contraction", "shooting", ""}
        How the orbit was established (see `long_term`); empty when not settled.
    reversals_per_period : float
        Reversals (a slide turning into the opposite slide, eq. 15) per surface period in
        the orbit (in the last period when not settled; NaN when not recorded). The
        symmetric sliding cycle of eqs. 18-21 has 2.
    sections : ndarray, shape (n + 1, 2)
        Dimensionless state (x / x_s, x' / (x_s omega)) at t0 + n T_b, for the n periods
        followed.
    orbit : Orbit or None
        The periodic orbit the motion settled onto, found by shooting (from the last
        section when the sections repeated or contracted), with its Floquet multipliers;
        None when not settled (and for `classify_sections`).
    reason : str
        Why the motion is "not settled" (empty otherwise, and for a classification of
        sections recorded elsewhere, `classify_sections`).
    """

    regime: str
    period_multiple: int
    settled_after: int
    stick_fraction: float
    settled_by: str
    reversals_per_period: float
    sections: NDArray[np.float64]
    orbit: Orbit | None = None
    reason: str = ""


def long_term(
    scenario: Scenario,
    *,
    x0: float | None = None,
    v0: float | None = None,
    t0: float = 0.0,
    max_periods: int = 50,
    max_multiple: int = 8,
    tol: float = 1e-9,
    tol_extrap: float = 1e-6,
    tol_orbit: float = 1e-10,
) -> LongTerm:
    """Classify the long-term response from one initial state.

    The motion is followed one surface period at a time (a Poincare section) and stops
    as soon as it has settled onto a periodic orbit of p surface periods, p <= max_multiple:

    - *repeat*: the last p sections each lie within ``tol`` of the one p periods earlier;
    - *contraction*: the sections approach the orbit geometrically (three successive
      distances at the orbit's phase shrink by steady ratios r < 1) and the geometric tail
      d r / (1 - r) still to go is within ``tol_extrap``. Pure slides settle this way:
      nothing damps the free oscillation but the friction's work, so they approach
      their cycle by a few per cent a period;
    - *shooting*: from period 3 on (then at periods spaced by a factor 1.5, and at the
      last), once the events of the last periods repeat at stride p, Newton's method from
      the current section finds a periodic orbit (`reference.orbits.find_orbit`) for
      p = 1 and for the stride at which the sections come back closest; the motion has
      settled onto it when the orbit repeats to ``tol_orbit`` when re-solved, is stable
      by its Floquet multipliers, has the events of the motion's last p periods and the
      current section is closer to it than the one p periods before. The period reported
      is the orbit's smallest.

    The stick time inside the orbit's p periods names the regime (paper, section 4).
    A motion that does not settle within ``max_periods`` says why (``reason``).

    Parameters
    ----------
    scenario : Scenario
    x0, v0, t0 : float, optional
        Initial state, as for `reference.solve` (default: relative rest at x_b(t0)).
    max_periods : int
        Surface periods to follow at most (transient included).
    max_multiple : int
        Largest period multiple p searched.
    tol, tol_extrap, tol_orbit : float
        Distances |dxi| + |dxi'| in units of (1 + alpha): two sections are the same
        state within ``tol``; a contraction has settled when its tail is within
        ``tol_extrap``; an orbit found by shooting repeats to ``tol_orbit``.

    Examples
    --------
    >>> long_term(Scenario.from_dimensionless(alpha=1.2, Omega=0.8, eta=2 / 3)).regime
    'stick'
    >>> lt = long_term(Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3))
    >>> lt.regime, lt.period_multiple
    ('stick-slip', 1)
    """
    if isinstance(max_periods, bool) or not (isinstance(max_periods, int) and max_periods >= 1):
        raise ValueError(f"max_periods must be an integer >= 1, got {max_periods!r}")
    if isinstance(max_multiple, bool) or not (isinstance(max_multiple, int) and max_multiple >= 1):
        raise ValueError(f"max_multiple must be an integer >= 1, got {max_multiple!r}")
    for label, value in (("tol", tol), ("tol_extrap", tol_extrap), ("tol_orbit", tol_orbit)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{label} must be a finite number > 0, got {value!r}")
    x, v = scenario.initial_state(x0, v0, t0)
    kind, xi, vi, lam, from_rest = initial_phase(scenario, x, v, t0, v0 is None)
    sections = np.empty((max_periods + 1, 2))
    stick_time = np.zeros(max_periods)
    stick_starts = np.zeros(max_periods, dtype=np.int64)
    reversals = np.zeros(max_periods, dtype=np.int64)
    slips = np.zeros(max_periods, dtype=np.int64)
    orbit = np.zeros(_shooting_kernel.OUT_SIZE)
    scale = 1.0 + scenario.alpha
    status, n, p, start, how, why = _orbit_kernel.settle(
        scenario.alpha,
        scenario.Omega,
        scenario.eta,
        t0 * scenario.omega_n,
        kind,
        xi,
        vi,
        lam,
        from_rest,
        max_multiple,
        tol * scale,
        tol_extrap * scale,
        tol_orbit * scale,
        sections,
        stick_time,
        stick_starts,
        reversals,
        slips,
        orbit,
    )
    if status != 0:
        raise RuntimeError(f"slide end not found while following {scenario!r}")
    if how == _orbit_kernel.NOT_SETTLED:
        lt = _long_term(
            scenario, sections[: n + 1], stick_time, stick_starts, reversals, 0, -1, how
        )
        return replace(lt, reason=REASONS[why])
    found = None
    if orbit[3] > 0:  # the orbit through section n, at t0 + n T_b
        found = Orbit.from_kernel(scenario, t0 + n * scenario.period_b, orbit)
    if how == _orbit_kernel.SHOT:
        assert found is not None
        return LongTerm(found.regime, p, n, found.stick_fraction, "shooting",
                        found.reversals_per_period, sections[: n + 1], found)  # fmt: skip
    lt = _long_term(scenario, sections[: n + 1], stick_time, stick_starts, reversals, p, start, how)
    if found is not None and found.period_multiple < lt.period_multiple:
        # a spiral seen at a stride p > 1 onto an orbit of fewer periods
        return replace(lt, period_multiple=found.period_multiple, orbit=found)
    return replace(lt, orbit=found)


def classify_sections(
    scenario: Scenario,
    sections: ArrayLike,
    stick_time: ArrayLike,
    stick_starts: ArrayLike,
    *,
    reversals: ArrayLike | None = None,
    max_multiple: int = 8,
    tol: float = 1e-9,
    tol_extrap: float = 1e-6,
) -> LongTerm:
    """Classify a Poincare section recorded elsewhere (an engine's run) as `long_term` does.

    Parameters
    ----------
    scenario : Scenario
    sections : array_like, shape (n + 1, 2)
        Dimensionless states (x / x_s, x' / (x_s omega)) at t0 + k T_b, k = 0..n.
    stick_time : array_like, shape (n,)
        Time spent sticking during each period [tau units, omega t].
    stick_starts : array_like, shape (n,)
        Sticks begun during each period.
    reversals : array_like, shape (n,), optional
        Reversals during each period (``reversals_per_period`` is NaN without them).
    max_multiple, tol, tol_extrap
        As for `long_term`; a sampled run needs tolerances above its own error.

    Examples
    --------
    >>> s = Scenario.from_dimensionless(alpha=1.2, Omega=0.8, eta=2 / 3)
    >>> period = 2 * np.pi / s.Omega
    >>> lt = classify_sections(s, [[0.0, 0.96]] * 4, [period] * 3, [0, 0, 0])
    >>> lt.regime, lt.period_multiple
    ('stick', 1)
    """
    sec = np.ascontiguousarray(sections, dtype=float)
    stuck = np.asarray(stick_time, dtype=float)
    starts = np.ascontiguousarray(stick_starts, dtype=np.int64)
    n = len(stuck)
    turns = np.full(n, np.nan) if reversals is None else np.asarray(reversals, dtype=float)
    if sec.shape != (n + 1, 2) or starts.shape != (n,) or turns.shape != (n,) or n < 1:
        raise ValueError(
            "sections must have shape (n + 1, 2) and stick_time, stick_starts, reversals "
            f"shape (n,), n >= 1; got {sec.shape}, {stuck.shape}, {starts.shape}, {turns.shape}"
        )
    scale = 1.0 + scenario.alpha
    p, start, how = _orbit_kernel.find_orbit(
        sec, starts, n, max_multiple, tol * scale, tol_extrap * scale
    )
    return _long_term(scenario, sec, stuck, starts, turns, p, start, how)


def _long_term(
    scenario: Scenario,
    sections: NDArray[np.float64],
    stick_time: NDArray[np.float64],
    stick_starts: NDArray[np.int64],
    reversals: NDArray[np.int64] | NDArray[np.float64],
    p: int,
    start: int,
    how: int,
) -> LongTerm:
    """The `LongTerm` of sections 0..n: the stick time inside the orbit's p periods names
    the regime."""
    n = len(sections) - 1
    period_time = 2.0 * np.pi / scenario.Omega
    if how == _orbit_kernel.NOT_SETTLED:
        frac = float(stick_time[n - 1] / period_time)
        return LongTerm("not settled", 0, -1, frac, "", float(reversals[n - 1]), sections)
    tail = slice(n - p, n)
    frac = float(stick_time[tail].sum() / (p * period_time))
    turns = float(reversals[tail].sum() / p)
    if frac >= 1.0 - 1e-12 and not stick_starts[tail].any():
        regime = "stick"
    elif frac == 0.0:
        regime = "slide"
    else:
        regime = "stick-slip"
    return LongTerm(regime, p, start, frac, _SETTLED_BY[how], turns, sections)
