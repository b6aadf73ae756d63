"""Invariants of the exact solution and the hard cases of issue 2, by name.

Whatever the parameters, a solution of the friction law (paper, eqs. 1, 2, 5, 13-15) has
continuous x and v, a friction force within F_s while it sticks and equal to F_k against
the relative velocity while it slides, a stick that keeps x - x_b constant, and events
that agree with the phases on either side. These hold exactly, so the tolerances below
only absorb floating-point rounding of states of size ~(1 + alpha) x_s.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from test_solver_vs_independent import Case, compare

from reference import SLIDE_NEG, SLIDE_POS, STICK, Scenario, Solution, solve

#: Rounding bound, relative to the size of the state: the closed forms are evaluated in
#: double precision (eps 2.2e-16) with a few dozen operations and arguments up to ~1e3.
ROUND = 1e-12
#: Time offset [natural periods] from an event at which the slide direction is read off
#: the sign of v_rel: far above rounding, and v_rel grows at least like (1 - eta) tau
#: (or like tau^2 when eta = 1) away from the event.
SIGN_OFFSET = 1e-6
SAMPLES = 2000

KIND_CODE = {"stick": STICK, "slide+": SLIDE_POS, "slide-": SLIDE_NEG}


def _scale(s: Scenario) -> tuple[float, float, float]:
    """Position, velocity and force scales of the rounding bound (x_s, x_s omega, F_s)."""
    size = 1.0 + s.alpha * (1.0 + s.Omega**2)
    return size * s.x_s, size * s.x_s * s.omega_n, size * s.F_s


def _needed_friction(s: Scenario, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Friction that keeps the block on the plate, m x_b'' + k x [N] (eq. 6)."""
    return -s.mass * s.omega_b**2 * s.plate_position(t) + s.stiffness * x


def check_structure(sol: Solution) -> None:
    """Phases tile [t0, t_end]; every event separates two different phases consistently."""
    ev, ph = sol.events, sol.phases
    assert len(ph) == len(ev) + 1 == sol.n_phases  # O(events) storage
    # the ends may be t0 and t_end converted to tau and back: one ulp
    ulp = 4 * np.finfo(float).eps * max(abs(sol.t0), abs(sol.t_end))
    assert abs(ph[0].t_start - sol.t0) <= ulp and abs(ph[-1].t_end - sol.t_end) <= ulp
    for e, a, b in zip(ev, ph[:-1], ph[1:], strict=True):
        assert a.t_end == b.t_start == e.t
        assert sol.t0 < e.t < sol.t_end
        if e.kind == "slip":
            assert a.kind == "stick" and b.kind != "stick"
        elif e.kind == "stick":
            assert a.kind != "stick" and b.kind == "stick"
        else:
            assert e.kind == "reversal"
            assert {a.kind, b.kind} == {"slide+", "slide-"}, (
                f"reversal at t = {e.t!r} s from {a.kind} to {b.kind}"
            )
    times = [e.t for e in ev]
    assert times == sorted(times) and len(set(times)) == len(times)


def check_events(sol: Solution) -> None:
    """x, v continuous at every event; v_rel = 0 there; the decision of eq. 15 / eq. 11."""
    s = sol.scenario
    xs, vs, fs = _scale(s)
    for e in sol.events:
        before = np.nextafter(e.t, -math.inf)
        tr = sol.sample(np.array([before, e.t]))
        assert abs(tr.x[0] - tr.x[1]) <= ROUND * xs and abs(tr.x[1] - e.x) <= ROUND * xs
        assert abs(tr.v[0] - tr.v[1]) <= ROUND * vs and abs(tr.v[1] - e.v) <= ROUND * vs
        assert abs(e.v - float(s.plate_velocity(e.t))) <= ROUND * vs  # relative rest
        need = abs(float(_needed_friction(s, np.array(e.t), np.array(e.x))))
        if e.kind == "slip":  # the static bound is reached (eq. 11)
            assert abs(need - s.F_s) <= ROUND * fs
        elif e.kind == "stick":  # a stick may begin only within F_k (eq. 15)
            assert need <= s.F_k + ROUND * fs
        else:  # otherwise the block slides on
            assert need >= s.F_k - ROUND * fs


