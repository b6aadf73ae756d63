"""The atlas's rows, engine classification and verdicts (no cluster: see test_sweep.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from compare.atlas import engine_states
from compare.atlas.analysis import cell_verdicts, confusion, engine_agreement
from compare.atlas.cells import (
    INITIAL_STATES,
    Axis,
    engine_rows,
    engine_strip_rows,
    initial_state,
    reference_rows,
)
from compare.atlas.engine_orbits import engine_sections
from compare.atlas.engine_states import (
    CHUNK_PERIODS,
    ENGINE_TOL,
    FIRST_LOOKS,
    REACH_MARGIN,
    REACH_WINDOW,
    engine_long_term,
    engine_state,
    look_periods,
)
from compare.atlas.sweep import Sweep, run_task
from compare.engine_runs import EngineRun, expand
from compare.files import InputError
from compare.suite.recording import entity_root
from engines import REGISTRY
from reference import Scenario, solve
from reference.cycles import SlidingCycle
from reference.longterm import long_term
from reference.maps import eta_bar, region


def test_axis_parses_start_stop_count():
    axis = Axis.parse("Omega", "0.05:3:4")
    np.testing.assert_allclose(axis.values(), [0.05, 1.0333333333333334, 2.0166666666666666, 3.0])
    log = Axis.parse("alpha", "0.1:10:3", log=True)
    np.testing.assert_allclose(log.values(), [0.1, 1.0, 10.0])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("0.05:3", "Omega must be START:STOP:COUNT"),
        ("a:3:4", "Omega must be START:STOP:COUNT"),
        ("3:0.05:4", "0 < START < STOP, got 3.0:0.05"),
        ("0:3:4", "0 < START < STOP"),
        ("0.05:3:0", r"COUNT must be in \[1, 2000\], got 0"),
        ("0.05:inf:4", "bounds must be finite"),
        ("1e-320:1e308:3", r"Omega must lie within \[1e-06, 1e\+06\], got 1e-320:1e\+308: beyond"),
        ("0.5:2e6:3", r"must lie within \[1e-06, 1e\+06\]"),
    ],
)
def test_axis_rejects_bad_text(text, match):
    with pytest.raises(ValueError, match=match):
        Axis.parse("Omega", text)


def test_initial_states():
    s = Scenario.from_dimensionless(
        alpha=8.0, Omega=0.6, eta=0.5
    )  # region 2: the sliding cycle exists
    assert initial_state(s, "rest") == (None, None)
    assert initial_state(s, "still") == (0.0, 0.0)
    assert initial_state(s, "stretched") == (2 * s.x_s, 0.0)
    assert initial_state(s, "cycle") == SlidingCycle.of(s).initial_state(s, 0.0)
    below_g0 = Scenario.from_dimensionless(alpha=0.5, Omega=0.6, eta=0.5)
    assert initial_state(below_g0, "cycle") is None
    with pytest.raises(ValueError, match="initial state must be one of"):
        initial_state(s, "sideways")


def test_reference_rows_are_long_term_per_state():
    """Each row is `long_term` of its initial state; the region is eq. 9 / eq. 22's."""
    cells = [(0, 0, 0.8, 1.2), (0, 1, 0.6, 8.0), (1, 0, 0.5, 3.0)]
    rows = reference_rows(2 / 3, cells, periods=50)
    assert {r["state"] for r in rows} <= set(INITIAL_STATES)
    for r in rows:
        s = Scenario.from_dimensionless(alpha=r["alpha"], Omega=r["Omega"], eta=2 / 3)
        x0, v0 = initial_state(s, r["state"])  # type: ignore[misc]
        lt = long_term(s, x0=x0, v0=v0, max_periods=50)
        assert (r["regime"], r["period_multiple"]) == (lt.regime, lt.period_multiple)
        assert r["region"] == region(alpha=r["alpha"], Omega=r["Omega"], eta=2 / 3)
        assert r["error"] == ""
    # the cycle state runs exactly where the closed-form cycle exists (eqs. 20-21)
    with_cycle = [
        (i, j)
        for i, j, o, a in cells
        if SlidingCycle.of(Scenario.from_dimensionless(alpha=a, Omega=o, eta=2 / 3)).exists
    ]
    assert [(r["i_omega"], r["i_alpha"]) for r in rows if r["state"] == "cycle"] == with_cycle
    assert (0, 0) not in with_cycle and (0, 1) in with_cycle


