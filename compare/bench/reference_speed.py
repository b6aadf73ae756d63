"""Benchmark: the exact solver against an event-located `solve_ivp` integration.

Both integrate the same cases; the peer (`compare.event_located`, DOP853 with directional
terminal events at rtol 1e-10) runs a shorter horizon because it is thousands of times
slower, so the comparison is per event. Each timing is the median of several repeats in
one run (the machines are shared and noisy: compare ratios, not absolute figures).

Run with ``stickslip bench reference`` or ``python -m compare.bench.reference_speed``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

from reference import Scenario, solve

from ..event_located import integrate

__all__ = ["CASES", "BenchRow", "run"]

#: (name, scenario, surface periods for the solver, surface periods for the peer)
CASES: tuple[tuple[str, Scenario, float, float], ...] = (
    ("wiper, 100 periods", Scenario.wiper(), 100.0, 0.5),
    (
        "stick-slip (0.4, 3, 2/3)",
        Scenario.from_dimensionless(alpha=3.0, Omega=0.4, eta=2 / 3),
        2000.0,
        20.0,
    ),
    (
        "sliding (0.6, 8, 1/2)",
        Scenario.from_dimensionless(alpha=8.0, Omega=0.6, eta=0.5),
        2000.0,
        20.0,
    ),
    (
        "fast plate (5, 200, 0.3)",
        Scenario.from_dimensionless(alpha=200.0, Omega=5.0, eta=0.3),
        20000.0,
        200.0,
    ),
)
PEER_RTOL = 1e-10


@dataclass(frozen=True)
class BenchRow:
    """Timings of one case: events and median seconds of each side, and their ratio."""

    name: str
    events: int
    seconds: float
    peer_events: int
    peer_seconds: float

    @property
    def events_per_second(self) -> float:
        """Events the exact solver resolves per second."""
        return self.events / self.seconds

    @property
    def peer_events_per_second(self) -> float:
        """Events the solve_ivp peer resolves per second."""
        return self.peer_events / self.peer_seconds

    @property
    def speedup(self) -> float:
        """How many times faster per event the solver is than the peer."""
        return self.events_per_second / self.peer_events_per_second


def _solver_events(s: Scenario, t_end: float) -> int:
    return solve(s, t_end).n_phases - 1  # the events themselves, built lazily, are not timed


def _peer_events(s: Scenario, t_end: float) -> int:
    return len(integrate(s, t_end, rtol=PEER_RTOL).events)


def _median_time(
    count_events: Callable[[Scenario, float], int], s: Scenario, t_end: float, repeats: int
) -> tuple[int, float]:
    times, count = [], 0
    for _ in range(repeats):
        start = time.perf_counter()
        count = count_events(s, t_end)
        times.append(time.perf_counter() - start)
    return count, statistics.median(times)


def run(*, repeats: int = 5, peer_repeats: int = 3) -> list[BenchRow]:
    """Time every case of `CASES`; the solver is compiled (warmed up) first."""
    _solver_events(Scenario.wiper(), Scenario.wiper().period_b)  # JIT warm-up, not timed
    rows = []
    for name, s, periods, peer_periods in CASES:
        n, sec = _median_time(_solver_events, s, periods * s.period_b, repeats)
        pn, psec = _median_time(_peer_events, s, peer_periods * s.period_b, peer_repeats)
        rows.append(BenchRow(name, n, sec, pn, psec))
    return rows


def main() -> None:
    """Print the table and the median speed-up."""
    from rich.console import Console
    from rich.table import Table

    rows = run()
    table = Table(title="exact solver vs solve_ivp (DOP853, rtol 1e-10, terminal events)")
    for col in ("case", "events", "events/s", "peer events", "peer events/s", "speed-up"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(
            r.name,
            f"{r.events}",
            f"{r.events_per_second:.3g}",
            f"{r.peer_events}",
            f"{r.peer_events_per_second:.3g}",
            f"{r.speedup:.0f}x",
        )
    console = Console()
    console.print(table)
    console.print(f"median speed-up per event: {statistics.median(r.speedup for r in rows):.0f}x")


if __name__ == "__main__":
    main()