def check_phases(sol: Solution) -> None:
    """Friction bounds, the stick constraint and the slide direction, sampled densely."""
    s = sol.scenario
    xs, vs, fs = _scale(s)
    eps = SIGN_OFFSET * s.period_n
    for p in sol.phases:
        code = KIND_CODE[p.kind]
        t = np.linspace(p.t_start, p.t_end, 9)[1:-1]
        if p.t_end - p.t_start > 2 * eps:  # read the direction just inside the phase too
            t = np.concatenate([[p.t_start + eps], t, [p.t_end - eps]])
        tr = sol.sample(t)
        assert tr.phase is not None and np.all(tr.phase == code)
        if code == STICK:
            assert np.all(np.abs(tr.friction) <= s.F_s + ROUND * fs)
            np.testing.assert_allclose(
                tr.friction, _needed_friction(s, t, tr.x), rtol=0, atol=ROUND * fs
            )
            assert np.ptp(tr.x_rel) <= ROUND * xs  # x = x_b + C (eq. 5), C constant
            assert np.all(np.abs(tr.v_rel) <= ROUND * vs)
        else:
            np.testing.assert_allclose(tr.friction, -code * s.F_k, rtol=ROUND, atol=0)
            # the slide's direction, above rounding: a slide that ends exactly on |f| = eta
            # (a turning point at the spring's equilibrium with F_k) rests to rounding
            assert np.all(tr.v_rel * code > -ROUND * vs), f"{p.kind} with v_rel of the other sign"


def matches_independent(
    s: Scenario, t_end: float, x0: float | None = None, v0: float | None = None, t0: float = 0.0
) -> None:
    """The run agrees with the independent integration to the bars of issue 2."""
    case = Case(s.alpha, s.Omega, s.eta, "named", t0, x0, v0, t_end)
    assert compare(case) is not None, "the named case must be well-conditioned"


def check_all(sol: Solution) -> None:
    """Every invariant of a solution."""
    check_structure(sol)
    check_events(sol)
    check_phases(sol)
    tr = sol.sample(np.linspace(sol.t0, sol.t_end, SAMPLES))
    assert np.all(np.isfinite(tr.x)) and np.all(np.isfinite(tr.v))


#: Where the generated runs stop short of Omega = 1 (exact resonance itself is generated).
NEAR_RESONANCE = 1e-9


@st.composite
def runs(draw: st.DrawFn) -> tuple[Scenario, float, float | None, float | None, float]:
    """A scenario over the issue's ranges, an initial state and a horizon."""
    Omega = 10 ** draw(st.floats(math.log10(0.005), math.log10(5.0)))
    # A known limitation, tested by name (test_known_limitation_rounding_chatter_at_resonance):
    # within 1e-9 of Omega = 1 a slide can carry a relative velocity below rounding.
    assume(Omega == 1.0 or abs(Omega - 1.0) > NEAR_RESONANCE)
    alpha = draw(st.one_of(st.just(0.0), st.floats(0.0, 200.0), st.floats(0.05, 5.0)))
    eta = draw(st.one_of(st.just(1.0), st.floats(0.01, 1.0)))
    s = Scenario.from_dimensionless(alpha=alpha, Omega=Omega, eta=eta)
    t0 = draw(st.floats(0.0, 1.0)) * s.period_b
    start = draw(st.sampled_from(["rest", "offset", "free"]))
    x0 = v0 = None
    if start == "offset":
        x0 = float(s.plate_position(t0)) + draw(st.floats(-2.0, 2.0)) * s.x_s
    elif start == "free":
        x0 = draw(st.floats(-1.0, 1.0)) * (alpha + 3) * s.x_s
        v0 = draw(st.floats(-1.0, 1.0)) * (alpha * Omega + 3) * s.x_s * s.omega_n
    span = draw(st.floats(0.05, 3.0)) * min(max(s.period_n, s.period_b), 30 * s.period_n)
    return s, t0 + span, x0, v0, t0