@pytest.mark.parametrize(
    ("alpha", "Omega", "eta", "state", "regime"),
    [
        (1.2, 0.8, 2 / 3, "rest", "stick"),
        (3.0, 0.5, 2 / 3, "rest", "stick-slip"),
        (8.0, 0.6, 0.5, "cycle", "slide"),
    ],
)
def test_sampled_classifier_agrees_with_the_exact_one(alpha, Omega, eta, state, regime):
    """The engine path (sections interpolated from samples, stick time from the
    segmentation) classifies the exact solution's own samples as `long_term` does."""
    s = Scenario.from_dimensionless(alpha=alpha, Omega=Omega, eta=eta)
    x0, v0 = initial_state(s, state)  # type: ignore[misc]
    periods = 12
    t = np.linspace(0.0, periods * s.period_b, periods * 4000 + 1)
    traj = solve(s, t[-1], x0=x0, v0=v0).sample(t)
    exact = long_term(s, x0=x0, v0=v0)
    assert exact.regime == regime
    lt = engine_long_term(traj)
    assert (lt.regime, lt.period_multiple) == (regime, 1)
    assert lt.reversals_per_period == exact.reversals_per_period


def test_engine_rows_run_the_real_engine():
    """pymunk, tuned switch, on a region-1 cell: it sticks from rest as the reference does."""
    rows = engine_rows(
        EngineRun("pymunk", "switch"), 2 / 3, (0, 0, 0.8, 1.2), periods=4, states=("rest", "still")
    )
    ref = reference_rows(2 / 3, [(0, 0, 0.8, 1.2)], periods=4, states=("rest", "still"))
    assert [r["state"] for r in rows] == ["rest", "still"]
    assert rows[0]["regime"] == ref[0]["regime"] == "stick"
    assert rows[0]["source"] == "pymunk_switch_tuned_1e-05"
    assert all(r["wall_time"] > 0 and r["error"] == "" for r in rows)


def test_engine_state_stops_once_settled():
    """A state that sticks after a transient (region 1) stops at the second look in a row
    that has settled on the same regime, with the classification of a one-shot run of
    that length (the chunked run is that run: tests/test_engine_registry.py); the look
    before settled on it too, the one before that not; without early stop it runs the
    whole horizon to the same regime."""
    run = EngineRun("pymunk", "switch")
    s = Scenario.from_dimensionless(alpha=1.0, Omega=0.6, eta=0.85)
    x0, v0 = initial_state(s, "still")  # type: ignore[misc]
    periods = FIRST_LOOKS + 2 * CHUNK_PERIODS
    lt, error, ran = engine_state(run, s, x0, v0, periods=periods)
    assert lt is not None and error == "" and 2 < ran <= FIRST_LOOKS  # looked every period
    one_shot = engine_long_term(run.simulate(s, t_end=ran * s.period_b, x0=x0, v0=v0))
    assert (lt.regime, lt.period_multiple, lt.settled_after) == (
        one_shot.regime, one_shot.period_multiple, one_shot.settled_after
    )  # fmt: skip
    np.testing.assert_array_equal(lt.sections, one_shot.sections)
    assert lt.regime == "stick"
    regimes = [
        engine_long_term(run.simulate(s, t_end=k * s.period_b, x0=x0, v0=v0)).regime
        for k in (ran - 2, ran - 1)
    ]
    assert regimes == ["not settled", "stick"]
    full, _, ran = engine_state(run, s, x0, v0, periods=periods, early_stop=False)
    assert ran == periods and full is not None and full.regime == "stick"
    assert len(full.sections) == periods + 1


@pytest.mark.parametrize("engine", ["pymunk", "mujoco-joint"])
def test_a_transient_that_repeats_for_one_look_does_not_stop_the_state(engine):
    """On the 24 x 24 atlas at eta 0.85 (Omega 0.948, alpha 9.62, ``stretched``) the
    sections of a stick-slip transient repeat within the engine tolerance at period 15,
    and the engines stick from period 16 on, as the reference does: a state stopped at
    the first look that settled was named stick-slip. Two looks in a row must agree, so
    the state ends in the regime of the whole horizon's run."""
    omega = Axis("Omega", 0.05, 3.0, 24).values()[7]
    alpha = Axis("alpha", 0.1, 20.0, 24).values()[11]
    s = Scenario.from_dimensionless(alpha=alpha, Omega=omega, eta=0.85)
    x0, v0 = initial_state(s, "stretched")  # type: ignore[misc]
    run = EngineRun(engine, "switch")
    early, _, ran = engine_state(run, s, x0, v0, periods=50)
    full, _, _ = engine_state(run, s, x0, v0, periods=50, early_stop=False)
    assert early is not None and full is not None and ran < 50
    assert early.regime == full.regime == "stick"
    assert long_term(s, x0=x0, v0=v0, max_periods=50).regime == "stick"


