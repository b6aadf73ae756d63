"""The Poincare classifier: orbits found by repeat or by certified geometric contraction.

Sections are built by hand here (a sequence whose limit and rate are known), so each
criterion of `reference._orbit_kernel.find_orbit` is checked against a value not computed by it.
"""

from __future__ import annotations

import numpy as np
import pytest

from reference import Scenario
from reference.longterm import classify_sections, long_term

SCENARIO = Scenario.from_dimensionless(
    alpha=2.0, Omega=1.5, eta=0.5
)  # alpha = 2: tolerances scale by 3
PERIOD = 2 * np.pi / SCENARIO.Omega
LIMIT = np.array([0.3, -0.7])


def _classify(sections: np.ndarray, stick_share: float = 0.0, **kwargs: float):
    n = len(sections) - 1
    return classify_sections(
        SCENARIO, sections, np.full(n, stick_share * PERIOD), np.zeros(n, dtype=int), **kwargs
    )


def test_geometric_approach_settles_when_its_tail_is_within_tol_extrap():
    """s_k = L + r^k d: the tail after section k is r^(k+1) |d| / (1 - r) (sum of the
    remaining steps), so with r = 0.5, |d| = 1 and tol_extrap (1 + alpha) = 3e-6 the
    first section n to settle is the first with d0 r / (1 - r) <= 3e-6, where
    d0 = |s_n - s_(n-1)| = r^(n-1) (1 - r)."""
    r, k = 0.5, np.arange(40)
    sections = LIMIT + np.outer(r**k, [0.6, 0.4])  # |d| = 1 in the |dx| + |dv| norm
    assert _classify(sections).settled_by == "repeat"  # 0.5^39 is below tol (1 + alpha)
    # find the first n at which the criterion holds, by hand: d0 = r^(n-1) (1 - r)
    first = next(n for n in range(3, 40) if r ** (n - 1) * (1 - r) * r / (1 - r) <= 3e-6)
    lt = _classify(sections[: first + 1])
    assert (lt.regime, lt.settled_by, lt.period_multiple) == ("slide", "contraction", 1)
    assert _classify(sections[:first]).regime == "not settled"


def test_exact_repeat_is_a_repeat():
    sections = np.vstack([[[1.0, 2.0], [0.5, 0.1]], np.tile(LIMIT, (4, 1))])
    lt = _classify(sections, stick_share=1.0)
    assert (lt.regime, lt.settled_by, lt.period_multiple, lt.settled_after) == (
        "stick",
        "repeat",
        1,
        2,
    )


def test_period_two_orbit():
    sections = np.tile([[0.2, 0.1], [-0.2, -0.1]], (4, 1))
    lt = _classify(sections, stick_share=0.3)
    assert (lt.regime, lt.period_multiple) == ("stick-slip", 2)


def test_spiral_onto_a_fixed_point_reports_period_one():
    """A rotation of 2 pi / 7 per period, shrinking by 0.8: consecutive distances do not
    shrink steadily (the direction turns), those 7 periods apart do; the orbit found at
    stride 7 is the fixed point, period 1."""
    k = np.arange(120)
    angle = 2 * np.pi * k / 7
    sections = LIMIT + 0.8 ** k[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    lt = _classify(sections)
    assert lt.settled_by in {"contraction", "repeat"}
    assert lt.period_multiple == 1


def test_linear_decay_is_not_settled():
    """Coulomb damping of a large free oscillation: the distance shrinks by a constant step,
    not a constant ratio; its geometric tail estimate stays large, so it is not settled."""
    k = np.arange(50)
    sections = LIMIT + np.outer(50.0 - k, [1.0, 0.0])
    assert _classify(sections).regime == "not settled"


def test_bad_shapes_are_rejected():
    with pytest.raises(ValueError, match="sections must have shape"):
        classify_sections(SCENARIO, np.zeros((3, 2)), np.zeros(3), np.zeros(3))


def test_long_term_rejects_a_bad_tolerance():
    with pytest.raises(ValueError, match="tol_extrap must be"):
        long_term(SCENARIO, tol_extrap=0.0)


def test_long_term_stops_at_the_first_orbit():
    """From relative rest below f0 the block sticks at once: one period suffices."""
    lt = long_term(Scenario.from_dimensionless(alpha=1.2, Omega=0.8, eta=2 / 3), max_periods=50)
    assert (lt.regime, lt.settled_after, len(lt.sections)) == ("stick", 0, 2)
