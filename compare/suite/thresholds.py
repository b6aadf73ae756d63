"""Fidelity thresholds: the checks behind ``stickslip suite --fail-on FILE``.

A threshold file is an array of ``[[check]]`` tables. Each names a metric column of
``results.parquet`` with an upper (``max``) and/or lower (``min``) bound, and optionally
restricts the rows it applies to::

    [[check]]
    metric = "max_abs_err_xs"        # a metric column
    max = 0.05                  # fail when a matching row exceeds it
    engines = ["mujoco-joint"]  # optional filters: engine variants,
    frictions = ["switch"]      # friction modes,
    profiles = ["tuned"]        # profiles,
    scenarios = ["wiper"]       # scenario names

A matching run that failed counts as a violation (it has no fidelity to speak of); a
metric that is NaN in an ``ok`` row (undefined there, e.g. a timing error with no events)
is not compared. The file is checked before anything runs: a metric must be one of
`METRICS`, ``min`` may not exceed ``max``, and `check_plan` refuses a filter value that no
planned run has, or a check that selects no run -- a typo would otherwise make a CI gate
that never gates. An example ships as ``compare/suite/thresholds.example.toml``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ..engine_runs import EngineRun
from ..files import InputError, read_toml
from ..metrics import SUMMARY_KEYS, TEXT_KEYS

__all__ = ["METRICS", "Check", "ThresholdError", "check_plan", "load_thresholds", "violations"]

#: The columns a check may bound: every numeric metric of a run, and its wall time [s].
METRICS = (*(k for k in SUMMARY_KEYS if k not in TEXT_KEYS), "wall_time")

#: Filter field of a check -> results column it selects on.
FILTERS = {
    "engines": "variant",
    "frictions": "friction",
    "profiles": "profile",
    "scenarios": "scenario",
}
FIELDS = ("metric", "max", "min", *FILTERS)
#: What each filtered column holds, in words.
WORDS = {
    "variant": "engine variants",
    "friction": "friction modes",
    "profile": "profiles",
    "scenario": "scenarios",
}


class ThresholdError(InputError):
    """A threshold file that cannot be read, or a check that names no results column."""


@dataclass(frozen=True)
class Check:
    """One bound on one metric, over the rows its filters select."""

    metric: str
    max: float | None
    min: float | None
    filters: dict[str, tuple[str, ...]]
    where: str = ""  # the file and the check's number, for messages

    def describe(self) -> str:
        """The check in words, e.g. ``max_abs_err_xs <= 0.05 [variant=pymunk]``."""
        bounds = [f"{self.metric} <= {self.max:g}"] if self.max is not None else []
        bounds += [f"{self.metric} >= {self.min:g}"] if self.min is not None else []
        where = ", ".join(f"{col}={'|'.join(v)}" for col, v in self.filters.items())
        return " and ".join(bounds) + (f" [{where}]" if where else "")


def load_thresholds(path: str | Path) -> tuple[Check, ...]:
    """Read and validate a threshold file.

    Raises
    ------
    ThresholdError
        When the file is missing, not TOML, or a check has an unknown field, no metric,
        no bound, or a bound that is not a finite number (the check is named by number).
    """
    path = Path(path)
    data = read_toml(path, "threshold file", ThresholdError)
    extra = sorted(set(data) - {"check"})
    tables = data.get("check")
    if extra or not isinstance(tables, list) or not tables:
        raise ThresholdError(f"{path}: expected only [[check]] tables, at least one")
    return tuple(_check(t, f"{path}: check #{i}") for i, t in enumerate(tables, start=1))


def _check(table: Any, where: str) -> Check:
    if not isinstance(table, dict):
        raise ThresholdError(f"{where} must be a table, got {table!r}")
    unknown = sorted(set(table) - set(FIELDS))
    if unknown:
        raise ThresholdError(f"{where}: unknown field {unknown[0]!r} (known: {', '.join(FIELDS)})")
    metric = table.get("metric")
    if metric not in METRICS:
        raise ThresholdError(
            f"{where}: field 'metric' must be a numeric result column ({', '.join(METRICS)}), "
            f"got {metric!r}"
        )
    bounds: dict[str, float | None] = {}
    for key in ("max", "min"):
        value = table.get(key)
        if value is not None and (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise ThresholdError(f"{where}: field {key!r} must be a finite number, got {value!r}")
        bounds[key] = None if value is None else float(value)
    if bounds["max"] is None and bounds["min"] is None:
        raise ThresholdError(f"{where}: give a bound, 'max' and/or 'min'")
    if bounds["max"] is not None and bounds["min"] is not None and bounds["min"] > bounds["max"]:
        raise ThresholdError(
            f"{where}: 'min' must not exceed 'max' (no value could pass), got min = "
            f"{bounds['min']:g}, max = {bounds['max']:g}"
        )
    filters = {}
    for key, column in FILTERS.items():
        if key in table:
            names = table[key]
            if (
                not isinstance(names, list)
                or not names
                or not all(isinstance(n, str) for n in names)
            ):
                raise ThresholdError(
                    f"{where}: field {key!r} must be a list of names, got {names!r}"
                )
            filters[column] = tuple(names)
    return Check(metric, bounds["max"], bounds["min"], filters, where)


def check_plan(checks: Sequence[Check], runs: Sequence[tuple[str, EngineRun]]) -> None:
    """Refuse checks that cannot gate the planned runs, before any of them runs.

    Parameters
    ----------
    checks : sequence of Check
        From `load_thresholds`.
    runs : sequence of (str, EngineRun)
        Every planned run: its scenario's name and its configuration.

    Raises
    ------
    ThresholdError
        When a filter names a value no planned run has (a typo: ``engines = ["pymnuk"]``),
        naming the values there are, or when a check's filters together select no run.
    """
    planned = [
        {"variant": r.variant, "friction": r.friction, "profile": r.profile, "scenario": name}
        for name, r in runs
    ]
    fields = {column: field for field, column in FILTERS.items()}
    for check in checks:
        for column, names in check.filters.items():
            there = list(dict.fromkeys(p[column] for p in planned))
            unknown = [n for n in names if n not in there]
            if unknown:
                raise ThresholdError(
                    f"{check.where}: field {fields[column]!r} must name {WORDS[column]} this "
                    f"suite runs ({', '.join(there)}), got {unknown[0]!r}"
                )
        if not any(all(p[c] in v for c, v in check.filters.items()) for p in planned):
            raise ThresholdError(f"{check.where}: its filters together select no planned run")


def violations(checks: tuple[Check, ...], results: pd.DataFrame) -> list[str]:
    """Every (check, row) pair that fails, in words; empty when all checks pass."""
    found = []
    for check in checks:
        rows = results
        for column, names in check.filters.items():
            rows = rows[rows[column].isin(names)]
        for row in rows.to_dict("records"):
            label = "/".join(str(row[c]) for c in ("scenario", "variant", "friction", "profile"))
            label += f" dt={row['dt']:g}"
            value = row.get(check.metric, math.nan)
            if row["status"] != "ok":
                first = str(row["message"]).strip().splitlines()
                found.append(f"{check.describe()}: {label} failed ({first[0] if first else ''})")
            elif pd.notna(value) and (
                (check.max is not None and value > check.max)
                or (check.min is not None and value < check.min)
            ):
                found.append(f"{check.describe()}: {label} has {value:g}")
    return found