@settings(
    max_examples=300,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(runs())
def test_invariants_hold_for_generated_runs(
    run: tuple[Scenario, float, float | None, float | None, float],
) -> None:
    """Continuity, friction bounds, stick constraint and consistent events, everywhere."""
    s, t_end, x0, v0, t0 = run
    check_all(solve(s, t_end, x0=x0, v0=v0, t0=t0))


# --- hard cases, by name ----------------------------------------------------------------


def test_near_resonance_on_the_static_bound_with_eta_one() -> None:
    """Omega = 1 + 2.3e-12, eta = 1, from relative rest exactly on the static bound: the
    stick ends at tau = pi / Omega (eq. 12a), and in the slide after it the two sinusoids of
    the relative velocity cancel to ~1e-12, below u's rounding: certified steps of M2 alone
    crawled an ulp at a time and hit the step cap (a RuntimeError that hypothesis found).
    The beat bound of u steps across. The block stays on the plate to within the beat:
    |x - x_b - x_s| and |v - v_b| of order |Omega^2 - 1| alpha (4.6e-12), 1e-10 allowing
    for rounding of x and x_b of size 1 (x_s units)."""
    s = Scenario.from_dimensionless(alpha=1.0, Omega=1.0 + 2.3e-12, eta=1.0)
    sol = solve(s, s.period_n, x0=s.x_s)
    check_all(sol)
    assert [e.kind for e in sol.events] == ["slip", "stick"]
    assert sol.events[0].t == pytest.approx(math.pi / s.Omega / s.omega_n, rel=1e-14)
    tr = sol.sample(np.linspace(0.0, s.period_n, 2001))
    assert np.max(np.abs(tr.x_rel / s.x_s - 1.0)) < 1e-10
    assert np.max(np.abs(tr.v_rel)) / (s.x_s * s.omega_n) < 1e-10


@pytest.mark.xfail(strict=True, reason="known limitation: rounding chatter near resonance")
def test_known_limitation_rounding_chatter_at_resonance() -> None:
    """A finding about the reference, kept visible: Omega = 1 + 2.3e-12, eta = 1, alpha =
    0.25, from relative rest on the static bound. f = 1 + 1.2e-12 sin(Omega tau): the slide
    after the slip at tau = pi has a relative velocity of ~1e-12 tau^2 / 2, below the
    rounding of u (its two O(1) sinusoids cancel), so a rounding zero ends it at once, the
    stick that follows leaves its bound at once, and so on: 870 events at ulp spacing
    within one natural period instead of (as at alpha = 1, above) one slip and one stick.
    Computing u free of that cancellation near Omega = 1 is the fix; until then the
    generated runs keep 1e-9 away from Omega = 1."""
    s = Scenario.from_dimensionless(alpha=0.25, Omega=1.0 + 2.3e-12, eta=1.0)
    sol = solve(s, s.period_n, x0=s.x_s)
    assert len(sol.events) <= 2


def test_transition_exactly_at_the_horizon_is_not_an_event() -> None:
    """A slide that ends exactly at t_end (alpha = 0, eta = 1, released at rest from 2 x_s:
    it stops at x = 0 after half a natural period, tau = pi) ends the run; its stop lies on
    the horizon, not inside it, so no event and no zero-length last phase."""
    s = Scenario.from_dimensionless(alpha=0.0, Omega=0.1, eta=1.0)
    sol = solve(s, s.period_n / 2, x0=2 * s.x_s)
    assert len(sol.events) == 0 and sol.n_phases == 1
    check_all(sol)


@pytest.mark.parametrize("Omega", [0.01, 0.1, 0.5, 2.0])
def test_eta_one(Omega: float) -> None:
    """eta = 1: the relative acceleration vanishes at breakaway, v_rel grows like tau^2.

    The slide after a slip must not stop at its own start: no zero-length phase and no
    reversal that keeps the direction.
    """
    s = Scenario.from_dimensionless(alpha=10.0, Omega=Omega, eta=1.0)
    t_end = min(s.period_b, 40 * s.period_n)
    sol = solve(s, t_end)
    assert sol.count("slip") > 0
    check_all(sol)
    matches_independent(s, t_end)


@pytest.mark.parametrize("alpha", [0.5, 10.0, 200.0, 1e6])
@pytest.mark.parametrize("lam", [0.0, 0.7, -0.99])
def test_omega_one_locks_from_relative_rest(alpha: float, lam: float) -> None:
    """Omega = 1: resonant locking, the needed friction is lam F_s for any alpha (eq. 7)."""
    s = Scenario.from_dimensionless(alpha=alpha, Omega=1.0, eta=2 / 3)
    t0 = 0.37 * s.period_b
    sol = solve(s, t0 + 1e3 * s.period_b, x0=float(s.plate_position(t0)) + lam * s.x_s, t0=t0)
    assert sol.events == ()
    check_all(sol)
    tr = sol.sample(np.linspace(t0, sol.t_end, 101))
    np.testing.assert_allclose(tr.friction, lam * s.F_s, rtol=0, atol=ROUND * _scale(s)[2])


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7])
@pytest.mark.parametrize("alpha", [0.8, 30.0])
def test_inverse_omega_integer(n: int, alpha: float) -> None:
    """1/Omega an integer, where eq. 20 of the sliding cycle degenerates."""
    s = Scenario.from_dimensionless(alpha=alpha, Omega=1.0 / n, eta=0.5)
    t_end = min(3 * s.period_b, 15 * s.period_n)
    for x0, v0 in ((None, None), (0.0, 0.0)):
        check_all(solve(s, t_end, x0=x0, v0=v0))
        matches_independent(s, t_end, x0, v0)


