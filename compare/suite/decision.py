"""What a suite's results decide: which engine and settings meet a tolerance, at what cost.

Pure tables from the rows of ``results.parquet`` -- no figures, no HTML -- for the first
screen of ``report.html`` and the console summary:

- `judge`: every run with its error, cost (compute seconds per simulated second), steps
  per second, and a verdict against the tolerance with the reason when it fails;
- `best_at_each_dt`, `cheapest_passing`: per scenario and engine variant, the best run at
  each step and the cheapest run that passes;
- `rankings`: configurations (variant, friction mode, profile) ranked at each dt kept
  apart, only over the scenarios every ranked configuration ran; configurations that ran
  fewer are ranked in a table of their own, labelled; failures are counted, never infinite;
- `ties`: configurations of different engines with the same error, and what the data say
  it comes from (for the paper's law emulated by a switch: the step, not the engine);
- `pareto_front`: the configurations no other one beats in both error and cost.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from engines import REGISTRY

from ..engine_runs import seconds
from ..files import InputError

__all__ = [
    "CONFIG",
    "DEFAULT_TOLERANCE",
    "ERROR_METRIC",
    "TIE_RELATIVE",
    "TOLERANCE_RANGE",
    "Ranking",
    "best_at_each_dt",
    "cheapest_passing",
    "check_tolerance",
    "judge",
    "pareto_front",
    "rankings",
    "ties",
]

#: The error that decides: max |x - x_ref| / x_s over the run.
ERROR_METRIC = "max_abs_err_xs"
#: The default pass bound on `ERROR_METRIC`: 1 % of x_s, the static stretch of the spring.
#: Tuned engines with the paper's law reach 1e-3 .. 1e-2 at dt = 1e-5 s, single-coefficient
#: laws 1e-1 and more, so this bound separates the two.
DEFAULT_TOLERANCE = 1e-2
#: The tolerances a user may give [x_s]: below 1e-12 the bound is under the reference's
#: own rounding (~1.5e-13 alpha x_s), above 1e6 (the largest alpha the reference takes) it
#: passes any run that completes -- and the cost chart's log axis would span 300 decades.
TOLERANCE_RANGE = (1e-12, 1e6)
#: A configuration of the suite: what a user chooses besides the step.
CONFIG = ("variant", "friction", "profile")
#: Two ranked configurations tie when their median errors differ by less than this share:
#: the metric's own spread between engines that compute the same law (0.1-2 % measured on
#: the default suite) is below it, the differences between laws and profiles far above.
TIE_RELATIVE = 1e-2


def check_tolerance(tolerance: object) -> float:
    """``tolerance`` [x_s] as a float within `TOLERANCE_RANGE`.

    Raises
    ------
    InputError
        ``field = "tolerance"``: the range, why, and the value given.

    Examples
    --------
    >>> check_tolerance(0.01)
    0.01
    >>> check_tolerance(1e281)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    compare.files.InputError: tolerance must be a number in [1e-12, 1e+06] [x_s] ...
    """
    low, high = TOLERANCE_RANGE
    number = isinstance(tolerance, int | float) and not isinstance(tolerance, bool)
    value = float(tolerance) if number else math.nan  # type: ignore[arg-type]
    if not low <= value <= high:
        raise InputError(
            f"tolerance must be a number in [{low:g}, {high:g}] [x_s] (below it the bound is "
            f"under the reference's rounding, above it any run passes), got {tolerance!r}",
            field="tolerance",
        )
    return value


def judge(results: pd.DataFrame, tolerance: float = DEFAULT_TOLERANCE) -> pd.DataFrame:
    """``results`` with the columns a decision needs.

    Added columns: ``error`` (`ERROR_METRIC`, NaN for a failed run), ``cost`` (wall
    seconds per simulated second), ``steps_per_s``, ``wrong_events`` (missed + spurious),
    ``passed`` (an ``ok`` run with ``error <= tolerance``), ``reason`` (why it did not
    pass; empty when it did) and ``paper_law`` (the run uses its engine's own mode closest
    to the paper's law: native mu_s != mu_k where it has it, else the switch emulation).
    Wrong events are shown beside the verdict, not part of it: a grazing stick of a few
    steps counts as an event, and the position error already measures what it costs.

    Parameters
    ----------
    results : DataFrame
        Rows of ``results.parquet``.
    tolerance : float
        The largest `ERROR_METRIC` a run may have and pass [x_s].
    """
    ok = results["status"] == "ok"
    error = _column(results, ERROR_METRIC).where(ok)
    wrong = _column(results, "missed_events").fillna(0) + _column(
        results, "spurious_events"
    ).fillna(0)
    frame = results.assign(
        error=error,
        cost=results["wall_time"] / results["t_end"],
        steps_per_s=results["steps"] / results["wall_time"],
        wrong_events=wrong.where(ok),
    )
    frame["passed"] = ok & (error <= tolerance)
    frame["reason"] = [_reason(row, tolerance) for row in frame.itertuples()]
    frame["paper_law"] = [
        variant in REGISTRY and friction == REGISTRY[variant].default_friction
        for variant, friction in zip(frame["variant"], frame["friction"], strict=True)
    ]
    return frame


def _column(frame: pd.DataFrame, name: str) -> pd.Series:
    if name not in frame.columns:
        return pd.Series(np.nan, index=frame.index)
    return frame[name].astype(float)


def _reason(row: Any, tolerance: float) -> str:
    """Why a run did not pass, in a few words (empty when it passed)."""
    if row.status != "ok":
        first = str(row.message or "").strip().splitlines()
        return f"failed: {first[0][:120] if first else 'no message'}"
    error = float(row.error)
    return "" if error <= tolerance else f"error {error:.2g} > {tolerance:g}"


def _best_first(frame: pd.DataFrame) -> pd.DataFrame:
    """Passing runs first, then ok runs, each by error then cost; failed runs last."""
    key = frame.assign(
        _fails=~frame["passed"], _broken=frame["status"] != "ok", _err=frame["error"]
    )
    order = key.sort_values(
        ["_fails", "_broken", "_err", "cost"], na_position="last", kind="stable"
    )
    return frame.loc[order.index]


def best_at_each_dt(judged: pd.DataFrame) -> pd.DataFrame:
    """The best run of each scenario x variant x dt (`_best_first`), in suite order."""
    best = _best_first(judged).groupby(["scenario", "variant", "dt"], sort=False).head(1)
    return _in_order(best, judged)


def cheapest_passing(judged: pd.DataFrame) -> pd.DataFrame:
    """Per scenario x variant: the passing run of least cost, else the best failing one."""
    first = judged.assign(_cost=judged["cost"].where(judged["passed"]))
    first = first.sort_values("_cost", na_position="last", kind="stable")
    best = pd.concat([first[first["passed"]], _best_first(judged[~judged["passed"]])])
    return _in_order(best.groupby(["scenario", "variant"], sort=False).head(1), judged)


def _in_order(rows: pd.DataFrame, judged: pd.DataFrame) -> pd.DataFrame:
    """``rows`` in the order their scenario and variant first appear in ``judged``."""
    scenario = {name: i for i, name in enumerate(dict.fromkeys(judged["scenario"]))}
    variant = {name: i for i, name in enumerate(dict.fromkeys(judged["variant"]))}
    keys = pd.DataFrame(
        {
            "s": rows["scenario"].map(scenario),
            "v": rows["variant"].map(variant),
            "d": rows["dt"],
        },
        index=rows.index,
    )
    return rows.loc[keys.sort_values(["s", "v", "d"], kind="stable").index].drop(
        columns=[c for c in ("_cost",) if c in rows.columns]
    )


# --- rankings ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Ranking:
    """Configurations ranked over the same runs.

    Attributes
    ----------
    label : str
        Which configurations and scenarios it compares, in words.
    scenarios : tuple of str
        The scenarios every ranked configuration ran (at each dt of the table).
    table : DataFrame
        One row per configuration x dt: ``rank`` (within its dt), `CONFIG`, ``dt``,
        ``runs``, ``passed``, ``failed``, ``median_error``, ``worst_error`` (over the ok
        runs), ``wrong_events``, ``median_cost``; by dt, then best first.
    per_scenario : DataFrame
        The runs it ranks (`judge` rows), for what the table aggregates.
    """

    label: str
    scenarios: tuple[str, ...]
    table: pd.DataFrame
    per_scenario: pd.DataFrame


def rankings(judged: pd.DataFrame) -> list[Ranking]:
    """Every configuration ranked once, each table over the runs all its rows share.

    A configuration's *coverage* is the set of (scenario, dt) it ran. The first table ranks
    the configurations whose coverage holds the set C that maximises (configurations) x |C|
    -- the broadest comparison where every row stands on the same runs. The configurations
    left out (e.g. one run only on a short case) are ranked in a further table, over the C
    that maximises the same product among those that include one of them, beside every
    configuration that ran C; until every configuration is ranked.

    Rows within a dt are ordered by runs passed (descending), failed runs, then median
    error; a failed run is counted in ``failed`` and never enters an error column.
    """
    if judged.empty:
        return []
    coverage = {
        config: frozenset(zip(grp["scenario"], grp["dt"], strict=True))
        for config, grp in judged.groupby(list(CONFIG), sort=False)
    }
    candidates = _intersection_closure(set(coverage.values()))
    left = list(coverage)
    tables: list[Ranking] = []
    while left:
        best_score, best_set = -1, frozenset[tuple[str, float]]()
        for shared in candidates:
            members = [c for c, cov in coverage.items() if shared <= cov]
            if not any(c in left for c in members) or not shared:
                continue
            score = len(members) * len(shared)
            if score > best_score:
                best_score, best_set = score, shared
        members = [c for c, cov in coverage.items() if best_set <= cov]
        tables.append(_ranking(judged, members, best_set, first=not tables))
        left = [c for c in left if c not in members]
    return tables


def _intersection_closure(sets: set[frozenset[Any]]) -> set[frozenset[Any]]:
    """``sets`` with every intersection of its members (a few distinct coverages)."""
    closed = set(sets)
    frontier = set(sets)
    while frontier:
        new = {a & b for a in frontier for b in closed} - closed
        closed |= new
        frontier = new
    return closed


def _ranking(
    judged: pd.DataFrame, members: Sequence[tuple], shared: frozenset, *, first: bool
) -> Ranking:
    pairs = pd.MultiIndex.from_frame(judged[["scenario", "dt"]])
    configs = pd.MultiIndex.from_frame(judged[list(CONFIG)])
    rows = judged[pairs.isin(list(shared)) & configs.isin(list(members))]
    table = (
        rows.groupby([*CONFIG, "dt"], as_index=False, sort=False)
        .agg(
            runs=("status", "size"),
            passed=("passed", "sum"),
            failed=("status", lambda s: int((s != "ok").sum())),
            median_error=("error", "median"),
            worst_error=("error", "max"),
            wrong_events=("wrong_events", "sum"),
            median_cost=("cost", "median"),
        )
        .assign(_neg=lambda t: -t["passed"])
        .sort_values(["dt", "_neg", "failed", "median_error"], na_position="last", kind="stable")
        .drop(columns="_neg")
        .reset_index(drop=True)
    )
    table.insert(0, "rank", table.groupby("dt").cumcount() + 1)
    named = {scenario for scenario, _ in shared}
    scenarios = tuple(s for s in dict.fromkeys(judged["scenario"]) if s in named)
    variants = sorted({c[0] for c in members})
    over = f"the {len(scenarios)} scenarios they all ran" if len(scenarios) > 1 else "the scenario"
    if first:
        label = f"{len(members)} configurations of {len(variants)} engine variants over {over}"
    else:
        label = (
            f"Ranked apart: the configurations that ran only some scenarios, beside every "
            f"configuration that ran the same ({', '.join(scenarios)})"
        )
    return Ranking(label, scenarios, table, rows)


# --- ties ----------------------------------------------------------------------------------


def ties(ranking: Ranking) -> list[str]:
    """Where configurations of different engines tie at the finest dt, and why.

    Configurations whose median errors differ by less than `TIE_RELATIVE` and that belong
    to at least two engine variants form a tie. The sentence gives the shared error, the
    largest difference between them in any scenario, how the error of the tied
    configurations changes with dt (least-squares slope of log error on log dt over the
    table's steps), and the median event-timing error in steps. Read from the data: an
    error that grows like dt with events a fraction of a step off, the same in every
    engine, is the step of what they share -- for ``switch``, the emulation of the
    paper's law, which can begin a stick or a slip only at a step; an error that does not
    change with dt is the friction law itself.
    """
    table = ranking.table.dropna(subset=["median_error"])
    if table.empty:
        return []
    finest = float(table["dt"].min())
    return [
        _tie_sentence(ranking, group, finest) for group in _tie_groups(table[table["dt"] == finest])
    ]


def _tie_groups(at_dt: pd.DataFrame) -> Iterable[pd.DataFrame]:
    ordered = at_dt.sort_values("median_error")
    errors = ordered["median_error"].to_numpy()
    start = 0
    for i in range(1, len(errors) + 1):
        if i == len(errors) or errors[i] > errors[start] * (1 + TIE_RELATIVE):
            group = ordered.iloc[start:i]
            if group["variant"].nunique() >= 2:
                yield group
            start = i


def _tie_sentence(ranking: Ranking, group: pd.DataFrame, dt: float) -> str:
    keys = set(map(tuple, group[list(CONFIG)].to_numpy()))
    runs = ranking.per_scenario
    mine = runs[[tuple(r) in keys for r in runs[list(CONFIG)].to_numpy()]]
    at_dt = mine[mine["dt"] == dt]
    apart = float(at_dt.groupby("scenario")["error"].agg(lambda e: e.max() - e.min()).max())
    frictions = sorted(set(group["friction"]))
    names = ", ".join(
        f"{v} ({f} · {p})" for v, f, p in group[list(CONFIG)].drop_duplicates().to_numpy()
    )
    sentence = (
        f"{names} tie at {float(group['median_error'].median()):.3g} x_s (median over the "
        f"scenarios; at most {apart:.2g} x_s apart in any one): the error is not the "
        f"engines' own but what these runs share, "
    )
    sentence += (
        "the switch emulation of the paper's law"
        if frictions == ["switch"]
        else f"the {' / '.join(frictions)} friction mode"
    )
    by_dt = mine.groupby("dt")["error"].median().dropna()
    by_dt = by_dt[by_dt > 0]
    timing = float(_column(at_dt, "timing_err_median_dt").median())
    if len(by_dt) < 2:
        return sentence + f" at dt = {seconds(dt)}."
    slope = float(np.polyfit(np.log(by_dt.index), np.log(by_dt.to_numpy()), 1)[0])
    steps = f"from {seconds(by_dt.index[0])} to {seconds(by_dt.index[-1])}"
    if abs(slope) < 0.2:
        return sentence + (
            f": it changes by {100 * (by_dt.max() / by_dt.min() - 1):.2g} % {steps}, so "
            "it is the friction law itself, not the step or the engine."
        )
    sentence += f": it grows as dt^{slope:.2g} {steps}"
    if math.isfinite(timing):
        sentence += f" and events land {timing:.2g} dt from the exact times (median)"
    if 0.5 <= slope <= 1.5 and 0.1 <= timing <= 1.5:
        sentence += (
            ", the signature of a law that begins a stick or a slip only at a step: a finer "
            "dt, not another engine, lowers it"
        )
    return sentence + "."


# --- cost against accuracy -----------------------------------------------------------------


def pareto_front(error: Sequence[float], cost: Sequence[float]) -> np.ndarray:
    """Which points no other point beats in both error and cost (lower is better).

    >>> pareto_front([1.0, 2.0, 0.5, 3.0], [3.0, 1.0, 4.0, 2.0]).tolist()
    [True, True, True, False]
    """
    e, c = np.asarray(error, float), np.asarray(cost, float)
    front = np.zeros(len(e), bool)
    for i in range(len(e)):
        if not (math.isfinite(e[i]) and math.isfinite(c[i])):
            continue
        beaten = (e <= e[i]) & (c <= c[i]) & ((e < e[i]) | (c < c[i]))
        front[i] = not beaten.any()
    return front
