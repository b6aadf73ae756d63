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
is not compared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ..files import InputError, read_toml

__all__ = ["Check", "ThresholdError", "load_thresholds", "violations"]

#: Filter field of a check -> results column it selects on.
FILTERS = {
    "engines": "variant",
    "frictions": "friction",
    "profiles": "profile",
    "scenarios": "scenario",
}
FIELDS = ("metric", "max", "min", *FILTERS)


class ThresholdError(InputError):
    """A threshold file that cannot be read, or a check that names no results column."""


@dataclass(frozen=True)
class Check:
    """One bound on one metric, over the rows its filters select."""

    metric: str
    max: float | None
    min: float | None
    filters: dict[str, tuple[str, ...]]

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
    if not isinstance(metric, str) or not metric:
        raise ThresholdError(f"{where}: field 'metric' must name a results column, got {metric!r}")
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
    return Check(metric, bounds["max"], bounds["min"], filters)


def violations(checks: tuple[Check, ...], results: pd.DataFrame) -> list[str]:
    """Every (check, row) pair that fails, in words; empty when all checks pass.

    Raises
    ------
    ThresholdError
        When a check names a metric that is not a column of ``results``.
    """
    found = []
    for check in checks:
        if check.metric not in results.columns:
            raise ThresholdError(
                f"threshold metric {check.metric!r} is not a results column "
                f"(columns: {', '.join(map(str, results.columns))})"
            )
        rows = results
        for column, names in check.filters.items():
            rows = rows[rows[column].isin(names)]
        for _, row in rows.iterrows():
            label = "/".join(str(row[c]) for c in ("scenario", "variant", "friction", "profile"))
            label += f" dt={row['dt']:g}"
            value = row[check.metric]
            if row["status"] != "ok":
                found.append(f"{check.describe()}: {label} failed ({row['message']})")
            elif pd.notna(value) and (
                (check.max is not None and value > check.max)
                or (check.min is not None and value < check.min)
            ):
                found.append(f"{check.describe()}: {label} has {value:g}")
    return found
