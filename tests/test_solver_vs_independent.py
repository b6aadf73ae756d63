"""The exact solver against an independent numerical integration of the same friction law.

Hundreds of seeded random cases span Omega in [0.005, 5] (log-uniform), alpha in [0, 200],
eta in (0, 1] and four kinds of initial state; for each, ``reference.solve`` and
``compare.event_located.integrate`` (scipy DOP853 with event location, no closed form shared)
must give the same event sequence, kind for kind, and the same motion.

Tolerances (issue 2, "Correctness bars"):
- event times to 1e-9 natural periods; the independent integration runs at rtol 3e-14 and
  locates roots to a few ulps, so its own error is ~1e-12 of a period over a case;
- positions to 1e-9 x_s and velocities to 1e-9 x_s omega, at the events and at random
  sample times, for the same reason (states of order alpha <= 200, relative error 1e-13).

A case is set aside only when the independent run itself came within `MARGIN` of a
discrete decision that a perturbation of the size of the tolerances could flip (see
`compare.event_located.Margins`): there the event sequence is ill-conditioned and no tolerance on
times is meaningful. The criterion never looks at the solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest

from compare.event_located import IndependentSolution, integrate
from reference import Scenario, solve

SEED = 20240611
N_CASES = 800
#: Events per case: enough for long stick-slip chains, few enough to keep a case cheap.
MAX_EVENTS = 40
#: Horizon cap in natural periods (a surface period is 200 of them at Omega = 0.005).
MAX_PERIODS = 30.0
#: Margin to a degenerate decision (in F_s, x_s omega or tau) below which a case is
#: ill-conditioned: 1e-7 leaves two orders above the 1e-9 bars and far above the ~1e-12
#: error of either side, so a kept case cannot flip a decision by rounding.
MARGIN = 1e-7
#: The bars of issue 2, in units of the natural period, x_s and x_s omega.
TIME_TOL = 1e-9
STATE_TOL = 1e-9
#: Share of cases the margin criterion may set aside; more would mean the generator or the
#: criterion hides the interesting cases. Random parameters hit a 1e-7 margin rarely.
MAX_EXCLUDED = 0.02
N_SAMPLES = 64


@dataclass(frozen=True)
class Case:
    """One generated comparison: a scenario, an initial state and a horizon."""

    alpha: float
    Omega: float
    eta: float
    start: str  # "rest" | "rest_offset" | "free" | "rest_x0"
    t0: float
    x0: float | None
    v0: float | None
    t_end: float

    def scenario(self) -> Scenario:
        """The scenario with the paper's wiper-blade block (default SI values)."""
        return Scenario.from_dimensionless(alpha=self.alpha, Omega=self.Omega, eta=self.eta)

    def __str__(self) -> str:
        return (
            f"Scenario.from_dimensionless({self.alpha!r}, {self.Omega!r}, {self.eta!r}), "
            f"t_end={self.t_end!r}, x0={self.x0!r}, v0={self.v0!r}, t0={self.t0!r}"
        )


def _draw(rng: np.random.Generator) -> Case:
    """One random case (parameters, initial state, horizon)."""
    Omega = float(10 ** rng.uniform(math.log10(0.005), math.log10(5.0)))
    r = rng.uniform()
    # alpha: the whole range [0, 200] with weight on small amplitudes, where the stick
    # and slide regions of Fig. 4 meet, and a few cases with the plate at rest.
    alpha = 0.0 if r < 0.04 else float(10 ** rng.uniform(-1.0, math.log10(200.0)))
    eta = 1.0 if rng.uniform() < 0.1 else float(rng.uniform(0.01, 1.0))
    s = Scenario.from_dimensionless(alpha=alpha, Omega=Omega, eta=eta)
    t0 = float(rng.uniform(0.0, s.period_b))
    xb, vb = float(s.plate_position(t0)), float(s.plate_velocity(t0))
    start = str(rng.choice(["rest", "rest_offset", "free", "rest_x0"]))
    x0: float | None = None
    v0: float | None = None
    if start == "rest_offset":  # relative rest, stick offset lambda within and beyond F_s
        x0 = xb + float(rng.uniform(-1.5, 1.5)) * s.x_s
    elif start == "rest_x0":  # relative rest anywhere
        x0 = float(rng.uniform(-1.0, 1.0)) * (alpha + 3.0) * s.x_s
    elif start == "free":  # sliding start
        x0 = float(rng.uniform(-1.0, 1.0)) * (alpha + 3.0) * s.x_s
        v0 = vb + float(rng.uniform(-1.0, 1.0)) * (alpha * Omega + 3.0) * s.x_s * s.omega_n
    span = float(rng.uniform(0.1, 3.0)) * max(s.period_n, s.period_b)
    return Case(alpha, Omega, eta, start, t0, x0, v0, t0 + min(span, MAX_PERIODS * s.period_n))


