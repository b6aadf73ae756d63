"""The atlas in numbers: verdicts against the analytic regions, engine agreement, summary.

Beside each cell stands its analytic region of the paper's Fig. 4 (eqs. 9 and 22,
`reference.maps.region`), and `cell_verdicts` says whether the simulated regimes agree:
region 1 never settles into sliding, region 2 never into sticking, region 3 into neither,
region 4 into either (and is *bistable* where both are reached from different starts).

Beside it stands the exact partition (`reference.partition`): steady sticking is
possible below f0 (eq. 9, exact), and sliding where the symmetric cycle is a possible
motion (eqs. 20-21 *and* no zero of the relative velocity inside a half period,
certified) or where a start settled onto another sliding orbit (found by shooting or by
its sections repeating: the 6-reversal slides next to odd 1/Omega), or where a stable
sliding orbit of a neighbouring cell continues into it (`continued_slides`). A cell
*contradicts the paper* when a settled regime is one its region rules out, when the region
promises sliding (2 or 4) and no sliding orbit is possible, or when a stable sliding orbit
no start reached lies in a region without sliding (1 or 3); it *contradicts the exact partition*
when a start sticks for good above f0, or when the exact solver started on the closed-form
cycle does not stay on it where it was certified a possible motion (or stays where it was
certified not to be) -- a self-consistency check that must find nothing.
`engine_agreement` sets an engine's rows beside the reference's, state by state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference import REFERENCE
from reference.maps import f0, g0
from reference.partition import CycleCheck, cycle_check

from .cells import LABELS, SETTLED

__all__ = [
    "FORBIDDEN",
    "cell_verdicts",
    "confusion",
    "engine_agreement",
    "exact_region",
    "sliding_families",
    "summarize_atlas",
]

#: Regimes region r's analytic cycles rule out (Fig. 4): no steady sliding in region 1,
#: no steady sticking in region 2, neither in region 3.
FORBIDDEN: dict[int, frozenset[str]] = {
    1: frozenset({"slide"}),
    2: frozenset({"stick"}),
    3: frozenset({"stick", "slide"}),
    4: frozenset(),
}

CELL = ["source", "i_omega", "i_alpha"]


def cell_verdicts(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per (source, cell): the regimes reached and whether they fit the region.

    Columns: ``source, i_omega, i_alpha, Omega, alpha, region``, ``reached`` (the settled
    regimes in the order of `SETTLED`, joined by ``+``; empty when none settled), ``states``,
    ``settled`` (states that settled), ``failed``, ``bistable`` (both steady sticking
    and steady sliding reached), ``multi_reversal_slide`` (a state settled into a period-1
    slide of more than 2 reversals a period, `sliding_families`), ``continued_slide`` (the
    reference's search found a stable sliding orbit no start settled into:
    `compare.atlas.cells.continued_slides`), and ``verdict``:
    ``"contradicts"`` when a settled regime is one the region rules out (`FORBIDDEN`),
    ``"undecided"`` when no state settled, else ``"agrees"``. The exact partition beside
    it (module docstring): ``sticking_possible`` (eq. 9), ``cycle_eq21`` (eqs. 20-21
    hold), ``cycle_possible`` (and certified a possible motion), ``sliding_possible``
    (that, or a start settled into a slide, or the search found a stable one),
    ``exact_region`` (1-4 as Fig. 4's, from these), ``contradicts_paper`` and
    ``contradicts_exact``.
    """
    if rows.empty:
        raise ValueError("rows must hold at least one atlas row, got an empty table")
    regime = rows["regime"]
    flags = rows.assign(
        _settled=~regime.isin(["not settled", "failed"]),
        _multi=regime.eq("slide")
        & rows["period_multiple"].eq(1)
        & rows["reversals_per_period"].gt(2.0),
        _failed=regime.eq("failed"),
        _continued=rows["continued_slide"].notna(),
        **{f"_{name}": regime.eq(name) for name in SETTLED},
    )
    cells = (
        flags.groupby(CELL, observed=True, sort=True)
        .agg(
            Omega=("Omega", "first"),
            alpha=("alpha", "first"),
            region=("region", "first"),
            states=("state", "size"),
            settled=("_settled", "sum"),
            failed=("_failed", "sum"),
            multi_reversal_slide=("_multi", "any"),
            continued_slide=("_continued", "any"),
            **{f"_{name}": (f"_{name}", "any") for name in SETTLED},
        )
        .reset_index()
    )
    reached = np.array([cells[f"_{name}"].to_numpy() for name in SETTLED])  # (3, cells)
    cells["reached"] = ["+".join(n for n, hit in zip(SETTLED, col, strict=True) if hit)
                        for col in reached.T]  # fmt: skip
    forbidden = np.array([[name in FORBIDDEN[r] for name in SETTLED] for r in (1, 2, 3, 4)])
    clash = (reached.T & forbidden[cells["region"].to_numpy() - 1]).any(axis=1)
    cells["bistable"] = cells["_stick"] & cells["_slide"]
    cells["verdict"] = np.select(
        [clash, cells["settled"].to_numpy() == 0], ["contradicts", "undecided"], "agrees"
    )
    cells = _exact_partition(cells, rows)
    return cells.drop(columns=[f"_{name}" for name in SETTLED])