@pytest.mark.parametrize(("omega", "alpha", "state"), [(0.6, 1.0, "still"), (2.5, 15.0, "rest")])
def test_a_skipped_look_is_one_that_does_not_settle(omega, alpha, state):
    """`engine_state` skips the classification of a look whose sections alone cannot have
    settled: at every period of a run that sticks after a transient and of one that never
    settles, such a look is one the full classifier calls "not settled" (the skip saves
    time, never a stop)."""
    s = Scenario.from_dimensionless(alpha=alpha, Omega=omega, eta=0.85)
    x0, v0 = initial_state(s, state)  # type: ignore[misc]
    looks = []
    with EngineRun("pymunk", "switch").start(s, x0=x0, v0=v0) as run:
        for k in range(1, 13):
            traj = run.advance(k * s.period_b)
            may = engine_states._may_have_settled(s, engine_sections(traj), 8)
            settled = engine_long_term(traj).regime != "not settled"
            assert may or not settled, k
            looks.append(settled)
    assert any(looks) == (omega == 0.6)  # both kinds of look are covered


def test_engine_state_that_never_settles_runs_the_horizon():
    """A stick-slip transient (24 x 24 atlas at eta 0.85: Omega 1.08, alpha 7.0, ``still``)
    that settles by repeat only at period 25 -- a motion that sticks is never shot -- does
    not settle within a horizon of 17 periods (off the look grid,
    shorter than the out-of-reach stop's window: 10 periods at 8 period multiples): it
    runs exactly 17, the row says so; over 50 it settles on the reference's regime."""
    omega = Axis("Omega", 0.05, 3.0, 24).values()[8]
    alpha = Axis("alpha", 0.1, 20.0, 24).values()[8]
    cell = (0, 0, omega, alpha)
    run = EngineRun("pymunk", "switch")
    periods = FIRST_LOOKS + CHUNK_PERIODS + 2
    rows = engine_rows(run, 0.85, cell, periods=periods, states=("still",))
    assert (rows[0]["regime"], rows[0]["periods_run"]) == ("not settled", periods)
    rows = engine_rows(run, 0.85, cell, periods=50, states=("still",))
    ref = reference_rows(0.85, [cell], periods=50, states=("still",))
    assert rows[0]["regime"] == ref[0]["regime"] == "stick-slip"
    assert rows[0]["settled_by"] == "repeat" and periods < rows[0]["periods_run"] < 50


@pytest.mark.parametrize("engine", ["pymunk", "mujoco-joint"])
def test_a_slow_approach_is_out_of_reach_as_its_horizon_would_end(engine):
    """The out-of-reach rule on a real slide's sections (Omega 2.5, alpha 15, eta 0.85,
    from rest, run 50 periods): at period 20, its first look past the window, the sections
    are still shrinking, thousands of tolerances off, and out of reach of settling by
    period 50; at period 50 their distance at every period multiple is indeed still above
    the margin the rule projected (measured: 85 tolerances at p = 5, 1,470-2,260 at the
    others). (The early stop shoots this slide's orbit before: test_engine_orbits.py.)"""
    run = EngineRun(engine, "switch")
    s = Scenario.from_dimensionless(alpha=15.0, Omega=2.5, eta=0.85)
    x0, v0 = initial_state(s, "rest")  # type: ignore[misc]
    sec = engine_sections(run.simulate(s, t_end=50 * s.period_b, x0=x0, v0=v0))
    first = min(k for k in look_periods(50) if k >= REACH_WINDOW + 8)
    reach = engine_states._out_of_reach
    assert reach(s, sec[: first + 1], 50, 8)
    assert not any(reach(s, sec[: k + 1], 50, 8) for k in range(REACH_WINDOW + 8))  # too soon
    off = np.abs(sec[50] - sec[50 - np.arange(1, 9)]).sum(axis=1) / (ENGINE_TOL * (1 + s.alpha))
    assert np.all(off > REACH_MARGIN)


