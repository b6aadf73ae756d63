"""Benchmark: the reference atlas end to end, on the default LocalCluster.

The issue's bar: 200 x 200 cells over Omega 0.05..3, alpha 0.1..20, every initial state of
`compare.atlas.cells.INITIAL_STATES` (4 in every cell, the sliding cycle's where it exists), up
to 50 surface periods each, in under 60 s on a 2-core machine. The time is the wall time
of `run_sweep` -- cluster start, tasks, the Parquet files, reading them back -- measured at
eta = 0.85 and 0.2 (the two panels of the paper's Fig. 4); the analysis and figures that
follow are timed apart.

Run with ``stickslip bench atlas`` or ``python -m compare.bench.atlas_speed``.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ..atlas.cells import Axis
from ..atlas.outputs import write_outputs
from ..atlas.sweep import Sweep, run_sweep

__all__ = ["AtlasTiming", "run"]


@dataclass(frozen=True)
class AtlasTiming:
    """One timed atlas: its size, the sweep's and the outputs' wall time."""

    eta: float
    cells: int
    states: int
    settled_share: float
    seconds: float
    output_seconds: float


def run(count: int = 200, etas: tuple[float, ...] = (0.85, 0.2)) -> list[AtlasTiming]:
    """Time a ``count`` x ``count`` reference atlas at each eta."""
    timings = []
    for eta in etas:
        sweep = Sweep(eta=eta, omega=Axis("Omega", 0.05, 3.0, count),
                      alpha=Axis("alpha", 0.1, 20.0, count))  # fmt: skip
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            rows = run_sweep(sweep, Path(tmp))
            seconds = time.perf_counter() - start
            start = time.perf_counter()
            written = write_outputs(sweep, rows, Path(tmp))
            output_seconds = time.perf_counter() - start
        ref = written.summary["sources"]["reference"]
        timings.append(
            AtlasTiming(eta, ref["cells"], ref["states"], ref["settled_share"], seconds,
                        output_seconds)
        )  # fmt: skip
    return timings


def main(count: int = 200) -> None:
    """Print the table."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"reference atlas, {count} x {count} cells, up to 50 surface periods")
    for col in ("eta", "cells", "states", "settled", "sweep s", "cells/s", "outputs s"):
        table.add_column(col, justify="right")
    for t in run(count):
        table.add_row(
            f"{t.eta:g}", str(t.cells), str(t.states), f"{100 * t.settled_share:.1f} %",
            f"{t.seconds:.1f}", f"{t.cells / t.seconds:.0f}", f"{t.output_seconds:.1f}",
        )  # fmt: skip
    Console().print(table)


if __name__ == "__main__":
    main()