def exact_region(sticking: NDArray[np.bool_], sliding: NDArray[np.bool_]) -> NDArray[np.int8]:
    """Regions numbered as Fig. 4's: 1 sticking only, 2 sliding only, 3 neither, 4 both."""
    return np.select([sticking & sliding, sticking, sliding], [4, 1, 2], 3).astype(np.int8)


def _exact_partition(cells: pd.DataFrame, rows: pd.DataFrame) -> pd.DataFrame:
    """Add the exact partition's columns to `cell_verdicts`' cells (see its docstring)."""
    eta = float(rows["eta"].iloc[0]) if "eta" in rows else float("nan")
    keys = list(zip(cells["Omega"], cells["alpha"], strict=True))
    below_g0 = CycleCheck(False, False, float("nan"))  # eq. 22 fails, so eqs. 20-21 do
    above = cells["alpha"].to_numpy() >= g0(Omega=cells["Omega"].to_numpy(), eta=eta)
    checks = {key: below_g0 for key in keys}
    for key in {k for k, up in zip(keys, above, strict=True) if up}:
        checks[key] = cycle_check(alpha=key[1], Omega=key[0], eta=eta)
    cells["sticking_possible"] = cells["alpha"].to_numpy() < f0(cells["Omega"].to_numpy())
    cells["cycle_eq21"] = [checks[k].holds_eq21 for k in keys]
    cells["cycle_possible"] = [checks[k].possible for k in keys]
    cells["sliding_possible"] = cells["cycle_possible"] | cells["_slide"] | cells["continued_slide"]
    cells["exact_region"] = exact_region(
        cells["sticking_possible"].to_numpy(), cells["sliding_possible"].to_numpy()
    )
    promised = cells["region"].isin([2, 4]) & ~cells["sliding_possible"]
    unforeseen = cells["region"].isin([1, 3]) & cells["continued_slide"]
    cells["contradicts_paper"] = (cells["verdict"] == "contradicts") | promised | unforeseen
    # the self-consistency of the exact partition with the exact solver's rows
    on_cycle = rows[(rows["state"] == "cycle") & (rows["source"] == REFERENCE)]
    stayed = on_cycle.assign(
        _stayed=(on_cycle["regime"] == "slide")
        & (on_cycle["period_multiple"] == 1)
        & (on_cycle["reversals_per_period"] == 2.0)
        & (on_cycle["settled_after"] == 0)
    )[[*CELL, "_stayed"]]
    cells = cells.merge(stayed, on=CELL, how="left")
    checked = cells["_stayed"].notna()
    cycle_clash = checked & (cells["_stayed"].astype(bool) != cells["cycle_possible"])
    stick_clash = cells["_stick"] & ~cells["sticking_possible"]
    cells["contradicts_exact"] = cycle_clash | stick_clash
    return cells.drop(columns=["_stayed"])


def sliding_families(rows: pd.DataFrame) -> list[dict[str, Any]]:
    """The sliding orbits beyond the symmetric cycle among ``rows`` (one source): states
    settled into a period-1 slide with more than 2 reversals per surface period (the
    6-reversal wedges next to odd 1/Omega), one family per reversal count and nearest odd
    integer n of 1/Omega.

    Each family (JSON-ready): ``reversals`` per period, ``near_inverse_omega`` n,
    ``cells`` holding such a state, ``inverse_omega`` [min, max] of their columns,
    ``below_g0_inverse_omega`` the same over those cells with alpha < g0 (eq. 22: they
    contradict region 3; None when none), and ``lower_edge_alpha_over_eta`` [min, max]
    over the columns of each column's lowest alpha/eta with such a state (the wedge's
    lower edge, fixed in alpha/eta by the scaling law).
    """
    slides = rows[
        (rows["regime"] == "slide")
        & (rows["period_multiple"] == 1)
        & (rows["reversals_per_period"] > 2.0)
    ]
    cells = slides.drop_duplicates(["i_omega", "i_alpha"]).assign(
        _inv=lambda t: 1.0 / t["Omega"],
        _scaled=lambda t: t["alpha"] / t["eta"],
        _below=lambda t: t["alpha"] < g0(Omega=t["Omega"].to_numpy(), eta=t["eta"].to_numpy()),
    )
    cells = cells.assign(_n=2 * np.round((cells["_inv"] - 1) / 2) + 1)

    def span(values: pd.Series) -> list[float] | None:
        return [float(values.min()), float(values.max())] if len(values) else None

    families = []
    for (reversals, n), one in cells.groupby(["reversals_per_period", "_n"], sort=True):
        edges = one.groupby("i_omega")["_scaled"].min()
        families.append({
            "reversals": int(reversals),
            "near_inverse_omega": int(n),
            "cells": len(one),
            "inverse_omega": span(one["_inv"]),
            "below_g0_inverse_omega": span(one.loc[one["_below"], "_inv"]),
            "lower_edge_alpha_over_eta": span(edges),
        })  # fmt: skip
    return families