def grazing_start(s: Scenario, eps: float, back: float = 0.3) -> tuple[float, float, float]:
    """(t0, x0, v0) of a slide+ whose v_rel has a minimum eps at tau* = pi / Omega.

    Built backwards from tau*, where the relative acceleration vanishes, with the slide's
    free motion xi = F + c1 cos + c2 sin (F = -eta); ``back`` is the slide's length before
    tau* in tau. eps > 0: a near miss; eps < 0: two stops 2 sqrt(2 |eps| / j) apart;
    eps = 0: a tangential zero.
    """
    alpha, om, eta, w = s.alpha, s.Omega, s.eta, s.omega_n
    tau_star = math.pi / om
    u_star = alpha * om * math.cos(om * tau_star) + eps
    xi_star = -eta + alpha * om**2 * math.sin(om * tau_star)  # a_rel = 0 at tau*
    c, sn = math.cos(back), math.sin(back)
    xi0 = -eta + (xi_star + eta) * c - u_star * sn
    u0 = (xi_star + eta) * sn + u_star * c
    return (tau_star - back) / w, xi0 * s.x_s, u0 * s.x_s * w


GRAZING = Scenario.from_dimensionless(
    alpha=5.0, Omega=0.3, eta=0.5
)  # j_rel = alpha Omega (1 - Omega^2)
#: Horizon after tau* [natural periods]: a stick begun there lasts ~0.06 periods, as the
#: needed friction runs from -eta to -1 at the rate alpha Omega (1 - Omega^2).
GRAZING_AFTER = 0.03


def test_grazing_near_miss_is_no_event() -> None:
    """v_rel dips to +1e-5 x_s omega without reaching 0: the slide goes on."""
    s = GRAZING
    t0, x0, v0 = grazing_start(s, 1e-5)
    t_star = math.pi / s.Omega / s.omega_n
    t_end = t_star + GRAZING_AFTER * s.period_n
    sol = solve(s, t_end, x0=x0, v0=v0, t0=t0)
    assert sol.events == ()
    check_all(sol)
    matches_independent(s, t_end, x0, v0, t0)


def test_grazing_crossing_pair_sticks_at_the_first_zero() -> None:
    """v_rel dips to -1e-5: two zeros 0.008 tau apart, the first one starts a stick."""
    s = GRAZING
    t0, x0, v0 = grazing_start(s, -1e-5)
    tau_star = math.pi / s.Omega
    j = s.alpha * s.Omega * (1 - s.Omega**2)
    half_gap = math.sqrt(2e-5 / j) / s.omega_n
    t_end = tau_star / s.omega_n + GRAZING_AFTER * s.period_n
    sol = solve(s, t_end, x0=x0, v0=v0, t0=t0)
    assert [e.kind for e in sol.events] == ["stick"]
    # the quadratic estimate of the first zero holds to a few percent of the half gap
    assert abs(sol.events[0].t - (tau_star / s.omega_n - half_gap)) <= 0.05 * half_gap
    check_all(sol)
    matches_independent(s, t_end, x0, v0, t0)


def test_tangential_zero_is_handled_consistently() -> None:
    """v_rel touches 0 exactly: either a stick there (|f| = eta, eq. 15) or none."""
    s = GRAZING
    t0, x0, v0 = grazing_start(s, 0.0)
    t_star = math.pi / s.Omega / s.omega_n
    sol = solve(s, t_star + GRAZING_AFTER * s.period_n, x0=x0, v0=v0, t0=t0)
    check_all(sol)
    kinds = [e.kind for e in sol.events]
    assert kinds in ([], ["stick"])
    if kinds:  # within the conditioning of a double root: sqrt(rounding)
        assert abs(sol.events[0].t - t_star) <= 1e-6 * s.period_n


