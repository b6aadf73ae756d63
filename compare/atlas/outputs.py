"""What a finished sweep leaves beside its rows: ``summary.json`` and the figures."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ..files import atomic_write
from .analysis import cell_verdicts, engine_agreement, summarize_atlas
from .cells import INITIAL_STATES
from .figures import Frame, agreement_figure, regime_figure
from .sweep import Sweep

__all__ = ["SweepOutputs", "write_outputs"]


@dataclass(frozen=True)
class SweepOutputs:
    """The files `write_outputs` wrote, and the summary they hold."""

    summary_path: Path
    figures: tuple[Path, ...]
    summary: dict[str, Any]


def write_outputs(
    sweep: Sweep, rows: pd.DataFrame, out: Path, *, scaled: bool = False
) -> SweepOutputs:
    """Write ``summary.json``, one regime map per source (``atlas-<source>.png``) and, with
    engines, ``agreement.png`` into ``out``; the figures against (1/Omega, alpha/eta)
    with ``scaled`` (`Frame`)."""
    cells = cell_verdicts(rows)
    summary = {"sweep": sweep.to_json(), "sources": summarize_atlas(rows)}
    summary_path = atomic_write(
        out / "summary.json", lambda tmp: tmp.write_text(json.dumps(summary, indent=2))
    )
    states = [s for s in sweep.states if s in INITIAL_STATES]
    frame = Frame(sweep.eta, scaled)
    figures = []
    for source, one in cells.groupby("source", observed=True):
        title = (
            f"{source}: long-term regimes at eta = {sweep.eta:g}\nfrom {len(states)} initial "
            f"states ({', '.join(states)}), up to {sweep.periods} surface periods"
        )
        figures.append(
            regime_figure(one, frame, sweep.omega, sweep.alpha, title, out / f"atlas-{source}.png")
        )
    if sweep.engines:
        agreement = engine_agreement(rows)
        figures.append(
            agreement_figure(agreement, frame, sweep.omega, sweep.alpha, out / "agreement.png")
        )
    return SweepOutputs(summary_path, tuple(figures), summary)
