"""The paper's closed forms (eqs. 8-10, 17, 22, Fig. 4), checked against the solver and
against values the paper prints."""

import numpy as np
import pytest

from reference import Scenario, solve
from reference.cycles import sticking_offset_bound
from reference.maps import eta_bar, f, f0, g0, omega_c, region


def test_eta_bar_matches_the_printed_value():
    # the paper prints 0.8264; our maximisation is converged far beyond that
    assert round(eta_bar(), 4) == 0.8264


def test_region_4_is_empty_above_eta_bar_and_present_below():
    om = np.linspace(0.05, 3.0, 3000)
    for eta, expect_4 in ((0.85, False), (eta_bar() + 1e-4, False), (eta_bar() - 1e-3, True)):
        lo, hi = g0(Omega=om, eta=eta), f0(om)
        assert bool(np.any(lo < hi)) is expect_4, eta


def test_f_and_f0_formulas():
    assert f0(0.0) == 1.0
    assert f0(2.0) == pytest.approx(1 / 3)
    assert f(Omega=0.5, lam=0.25) == pytest.approx(0.75 / 0.75)
    assert np.isinf(f0(1.0))  # resonant locking: endless sticking for every alpha
    assert np.isnan(f(Omega=0.5, lam=1.0))  # |lambda| = 1: no stick at all


def test_omega_c_band_brackets_f():
    alpha, lam = 2.0, 0.3
    c1, c2 = omega_c(alpha=alpha, lam=lam)
    # at the band's ends alpha equals f(Omega, lam) (eqs. 8 and 10 are the same boundary)
    assert f(Omega=c1, lam=lam) == pytest.approx(alpha)
    assert f(Omega=c2, lam=lam) == pytest.approx(alpha)
    assert omega_c(alpha=0.5, lam=0.3)[0] == 0.0  # alpha <= 1 - |lambda|: sticks down to Omega = 0


def test_g0_degenerate_cases():
    assert np.isinf(g0(Omega=1 / 3, eta=0.5))  # 1/Omega odd: eq. 20 has no solution
    assert g0(Omega=0.5, eta=0.5) == pytest.approx(0.5 / 0.25)  # 1/Omega even: tan term vanishes


def test_region_codes():
    # one point per region at eta = 0.2, where all four exist (Fig. 4b); by hand:
    # (2, 0.05): f0 = 1/3, g0 = 0.112 -> stick only; (0.6, 8): f0 = 1.56, g0 ~ 0.6 -> slide
    # only; (1/3, 2): f0 = 1.125, g0 = inf -> neither; (1.2, 2): f0 = 2.27, g0 = 0.64 -> both
    om = np.array([2.0, 0.6, 1 / 3, 1.2])
    alpha = np.array([0.05, 8.0, 2.0, 2.0])
    assert region(alpha=alpha, Omega=om, eta=0.2).tolist() == [1, 2, 3, 4]


@pytest.mark.parametrize("Omega", [0.3, 0.8, 1.7, 3.0])
def test_region_1_boundary_is_where_sticking_from_rest_stops(Omega):
    """Just below alpha = 1/|1 - Omega^2| a block at relative rest with lambda = 0 sticks for
    ever; just above it slips within one surface period (eqs. 7-9)."""
    boundary = float(f0(Omega))
    for alpha, sticks in ((boundary * (1 - 1e-9), True), (boundary * (1 + 1e-9), False)):
        s = Scenario.from_dimensionless(alpha=alpha, Omega=Omega, eta=0.5)
        sol = solve(s, 3 * s.period_b)
        assert (len(sol.events) == 0) is sticks, alpha


def test_sticking_cycle_offsets_are_exactly_the_ones_that_stick():
    """Eq. 17: a stick with offset lambda lasts for ever iff |lambda| <= 1 - alpha|1-Omega^2|."""
    s = Scenario.from_dimensionless(alpha=0.8, Omega=0.6, eta=0.7)
    bound = float(sticking_offset_bound(alpha=s.alpha, Omega=s.Omega))
    for lam, sticks in ((bound * (1 - 1e-9), True), (bound * (1 + 1e-6), False)):
        x0 = s.plate_position(0.0) + lam * s.x_s
        sol = solve(s, 4 * s.period_b, x0=float(x0))
        assert (len(sol.events) == 0) is sticks, lam
