"""The solver reproduces what the paper states: the sliding limit cycle, the wiper blade's
stick-slip count, resonant locking; and the long-term classifier names the regimes."""

import numpy as np
import pytest

from reference import Scenario, solve
from reference.cycles import SlidingCycle
from reference.longterm import classify_sections, long_term
from reference.maps import g0


@pytest.mark.parametrize(
    ("alpha", "Omega", "eta"), [(8.0, 0.6, 0.5), (3.0, 2.0, 0.85), (40.0, 0.3, 0.2)]
)
def test_solver_started_on_the_sliding_cycle_stays_on_it(alpha, Omega, eta):
    s = Scenario.from_dimensionless(alpha=alpha, Omega=Omega, eta=eta)
    cycle = SlidingCycle.of(s)
    assert cycle.exists and alpha >= g0(Omega=Omega, eta=eta)  # eq. 21 holds
    t0 = cycle.start(s) + 0.3 * s.period_b  # mid-slide, so no stick decision at t0
    x0, v0 = cycle.initial_state(s, t0)
    t_end = t0 + 6 * s.period_b
    sol = solve(s, t_end, x0=x0, v0=v0, t0=t0)
    # a reversal at every half period, nothing else
    assert {e.kind for e in sol.events} == {"reversal"}
    np.testing.assert_allclose(np.diff(sol.event_times), s.period_b / 2, rtol=1e-12)
    t = np.linspace(t0, t_end, 4001)
    xi, v = cycle.state((t - cycle.start(s)) * s.omega_n)
    traj = sol.sample(t)
    # 1e-12 x_s: the closed form and the solver differ only by rounding over 12 phases
    assert np.max(np.abs(traj.x / s.x_s - xi)) < 1e-12
    assert np.max(np.abs(traj.v / (s.x_s * s.omega_n) - v)) < 1e-12


def test_sliding_cycle_absent_below_g0_and_at_odd_inverse_omega():
    assert not SlidingCycle.of(Scenario.from_dimensionless(alpha=1.0, Omega=0.6, eta=0.5)).exists
    assert not SlidingCycle.of(Scenario.from_dimensionless(alpha=50.0, Omega=1 / 3, eta=0.5)).exists


def test_wiper_case_has_about_126_stick_slip_cycles_per_period():
    s = Scenario.wiper()
    sol = solve(s, s.period_b)
    # "about 126" (section 5); the exact count from relative rest at t = 0 is 125 sticks
    assert 120 <= sol.count("stick") <= 130
    assert sol.count("slip") == sol.count("stick") + 1  # it ends in a slide
    assert sol.count("reversal") == 0


def test_wiper_spectrum_peaks_at_surface_and_natural_frequency():
    """Fig. 8: the dominant peak of x(t) is at the surface frequency, a second major one
    at the natural frequency."""
    s = Scenario.wiper()
    n_periods = 4
    t = np.linspace(0, n_periods * s.period_b, 2**18, endpoint=False)
    x = solve(s, n_periods * s.period_b).sample(t).x
    spec = np.abs(np.fft.rfft(x - x.mean()))
    freq = np.fft.rfftfreq(len(t), t[1] - t[0]) * 2 * np.pi  # rad/s
    assert freq[np.argmax(spec)] == pytest.approx(s.omega_b, rel=1e-6)
    away = freq > 10 * s.omega_b
    second = freq[away][np.argmax(spec[away])]
    # the stick-slip oscillation rides near, not exactly at, the natural frequency
    assert second == pytest.approx(s.omega_n, rel=0.1)


@pytest.mark.parametrize("alpha", [0.5, 10.0, 1e4])
def test_resonant_locking_at_omega_1_for_any_alpha(alpha):
    s = Scenario.from_dimensionless(alpha=alpha, Omega=1.0, eta=0.5)
    sol = solve(s, 10 * s.period_b)
    assert sol.events == ()
    t = np.linspace(0, 10 * s.period_b, 1001)
    traj = sol.sample(t)
    # the block rides the plate: x and x_b differ only by the rounding of the two ways
    # they are computed (dimensionless then scaled, or SI directly), a few ulps of A
    assert np.max(np.abs(traj.x - traj.x_b)) <= 8 * np.finfo(float).eps * s.amplitude
    assert long_term(s).regime == "stick"


