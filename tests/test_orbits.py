"""Periodic orbits by shooting (`reference.orbits`) and `long_term` settling by them.

Every orbit is checked against something it did not compute: the public solver run long
(the motion settles onto the orbit found), re-run over one orbit (it repeats), the
closed-form symmetric cycle of eqs. 19-20 and its monodromy from the saltation at its two
reversals, and the scaling of a never-sticking motion with eta.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from reference import Scenario, solve
from reference.cycles import SlidingCycle
from reference.longterm import long_term
from reference.orbits import continue_orbit, find_orbit


def _scenario(alpha: float, Omega: float, eta: float) -> Scenario:
    return Scenario.from_dimensionless(alpha=alpha, Omega=Omega, eta=eta)


def _section(sol, t: float) -> np.ndarray:
    """Dimensionless (xi, xi') of the exact solution at t."""
    s = sol.scenario
    traj = sol.sample([t])
    return np.array([traj.x[0] / s.x_s, traj.v[0] / (s.x_s * s.omega_n)])


#: Cells whose long-term orbit shooting finds within 50 periods: a slow period-1 spiral
#: (|multiplier| 0.978, which the section classifier called p = 2 after 1000 periods), the
#: paper's symmetric cycle, a stick-slip cycle, and the 6-reversal slide next to 1/Omega = 3.
SETTLING = [
    (4.365, 2.0437, 0.2, "slide", 2.0),
    (8.0, 0.6, 0.5, "slide", 2.0),
    (3.0, 0.5, 2 / 3, "stick-slip", 1.0),
    (16.0, 1 / 3.015151515151515, 0.2, "slide", 6.0),
]


@pytest.mark.parametrize(("alpha", "Omega", "eta", "regime", "turns"), SETTLING)
def test_the_motion_settles_onto_the_orbit_found(alpha, Omega, eta, regime, turns):
    """From relative rest, `long_term` settles by shooting within 50 periods, onto an orbit
    of p = 1 that is stable; the exact solver run on for 1500 periods from the same start
    ends on that orbit. Tolerance 1e-9 (1 + alpha): the largest multiplier is at most 0.98,
    so after ~1500 periods the transient is below 0.98^1500 ~ 1e-13 of its size; what is
    left is the rounding of a long run (~1e-12)."""
    s = _scenario(alpha, Omega, eta)
    lt = long_term(s)
    assert (lt.regime, lt.period_multiple, lt.reversals_per_period) == (regime, 1, turns)
    assert lt.settled_by in {"shooting", "contraction"}
    orbit = find_orbit(s, x0=lt.sections[-1][0] * s.x_s, v0=lt.sections[-1][1] * s.x_s * s.omega_n)
    assert orbit is not None and orbit.stable and orbit.period_multiple == 1
    assert orbit.regime == regime
    end = 1500 * s.period_b
    reached = _section(solve(s, end), end)
    np.testing.assert_allclose(reached, [orbit.xi, orbit.v], atol=1e-9 * (1 + alpha))


@pytest.mark.parametrize(("alpha", "Omega", "eta", "regime", "turns"), SETTLING)
def test_an_orbit_repeats_when_solved_again(alpha, Omega, eta, regime, turns):
    """The orbit `long_term` settled onto (through its last section, at t0), solved
    exactly over p periods with the public solver from t0, comes back to itself to
    1e-10 (1 + alpha), with the orbit's events."""
    s = _scenario(alpha, Omega, eta)
    lt = long_term(s)
    orbit = lt.orbit  # every settled state carries its orbit, however it settled
    assert orbit is not None and orbit.stable
    assert abs(orbit.t0 - (len(lt.sections) - 1) * s.period_b) <= 1e-12 * orbit.t0
    x0, v0 = orbit.initial_state()
    end = orbit.t0 + orbit.period_multiple * s.period_b
    sol = solve(s, end, x0=x0, v0=v0, t0=orbit.t0)
    np.testing.assert_allclose(_section(sol, end), [orbit.xi, orbit.v], atol=1e-10 * (1 + alpha))
    assert {k: sol.count(k) for k in ("slip", "stick", "reversal")} == orbit.events


def test_the_symmetric_cycle_is_the_closed_form_one_with_its_monodromy():
    """Region 2 (alpha = 8 > g0): the orbit found from the closed-form cycle's state at
    t = 0 is that cycle (eqs. 19-20) to 1e-10, and its multipliers -- from central
    differences on the exact map -- are the eigenvalues of the monodromy built from the
    closed form: the free flow turns (xi, xi') by pi / Omega per half period, and each
    reversal multiplies xi' by the saltation factor
    (alpha Omega^2 |sin phi| - eta) / (alpha Omega^2 |sin phi| + eta)
    (the jump 2 eta of the friction over the relative acceleration before the reversal,
    -(eta + alpha Omega^2 |sin phi|), with x = 0 there, eq. 18). Tolerance 1e-7: the
    differences are accurate to ~1e-9 of the Jacobian (step 1e-6 (1 + alpha))."""
    alpha, Omega, eta = 8.0, 0.6, 0.5
    s = _scenario(alpha, Omega, eta)
    cycle = SlidingCycle.of(s)
    assert cycle.exists
    x0, v0 = cycle.initial_state(s, 0.0)
    orbit = find_orbit(s, x0=x0, v0=v0)
    assert orbit is not None and orbit.events == {"slip": 0, "stick": 0, "reversal": 2}
    np.testing.assert_allclose(
        [orbit.xi, orbit.v], [x0 / s.x_s, v0 / (s.x_s * s.omega_n)], atol=1e-10 * (1 + alpha)
    )
    push = alpha * Omega**2 * abs(math.sin(cycle.phi))
    jump = np.diag([1.0, (push - eta) / (push + eta)])
    th = math.pi / Omega
    turn = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
    expected = np.linalg.eigvals(jump @ turn @ jump @ turn)
    got = orbit.multipliers
    np.testing.assert_allclose(sorted(got, key=np.angle), sorted(expected, key=np.angle), atol=1e-7)
    assert orbit.stable


def test_a_stick_forgets_the_velocity():
    """Stick-slip (alpha 3, Omega 0.5, eta 2/3): the map through a stick has rank one, so
    one multiplier is exactly 0. A section inside the stick is one number (lam): shooting
    there (t0 in the middle of the orbit's stick) finds the same orbit, stuck at t0, with
    the multiplier d lam_end / d lam -- checked against the public solver's sections from
    lam +- 1e-5 (a central difference, error ~1e-10 relative) -- which equals the nonzero
    multiplier at the sliding section: both are the one multiplier of the orbit."""
    s = _scenario(3.0, 0.5, 2 / 3)
    orbit = find_orbit(s)
    assert orbit is not None and not orbit.stuck and orbit.multipliers[1] == 0.0
    x0, v0 = orbit.initial_state()
    sol = solve(s, s.period_b, x0=x0, v0=v0)
    stick = next(ph for ph in sol.phases if ph.kind == "stick")
    t0 = 0.5 * (stick.t_start + stick.t_end)
    xi_mid = _section(sol, t0)[0]
    inside = find_orbit(s, x0=xi_mid * s.x_s, t0=t0)
    assert inside is not None and inside.stuck and inside.period_multiple == 1
    assert inside.events == orbit.events
    assert abs(inside.xi - xi_mid) <= 1e-10 * 4
    slopes = []
    for d in (1e-5, -1e-5):
        start = (xi_mid + d) * s.x_s
        end = t0 + s.period_b
        slopes.append(_section(solve(s, end, x0=start, t0=t0), end)[0])
    slope = (slopes[0] - slopes[1]) / 2e-5
    assert inside.multipliers[1] == 0.0
    assert abs(inside.multipliers[0].real - slope) <= 1e-6
    assert abs(inside.multipliers[0] - orbit.multipliers[0]) <= 1e-6


def test_a_continuous_stick_is_a_neutral_orbit():
    """Region 1 from rest: stuck all period, no event; every nearby lam is a sticking
    cycle too (eq. 16), so the multiplier along lam is 1 and the orbit counts as stable."""
    orbit = find_orbit(_scenario(1.2, 0.8, 2 / 3))
    assert orbit is not None and orbit.regime == "stick" and orbit.stable
    np.testing.assert_allclose(orbit.multipliers, [1.0, 0.0], atol=1e-9)


def test_the_six_reversal_orbit_next_to_one_over_omega_three():
    """alpha = 15, Omega = 1/3.015, eta = 0.2 (region 3 of Fig. 4: alpha < g0 = 25.6): a
    stable slide of one period with 6 reversals, 3 per half period, antisymmetric --
    x(t + T_b / 2) = -x(t), checked on the public solver's run of the orbit."""
    s = _scenario(15.0, 1 / 3.015, 0.2)
    lt = long_term(s)
    assert (lt.regime, lt.period_multiple, lt.reversals_per_period) == ("slide", 1, 6.0)
    orbit = find_orbit(s, x0=lt.sections[-1][0] * s.x_s, v0=lt.sections[-1][1] * s.x_s * s.omega_n)
    assert orbit is not None and orbit.stable
    assert orbit.events == {"slip": 0, "stick": 0, "reversal": 6}
    x0, v0 = orbit.initial_state()
    sol = solve(s, s.period_b, x0=x0, v0=v0)
    half = [t for t in (e.t for e in sol.events) if t < 0.5 * s.period_b]
    assert len(half) == 3
    np.testing.assert_allclose(
        _section(sol, 0.5 * s.period_b), [-orbit.xi, -orbit.v], atol=1e-10 * 16
    )


def test_a_continued_orbit_is_the_one_the_motion_settles_onto_there():
    """The 6-reversal orbit at alpha = 15 (Omega = 1/3.015, eta = 0.2) continued to
    alpha = 14.8 is the orbit the motion from rest settles onto at 14.8 (sections to
    1e-9 (1 + alpha): two orbits each repeating to 1e-10 (1 + alpha)), and the symmetric
    cycle of a region-2 cell continued into region 4 (Omega = 0.9, alpha 5.6 -> 4.8) is
    the closed-form cycle of eqs. 18-21 there, which no rest start reaches (it sticks)."""
    s = _scenario(14.8, 1 / 3.015, 0.2)
    orbit = continue_orbit(long_term(_scenario(15.0, 1 / 3.015, 0.2)).orbit, s)
    settled = long_term(s).orbit
    assert orbit is not None and settled is not None and orbit.reversals_per_period == 6.0
    np.testing.assert_allclose([orbit.xi, orbit.v], [settled.xi, settled.v], atol=1e-9 * 15.8)
    s = _scenario(4.8, 0.9, 0.2)
    orbit = continue_orbit(long_term(_scenario(5.6, 0.9, 0.2)).orbit, s)
    assert long_term(s).regime == "stick"
    assert orbit is not None and orbit.regime == "slide" and orbit.stable
    x0, v0 = SlidingCycle.of(s).initial_state(s, 0.0)
    np.testing.assert_allclose(
        [orbit.xi, orbit.v], [x0 / s.x_s, v0 / (s.x_s * s.omega_n)], atol=1e-9 * 5.8
    )


def test_a_continued_orbit_ends_where_its_reversal_margin_does():
    """Down the 6-reversal wedge's column (Omega = 1/3.015, eta = 0.2) the orbit's
    smallest reversal margin |f| - eta shrinks (0.08 at alpha/eta = 79, 0.008 at 65) and
    the orbit ends: one step further (alpha/eta = 63.75) continuation finds none, and no
    start slides there -- the wedge's lower edge is where the orbit stops existing, not
    the edge of what the five starts reach."""
    Omega, eta = 1 / 3.015, 0.2
    orbit = long_term(_scenario(65.0 * eta, Omega, eta)).orbit
    assert orbit is not None and orbit.reversals_per_period == 6.0 and orbit.margin < 0.01
    below = _scenario(63.75 * eta, Omega, eta)
    assert continue_orbit(orbit, below) is None
    starts = [(None, None), (0.0, 0.0), (2 * below.x_s, 0.0), (-2 * below.x_s, 0.0)]
    assert all(long_term(below, x0=x0, v0=v0).regime != "slide" for x0, v0 in starts)


def test_a_never_sticking_motion_depends_on_eta_only_through_the_scaling():
    """xi'' + xi = +-eta, the relative velocity xi' - alpha Omega cos(Omega tau) and the
    reversal test |f| > eta (eq. 15) are all homogeneous in (xi, alpha, eta): a motion that
    never sticks at (alpha, eta) is c times the one at (alpha / c, eta / c). Checked on
    the 6-reversal orbit at eta = 0.2 and 0.4 (c = 2): the sections scale by c and the
    multipliers and events are the same; tolerances 1e-10 (1 + alpha) on the sections
    (the orbits' residual), 1e-7 on multipliers (the differences)."""
    Omega = 1 / 3.015
    orbits = []
    for c in (1.0, 2.0):
        s = _scenario(15.0 * c, Omega, 0.2 * c)
        lt = long_term(s)
        orbit = find_orbit(
            s, x0=lt.sections[-1][0] * s.x_s, v0=lt.sections[-1][1] * s.x_s * s.omega_n
        )
        assert orbit is not None
        orbits.append(orbit)
    one, two = orbits
    np.testing.assert_allclose([two.xi, two.v], [2 * one.xi, 2 * one.v], atol=1e-10 * 31)
    np.testing.assert_allclose(two.multipliers, one.multipliers, atol=1e-7)
    assert two.events == one.events
    # the same on the solver's events from a scaled start that slides throughout
    s1, s2 = _scenario(15.0, Omega, 0.2), _scenario(30.0, Omega, 0.4)
    t1 = [
        e.t
        for e in solve(
            s1, 3 * s1.period_b, x0=one.xi * s1.x_s, v0=one.v * s1.x_s * s1.omega_n
        ).events
    ]
    t2 = [
        e.t
        for e in solve(
            s2, 3 * s2.period_b, x0=two.xi * s2.x_s, v0=two.v * s2.x_s * s2.omega_n
        ).events
    ]
    np.testing.assert_allclose(np.array(t2) * s2.omega_n, np.array(t1) * s1.omega_n, atol=1e-9)


def test_period_multiples_of_spirals_are_their_smallest():
    """Slow spirals onto a period-1 slide (complex multipliers of modulus 0.97-0.98) that the
    section classifier alone reported as p = 2 and p = 5 after 1000 periods: shooting
    names p = 1 within 50 periods, and the exact orbit repeats after one period."""
    for alpha, Omega, eta in ((4.365, 2.0437, 0.2), (10.0, 2.5, 0.85)):
        s = _scenario(alpha, Omega, eta)
        lt = long_term(s)
        assert (lt.regime, lt.period_multiple, lt.settled_by) == ("slide", 1, "shooting")
        assert lt.orbit is not None and lt.orbit.stable
        assert 0.95 < np.abs(lt.orbit.multipliers).max() < 1.0
        assert np.iscomplexobj(lt.orbit.multipliers) and lt.orbit.multipliers[0].imag != 0.0


def test_the_closed_form_cycle_is_not_always_a_possible_motion():
    """Omega = 1/3.15, alpha = 4.277, eta = 0.2: eqs. 20-21 hold (alpha >= g0), but started
    on the closed-form cycle at t = 0 the relative velocity vanishes at tau = 3.1275,
    before the cycle's reversal at tau = 7.0287 (its start minus half a period), and the
    motion settles into stick-slip."""
    s = _scenario(4.277, 1 / 3.15, 0.2)
    cycle = SlidingCycle.of(s)
    assert cycle.exists
    x0, v0 = cycle.initial_state(s, 0.0)
    first = solve(s, s.period_b, x0=x0, v0=v0).events[0]
    assert abs(first.t * s.omega_n - 3.1275) < 1e-4
    predicted = cycle.start(s) * s.omega_n - cycle.half_period
    assert abs(predicted - 7.0287) < 1e-4 and first.t * s.omega_n < predicted
    assert long_term(s, x0=x0, v0=v0).regime == "stick-slip"


def test_not_settled_says_why():
    """A slow spiral cut at 2 periods (too few for its events to show a pattern), and a
    stick-slip orbit of 9 periods looked for with max_multiple 8 (Newton's method finds no
    orbit of the multiples up to 8): each is "not settled" with its reason; with
    max_multiple 9 the second settles, with p = 9."""
    short = long_term(_scenario(4.365, 2.0437, 0.2), max_periods=2)
    assert short.regime == "not settled" and "never repeated" in short.reason
    nine = long_term(_scenario(2.4, 0.3316582914572864, 0.2))
    assert nine.regime == "not settled" and nine.reason.startswith("no convergent orbit")
    assert (
        long_term(
            _scenario(2.4, 0.3316582914572864, 0.2), max_periods=60, max_multiple=9
        ).period_multiple
        == 9
    )


def test_find_orbit_rejects_bad_arguments():
    s = _scenario(3.0, 0.5, 2 / 3)
    with pytest.raises(ValueError, match="multiple must be an integer >= 1, got 0"):
        find_orbit(s, multiple=0)
    with pytest.raises(ValueError, match="tol must be a finite number > 0"):
        find_orbit(s, tol=-1.0)