def engine_agreement(rows: pd.DataFrame) -> pd.DataFrame:
    """Every engine row beside the reference row of the same cell and initial state.

    Returns the engine rows with ``reference_regime``, ``agrees`` (the same label) and
    ``both_settled`` (the engine and the reference settled: where a difference is a wrong
    regime, not a slower or faster approach) added; states the reference did not run are
    dropped.
    """
    ref = rows[rows["source"] == REFERENCE][["i_omega", "i_alpha", "state", "regime"]]
    ref = ref.rename(columns={"regime": "reference_regime"})
    runs = rows[rows["source"] != REFERENCE]
    both = runs.merge(ref, on=["i_omega", "i_alpha", "state"], how="inner")
    both["agrees"] = both["regime"] == both["reference_regime"]
    both["both_settled"] = both["regime"].isin(SETTLED) & both["reference_regime"].isin(SETTLED)
    return both


def confusion(agreement: pd.DataFrame, source: str) -> pd.DataFrame:
    """The confusion matrix of one engine source: reference regime (rows) against the
    engine's (columns), counting states, over every label of `LABELS`."""
    one = agreement[agreement["source"] == source]
    table = pd.crosstab(one["reference_regime"], one["regime"])
    return table.reindex(index=list(LABELS[:-1]), columns=list(LABELS), fill_value=0)


def summarize_atlas(rows: pd.DataFrame) -> dict[str, Any]:
    """The atlas in numbers, per source (JSON-ready): cells and states, how many settled,
    the verdicts against the analytic regions, bistable cells, the regimes, the median
    compute time per cell, the sliding families beyond the symmetric cycle
    (`sliding_families`), and for engines the agreement with the reference (over all
    states, and over the states both settled: where a difference is a wrong regime, not
    a slower or faster approach) and the confusion matrix."""
    cells = cell_verdicts(rows)
    agreement = engine_agreement(rows)
    out: dict[str, Any] = {}
    for source, one in cells.groupby("source", observed=True):
        mine = rows[rows["source"] == source]
        wall = mine.groupby(["i_omega", "i_alpha"])["wall_time"].sum()

        def counts(series: pd.Series) -> dict[str, int]:
            return {str(k): int(v) for k, v in series.value_counts().sort_index().items()}

        entry: dict[str, Any] = {
            "cells": len(one),
            "states": len(mine),
            "settled_share": float(mine["regime"].isin(SETTLED).mean()),
            "regimes": counts(mine["regime"]),
            "regions": counts(one["region"]),
            "verdicts": counts(one["verdict"]),
            "exact_regions": counts(one["exact_region"]),
            "cycle_not_a_motion": int((one["cycle_eq21"] & ~one["cycle_possible"]).sum()),
            "continued_slide_cells": int(one["continued_slide"].sum()),
            "contradicts_paper": int(one["contradicts_paper"].sum()),
            "contradicts_paper_no_sliding": int(
                (one["region"].isin([2, 4]) & ~one["sliding_possible"]).sum()
            ),
            "contradicts_exact": int(one["contradicts_exact"].sum()),
            "bistable_cells_by_region": counts(one.loc[one["bistable"], "region"]),
            "median_seconds_per_cell": float(wall.median()),
            "sliding_families": sliding_families(mine),
        }
        if source != REFERENCE:
            both = agreement[agreement["source"] == source]
            matrix = confusion(agreement, str(source))
            entry["agreement"] = float(both["agrees"].mean()) if len(both) else float("nan")
            settled = both[both["both_settled"]]
            entry["both_settled"] = len(settled)
            entry["agreement_when_both_settled"] = (
                float(settled["agrees"].mean()) if len(settled) else float("nan")
            )
            entry["confusion"] = {
                ref: {col: int(matrix.loc[ref, col]) for col in matrix.columns}
                for ref in matrix.index
            }
        out[str(source)] = entry
    return out