@pytest.mark.parametrize(
    ("alpha", "Omega", "eta", "regime"),
    [
        (1.2, 0.8, 2 / 3, "stick"),  # region 1, from relative rest
        (3.0, 0.5, 2 / 3, "stick-slip"),  # region 3
        (8.0, 0.6, 0.5, "slide"),  # region 2, reaches the symmetric cycle
        (111.4, 0.007, 2 / 3, "stick-slip"),  # the wiper blade
    ],
)
def test_long_term_regimes(alpha, Omega, eta, regime):
    lt = long_term(Scenario.from_dimensionless(alpha=alpha, Omega=Omega, eta=eta), max_periods=400)
    assert lt.regime == regime
    assert lt.period_multiple >= 1


def _cycle_section(s: Scenario) -> tuple[float, float]:
    """The closed-form sliding cycle's state at the sections t = n T_b (eq. 19)."""
    cycle = SlidingCycle.of(s)
    xi, v = cycle.state(-cycle.start(s) * s.omega_n % (2 * np.pi / s.Omega))
    return float(xi), float(v)


def test_long_term_slide_settles_onto_the_closed_form_cycle():
    """Region 2 from rest: shooting finds the orbit the slide approaches, and it is the
    closed-form cycle of eqs. 18-21 (one reversal per half period) to 1e-10 (1 + alpha),
    the residual its exact re-solve is held to."""
    s = Scenario.from_dimensionless(alpha=8.0, Omega=0.6, eta=0.5)
    lt = long_term(s, max_periods=400)
    assert (lt.regime, lt.settled_by, lt.period_multiple) == ("slide", "shooting", 1)
    assert lt.reversals_per_period == 2.0  # one per half period (eqs. 18-21)
    assert lt.orbit is not None and lt.orbit.stable
    xi, v = _cycle_section(s)  # the orbit's section is at a whole number of periods
    assert abs(lt.orbit.xi - xi) + abs(lt.orbit.v - v) < 1e-10 * (1 + s.alpha)


def test_contraction_stops_within_its_tail_bound_of_the_cycle():
    """The section tests alone (`classify_sections`, as for an engine's run) on the exact
    sections of the slide from rest: it settles by contraction once the geometric tail is
    within tol_extrap (1 + alpha), and the last section is then that close to the
    closed-form cycle (a factor 2 for the ratio estimated from three distances)."""
    s = Scenario.from_dimensionless(alpha=8.0, Omega=0.6, eta=0.5)
    n = 400
    times = s.period_b * np.arange(n + 1)
    traj = solve(s, times[-1]).sample(times)
    sections = np.column_stack([traj.x / s.x_s, traj.v / (s.x_s * s.omega_n)])
    never = np.zeros(n)

    def classify(k):  # the sections 0..k, as a run of k periods would record them
        return classify_sections(s, sections[: k + 1], never[:k], never[:k].astype(int))

    first = next(k for k in range(3, n + 1) if classify(k).regime != "not settled")
    lt = classify(first)
    assert (lt.regime, lt.settled_by, lt.period_multiple) == ("slide", "contraction", 1)
    xi, v = _cycle_section(s)
    gap = abs(sections[first, 0] - xi) + abs(sections[first, 1] - v)
    assert gap <= 2 * 1e-6 * (1 + s.alpha)


def test_long_term_region_4_is_bistable():
    """Region 4 (eta = 0.2, Omega = 1.2, alpha = 2): sticks from relative rest, slides for
    ever from the sliding cycle's state."""
    s = Scenario.from_dimensionless(alpha=2.0, Omega=1.2, eta=0.2)
    assert long_term(s).regime == "stick"
    cycle = SlidingCycle.of(s)
    t0 = cycle.start(s) + 0.3 * s.period_b
    x0, v0 = cycle.initial_state(s, t0)
    assert long_term(s, x0=x0, v0=v0, t0=t0).regime == "slide"


def test_long_term_rejects_bad_arguments():
    s = Scenario.wiper()
    with pytest.raises(ValueError, match="max_periods"):
        long_term(s, max_periods=0)
    with pytest.raises(ValueError, match="max_multiple"):
        long_term(s, max_multiple=0)