def _approach(rate: float, start: float, n: int) -> np.ndarray:
    """Sections 0..n of a spiral onto the origin by ``rate`` a period (half a turn each)."""
    k = np.arange(n + 1)
    return np.column_stack(
        [start * rate**k * np.cos(np.pi * k / 2), start * rate**k * np.sin(np.pi * k / 2)]
    )


def test_out_of_reach_needs_a_steady_slow_approach_far_from_repeating():
    """`_out_of_reach` on sections whose answer is known: a spiral at 0.97 a period from
    1,000 tolerances cannot come within 10 by period 50 even at twice that rate (0.97^64 x
    1000 > 10); at 0.8 a period it can; sections that stopped shrinking (a regime that may
    still change) and a run shorter than the window always run on."""
    s = Scenario.from_dimensionless(alpha=1.0, Omega=2.0, eta=0.85)
    tol = ENGINE_TOL * (1 + s.alpha)
    reach = engine_states._out_of_reach
    assert reach(s, _approach(0.97, 1000 * tol, 18), 50, 8)
    assert not reach(s, _approach(0.8, 1000 * tol, 18), 50, 8)
    assert not reach(s, _approach(0.97, 1000 * tol, 17), 50, 8)  # before the window
    growing = _approach(1.01, 1000 * tol, 18)
    assert not reach(s, growing, 50, 8)
    assert not reach(s, _approach(0.97, 1000 * tol, 50), 50, 8)  # at the horizon: classify


#: A strip of mjx cells whose four states stop at different looks (measured: alpha 0.5
#: sticks from rest and from stretched, stopping at periods 2 and 3; alpha 5 has not
#: settled in the 4 periods of either start).
MJX_STRIP = Sweep(
    eta=0.85,
    omega=Axis("Omega", 1.5, 2.0, 1),
    alpha=Axis("alpha", 0.5, 5.0, 2),
    engines=(EngineRun("mjx", "switch"),),
    periods=4,
    states=("rest", "stretched"),
)


@pytest.mark.skipif(not REGISTRY["mjx"].available(), reason="mujoco-mjx is not installed")
def test_a_batched_strip_has_the_rows_of_its_states_run_one_at_a_time():
    """A sweep's mjx strip (one Omega, 2 cells x 2 states) is one task run as one batch;
    its rows are those of the cells' tasks run one state at a time, every column but the
    wall time (the batch's trajectories are the runs', bit for bit: tests/test_mjx_batch.py),
    each state stopping at its own look."""
    tasks = [task for task in MJX_STRIP.tasks() if task.engine is not None]
    assert [task.name for task in tasks] == ["strip-0000-0000"]
    assert MJX_STRIP.batches(tasks[0].engine)
    assert MJX_STRIP.task_count() == 2
    one_at_a_time = replace(MJX_STRIP, batch=False)
    alone = [task for task in one_at_a_time.tasks() if task.engine is not None]
    assert [task.name for task in alone] == ["cell-0000-0000", "cell-0000-0001"]
    batched = pd.DataFrame(run_task(tasks[0], MJX_STRIP))
    rows = pd.DataFrame([row for task in alone for row in run_task(task, one_at_a_time)])
    pd.testing.assert_frame_equal(batched.drop(columns="wall_time"), rows.drop(columns="wall_time"))
    assert batched["periods_run"].nunique() > 1  # the states stopped at different looks
    assert np.allclose(batched["wall_time"], batched["wall_time"].iloc[0])  # shared equally


def test_a_batch_the_engine_refuses_is_failed_rows():
    """A batch the engine refuses (dt coarser than the natural period / 20) makes every
    state of the strip a failed row with the engine's message."""
    strip = [(0, 0, 1.5, 0.5), (0, 1, 1.5, 5.0)]
    rows = engine_strip_rows(
        EngineRun("mjx", "switch", dt=1e-3), 0.85, strip, periods=2, states=("rest",)
    )
    assert [(r["i_alpha"], r["regime"]) for r in rows] == [(0, "failed"), (1, "failed")]
    assert all("dt must be in" in r["error"] for r in rows)


