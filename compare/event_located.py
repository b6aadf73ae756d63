"""An independent peer of the exact solver: the friction law integrated numerically.

The tests use it as their independent reference; `compare.bench.reference_speed` times the
solver against it.

This module shares no closed form with ``reference.solver``. Every slide is integrated as
the ODE m x'' + k x = -F_k sign(x' - x_b') (paper, eqs. 2 and 13) with scipy's DOP853 at
rtol 3e-14, and ends at a directional terminal event on the relative velocity. Every
stick follows the plate, x = x_b + C (eq. 5), and ends where the friction needed to stick,
m x_b'' + k x (eq. 6), leaves [-F_s, F_s]; that crossing is found by scanning the force on a
fine grid and refining with Brent's method, not by the paper's eq. (12). At the end of a
slide the law (15) decides: stick if the needed force is within F_k, else slide on with
the friction reversed. From relative rest the static bound applies (eq. 1).

Besides the motion, the run records how close it came to a discrete decision that a tiny
perturbation could flip (`Margins`), so that tests can set aside ill-conditioned cases by
an explicit criterion computed here, never by looking at the solver under test.

Internally the variables are dimensionless (tau = omega t, xi = x / x_s, derivatives with
respect to tau); the interface is in SI units like the solver's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from reference.scenario import Scenario

__all__ = ["IndependentEvent", "IndependentSolution", "Margins", "integrate"]

#: DOP853 tolerances: rtol near the smallest scipy accepts (100 eps), so that the
#: integration error (~1e-13 relative over a case) stays far below the 1e-9 bars. Measured
#: against the solver: 6.6e-11 x_s at worst (2.6e-10 at rtol 1e-13, so this side dominates).
RTOL = 3e-14
ATOL = 1e-16
#: Grid points per period of the fastest frequency in a phase (1 and Omega in a slide,
#: Omega in a stick). A level crossing between two grid points is always bracketed;
#: a double crossing inside one cell is caught through the extremum between them.
POINTS_PER_PERIOD = 64
#: Extrema of the relative velocity closer than this (in tau) to the start of a slide are
#: the start itself: with eta = 1 the relative acceleration vanishes at a slip too.
START_SKIP = 1e-8
#: brentq settings: converge to a few ulps of the root.
_XTOL = 1e-300
_BRENT_RTOL = 4 * np.finfo(float).eps

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class IndependentEvent:
    """A phase transition: time [s], kind ("slip", "stick", "reversal"), x [m], v [m/s]."""

    t: float
    kind: str
    x: float
    v: float


@dataclass
class Margins:
    """How far the run stayed from every ill-conditioned discrete decision.

    All in units of F_s for forces and x_s * omega for velocities; each is the minimum over
    the run (inf when the situation never occurred).

    Attributes
    ----------
    decision : float
        min | |f| - eta | at the end of a slide (stick or reversal, eq. 15) and
        | |f| - 1 | at a start from relative rest, f the friction needed to stick.
    stick_touch : float
        min (1 - |f|) over the interior local maxima of |f| within sticks (a near miss of
        the static bound), and over the stick ends the depth f'^2 / (2 |f''|) that a
        perturbation would need to turn the crossing into a touch.
    slide_touch : float
        min |v_rel| over the interior local extrema of the relative velocity within
        slides (a near miss of a stop), and the depth a_rel^2 / (2 |a_rel'|) at each slide
        end (a near-tangent stop).
    horizon : float
        Distance in tau from t_end to the nearest event.
    """

    decision: float = math.inf
    stick_touch: float = math.inf
    slide_touch: float = math.inf
    horizon: float = math.inf

    def smallest(self) -> float:
        """The smallest of all margins."""
        return min(self.decision, self.stick_touch, self.slide_touch, self.horizon)


@dataclass
class _Phase:
    tau_a: float
    tau_b: float
    kind: str  # "stick" | "slide+" | "slide-"
    lam: float = 0.0  # stick offset C / x_s
    ode: Any = None  # scipy OdeSolution of a slide


@dataclass
class IndependentSolution:
    """The integrated motion: events, phases and a dense evaluator, in SI units."""

    scenario: Scenario
    t0: float
    t_end: float
    events: list[IndependentEvent]
    margins: Margins
    _phases: list[_Phase] = field(repr=False)

    @property
    def phase_kinds(self) -> list[str]:
        """The kind of each phase in order ("stick", "slide+", "slide-")."""
        return [p.kind for p in self._phases]

    def evaluate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.int8]]:
        """x [m], v [m/s] and the phase code (0 stick, +-1 slide sign) at times ``t``."""
        s = self.scenario
        w, alpha, om = s.omega_n, s.alpha, s.Omega
        tau = np.asarray(t, dtype=float) * w
        starts = np.array([p.tau_a for p in self._phases])
        idx = np.clip(np.searchsorted(starts, tau, side="right") - 1, 0, len(starts) - 1)
        xi = np.empty_like(tau)
        u = np.empty_like(tau)
        code = np.empty(tau.shape, dtype=np.int8)
        for i in np.unique(idx):
            p = self._phases[i]
            sel = idx == i
            if p.kind == "stick":
                xi[sel] = alpha * np.sin(om * tau[sel]) + p.lam
                u[sel] = alpha * om * np.cos(om * tau[sel])
                code[sel] = 0
            else:
                y = p.ode(tau[sel])
                xi[sel], u[sel] = y[0], y[1]
                code[sel] = 1 if p.kind == "slide+" else -1
        return xi * s.x_s, u * s.x_s * w, code


class _Plate:
    """The plate motion xi_b = alpha sin(Omega tau) and its tau-derivatives."""

    def __init__(self, alpha: float, om: float):
        self.alpha, self.om = alpha, om

    def d(self, tau: Any, n: int) -> Any:
        """The n-th derivative of xi_b at tau."""
        return self.alpha * self.om**n * np.sin(self.om * tau + n * np.pi / 2)


def _first_up_crossing(
    g: Any, dg: Any, a: float, b: float, h: float
) -> tuple[float | None, list[float]]:
    """First tau in (a, b] where g rises through 0 (g(a) <= 0 assumed), and the maxima of g.

    g is scanned on a grid of step h; besides sign changes of g, every local maximum of g
    (a sign change of dg from + to -) is located with brentq, so that a crossing pair
    inside one grid cell is not missed. Returns (root or None, values of g at the local
    maxima before the root).
    """
    n = max(2, math.ceil((b - a) / h) + 1)
    grid = np.linspace(a, b, n)
    gv, dv = g(grid), dg(grid)
    maxima: list[float] = []
    for i in range(n - 1):
        lo, hi = grid[i], grid[i + 1]
        if gv[i + 1] > 0:
            if gv[i] > 0:  # only at i = 0: the start itself is on the bound (rounding)
                return lo, maxima
            return brentq(g, lo, hi, xtol=_XTOL, rtol=_BRENT_RTOL), maxima
        if dv[i] > 0 >= dv[i + 1]:
            c = brentq(dg, lo, hi, xtol=_XTOL, rtol=_BRENT_RTOL)
            gc = float(g(c))
            if gc > 0:  # a crossing pair inside the cell
                return brentq(g, lo, c, xtol=_XTOL, rtol=_BRENT_RTOL), maxima
            maxima.append(gc)
    return None, maxima


class _Integrator:
    """Runs the phases of one scenario in dimensionless variables."""

    def __init__(self, s: Scenario, tau_end: float, max_events: int | None, rtol: float):
        self.s = s
        self.rtol = rtol
        self.plate = _Plate(s.alpha, s.Omega)
        self.eta = s.eta
        self.tau_end = tau_end
        self.max_events = max_events
        self.phases: list[_Phase] = []
        self.events: list[tuple[float, str, float, float]] = []
        self.margins = Margins()

    def required(self, tau: float, xi: float) -> float:
        """Friction needed to keep the block on the plate, (m x_b'' + k x) / F_s (eq. 6)."""
        return float(self.plate.d(tau, 2)) + xi

    def stick(self, tau_a: float, lam: float) -> tuple[float, float, float] | None:
        """A stick from tau_a with offset lam; returns (tau, xi, u) at its end or None."""
        p = self.plate

        def f(t: Any) -> Any:
            return p.d(t, 2) + p.d(t, 0) + lam

        def df(t: Any) -> Any:
            return p.d(t, 3) + p.d(t, 1)

        def g(t: Any) -> Any:  # > 0 outside the static bound
            return f(t) ** 2 - 1.0

        def dg(t: Any) -> Any:
            return 2.0 * f(t) * df(t)

        h = 2 * math.pi / (max(p.om, 1e-300) * POINTS_PER_PERIOD)
        h = min(h, max(self.tau_end - tau_a, 1e-12))
        root, maxima = _first_up_crossing(g, dg, tau_a, self.tau_end, h)
        for gm in maxima:
            if gm > -0.5:  # a local maximum of |f| (f = 0 gives g = -1)
                self.margins.stick_touch = min(self.margins.stick_touch, 1 - math.sqrt(gm + 1))
        end = self.tau_end if root is None else root
        self.phases.append(_Phase(tau_a, end, "stick", lam=lam))
        if root is None:
            return None
        d1 = float(df(root))
        d2 = float(p.d(root, 4) + p.d(root, 2))
        depth = d1 * d1 / (2 * abs(d2)) if d2 != 0 else math.inf
        self.margins.stick_touch = min(self.margins.stick_touch, depth)
        return root, float(p.d(root, 0)) + lam, float(p.d(root, 1))

    def slide(
        self, tau_a: float, xi: float, u: float, sgn: int
    ) -> tuple[float, float, float] | None:
        """A slide with relative-velocity sign ``sgn``; returns (tau, xi, u) at its end."""
        p, eta = self.plate, self.eta
        friction = -sgn * eta  # eq. (13): F_a = -F_k sign(v_rel), in units of F_s

        def rhs(t: float, y: FloatArray) -> list[float]:
            return [y[1], -y[0] + friction]

        def v_rel(t: float, y: FloatArray) -> float:
            return float(y[1] - p.d(t, 1))

        def a_rel(t: float, y: FloatArray) -> float:
            return float(-y[0] + friction - p.d(t, 2))

        v_rel.terminal = True  # type: ignore[attr-defined]
        v_rel.direction = -sgn  # type: ignore[attr-defined]  # only the crossing that ends it
        max_step = 2 * math.pi / (max(1.0, p.om) * POINTS_PER_PERIOD / 4)
        res = solve_ivp(
            rhs,
            (tau_a, self.tau_end),
            [xi, u],
            method="DOP853",
            rtol=self.rtol,
            atol=ATOL,
            max_step=max_step,
            dense_output=True,
            events=[v_rel, a_rel],
        )
        if res.status < 0:
            raise RuntimeError(f"solve_ivp failed: {res.message}")
        ode = res.sol
        # The relative velocity is monotone between its extrema (the roots of a_rel), so
        # the stop is the first such segment that ends on the other side of zero. The
        # terminal event alone can miss it: two crossings may fall inside one step, or
        # rounding at the start (where v_rel = 0) may hide the first sign change.
        # Extrema left on the sliding side are near misses of a stop.
        end_tau = res.t_events[0][0] if len(res.t_events[0]) else None
        lo = tau_a
        for t_ex in res.t_events[1]:
            if t_ex - tau_a < START_SKIP:  # eta = 1: a_rel starts at 0 at a slip
                continue
            if end_tau is not None and t_ex >= end_tau:
                break
            vr = float(ode(t_ex)[1] - p.d(t_ex, 1))
            if vr * sgn <= 0:
                if (ode(lo)[1] - p.d(lo, 1)) * sgn <= 0:  # only from relative rest
                    raise RuntimeError(f"slide from tau = {tau_a!r} left against its sign")
                end_tau = brentq(
                    lambda t: float(ode(t)[1] - p.d(t, 1)), lo, t_ex, xtol=_XTOL, rtol=_BRENT_RTOL
                )
                break
            self.margins.slide_touch = min(self.margins.slide_touch, abs(vr))
            lo = t_ex
        end = self.tau_end if end_tau is None else float(end_tau)
        self.phases.append(_Phase(tau_a, end, "slide+" if sgn > 0 else "slide-", ode=ode))
        if end_tau is None:
            return None
        y = ode(end)
        a = float(-y[0] + friction - p.d(end, 2))
        da = float(-y[1] - p.d(end, 3))
        depth = a * a / (2 * abs(da)) if da != 0 else math.inf
        self.margins.slide_touch = min(self.margins.slide_touch, depth)
        return end, float(y[0]), float(y[1])

    def record(self, tau: float, kind: str, xi: float, u: float) -> bool:
        """Store an event; True when the event cap is reached."""
        self.events.append((tau, kind, xi, u))
        return self.max_events is not None and len(self.events) >= self.max_events

    def run(self, tau0: float, xi0: float, u0: float, rest: bool) -> None:
        """Follow the phases from the initial state to tau_end or the event cap."""
        p, eta = self.plate, self.eta
        if rest:
            f0 = self.required(tau0, xi0)
            self.margins.decision = abs(abs(f0) - 1.0)
            if abs(f0) <= 1.0:  # static bound from relative rest (eq. 1)
                state: tuple[str, int] = ("stick", 0)
            else:  # slides against the needed force
                state = ("slide", -1 if f0 > 0 else 1)
            u0 = float(p.d(tau0, 1))
        else:
            vr = u0 - float(p.d(tau0, 1))
            state = ("slide", 1 if vr > 0 else -1)
        tau, xi, u = tau0, xi0, u0
        while True:
            if state[0] == "stick":
                end = self.stick(tau, xi - float(p.d(tau, 0)))
                if end is None:
                    return
                tau, xi, u = end
                f = self.required(tau, xi)
                state = ("slide", -1 if f > 0 else 1)
                if self.record(tau, "slip", xi, u):
                    return
                continue
            sgn = state[1]
            end = self.slide(tau, xi, u, sgn)
            if end is None:
                return
            tau, xi, u = end
            f = self.required(tau, xi)
            self.margins.decision = min(self.margins.decision, abs(abs(f) - eta))
            if abs(f) <= eta:  # eq. (15): a stick may begin
                state = ("stick", 0)
                u = float(p.d(tau, 1))
                kind = "stick"
            else:
                state = ("slide", -sgn)
                kind = "reversal"
            if self.record(tau, kind, xi, u):
                return


def integrate(
    scenario: Scenario,
    t_end: float,
    *,
    x0: float | None = None,
    v0: float | None = None,
    t0: float = 0.0,
    max_events: int | None = None,
    rtol: float = RTOL,
) -> IndependentSolution:
    """Integrate the stick-slip motion numerically from t0 to t_end.

    Parameters
    ----------
    scenario : Scenario
        The system.
    t_end : float
        End time [s].
    x0, v0 : float, optional
        Initial state [m, m/s]; a missing one is the plate's. With v0 left out the block
        starts at relative rest (static bound).
    t0 : float
        Start time [s].
    max_events : int, optional
        Stop after this many events; the horizon then ends halfway between the last two,
        and the last is dropped, so the returned events are exactly those before t_end.
    rtol : float
        DOP853 relative tolerance (the default is what the tests' 1e-9 bars need).

    Returns
    -------
    IndependentSolution
    """
    s = scenario
    w = s.omega_n
    x, v = s.initial_state(x0, v0, t0)
    it = _Integrator(s, t_end * w, max_events, rtol)
    it.run(t0 * w, x / s.x_s, v / (s.x_s * w), rest=v0 is None)
    tau_end = t_end * w
    events = it.events
    phases = it.phases
    if max_events is not None and len(events) >= max_events:
        tau_end = 0.5 * (events[-1][0] + (events[-2][0] if len(events) > 1 else t0 * w))
        events = events[:-1]
        phases = phases[: len(events) + 1]
    if events:
        it.margins.horizon = tau_end - events[-1][0]
    sx, sv = s.x_s, s.x_s * w
    return IndependentSolution(
        scenario=s,
        t0=t0,
        t_end=tau_end / w,
        events=[IndependentEvent(tau / w, k, xi * sx, u * sv) for tau, k, xi, u in events],
        margins=it.margins,
        _phases=phases,
    )
