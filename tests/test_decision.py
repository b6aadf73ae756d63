"""The decision tables: verdicts, fair rankings, ties -- on result rows written by hand.

The rows are the input of pure functions; every expected value below is worked out by hand
from them, not by the code under test.
"""

from __future__ import annotations

import math

import pandas as pd
import pytest

from compare.suite import decision


def row(scenario: str, variant: str, dt: float, error: float, **extra: object) -> dict:
    """One result row: 1 s simulated, 1 s of compute per 1e-5 s of step (cost = 1e-5 / dt)."""
    return {
        "scenario": scenario,
        "variant": variant,
        "friction": extra.pop("friction", "switch"),
        "profile": extra.pop("profile", "tuned"),
        "dt": dt,
        "status": extra.pop("status", "ok"),
        "message": extra.pop("message", ""),
        "max_abs_err_xs": error,
        "missed_events": 0,
        "spurious_events": 0,
        "timing_err_median_dt": 0.5,
        "t_end": 1.0,
        "steps": round(1 / dt),
        "wall_time": 1e-5 / dt,
        **extra,
    }


@pytest.fixture
def results() -> pd.DataFrame:
    """Three scenarios at two steps: pymunk and dart tie (the same switch error at each dt,
    growing like dt), mujoco-joint fails once, drake-continuous ran only scenario "a"."""
    rows = []
    for scenario, base in (("a", 1e-3), ("b", 2e-3), ("c", 4e-3)):
        for dt in (1e-5, 1e-4):
            scale = dt / 1e-5
            rows.append(row(scenario, "pymunk", dt, base * scale))
            rows.append(row(scenario, "dart", dt, base * scale * (1 + 1e-6)))
            failed = scenario == "c" and dt == 1e-5
            rows.append(
                row(scenario, "mujoco-joint", dt, math.nan if failed else 0.5 * base * scale,
                    status="failed" if failed else "ok", message="RuntimeError: diverged\nmore")
            )  # fmt: skip
    rows.append(row("a", "drake-continuous", 1e-5, 1e-4, friction="native"))
    return pd.DataFrame(rows)


def test_verdicts_against_the_tolerance(results: pd.DataFrame) -> None:
    judged = decision.judge(results, tolerance=5e-3)
    by = judged.set_index(["scenario", "variant", "dt"])
    assert by.loc[("c", "pymunk", 1e-5), "passed"]  # 4e-3 <= 5e-3
    assert not by.loc[("b", "pymunk", 1e-4), "passed"]  # 2e-2 > 5e-3
    assert by.loc[("b", "pymunk", 1e-4), "reason"] == "error 0.02 > 0.005"
    failed = by.loc[("c", "mujoco-joint", 1e-5)]
    assert not failed["passed"] and failed["reason"] == "failed: RuntimeError: diverged"
    assert math.isnan(failed["error"])
    assert by.loc[("a", "pymunk", 1e-4), "cost"] == pytest.approx(0.1)  # 0.1 s for 1 s
    assert by.loc[("a", "drake-continuous", 1e-5), "paper_law"]  # its native mode
    assert by.loc[("a", "pymunk", 1e-5), "paper_law"]  # the switch emulation


def test_cheapest_passing_run_per_scenario_and_engine(results: pd.DataFrame) -> None:
    judged = decision.judge(results, tolerance=5e-3)
    cheap = decision.cheapest_passing(judged).set_index(["scenario", "variant"])
    # pymunk on "a": 1e-3 at 1e-5 s (cost 1) and 1e-2 at 1e-4 s: only the fine step passes.
    assert cheap.loc[("a", "pymunk"), "dt"] == 1e-5
    # mujoco-joint on "a": 5e-4 and 5e-3 both pass; the coarse step is 10x cheaper.
    assert cheap.loc[("a", "mujoco-joint"), "dt"] == 1e-4
    # mujoco-joint on "c": failed at 1e-5 s, 2e-2 at 1e-4 s: nothing passes; the best
    # failing run shown is the one that completed.
    assert not cheap.loc[("c", "mujoco-joint"), "passed"]
    assert cheap.loc[("c", "mujoco-joint"), "dt"] == 1e-4


def test_ranking_is_over_shared_runs_with_failures_counted(results: pd.DataFrame) -> None:
    judged = decision.judge(results, tolerance=5e-3)
    main, apart = decision.rankings(judged)
    # Main: 3 configurations x 6 (scenario, dt) = 18 beats drake's group, 4 x 1 = 4.
    assert main.scenarios == ("a", "b", "c")
    fine = main.table[main.table["dt"] == 1e-5].set_index("variant")
    assert set(fine.index) == {"pymunk", "dart", "mujoco-joint"}
    assert fine.loc["mujoco-joint", "failed"] == 1
    assert fine.loc["mujoco-joint", "runs"] == 3
    # Its median over the 2 completed runs (5e-4, 1e-3), never an infinite error.
    assert fine.loc["mujoco-joint", "median_error"] == pytest.approx(7.5e-4)
    assert math.isfinite(fine.loc["mujoco-joint", "worst_error"])
    # pymunk and dart pass 3 of 3 at 1e-5 s, mujoco-joint 2 (one failed): it ranks last
    # despite the lowest median error.
    assert fine.loc["mujoco-joint", "rank"] == 3
    assert fine.loc["pymunk", "passed"] == 3
    # dt kept apart: at 1e-4 s only mujoco-joint's "a" (5e-3) passes.
    coarse = main.table[main.table["dt"] == 1e-4].set_index("variant")
    assert coarse.loc["mujoco-joint", "rank"] == 1 and coarse.loc["pymunk", "passed"] == 0
    # drake-continuous, which ran only "a" at 1e-5 s, is ranked apart, with everyone who ran it.
    assert apart.scenarios == ("a",)
    assert "only some scenarios" in apart.label
    assert set(apart.table["variant"]) == {"drake-continuous", "pymunk", "dart", "mujoco-joint"}
    assert set(apart.table["dt"]) == {1e-5}
    assert apart.table.iloc[0]["variant"] == "drake-continuous"  # 1e-4 beats 5e-4


def test_a_tie_is_explained_from_the_data(results: pd.DataFrame) -> None:
    main = decision.rankings(decision.judge(results))[0]
    (sentence,) = decision.ties(main)
    assert sentence.startswith("pymunk (switch · tuned), dart (switch · tuned) tie at 0.002 x_s")
    assert "the switch emulation of the paper's law" in sentence
    assert "grows as dt^1 from 1e-5 s to 1e-4 s" in sentence  # 10x the error for 10x dt
    assert "events land 0.5 dt" in sentence
    assert "a finer dt, not another engine, lowers it" in sentence


def test_a_law_that_does_not_change_with_dt_is_named_as_such() -> None:
    rows = [
        row(s, v, dt, e, friction="kinetic")
        for s, e in (("a", 0.1), ("b", 0.2))
        for v in ("pymunk", "dart")
        for dt in (1e-5, 1e-4)
    ]
    (sentence,) = decision.ties(decision.rankings(decision.judge(pd.DataFrame(rows)))[0])
    assert "the kinetic friction mode" in sentence
    assert "it is the friction law itself, not the step or the engine" in sentence


def test_pareto_front_keeps_only_unbeaten_points() -> None:
    front = decision.pareto_front([1e-3, 1e-3, 1e-2, 1e-1, math.nan], [2.0, 1.0, 1.0, 0.1, 0.0])
    assert front.tolist() == [False, True, False, True, False]