def test_engine_failure_is_a_row_with_the_error():
    """A run the engine refuses (dt coarser than the natural period / 20) is a failed row
    with the engine's message, and the other states still run."""
    rows = engine_rows(
        EngineRun("pymunk", "switch", dt=1e-3), 2 / 3, (0, 0, 0.8, 1.2), periods=2, states=("rest",)
    )
    assert rows[0]["regime"] == "failed"
    assert "dt must be in" in rows[0]["error"]


def _rows(*specs: tuple[int, int, int, str, str]) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "source": "reference",
                "i_omega": i,
                "i_alpha": j,
                "Omega": 1.0,
                "alpha": 1.0,
                "eta": 0.5,
                "region": reg,
                "state": state,
                "regime": regime,
                "period_multiple": 1,
                "reversals_per_period": 2.0,
                "settled_after": 1,
                "continued_slide": np.nan,
            }
            for i, j, reg, state, regime in specs
        ]
    )


def test_verdicts_follow_the_regions():
    rows = _rows(
        (0, 0, 1, "rest", "stick"), (0, 0, 1, "still", "slide"),  # region 1 slides: no
        (0, 1, 2, "rest", "slide"), (0, 1, 2, "still", "stick-slip"),  # allowed
        (1, 0, 3, "rest", "not settled"), (1, 0, 3, "still", "failed"),  # nothing settled
        (1, 1, 4, "rest", "stick"), (1, 1, 4, "cycle", "slide"),  # bistable
        (2, 0, 3, "rest", "stick"),  # region 3 sticks: no
    )  # fmt: skip
    cells = cell_verdicts(rows).set_index(["i_omega", "i_alpha"])
    assert cells.loc[(0, 0), "verdict"] == "contradicts"
    assert cells.loc[(0, 1), ["verdict", "reached"]].tolist() == ["agrees", "slide+stick-slip"]
    assert cells.loc[(1, 0), ["verdict", "settled", "failed"]].tolist() == ["undecided", 0, 1]
    assert cells.loc[(1, 1), ["verdict", "bistable"]].tolist() == ["agrees", True]
    assert cells.loc[(2, 0), "verdict"] == "contradicts"
    assert cells["bistable"].sum() == 2  # (0, 0) reached both too, against its region


def test_confusion_counts_states():
    ref = _rows((0, 0, 1, "rest", "stick"), (0, 0, 1, "still", "stick"), (0, 1, 2, "rest", "slide"))
    run = ref.assign(source="e", regime=["stick", "stick-slip", "failed"])
    both = engine_agreement(pd.concat([ref, run]))
    assert both["agrees"].tolist() == [True, False, False]
    matrix = confusion(both, "e")
    assert matrix.loc["stick", "stick"] == 1
    assert matrix.loc["stick", "stick-slip"] == 1
    assert matrix.loc["slide", "failed"] == 1
    assert matrix.to_numpy().sum() == 3


@pytest.mark.parametrize("eta", [0.85, 0.2])
def test_atlas_reproduces_fig_4(eta):
    """The paper's partition on a 24 x 24 grid: no simulated regime contradicts its region;
    region 4 is empty above eta_bar and, below it, its cells reach steady sticking *and*
    steady sliding from different initial states -- which no other region does."""
    om, al = Axis("Omega", 0.05, 3.0, 24).values(), Axis("alpha", 0.1, 20.0, 24).values()
    cells = [(i, j, float(o), float(a)) for i, o in enumerate(om) for j, a in enumerate(al)]
    verdicts = cell_verdicts(pd.DataFrame(reference_rows(eta, cells, periods=50)))
    assert (verdicts["verdict"] == "contradicts").sum() == 0
    in_4 = verdicts["region"] == 4
    if eta > eta_bar():
        assert not in_4.any() and not verdicts["bistable"].any()
    else:
        assert in_4.sum() >= 10
        assert verdicts.loc[in_4, "bistable"].mean() >= 0.9
        assert not verdicts.loc[~in_4, "bistable"].any()
    # every region that exists is mostly decided within 50 periods
    assert (verdicts["verdict"] == "undecided").mean() < 0.05


