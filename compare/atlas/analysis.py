"""The atlas in numbers: verdicts against the analytic regions, engine agreement, summary.

Beside each cell stands its analytic region of the paper's Fig. 4 (eqs. 9 and 22,
`reference.maps.region`), and `cell_verdicts` says whether the simulated regimes agree:
region 1 never settles into sliding, region 2 never into sticking, region 3 into neither,
region 4 into either (and is *bistable* where both are reached from different starts).
`engine_agreement` sets an engine's rows beside the reference's, state by state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from reference import REFERENCE

from .cells import LABELS, SETTLED

__all__ = ["FORBIDDEN", "cell_verdicts", "confusion", "engine_agreement", "summarize_atlas"]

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
    and steady sliding reached), and ``verdict``: ``"contradicts"`` when a settled
    regime is one the region rules out (`FORBIDDEN`), ``"undecided"`` when no state
    settled, else ``"agrees"``.
    """
    if rows.empty:
        raise ValueError("rows must hold at least one atlas row, got an empty table")
    regime = rows["regime"]
    flags = rows.assign(
        _settled=~regime.isin(["not settled", "failed"]),
        _failed=regime.eq("failed"),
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
    return cells.drop(columns=[f"_{name}" for name in SETTLED])


def engine_agreement(rows: pd.DataFrame) -> pd.DataFrame:
    """Every engine row beside the reference row of the same cell and initial state.

    Returns the engine rows with ``reference_regime`` and ``agrees`` (the same label)
    added; states the reference did not run are dropped.
    """
    ref = rows[rows["source"] == REFERENCE][["i_omega", "i_alpha", "state", "regime"]]
    ref = ref.rename(columns={"regime": "reference_regime"})
    runs = rows[rows["source"] != REFERENCE]
    both = runs.merge(ref, on=["i_omega", "i_alpha", "state"], how="inner")
    both["agrees"] = both["regime"] == both["reference_regime"]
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
    compute time per cell, and for engines the agreement with the reference (over all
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
            "bistable_cells_by_region": counts(one.loc[one["bistable"], "region"]),
            "median_seconds_per_cell": float(wall.median()),
        }
        if source != REFERENCE:
            both = agreement[agreement["source"] == source]
            matrix = confusion(agreement, str(source))
            entry["agreement"] = float(both["agrees"].mean()) if len(both) else float("nan")
            settled = both[both["regime"].isin(SETTLED) & both["reference_regime"].isin(SETTLED)]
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
