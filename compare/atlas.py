"""The regime atlas: long-term response over a grid of (Omega, alpha) at one eta.

Each cell of the grid is one system (`Scenario.from_dimensionless`); each is followed
from several initial states (`INITIAL_STATES`, all at t = 0 so that an engine can start
from them too) and each state's long-term regime is named by the Poincare classifier of
`reference.longterm`: the exact solver's own (`long_term`), or the same classifier on the
sections of an engine's samples (`engine_long_term`). One state of one cell is one row.

Beside each cell stands its analytic region of the paper's Fig. 4 (eqs. 9 and 22,
`reference.maps.region`), and `cell_verdicts` says whether the simulated regimes agree:
region 1 never settles into sliding, region 2 never into sticking, region 3 into neither,
region 4 into either (and is *bistable* where both are reached from different starts).
`engine_agreement` sets an engine's rows beside the reference's, state by state.

The sweep that runs the rows on Dask and stores them is `compare.sweep`.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from engines import PROFILES, REGISTRY
from reference import STICK, Scenario, Trajectory
from reference.cycles import SlidingCycle
from reference.longterm import LongTerm, classify_sections, long_term
from reference.maps import region

from .events import segment

__all__ = [
    "ENGINE_TOL",
    "INITIAL_STATES",
    "LABELS",
    "Axis",
    "EngineConfig",
    "cell_verdicts",
    "confusion",
    "engine_agreement",
    "engine_long_term",
    "engine_rows",
    "initial_state",
    "reference_rows",
    "result_columns",
    "summarize_atlas",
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
#: Regimes region r's analytic cycles rule out (Fig. 4): no steady sliding in region 1,
#: no steady sticking in region 2, neither in region 3.
FORBIDDEN: dict[int, frozenset[str]] = {
    1: frozenset({"slide"}),
    2: frozenset({"stick"}),
    3: frozenset({"stick", "slide"}),
    4: frozenset(),
}
#: Section tolerances for engine runs, in units of (1 + alpha): tuned engines at
#: dt = 1e-5 reproduce the stick-slip case to ~1e-3 x_s (tests/test_*_adapter.py), so
#: their sections cannot repeat more tightly than that; a repeat or a geometric tail
#: within it settles the regime's name, which is all the atlas compares.
ENGINE_TOL = 1e-3
#: Grid axes are at most this long (a 10^6-cell grid is a typo, not a study).
MAX_AXIS = 2000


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
            raise ValueError(
                f"--{name.lower()} must be START:STOP:COUNT (e.g. 0.05:3:200), got {text!r}"
            ) from None
        axis = cls(name, start, stop, count, log)
        axis.validate()
        return axis

    def validate(self) -> None:
        """Check the axis: finite positive bounds, start < stop, 1 <= count <= MAX_AXIS."""
        if not (math.isfinite(self.start) and math.isfinite(self.stop)):
            raise ValueError(f"{self.name} bounds must be finite, got {self.start}:{self.stop}")
        if not 0 < self.start < self.stop:
            raise ValueError(
                f"{self.name} must satisfy 0 < START < STOP, got {self.start}:{self.stop}"
            )
        if not 1 <= self.count <= MAX_AXIS:
            raise ValueError(f"{self.name} COUNT must be in [1, {MAX_AXIS}], got {self.count}")

    def values(self) -> NDArray[np.float64]:
        """The grid values, start and stop included (start alone when count is 1)."""
        if self.log:
            return np.geomspace(self.start, self.stop, self.count)
        return np.linspace(self.start, self.stop, self.count)

    def spec(self) -> str:
        """The axis as the command line writes it."""
        return f"{self.start:g}:{self.stop:g}:{self.count}" + (" log" if self.log else "")


@dataclass(frozen=True)
class EngineConfig:
    """One engine configuration of an engine atlas: variant, friction mode, profile, step."""

    variant: str
    friction: str = "switch"
    profile: str = "tuned"
    dt: float = 1e-5

    def validate(self) -> None:
        """Check the variant is registered and supports the mode; the profile and dt."""
        if self.variant not in REGISTRY:
            raise ValueError(f"engine must be one of {sorted(REGISTRY)}, got {self.variant!r}")
        modes = REGISTRY[self.variant].capabilities.friction_modes
        if self.friction not in modes:
            raise ValueError(
                f"friction must be one of {list(modes)} for {self.variant}, got {self.friction!r}"
            )
        if self.profile not in PROFILES:
            raise ValueError(f"profile must be one of {list(PROFILES)}, got {self.profile!r}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a finite step > 0 s, got {self.dt!r}")

    @property
    def source(self) -> str:
        """The rows' ``source`` (a file-name-safe label), e.g. ``pymunk_switch_tuned_1e-05``."""
        return f"{self.variant}_{self.friction}_{self.profile}_{self.dt:g}"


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
    raise ValueError(f"initial state must be one of {list(INITIAL_STATES)}, got {name!r}")