def test_alpha_zero_is_the_coulomb_damped_oscillator() -> None:
    """Plate at rest: turning points every half period, 2 eta x_s apart, stop within eta."""
    eta = 0.5
    s = Scenario.from_dimensionless(alpha=0.0, Omega=0.3, eta=eta)
    sol = solve(s, 10 * s.period_n, x0=5.3 * s.x_s)
    kinds = [e.kind for e in sol.events]
    assert kinds == ["reversal"] * 4 + ["stick"]
    half = 0.5 * s.period_n
    for n, e in enumerate(sol.events, start=1):
        assert abs(e.t - n * half) <= 1e-9 * s.period_n
        assert abs(e.x - (-1) ** n * (5.3 - 2 * n * eta) * s.x_s) <= 1e-9 * s.x_s
    check_all(sol)
    matches_independent(s, sol.t_end, 5.3 * s.x_s)
    tr = sol.sample(np.linspace(sol.events[-1].t, sol.t_end, 50))
    np.testing.assert_allclose(tr.x, -0.3 * s.x_s, rtol=0, atol=ROUND * s.x_s)


def test_turning_point_exactly_on_the_kinetic_bound() -> None:
    """Plate at rest, eta = 31/64, released at 93/64 x_s: the first half swing ends at
    x = 2 eta - 93/64 = -eta exactly, where the spring holds exactly F_k. The block then
    stays there (to rounding) whichever side of eq. 15's bound rounding puts it."""
    s = Scenario.from_dimensionless(alpha=0.0, Omega=0.3, eta=31 / 64)
    sol = solve(s, 3 * s.period_n, x0=93 / 64 * s.x_s, v0=0.0)
    check_all(sol)
    half = 0.5 * s.period_n
    tr = sol.sample(np.linspace(half, sol.t_end, 50))
    np.testing.assert_allclose(tr.x, -31 / 64 * s.x_s, rtol=0, atol=ROUND * s.x_s)


def test_rest_start_exactly_on_the_static_bound_is_a_slide() -> None:
    """eta = 1, relative rest at x0 = -A = -x_s: the friction needed is exactly -F_s and
    growing in size, so the block slides from t0 on, as for |f| > 1 (no event at t0)."""
    s = Scenario.from_dimensionless(alpha=1.0, Omega=2.0, eta=1.0)
    sol = solve(s, 0.5 * s.period_b, x0=-s.amplitude)
    check_all(sol)
    assert sol.phases[0].kind == "slide+"
    assert all(e.t > sol.t0 for e in sol.events)


@pytest.mark.parametrize("Omega", [0.05, 0.7, 3.0])
def test_very_large_alpha(Omega: float) -> None:
    """alpha = 1e6: states a million x_s large, the invariants still hold."""
    s = Scenario.from_dimensionless(alpha=1e6, Omega=Omega, eta=0.6)
    sol = solve(s, min(2 * s.period_b, 20 * s.period_n))
    check_all(sol)


@pytest.mark.parametrize("start", ["stick", "slide"])
def test_t_end_inside_the_first_phase(start: str) -> None:
    """A horizon shorter than the first phase: no event, one phase [t0, t_end]."""
    s = Scenario.from_dimensionless(alpha=2.0, Omega=0.2, eta=0.5)
    if start == "stick":
        x0, v0 = None, None  # |f| = 0 at t0 = 0: sticks until |f| = 1
        kind = "stick"
    else:
        x0, v0 = 0.0, 3.0 * s.x_s * s.omega_n  # v_rel > 0
        kind = "slide+"
    t_end = 1e-3 * s.period_n
    sol = solve(s, t_end, x0=x0, v0=v0)
    assert sol.events == ()
    assert [(p.t_start, p.t_end, p.kind) for p in sol.phases] == [(0.0, t_end, kind)]
    check_all(sol)
    matches_independent(s, t_end, x0, v0)


def test_storage_is_o_events() -> None:
    """One row per phase: 1e6 surface periods of locking cost no more than one phase."""
    lock = Scenario.from_dimensionless(alpha=50.0, Omega=1.0, eta=0.5)
    wiper = Scenario.wiper()
    solve(lock, lock.period_b)  # compile outside the measurement
    tracemalloc.start()
    try:
        sol = solve(lock, 1e6 * lock.period_b)
        _, lock_peak = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        long = solve(wiper, 10 * wiper.period_b)
        _, wiper_peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert sol.n_phases == 1
    assert long.n_phases == len(long.events) + 1
    # A time-stepped record would need ~1e8 (lock) and ~1e7 (wiper) samples; the bound
    # allows a fixed 128 KiB plus 1 KiB per event.
    assert lock_peak <= 128 * 1024
    assert wiper_peak <= 128 * 1024 + 1024 * len(long.events)