def _cases() -> list[Case]:
    rng = np.random.default_rng(SEED)
    return [_draw(rng) for _ in range(N_CASES)]


CASES = _cases()


@cache
def independent(case: Case) -> IndependentSolution:
    """The independent integration of a case (cached: three tests read it)."""
    s = case.scenario()
    return integrate(s, case.t_end, x0=case.x0, v0=case.v0, t0=case.t0, max_events=MAX_EVENTS)


def compare(case: Case) -> tuple[IndependentSolution, dict[str, float]] | None:
    """Run both sides; None when the case is ill-conditioned, else the largest errors.

    Raises AssertionError on any mismatch of the event sequence or a bar exceeded.
    """
    s = case.scenario()
    ind = independent(case)
    if ind.margins.smallest() < MARGIN:
        return None
    sol = solve(s, ind.t_end, x0=case.x0, v0=case.v0, t0=case.t0)
    got = [(e.kind, e.t, e.x, e.v) for e in sol.events]
    want = [(e.kind, e.t, e.x, e.v) for e in ind.events]
    assert [g[0] for g in got] == [w[0] for w in want], (
        f"event kinds differ for {case}: solver {[g[0] for g in got]}, "
        f"independent {[w[0] for w in want]}"
    )
    assert [p.kind for p in sol.phases] == ind.phase_kinds
    xs, vs, T = s.x_s, s.x_s * s.omega_n, s.period_n
    err = {"t": 0.0, "x": 0.0, "v": 0.0}
    if want:
        g, w = np.array([g[1:] for g in got]), np.array([w[1:] for w in want])
        err["t"] = float(np.max(np.abs(g[:, 0] - w[:, 0]))) / T
        err["x"] = float(np.max(np.abs(g[:, 1] - w[:, 1]))) / xs
        err["v"] = float(np.max(np.abs(g[:, 2] - w[:, 2]))) / vs
    t = np.linspace(case.t0, ind.t_end, N_SAMPLES)[1:-1]
    traj = sol.sample(t)
    x, v, code = ind.evaluate(t)
    err["x"] = max(err["x"], float(np.max(np.abs(traj.x - x))) / xs)
    err["v"] = max(err["v"], float(np.max(np.abs(traj.v - v))) / vs)
    assert traj.phase is not None
    np.testing.assert_array_equal(traj.phase, code, err_msg=f"phases differ for {case}")
    assert err["t"] <= TIME_TOL, f"event time error {err['t']:.3g} T_n for {case}"
    assert err["x"] <= STATE_TOL, f"position error {err['x']:.3g} x_s for {case}"
    assert err["v"] <= STATE_TOL, f"velocity error {err['v']:.3g} x_s omega for {case}"
    return ind, err


@pytest.mark.parametrize("case", CASES, ids=[f"case{i}" for i in range(N_CASES)])
def test_solver_matches_independent_integration(case: Case) -> None:
    """Same events (kind, time, state) and same sampled motion as the ODE integration."""
    if compare(case) is None:
        pytest.skip(f"within {MARGIN} of a degenerate decision (independent margins)")


def test_few_cases_are_ill_conditioned() -> None:
    """The margin criterion sets aside only a small share of the generated cases."""
    excluded = sum(independent(case).margins.smallest() < MARGIN for case in CASES)
    assert excluded <= MAX_EXCLUDED * N_CASES


def test_cases_span_the_regimes() -> None:
    """The generated cases cover every event kind, long chains and every start."""
    kinds: set[str] = set()
    longest = 0
    for case in CASES:
        ind = independent(case)
        kinds |= {e.kind for e in ind.events}
        longest = max(longest, len(ind.events))
    assert kinds == {"slip", "stick", "reversal"}
    assert longest == MAX_EVENTS - 1
    assert {c.start for c in CASES} == {"rest", "rest_offset", "free", "rest_x0"}
