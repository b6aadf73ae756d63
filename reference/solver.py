"""The exact, semi-analytical solution of the stick-slip oscillator (paper, section 5).

The motion is a sequence of sticking phases (eq. 5) and sliding phases (eq. 14). A stick
ends where the friction it needs reaches the static bound (eqs. 11, 12a/b); a slide ends
where the relative velocity vanishes, and a new stick begins there only if the friction
it needs is within the kinetic bound (eq. 15) — otherwise the block slides on with the
friction reversed. `solve` assembles the phases with the compiled kernel of
`reference._phase_kernel`; `Solution` evaluates the closed forms at any time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _phase_kernel
from .scenario import Scenario
from .trajectory import PHASE_NAMES, REFERENCE, STICK, RunInfo, Trajectory

__all__ = ["Event", "Phase", "Solution", "solve"]

#: Event kind of a transition, from (phase before, phase after).
_STICK_TO_SLIDE = "slip"
_SLIDE_TO_STICK = "stick"
_SLIDE_TO_SLIDE = "reversal"
#: A relative velocity this small against the velocity scale counts as relative rest.
_REST_TOL = 1e-12
_FIRST_CAPACITY = 1024


@dataclass(frozen=True)
class Event:
    """A transition between phases, with the (continuous) state there, SI units.

    Attributes
    ----------
    t : float
        Time [s].
    kind : {"slip", "stick", "reversal"}
        stick -> slide, slide -> stick, or slide -> slide in the other direction.
    x, v : float
        Block position [m] and velocity [m/s] at the event.
    """

    t: float
    kind: str
    x: float
    v: float


@dataclass(frozen=True)
class Phase:
    """One interval of the motion: ``kind`` is "stick", "slide+" or "slide-" (sign of the
    relative velocity); ``t_end`` is the next event or the end of the solution."""

    t_start: float
    t_end: float
    kind: str


class Solution:
    """The exact motion from ``t0`` to ``t_end``.

    Holds one row per phase (O(events) memory) and evaluates the closed forms of the
    paper (eqs. 5 and 14) at any times with `sample`.

    Attributes
    ----------
    scenario : Scenario
    t0, t_end : float
        The solved interval [s].
    """

    def __init__(self, scenario: Scenario, t0: float, t_end: float, rows: NDArray[np.float64]):
        self.scenario = scenario
        self.t0 = t0
        self.t_end = t_end
        self._rows = rows
        self._rows.setflags(write=False)

    # --- phase table --------------------------------------------------------------------

    @property
    def n_phases(self) -> int:
        """Number of phases (events + 1)."""
        return len(self._rows)

    @property
    def phase_starts(self) -> NDArray[np.float64]:
        """Start time of each phase [s]."""
        return self._rows[:, 0] / self.scenario.omega_n

    @property
    def phase_kinds(self) -> NDArray[np.int8]:
        """Phase code of each phase (``STICK``, ``SLIDE_POS``, ``SLIDE_NEG``)."""
        return self._rows[:, 1].astype(np.int8)

    @cached_property
    def events(self) -> tuple[Event, ...]:
        """All transitions in order (the start of every phase but the first)."""
        s = self.scenario
        kinds = self.phase_kinds
        out = []
        for i in range(1, len(kinds)):
            if kinds[i - 1] == STICK:
                kind = _STICK_TO_SLIDE
            elif kinds[i] == STICK:
                kind = _SLIDE_TO_STICK
            else:
                kind = _SLIDE_TO_SLIDE
            tau, _, xi, v, _, _ = self._rows[i]
            out.append(
                Event(float(tau / s.omega_n), kind, float(xi * s.x_s), float(v * s.x_s * s.omega_n))
            )
        return tuple(out)

    @property
    def event_times(self) -> NDArray[np.float64]:
        """Times of all events [s]."""
        return self.phase_starts[1:]

    @cached_property
    def phases(self) -> tuple[Phase, ...]:
        """All phases in order, the last one ending at ``t_end``."""
        starts = self.phase_starts
        ends = np.append(starts[1:], self.t_end)
        return tuple(
            Phase(float(a), float(b), PHASE_NAMES[int(k)])
            for a, b, k in zip(starts, ends, self.phase_kinds, strict=True)
        )

    def count(self, kind: str) -> int:
        """Number of events of ``kind`` ("slip", "stick" or "reversal")."""
        return sum(e.kind == kind for e in self.events)

    # --- dense evaluation ---------------------------------------------------------------

    def sample(self, t: ArrayLike) -> Trajectory:
        """The exact state at times ``t`` (within [t0, t_end]) as a `Trajectory`.

        In a stick x = x_b + C (eq. 5) and the friction is the force needed to stick,
        F_s (alpha (1 - Omega^2) sin(omega_b t) + lambda) (eqs. 6-7); in a slide x follows
        eq. 14 and the friction is -F_k sign(x' - x_b').
        """
        s = self.scenario
        t = np.atleast_1d(np.asarray(t, dtype=float))
        slack = 1e-12 * max(1.0, abs(self.t0), abs(self.t_end))  # rounding of t grids
        if t.size and (t.min() < self.t0 - slack or t.max() > self.t_end + slack):
            raise ValueError(
                f"t must lie in the solved interval [{self.t0!r}, {self.t_end!r}] s, "
                f"got [{t.min()!r}, {t.max()!r}]"
            )
        xi, v, f, kind = self._evaluate(t * s.omega_n)
        w = s.omega_n
        return Trajectory(
            scenario=s,
            t=t,
            x=xi * s.x_s,
            v=v * s.x_s * w,
            x_b=s.plate_position(t),
            v_b=s.plate_velocity(t),
            friction=f * s.F_s,
            phase=kind,
            run=RunInfo(
                variant=REFERENCE,
                engine=REFERENCE,
                version="exact",
                friction="exact",
                profile="exact",
                steps=self.n_phases,
                wall_time=0.0,
            ),
        )

    def _evaluate(
        self, tau: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.int8]]:
        s = self.scenario
        alpha, Om, eta = s.alpha, s.Omega, s.eta
        rows = self._rows
        idx = np.clip(np.searchsorted(rows[:, 0], tau, side="right") - 1, 0, None)
        tau_s, kind, xi_s, v_s, lam = (rows[idx, j] for j in range(5))
        stick = kind == STICK
        ob = Om * tau
        # stick (eq. 5): xi = xi_b + lam; needed friction eq. 7
        xi = alpha * np.sin(ob) + lam
        v = alpha * Om * np.cos(ob)
        f = alpha * (1.0 - Om * Om) * np.sin(ob) + lam
        # slide (eq. 14) with friction sf * eta, sf = -kind
        sl = ~stick
        if sl.any():
            sf = -kind[sl]
            c1 = xi_s[sl] - sf * eta
            th = tau[sl] - tau_s[sl]
            c, sn = np.cos(th), np.sin(th)
            xi[sl] = sf * eta + c1 * c + v_s[sl] * sn
            v[sl] = -c1 * sn + v_s[sl] * c
            f[sl] = sf * eta
        return xi, v, f, kind.astype(np.int8)


def solve(
    scenario: Scenario,
    t_end: float,
    *,
    x0: float | None = None,
    v0: float | None = None,
    t0: float = 0.0,
) -> Solution:
    """The exact motion of ``scenario`` from ``t0`` to ``t_end``.

    Parameters
    ----------
    scenario : Scenario
        The system.
    t_end : float
        End time [s], > t0.
    x0, v0 : float, optional
        Initial position [m] and velocity [m/s]; a missing one is the plate's, so by
        default the block starts at relative rest at x = x_b(t0) (lambda = 0).
    t0 : float
        Start time [s].

    Returns
    -------
    Solution

    Notes
    -----
    From relative rest the static bound applies from the first instant: the block sticks
    if |m x_b'' + k x| <= F_s (eq. 6), else it slides with the friction of that sign.
    Otherwise the first phase is a slide against the relative velocity (eq. 13).

    Examples
    --------
    The stick-slip case Omega = 0.5, alpha = 3, eta = 2/3 over two surface periods:

    >>> s = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)
    >>> sol = solve(s, 2 * s.period_b)
    >>> [e.kind for e in sol.events]
    ['slip', 'reversal', 'reversal', 'stick', 'slip', 'reversal']

    The paper's wiper blade sticks about 126 times per surface period (section 5):

    >>> solve(Scenario.wiper(), Scenario.wiper().period_b).count("stick")
    125
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    for name, value in (("t0", t0), ("t_end", t_end)):
        if not (isinstance(value, int | float) and math.isfinite(value)):
            raise ValueError(f"{name} must be a finite time in s, got {value!r}")
    if not t_end > t0:
        raise ValueError(f"t_end must be > t0 = {t0!r} s, got {t_end!r}")
    rest = v0 is None
    x, v = scenario.initial_state(x0, v0, t0)
    kind, xi, vi, lam, from_rest = initial_phase(scenario, x, v, t0, rest)
    w = scenario.omega_n
    tau0, tau_end = t0 * w, t_end * w
    alpha, Om, eta = scenario.alpha, scenario.Omega, scenario.eta

    chunks = [np.array([[tau0, kind, xi, vi, lam, from_rest]])]
    capacity = _FIRST_CAPACITY
    while True:
        out = _phase_kernel.empty_rows(capacity)
        last = chunks[-1][-1]
        status, n = _phase_kernel.run_phases(
            alpha,
            Om,
            eta,
            tau_end,
            int(last[1]),
            last[0],
            last[2],
            last[3],
            last[4],
            bool(last[5]),
            out,
        )
        chunks.append(out[:n])
        if status == _phase_kernel.ROOT_FAILED:
            raise RuntimeError(
                f"slide end not found after {_phase_kernel._MAX_STEPS} certified steps "
                f"(t = {last[0] / w!r} s) for {scenario!r}"
            )
        if status == _phase_kernel.REACHED_END:
            break
        capacity *= 2
    return Solution(scenario, float(t0), float(t_end), np.concatenate(chunks))


