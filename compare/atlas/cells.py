"""The regime atlas: long-term response over a grid of (Omega, alpha) at one eta.

Each cell of the grid is one system (`Scenario.from_dimensionless`); each is followed
from several initial states (`INITIAL_STATES`, all at t = 0 so that an engine can start
from them too) and each state's long-term regime is named by the Poincare classifier of
`reference.longterm`: the exact solver's own (`long_term`), or the same classifier on the
sections of an engine's samples (`compare.atlas.engine_states.engine_long_term`). One
state of one cell is one row, labelled by its ``source``: ``"reference"``, or the
`EngineRun.slug` of an engine run.

An engine state runs in chunks of surface periods and stops once its sections settle by that
classifier, or once they are out of reach of settling within the horizon
(`compare.atlas.engine_states`); one that does neither runs the whole horizon. Every row
says how many periods its state ran (``periods_run``). An engine whose runs batch
(`engines.Engine.batched`) may run the states of a strip of cells (one Omega: one surface
period, the same looks) together (`engine_strip_rows`), each state stopping as it would
alone.

The reference's rows also carry a search for sliding orbits that no start reached: the
sliding orbits of a cell's neighbours along its Omega column, continued into it by
shooting (`continued_slides`).

What the rows say against the paper's regions is `compare.atlas.analysis`; the sweep that
runs them on Dask and stores them is `compare.atlas.sweep`.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reference import REFERENCE, Scenario
from reference.cycles import SlidingCycle
from reference.longterm import LongTerm, long_term
from reference.maps import region
from reference.orbits import Orbit, continue_orbit

from ..engine_runs import EngineRun
from ..files import InputError
from .engine_states import engine_batch_states, engine_state

__all__ = [
    "AXIS_BOUNDS",
    "INITIAL_STATES",
    "LABELS",
    "ROW_COLUMNS",
    "SETTLED",
    "Axis",
    "cell_states",
    "continued_slides",
    "engine_rows",
    "engine_strip_rows",
    "failed_rows",
    "initial_state",
    "reference_rows",
    "result_columns",
]

#: The initial states of every cell, at t = 0 (x0 in x_s, v0 in x_s omega):
INITIAL_STATES: dict[str, str] = {
    "rest": "relative rest on the plate, x0 = x_b(0) = 0 (the sticking cycle with lambda = 0)",
    "still": "absolute rest at x0 = 0 while the plate passes at full speed",
    "stretched": "absolute rest at x0 = +2 x_s (spring pulled past the static bound)",
    "compressed": "absolute rest at x0 = -2 x_s",
    "cycle": "on the closed-form sliding cycle (eqs. 18-21), where it exists (alpha >= g0)",
}
#: The labels a row's regime can take: the classifier's, or a run that crashed.
LABELS = ("stick", "slide", "stick-slip", "not settled", "failed")
#: The settled regimes, in the order `cell_verdicts` joins them.
SETTLED = ("stick", "slide", "stick-slip")
#: Grid axes are at most this long (a 10^6-cell grid is a typo, not a study).
MAX_AXIS = 2000
#: The range of each axis where its numbers keep a meaning in float64 (16 digits), and why.
AXIS_BOUNDS: dict[str, tuple[float, float, str]] = {
    "Omega": (
        1e-6,
        1e6,
        "beyond it the surface and natural (2 pi / omega) periods differ by over 10^6, "
        "more than float64 (16 digits) resolves of both motions in one run of up to "
        "100000 periods",
    ),
    "alpha": (
        0.0,
        1e8,
        "above it the exact classifier's section tolerance, 1e-9 (1 + alpha), exceeds "
        "0.1 x_s, the scale of friction itself, and any motion would repeat",
    ),
}
#: The columns of an atlas row and their types (a task's rows are stored with them, so
#: every file of a sweep has one schema, a task with no rows included). ``wall_time`` is
#: the seconds of the state's run and classification; for the states of a batch
#: (`engine_strip_rows`), the batch's wall time over its number of states.
ROW_COLUMNS: dict[str, type] = {
    "source": str,
    "i_omega": int,
    "i_alpha": int,
    "Omega": float,
    "alpha": float,
    "eta": float,
    "region": int,
    "state": str,
    "x0": float,
    "v0": float,
    "variant": str,
    "friction": str,
    "profile": str,
    "dt": float,
    "regime": str,
    "period_multiple": int,
    "settled_after": int,
    "stick_fraction": float,
    "reversals_per_period": float,
    "settled_by": str,
    "periods_run": int,
    "error": str,
    "wall_time": float,
    "continued_slide": float,
}


@dataclass(frozen=True)
class Axis:
    """One grid axis: ``count`` values from ``start`` to ``stop``, linear or log spaced."""

    name: str
    start: float
    stop: float
    count: int
    log: bool = False

    @classmethod
    def parse(cls, name: str, text: str, *, log: bool = False) -> Axis:
        """Read ``START:STOP:COUNT`` (e.g. ``0.05:3:200``) for the axis ``name``.

        Raises
        ------
        ValueError
            Naming the axis, the expected form and the text given.
        """
        match = re.fullmatch(r"\s*([^:]+):([^:]+):([^:]+)\s*", text)
        try:
            if match is None:
                raise ValueError
            start, stop, count = float(match[1]), float(match[2]), int(match[3])
        except ValueError:
            raise InputError(
                f"{name} must be START:STOP:COUNT (e.g. 0.05:3:200), got {text!r}", field=name
            ) from None
        axis = cls(name, start, stop, count, log)
        axis.validate()
        return axis

    def validate(self) -> None:
        """Check the axis: finite positive bounds, start < stop, 1 <= count <= MAX_AXIS,
        and for Omega and alpha the range of `AXIS_BOUNDS`.

        Raises
        ------
        InputError
            With ``field`` the axis name.
        """
        name, bounds = self.name, f"{self.start}:{self.stop}"
        if not (math.isfinite(self.start) and math.isfinite(self.stop)):
            raise InputError(f"{name} bounds must be finite, got {bounds}", field=name)
        if not 0 < self.start < self.stop:
            raise InputError(f"{name} must satisfy 0 < START < STOP, got {bounds}", field=name)
        low, high, why = AXIS_BOUNDS.get(name, (0.0, math.inf, ""))
        if self.start < low or self.stop > high:
            raise InputError(
                f"{name} must lie within [{low:g}, {high:g}], got {bounds}: {why}", field=name
            )
        if not 1 <= self.count <= MAX_AXIS:
            raise InputError(
                f"{name} COUNT must be in [1, {MAX_AXIS}], got {self.count}", field=name
            )

    def values(self) -> NDArray[np.float64]:
        """The grid values, start and stop included (start alone when count is 1)."""
        if self.log:
            return np.geomspace(self.start, self.stop, self.count)
        return np.linspace(self.start, self.stop, self.count)

    def spec(self) -> str:
        """The axis as the command line writes it."""
        return f"{self.start:g}:{self.stop:g}:{self.count}" + (" log" if self.log else "")


def initial_state(scenario: Scenario, name: str) -> tuple[float | None, float | None] | None:
    """The SI initial state (x0, v0) at t = 0 named ``name`` (`INITIAL_STATES`).

    ``(None, None)`` is relative rest (the solver's and engines' default); ``None`` means
    the state does not exist for this scenario (the sliding cycle below g0).
    """
    s = scenario
    if name == "rest":
        return None, None
    if name == "still":
        return 0.0, 0.0
    if name == "stretched":
        return 2.0 * s.x_s, 0.0
    if name == "compressed":
        return -2.0 * s.x_s, 0.0
    if name == "cycle":
        cycle = SlidingCycle.of(s)
        return cycle.initial_state(s, 0.0) if cycle.exists else None
    raise InputError(
        f"initial state must be one of {list(INITIAL_STATES)}, got {name!r}", field="states"
    )


def cell_states(
    scenario: Scenario, states: tuple[str, ...]
) -> list[tuple[str, tuple[float | None, float | None]]]:
    """The initial states of ``states`` that exist for ``scenario``, with their (x0, v0)
    (`initial_state`): every one but the sliding cycle where it does not exist."""
    found = ((state, initial_state(scenario, state)) for state in states)
    return [(state, x0v0) for state, x0v0 in found if x0v0 is not None]


#: What classifies one initial state (x0, v0): its long-term response, or None and why not,
#: and the surface periods it ran.
Classifier = Callable[[float | None, float | None], tuple[LongTerm | None, str, int]]


def _cell_head(
    source: str, cell: tuple[int, int, float, float], eta: float
) -> tuple[Scenario, dict[str, Any]]:
    """The scenario of ``cell`` (i_omega, i_alpha, Omega, alpha) at ``eta``, and the
    columns its rows begin with."""
    i_omega, i_alpha, omega, alpha = cell
    scenario = Scenario.from_dimensionless(alpha=alpha, Omega=omega, eta=eta)
    code = int(region(alpha=alpha, Omega=omega, eta=eta))
    head = {"source": source, "i_omega": i_omega, "i_alpha": i_alpha, "Omega": omega,
            "alpha": alpha, "eta": eta, "region": code}  # fmt: skip
    return scenario, head


def _state_columns(
    scenario: Scenario, state: str, x0v0: tuple[float | None, float | None]
) -> dict[str, Any]:
    """The initial-state columns of a row: its name, x0 in x_s and v0 in x_s omega."""
    x, v = scenario.initial_state(*x0v0)
    return {"state": state, "x0": x / scenario.x_s, "v0": v / (scenario.x_s * scenario.omega_n)}


def _state_rows(
    source: str,
    cell: tuple[int, int, float, float],
    eta: float,
    states: tuple[str, ...],
    config: dict[str, Any],
    classify: Callable[[Scenario], Classifier],
) -> list[dict[str, Any]]:
    """One row per initial state of ``cell`` that exists, classified by ``classify``; a
    state that raises becomes a row with regime ``"failed"`` and the error."""
    scenario, head = _cell_head(source, cell, eta)
    of_state = classify(scenario)
    rows = []
    for state, x0v0 in cell_states(scenario, states):
        columns = head | _state_columns(scenario, state, x0v0) | config
        start = time.perf_counter()
        try:
            lt, error, ran = of_state(*x0v0)
        except Exception as exc:  # a failing state is a row, not a failed sweep
            lt, error, ran = None, f"{type(exc).__name__}: {exc}", 0
        rows.append(columns | result_columns(lt, error, time.perf_counter() - start, ran))
    return rows


def result_columns(
    lt: LongTerm | None, error: str, wall: float, periods_run: int
) -> dict[str, Any]:
    """The result columns of a row: ``lt``'s, or regime ``"failed"`` with ``error``;
    ``periods_run`` surface periods followed (for a failed state, those run before it
    failed; 0 where nothing ran); ``continued_slide`` NaN (`reference_rows` sets the
    reference's)."""
    if lt is None:
        return {"regime": "failed", "period_multiple": 0, "settled_after": -1,
                "stick_fraction": math.nan, "reversals_per_period": math.nan,
                "settled_by": "", "periods_run": periods_run, "error": error,
                "wall_time": wall, "continued_slide": math.nan}  # fmt: skip
    return {
        "regime": lt.regime,
        "period_multiple": lt.period_multiple,
        "settled_after": lt.settled_after,
        "stick_fraction": lt.stick_fraction,
        "reversals_per_period": lt.reversals_per_period,
        "settled_by": lt.settled_by,
        "periods_run": periods_run,
        "error": "",
        "wall_time": wall,
        "continued_slide": math.nan,
    }


#: The engine-run columns of the reference's rows.
REFERENCE_CONFIG: dict[str, Any] = {
    "variant": REFERENCE,
    "friction": "exact",
    "profile": "",
    "dt": math.nan,
}


def reference_rows(
    eta: float,
    cells: Iterable[tuple[int, int, float, float]],
    *,
    periods: int,
    states: tuple[str, ...] = tuple(INITIAL_STATES),
    max_multiple: int = 8,
) -> list[dict[str, Any]]:
    """The exact solver's rows for ``cells`` = [(i_omega, i_alpha, Omega, alpha), ...].

    A state that raises becomes a row with regime ``"failed"`` and the error; the others
    go on. Each row also says whether the search of `continued_slides` found a stable
    sliding orbit in its cell that no start settled into (``continued_slide``).

    Examples
    --------
    >>> rows = reference_rows(2 / 3, [(0, 0, 0.8, 1.2)], periods=50, states=("rest",))
    >>> rows[0]["regime"], rows[0]["region"]
    ('stick', 1)
    """
    cells = list(cells)
    rows: list[dict[str, Any]] = []
    slides: dict[tuple[int, int], list[Orbit]] = {}
    for cell in cells:
        cell_rows, slides[cell[:2]] = _reference_cell(eta, cell, periods, states, max_multiple)
        rows += cell_rows
    continued = continued_slides(eta, cells, slides)
    for row in rows:
        row["continued_slide"] = continued.get((row["i_omega"], row["i_alpha"]), math.nan)
    return rows


def _reference_cell(
    eta: float,
    cell: tuple[int, int, float, float],
    periods: int,
    states: tuple[str, ...],
    max_multiple: int,
) -> tuple[list[dict[str, Any]], list[Orbit]]:
    """The exact solver's rows for one cell, and the sliding orbits its states settled
    onto (one per distinct period multiple and reversal count)."""
    slides: dict[tuple[int, float], Orbit] = {}

    def classify(scenario: Scenario) -> Classifier:
        def of_state(x0: float | None, v0: float | None) -> tuple[LongTerm | None, str, int]:
            lt = long_term(scenario, x0=x0, v0=v0, max_periods=periods, max_multiple=max_multiple)
            if lt.regime == "slide" and lt.orbit is not None:
                slides.setdefault((lt.period_multiple, lt.reversals_per_period), lt.orbit)
            return lt, "", len(lt.sections) - 1

        return of_state

    rows = _state_rows(REFERENCE, cell, eta, states, REFERENCE_CONFIG, classify)
    return rows, list(slides.values())


def continued_slides(
    eta: float,
    cells: list[tuple[int, int, float, float]],
    slides: dict[tuple[int, int], list[Orbit]],
) -> dict[tuple[int, int], float]:
    """Stable sliding orbits that no start settled into, found by continuing those of the
    neighbouring cells (`reference.orbits.continue_orbit`).

    Along each Omega column, up and then down in alpha, the sliding orbits of a cell
    (``slides``: those its starts settled onto, or those found here) are continued into
    the next cell (i_alpha one apart) when none of its own starts slid; a continued orbit
    counts where it is a stable slide (every Floquet multiplier inside the unit circle):
    a steady slide that the cell's starts missed (they settle elsewhere: the cell is
    bistable). The search stops where the orbits end (the continuation finds none).

    Returns
    -------
    dict
        (i_omega, i_alpha) -> reversals per surface period of the first such orbit found,
        for the cells that have one.
    """
    found: dict[tuple[int, int], float] = {}
    columns: dict[int, list[tuple[int, int, float, float]]] = {}
    for cell in cells:
        columns.setdefault(cell[0], []).append(cell)
    for column in columns.values():
        ordered = sorted(column, key=lambda cell: cell[1])
        for direction in (ordered, ordered[::-1]):
            carried: list[Orbit] = []
            last = -2
            for i_omega, i_alpha, omega, alpha in direction:
                if abs(i_alpha - last) != 1:
                    carried = []
                last = i_alpha
                own = slides.get((i_omega, i_alpha), [])
                if own:
                    carried = own
                    continue
                scenario = Scenario.from_dimensionless(alpha=alpha, Omega=omega, eta=eta)
                continued = (continue_orbit(orbit, scenario) for orbit in carried)
                carried = [
                    o for o in continued if o is not None and o.regime == "slide" and o.stable
                ]
                if carried:
                    found.setdefault((i_omega, i_alpha), carried[0].reversals_per_period)
    return found


def failed_rows(
    source: str,
    config: dict[str, Any],
    eta: float,
    cell: tuple[int, int, float, float],
    states: tuple[str, ...],
    error: str,
) -> list[dict[str, Any]]:
    """The rows of a cell whose computation failed as a whole (its task raised, or its
    worker died under it): the rows `reference_rows` or `engine_rows` would have made --
    one per initial state that exists in the cell, with its x0 and v0 -- with regime
    ``"failed"``, ``error``, and no wall time (NaN).

    ``config`` is the engine-run columns (`REFERENCE_CONFIG`, or an `EngineRun`'s).

    >>> rows = failed_rows("reference", REFERENCE_CONFIG, 0.85, (0, 0, 0.3, 0.1),
    ...                    tuple(INITIAL_STATES), "KilledWorker: ...")
    >>> [r["state"] for r in rows]  # no sliding cycle at alpha = 0.1 < g0
    ['rest', 'still', 'stretched', 'compressed']
    """

    def classify(scenario: Scenario) -> Classifier:
        return lambda x0, v0: (None, error, 0)

    rows = _state_rows(source, cell, eta, states, config, classify)
    return [row | {"wall_time": math.nan} for row in rows]


def engine_rows(
    run: EngineRun,
    eta: float,
    cell: tuple[int, int, float, float],
    *,
    periods: int,
    states: tuple[str, ...] = tuple(INITIAL_STATES),
    max_multiple: int = 8,
    early_stop: bool = True,
) -> list[dict[str, Any]]:
    """One engine run's rows for one cell (i_omega, i_alpha, Omega, alpha).

    The engine runs each state up to ``periods`` surface periods, stopping once it has
    settled where ``early_stop`` (`engine_state`); a crash or a NaN (a failed
    `Trajectory`) becomes a row with regime ``"failed"`` and the engine's message.
    """

    def classify(scenario: Scenario) -> Classifier:
        def of_state(x0: float | None, v0: float | None) -> tuple[LongTerm | None, str, int]:
            return engine_state(
                run, scenario, x0, v0, periods=periods, max_multiple=max_multiple,
                early_stop=early_stop,
            )  # fmt: skip

        return of_state

    return _state_rows(run.slug, cell, eta, states, run.columns, classify)


def engine_strip_rows(
    run: EngineRun,
    eta: float,
    cells: list[tuple[int, int, float, float]],
    *,
    periods: int,
    states: tuple[str, ...] = tuple(INITIAL_STATES),
    max_multiple: int = 8,
    early_stop: bool = True,
) -> list[dict[str, Any]]:
    """One engine run's rows for ``cells`` of one Omega (a strip, or part of one), every
    state of every cell run together as one batch of the engine (`engine_batch_states`,
    for an engine whose runs batch: `engines.Engine.batched`).

    The rows are those `engine_rows` makes of each cell, given the same trajectories: each
    state stops at its own look (``periods_run`` is its own), a failed run is a row with
    the engine's message. ``wall_time`` is the batch's wall time shared equally by its
    states (a state's own time is not measured: all are stepped together). A batch the
    engine refuses, or that raises, makes every row ``"failed"`` with the error.
    """
    rows, batch = [], []
    for cell in cells:
        scenario, head = _cell_head(run.slug, cell, eta)
        for state, x0v0 in cell_states(scenario, states):
            rows.append(head | _state_columns(scenario, state, x0v0) | run.columns)
            batch.append((scenario, *x0v0))
    if not batch:
        return []
    start = time.perf_counter()
    try:
        results = engine_batch_states(
            run, batch, periods=periods, max_multiple=max_multiple, early_stop=early_stop
        )
    except Exception as exc:  # a failing batch is rows, not a failed sweep
        results = [(None, f"{type(exc).__name__}: {exc}", 0)] * len(batch)
    wall = (time.perf_counter() - start) / len(batch)
    return [
        row | result_columns(*result[:2], wall, result[2])
        for row, result in zip(rows, results, strict=True)
    ]