#: What classifies one initial state (x0, v0): its long-term response, or None and why not.
Classifier = Callable[[float | None, float | None], tuple[LongTerm | None, str]]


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
    i_omega, i_alpha, omega, alpha = cell
    scenario = Scenario.from_dimensionless(alpha=alpha, Omega=omega, eta=eta)
    of_state = classify(scenario)
    code = int(region(alpha=alpha, Omega=omega, eta=eta))
    head = {"source": source, "i_omega": i_omega, "i_alpha": i_alpha, "Omega": omega,
            "alpha": alpha, "eta": eta, "region": code}  # fmt: skip
    rows = []
    for state in states:
        x0v0 = initial_state(scenario, state)
        if x0v0 is None:
            continue
        x, v = scenario.initial_state(*x0v0)
        start = time.perf_counter()
        try:
            lt, error = of_state(*x0v0)
        except Exception as exc:  # a failing state is a row, not a failed sweep
            lt, error = None, f"{type(exc).__name__}: {exc}"
        rows.append(
            head
            | {"state": state, "x0": x / scenario.x_s, "v0": v / (scenario.x_s * scenario.omega_n)}
            | config
            | result_columns(lt, error, time.perf_counter() - start)
        )
    return rows


def result_columns(lt: LongTerm | None, error: str, wall: float) -> dict[str, Any]:
    """The result columns of a row: ``lt``'s, or regime ``"failed"`` with ``error``."""
    if lt is None:
        return {"regime": "failed", "period_multiple": 0, "settled_after": -1,
                "stick_fraction": math.nan, "reversals_per_period": math.nan,
                "settled_by": "", "error": error, "wall_time": wall}  # fmt: skip
    return {
        "regime": lt.regime,
        "period_multiple": lt.period_multiple,
        "settled_after": lt.settled_after,
        "stick_fraction": lt.stick_fraction,
        "reversals_per_period": lt.reversals_per_period,
        "settled_by": lt.settled_by,
        "error": "",
        "wall_time": wall,
    }


REFERENCE_CONFIG: dict[str, Any] = {
    "variant": "reference",
    "friction": "exact",
    "profile": "",
    "dt": math.nan,
}


def reference_rows(
    eta: float,
    cells: list[tuple[int, int, float, float]],
    *,
    periods: int,
    states: tuple[str, ...] = tuple(INITIAL_STATES),
    max_multiple: int = 8,
) -> list[dict[str, Any]]:
    """The exact solver's rows for ``cells`` = [(i_omega, i_alpha, Omega, alpha), ...].

    A state that raises becomes a row with regime ``"failed"`` and the error; the others
    go on.

    Examples
    --------
    >>> rows = reference_rows(2 / 3, [(0, 0, 0.8, 1.2)], periods=50, states=("rest",))
    >>> rows[0]["regime"], rows[0]["region"]
    ('stick', 1)
    """

    def classify(scenario: Scenario) -> Classifier:
        def of_state(x0: float | None, v0: float | None) -> tuple[LongTerm | None, str]:
            lt = long_term(scenario, x0=x0, v0=v0, max_periods=periods, max_multiple=max_multiple)
            return lt, ""

        return of_state

    rows: list[dict[str, Any]] = []
    for cell in cells:
        rows += _state_rows("reference", cell, eta, states, REFERENCE_CONFIG, classify)
    return rows