def initial_phase(
    scenario: Scenario, x: float, v: float, t0: float, rest: bool
) -> tuple[int, float, float, float, bool]:
    """The first phase for the state (x, v) at t0, in the kernel's dimensionless terms.

    Returns (kind, xi, xi', lam, from_rest). ``rest`` forces relative rest (the default
    initial state, where v is the plate's velocity by construction).
    """
    s = scenario
    w = s.omega_n
    xi, vi = x / s.x_s, v / (s.x_s * w)
    ob = s.Omega * t0 * w
    u = vi - s.alpha * s.Omega * math.cos(ob)
    if rest or abs(u) <= _REST_TOL * (abs(vi) + s.alpha * s.Omega + 1.0):
        f = xi - s.alpha * s.Omega**2 * math.sin(ob)  # friction needed to stick (eq. 6)
        # a stick that starts on the bound with f heading out of it would end at once
        # (eq. 12): it is a slide from rest, as for |f| > 1 (no event at t0)
        df = s.alpha * (1.0 - s.Omega**2) * s.Omega * math.cos(ob)
        on_bound_leaving = abs(abs(f) - 1.0) <= _phase_kernel.BOUND_TOL and f * df > 0.0
        if abs(f) <= 1.0 and not on_bound_leaving:
            return STICK, xi, s.alpha * s.Omega * math.cos(ob), xi - s.alpha * math.sin(ob), False
        return (-1 if f > 0 else 1), xi, s.alpha * s.Omega * math.cos(ob), 0.0, True
    return (1 if u > 0 else -1), xi, vi, 0.0, False