def test_region_3_slides_for_good_next_to_the_pole_of_g0():
    """A finding of the 200 x 200 atlas at eta = 0.2: on the column 1/Omega = 3.015, next
    to g0's pole at 1/Omega = 3 (eq. 20 degenerates at odd integers), cells with alpha
    from 12.9 up to 20 lie in region 3 (alpha < g0 = 25.4), yet every start settles into
    continuous sliding. The cycle is not the symmetric one of eqs. 18-21 (one reversal
    per half period), which g0 rules out: it reverses three times per half period. The
    atlas marks these cells as contradicting the partition, as it should."""
    Omega = 1 / 3.015151515151515
    s = Scenario.from_dimensionless(alpha=16.0, Omega=Omega, eta=0.2)
    assert region(alpha=16.0, Omega=Omega, eta=0.2) == 3 and not SlidingCycle.of(s).exists
    lt = long_term(s)
    assert (lt.regime, lt.period_multiple, lt.reversals_per_period) == ("slide", 1, 6.0)
    start = (lt.settled_after + 2) * s.period_b
    sol = solve(s, start + s.period_b)
    kinds = [e.kind for e in sol.events if e.t > start]
    assert kinds == ["reversal"] * 6
    rows = pd.DataFrame(reference_rows(0.2, [(0, 0, Omega, 16.0)], periods=50))
    assert set(rows["reversals_per_period"]) == {6.0}  # the atlas's rows show it
    assert cell_verdicts(rows)["verdict"].item() == "contradicts"


def test_runs_that_differ_only_in_dt_have_names_of_their_own():
    """A source name (and a recording's entity) writes dt as the shortest text that reads
    back as the same float: 1e-5 keeps its name, a step one part in 10^7 away gets its own
    (``{dt:g}`` gave both ``1e-05``)."""
    a = EngineRun("pymunk", "switch", dt=1e-5)
    b = EngineRun("pymunk", "switch", dt=1.0000001e-5)
    assert a.slug == "pymunk_switch_tuned_1e-05"
    assert b.slug == "pymunk_switch_tuned_1.0000001e-05"
    assert entity_root(a) != entity_root(b)


def test_expand_refuses_a_repeated_step_or_variant():
    """Each would make every one of its runs twice."""
    with pytest.raises(InputError, match="dt lists 1e-05 twice") as info:
        expand(["pymunk"], dts=[1e-5, 3e-5, 1e-5])
    assert info.value.field == "dt"
    with pytest.raises(InputError, match="engines lists 'pymunk' twice"):
        expand(["pymunk", "pymunk"], dts=[1e-5])


def test_the_agreement_figure_tells_a_slow_approach_from_a_wrong_regime(tmp_path):
    """Four cells of one engine: its states settled in the reference's regime (green), in
    another regime (red), none settled within the horizon (pale blue: the reference
    shoots its orbits, an engine only follows its sections, so "not settled" is a slow
    approach, not a wrong regime), or settled where the reference's did not (pale purple:
    nothing to judge them by -- on the 24 x 24 atlas, stick-slips at Omega 0.31 whose
    stick creeps by ~1e-4 x_s a period, painted red before). Without the red cell, no
    red is drawn."""
    from matplotlib.colors import to_rgb
    from matplotlib.image import imread

    from compare.atlas.figures import UNJUDGED_COLOUR, UNSETTLED_COLOUR, Frame, agreement_figure

    regimes = {0: ("slide", "slide"), 1: ("slide", "stick"), 2: ("slide", "not settled"),
               3: ("not settled", "stick-slip")}  # fmt: skip

    def figure(cells: list[int]) -> np.ndarray:
        rows = pd.DataFrame(
            [{"source": src, "i_omega": i, "i_alpha": 0, "state": "rest", "regime": reg}
             for i in cells for src, reg in zip(("reference", "engine"), regimes[i], strict=True)]
        )  # fmt: skip
        path = agreement_figure(engine_agreement(rows), Frame(0.85), Axis("Omega", 1.5, 3.0, 4),
                                Axis("alpha", 5.0, 6.0, 1), tmp_path / "agreement.png")  # fmt: skip
        return imread(path)[..., :3].reshape(-1, 3)

    def present(pixels: np.ndarray, colour: str) -> bool:  # over many pixels, to 1/255
        return int((np.abs(pixels - to_rgb(colour)).max(axis=1) < 2 / 255).sum()) > 1000

    every = figure([0, 1, 2, 3])
    assert all(present(every, c) for c in ("#2ca02c", "#c44e52", UNSETTLED_COLOUR, UNJUDGED_COLOUR))
    judged_right = figure([0, 2, 3])
    assert present(judged_right, UNJUDGED_COLOUR) and not present(judged_right, "#c44e52")
