"""The exact partition beside the paper's Fig. 4: the symmetric cycle certified as a
possible motion (or not), and the atlas's verdicts against both partitions."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from compare.atlas.analysis import cell_verdicts
from compare.atlas.cells import reference_rows
from reference import Scenario, solve
from reference.cycles import SlidingCycle
from reference.maps import region
from reference.partition import steady_sticking_possible, symmetric_cycle_check


def _scenario(alpha: float, Omega: float, eta: float) -> Scenario:
    return Scenario.from_dimensionless(alpha=alpha, Omega=Omega, eta=eta)


@pytest.mark.parametrize(
    ("alpha", "Omega", "eta"), [(8.0, 0.6, 0.5), (20.0, 1 / 3.15, 0.2), (15.0, 0.4, 0.2)]
)
def test_a_possible_cycle_is_what_the_solver_follows(alpha, Omega, eta):
    """Where the check certifies the cycle, the solver started on the closed form a
    hundredth of a half period after a reversal meets its first event -- a reversal --
    at the next one, pi / Omega after it (to 1e-9 in tau: the event times are exact to
    ~1e-15 relative, the start's phase to rounding)."""
    s = _scenario(alpha, Omega, eta)
    check = symmetric_cycle_check(s)
    cycle = SlidingCycle.of(s)
    assert check.holds_eq21 and check.possible and check.first_zero == cycle.half_period
    t0 = cycle.start(s) + 0.01 * cycle.half_period / s.omega_n
    x0, v0 = cycle.initial_state(s, t0)
    first = solve(s, t0 + s.period_b, x0=x0, v0=v0, t0=t0).events[0]
    assert first.kind == "reversal"
    assert abs((first.t - cycle.start(s)) * s.omega_n - cycle.half_period) < 1e-9


def test_the_invalid_cycle_example_is_not_a_possible_motion():
    """Omega = 1/3.15, alpha = 4.277, eta = 0.2 (region 2 of Fig. 4): eq. 21 holds, but the
    relative velocity on the closed form vanishes at tau' = first_zero < pi / Omega after a
    reversal. Started on the cycle at t = 0 (the atlas's cycle state), the solver's first
    event is there: first_zero after the cycle's last reversal before t = 0 (the cycle's
    start less one surface period), at tau = 3.1275 -- not at the next reversal."""
    s = _scenario(4.277, 1 / 3.15, 0.2)
    check = symmetric_cycle_check(s)
    cycle = SlidingCycle.of(s)
    assert region(alpha=4.277, Omega=1 / 3.15, eta=0.2) == 2
    assert check.holds_eq21 and not check.possible
    assert 0.0 < check.first_zero < cycle.half_period
    previous_reversal = cycle.start(s) * s.omega_n - 2 * cycle.half_period  # before t = 0
    assert previous_reversal < 0.0
    x0, v0 = cycle.initial_state(s, 0.0)
    first = solve(s, s.period_b, x0=x0, v0=v0).events[0]
    assert abs(first.t * s.omega_n - (previous_reversal + check.first_zero)) < 1e-9
    assert abs(first.t * s.omega_n - 3.1275) < 1e-4  # the figure


def test_steady_sticking_is_eq_9():
    assert steady_sticking_possible(_scenario(1.2, 0.8, 2 / 3))  # f0 = 2.78
    assert not steady_sticking_possible(_scenario(3.0, 0.8, 2 / 3))


def test_atlas_verdicts_on_the_named_cells():
    """eta = 0.2, every initial state, 50 periods, the exact solver:

    - 1/Omega = 3.015, alpha = 16 (region 3): every start slides with 6 reversals per
      period -- contradicts the paper (the narrow verdict too), not the exact partition,
      whose sliding side holds it (exact region 2);
    - 1/Omega = 3.15, alpha = 4.277 (region 2): the closed-form cycle is not a possible
      motion and no start slides -- contradicts the paper only in the broad reading
      (region 2 promises sliding), exact region 3;
    - alpha = 15, Omega = 0.4 (region 2, cycle certified) and alpha = 1.2, Omega = 0.8
      (region 1): no contradiction of either; exact regions 2 and 4 (alpha < f0 and the
      cycle certified at eta = 0.2: bistable, region 4 of Fig. 4 too).
    """
    cells = [(0, 0, 1 / 3.015151515151515, 16.0), (1, 0, 1 / 3.15, 4.277),
             (2, 0, 0.4, 15.0), (3, 0, 0.8, 1.2)]  # fmt: skip
    rows = pd.DataFrame(reference_rows(0.2, cells, periods=50))
    verdicts = cell_verdicts(rows).set_index("i_omega")
    wedge, invalid, slide, stick = (verdicts.loc[i] for i in range(4))
    assert (wedge["region"], wedge["verdict"], wedge["exact_region"]) == (3, "contradicts", 2)
    assert wedge["contradicts_paper"] and not wedge["contradicts_exact"]
    assert (invalid["region"], invalid["verdict"], invalid["exact_region"]) == (2, "agrees", 3)
    assert invalid["cycle_eq21"] and not invalid["cycle_possible"]
    assert invalid["contradicts_paper"] and not invalid["contradicts_exact"]
    assert (slide["region"], slide["exact_region"], slide["cycle_possible"]) == (2, 2, True)
    assert (stick["region"], stick["exact_region"]) == (4, 4)
    assert not (slide["contradicts_paper"] or stick["contradicts_paper"])
    assert not verdicts["contradicts_exact"].any()
    # the reference's cycle state stays on the cycle exactly where it is certified
    on_cycle = rows[rows["state"] == "cycle"].set_index("i_omega")
    assert on_cycle.loc[2, "settled_after"] == 0 and on_cycle.loc[1, "regime"] == "stick-slip"


def test_a_slide_no_start_reaches_is_found_by_continuation():
    """A column of three cells at eta = 0.2, Omega = 0.9 started from rest only: at
    alpha = 5.6 (region 2) rest slides; at 5.2 and 4.8 (region 4) it sticks, and the
    search continues the slide's orbit into both (the closed-form cycle there, which
    test_orbits checks): their rows say so, and the exact partition counts them as
    sliding (exact region 4) though no start slid. With the rest start alone, the
    bistable cells are known as such only by the search."""
    cells = [(0, j, 0.9, alpha) for j, alpha in enumerate((4.8, 5.2, 5.6))]
    rows = pd.DataFrame(reference_rows(0.2, cells, periods=50, states=("rest",)))
    assert rows["regime"].tolist() == ["stick", "stick", "slide"]
    np.testing.assert_array_equal(rows["continued_slide"], [2.0, 2.0, np.nan])
    verdicts = cell_verdicts(rows).set_index("i_alpha")
    assert verdicts["continued_slide"].tolist() == [True, True, False]
    assert verdicts["exact_region"].tolist() == [4, 4, 2]
    assert not verdicts["contradicts_paper"].any()


def test_a_continued_slide_where_the_paper_has_none_contradicts_it():
    """A stable sliding orbit found by the search in region 1 or 3 is a steady slide the
    paper's partition rules out (hand-made rows: the verdict reads the column only)."""
    rows = pd.DataFrame(reference_rows(2 / 3, [(0, 0, 0.8, 1.2)], periods=20, states=("rest",)))
    assert rows["region"].tolist() == [1] and rows["continued_slide"].isna().all()
    assert not cell_verdicts(rows)["contradicts_paper"].iloc[0]
    found = cell_verdicts(rows.assign(continued_slide=2.0)).iloc[0]
    assert found["contradicts_paper"] and found["sliding_possible"]
    assert found["exact_region"] == 4  # sticking (eq. 9) and sliding both possible
