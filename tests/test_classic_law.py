"""Where the paper's law and the classic Coulomb law part, on exact solutions."""

from __future__ import annotations

import math

import pytest

from compare.classic_law import classic_law_stops, force_to_stick
from reference import Scenario, solve

ETA = 2 / 3


def test_force_to_stick_is_eq_7() -> None:
    s = Scenario.from_dimensionless(alpha=3.0, Omega=0.4, eta=ETA)
    for event in solve(s, 2 * s.period_b).events:
        lam = (event.x - float(s.plate_position(event.t))) / s.x_s  # the stick offset
        eq7 = s.alpha * (1 - s.Omega**2) * math.sin(s.omega_b * event.t) + lam
        assert force_to_stick(s, event) == pytest.approx(eq7, abs=1e-9)


@pytest.mark.parametrize(
    ("Omega", "periods", "stops"),
    [
        # the suite's stick-slip case: its 4 reversals need 0.908, 0.740, 0.709 and
        # 0.678 F_s, all within F_s (measured with an independent classic-law integrator)
        (0.4, 20, 4),
        # native-stick-slip: its 3 reversals need 1.087, 1.037, 1.084 F_s: both laws reverse
        (0.5, 2, 0),
    ],
)
def test_reversals_where_the_classic_law_would_stick(
    Omega: float, periods: int, stops: int
) -> None:
    s = Scenario.from_dimensionless(alpha=3.0, Omega=Omega, eta=ETA)
    sol = solve(s, periods * s.period_b)
    found = classic_law_stops(sol)
    assert len(found) == stops
    for event in found:  # beyond F_k (or the paper's law would stick), within F_s
        assert ETA < abs(force_to_stick(s, event)) <= 1.0