def engine_long_term(traj: Trajectory, *, max_multiple: int = 8) -> LongTerm:
    """The long-term regime of an engine run, by the reference's Poincare classifier.

    Sections are the run's (x, v) at t = k T_b, interpolated linearly between samples
    (O(dt^2) for x); stick time per period is the share of its samples that the
    segmentation (`compare.events.segment`) calls sticking, so a period stuck throughout
    counts exactly one period; sticks begun and reversals (a slide sample followed by one
    of the opposite direction) are counted per period from the same segmentation.
    Tolerances are `ENGINE_TOL`.
    """
    s = traj.scenario
    period = s.period_b
    n = int(np.floor(traj.t[-1] / period + 1e-9))
    if n < 1:
        raise ValueError(f"traj must span at least one surface period, got {traj.t[-1]:.3g} s")
    times = period * np.arange(n + 1)
    sections = np.column_stack(
        [np.interp(times, traj.t, traj.x) / s.x_s,
         np.interp(times, traj.t, traj.v) / (s.x_s * s.omega_n)]
    )  # fmt: skip
    codes = segment(traj).codes.astype(np.int64)
    stuck = codes == STICK
    which = np.minimum((traj.t / period + 1e-9).astype(np.int64), n)  # period of each sample

    def per_period(at: NDArray[np.intp]) -> NDArray[np.int64]:
        return np.bincount(which[at], minlength=n + 1)[:n]

    samples = np.bincount(which, minlength=n + 1)[:n]
    stick_samples = np.bincount(which, weights=stuck, minlength=n + 1)[:n]
    stick_time = stick_samples / np.maximum(samples, 1) * (2.0 * np.pi / s.Omega)
    stick_starts = per_period(np.flatnonzero(stuck[1:] & ~stuck[:-1]) + 1)
    reversals = per_period(np.flatnonzero(codes[1:] * codes[:-1] == -1) + 1)  # slide to slide
    return classify_sections(
        s, sections, stick_time, stick_starts, reversals=reversals,
        max_multiple=max_multiple, tol=ENGINE_TOL, tol_extrap=ENGINE_TOL,
    )  # fmt: skip


def engine_rows(
    config: EngineConfig,
    eta: float,
    cell: tuple[int, int, float, float],
    *,
    periods: int,
    states: tuple[str, ...] = tuple(INITIAL_STATES),
    max_multiple: int = 8,
) -> list[dict[str, Any]]:
    """One engine configuration's rows for one cell (i_omega, i_alpha, Omega, alpha).

    The engine runs ``periods`` surface periods from each state; a crash or a NaN (a
    failed `Trajectory`) becomes a row with regime ``"failed"`` and the engine's message.
    """
    engine = REGISTRY[config.variant]

    def classify(scenario: Scenario) -> Classifier:
        def of_state(x0: float | None, v0: float | None) -> tuple[LongTerm | None, str]:
            traj = engine.simulate(
                scenario,
                t_end=periods * scenario.period_b,
                dt=config.dt,
                x0=x0,
                v0=v0,
                friction=config.friction,
                profile=config.profile,
            )
            if not traj.ok:
                return None, traj.message
            return engine_long_term(traj, max_multiple=max_multiple), ""

        return of_state

    return _state_rows(config.source, cell, eta, states, asdict(config), classify)


# --- analysis --------------------------------------------------------------------------------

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
    ref = rows[rows["source"] == "reference"][["i_omega", "i_alpha", "state", "regime"]]
    ref = ref.rename(columns={"regime": "reference_regime"})
    runs = rows[rows["source"] != "reference"]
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
        if source != "reference":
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
