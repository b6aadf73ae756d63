"""Suite files: the scenarios a comparison runs, read from TOML and validated.

A suite file holds an optional ``name``, a ``[defaults]`` table and an array of
``[[scenario]]`` tables. Each scenario is given by the paper's dimensionless groups
(section 3) -- ``alpha`` = A / x_s, ``Omega`` = omega_b / omega, ``eta`` = mu_k / mu_s --
with the block, spring and load of the wiper blade (section 5) unless it names them::

    name = "mine"

    [defaults]
    periods = 10          # plate periods simulated
    dt = [1e-5, 1e-4]     # engine steps [s]

    [[scenario]]
    name = "stick-slip"
    alpha = 3.0
    Omega = 0.5
    eta = 0.6666666666666666
    x0 = 0.5              # initial position [x_s]; default: relative rest on the plate
    engines = ["pymunk"]    # optional filters; default: every engine, friction mode and profile
    frictions = ["switch"]
    profiles = ["tuned"]

Every problem is reported as a `SuiteError` naming the file, the scenario and the field.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from engines import FRICTION_MODES, PROFILES, REGISTRY
from reference import Scenario
from reference.scenario import WIPER

from ..files import InputError, read_toml

__all__ = ["Suite", "SuiteError", "SuiteScenario", "default_suite_path", "load_suite"]

#: A scenario name becomes a file name (its recording), so it is kept portable.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")

#: Fields a ``[defaults]`` table may set, with the value used when neither sets it.
DEFAULTS: dict[str, Any] = {
    "periods": 10.0,
    "dt": [1e-5],
    "engines": None,
    "frictions": None,
    "profiles": None,
    "mass": WIPER["mass"],
    "stiffness": WIPER["stiffness"],
    "mu_s": WIPER["mu_s"],
    "load": WIPER["load"],
}
REQUIRED = ("name", "alpha", "Omega", "eta")
OPTIONAL = ("description", "x0", "v0")
SCENARIO_FIELDS = (*REQUIRED, *OPTIONAL, *DEFAULTS)
TOP_LEVEL = ("name", "description", "defaults", "scenario")


class SuiteError(InputError):
    """A suite file that cannot be read or does not describe valid scenarios."""


@dataclass(frozen=True)
class SuiteScenario:
    """One validated scenario of a suite.

    Attributes
    ----------
    name, description : str
        Identifier (also the recording's file name) and free text.
    scenario : Scenario
        The system in SI units.
    periods : float
        Duration in plate periods; `t_end` in seconds.
    x0, v0 : float or None
        Initial position [x_s] and velocity [x_s omega]; None means relative rest on the
        plate (stick offset lambda = 0).
    dts : tuple of float
        Engine steps [s], finest first.
    engines, frictions, profiles : tuple of str or None
        Filters on the engine variants, friction modes and profiles; None means all.
    """

    name: str
    description: str
    scenario: Scenario
    periods: float
    x0: float | None
    v0: float | None
    dts: tuple[float, ...]
    engines: tuple[str, ...] | None
    frictions: tuple[str, ...] | None
    profiles: tuple[str, ...] | None

    @property
    def t_end(self) -> float:
        """Simulated time, ``periods`` plate periods [s]."""
        return self.periods * self.scenario.period_b

    @property
    def x0_si(self) -> float | None:
        """Initial position [m], or None."""
        return None if self.x0 is None else self.x0 * self.scenario.x_s

    @property
    def v0_si(self) -> float | None:
        """Initial velocity [m/s], or None."""
        s = self.scenario
        return None if self.v0 is None else self.v0 * s.x_s * s.omega_n

    def parameters(self) -> dict[str, float]:
        """The scenario's defining numbers, flat (NaN for a default initial state)."""
        s = self.scenario
        return {
            "alpha": s.alpha,
            "Omega": s.Omega,
            "eta": s.eta,
            "periods": self.periods,
            "x0": math.nan if self.x0 is None else self.x0,
            "v0": math.nan if self.v0 is None else self.v0,
            "mass": s.mass,
            "stiffness": s.stiffness,
            "mu_s": s.mu_s,
            "load": s.load,
        }


@dataclass(frozen=True)
class Suite:
    """A named, ordered collection of scenarios and the file it came from."""

    name: str
    description: str
    scenarios: tuple[SuiteScenario, ...]
    source: str


def default_suite_path() -> Path:
    """The default suite shipped with the package (``compare/suite/default.toml``)."""
    return Path(str(resources.files("compare.suite") / "default.toml"))


def load_suite(path: str | Path) -> Suite:
    """Read and validate a suite file.

    Parameters
    ----------
    path : str or Path
        A TOML file in the format of the module docstring.

    Returns
    -------
    Suite

    Raises
    ------
    SuiteError
        When the file is missing or malformed, or a field is unknown, of the wrong type
        or out of range; the message names the file, the scenario and the field.

    Examples
    --------
    >>> suite = load_suite(default_suite_path())
    >>> suite.scenarios[0].name
    'wiper'
    """
    path = Path(path)
    return parse_suite(read_toml(path, "suite file", SuiteError), source=str(path))


def parse_suite(data: Mapping[str, Any], *, source: str) -> Suite:
    """Validate an already parsed suite (see `load_suite`); ``source`` names it in errors."""
    _reject_unknown(data, TOP_LEVEL, f"{source}: top level")
    name = _string(data.get("name", Path(source).stem), f"{source}: field 'name'")
    description = _string(data.get("description", ""), f"{source}: field 'description'")
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise SuiteError(f"{source}: [defaults] must be a table, got {defaults!r}")
    _reject_unknown(defaults, tuple(DEFAULTS), f"{source}: [defaults]")
    tables = data.get("scenario")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise SuiteError(f"{source}: expected at least one [[scenario]] table")
    scenarios = []
    for i, table in enumerate(tables, start=1):
        label = f"{source}: scenario #{i}"
        if isinstance(table.get("name"), str):
            label += f" {table['name']!r}"
        scenarios.append(_scenario({**DEFAULTS, **defaults, **table}, label))
    seen: set[str] = set()
    for sc in scenarios:
        if sc.name in seen:
            raise SuiteError(f"{source}: scenario name {sc.name!r} is used twice")
        seen.add(sc.name)
    return Suite(name, description, tuple(scenarios), source)


def _scenario(table: Mapping[str, Any], label: str) -> SuiteScenario:
    _reject_unknown(table, SCENARIO_FIELDS, label)
    for key in REQUIRED:
        if key not in table:
            raise SuiteError(f"{label}: field {key!r} is required")
    name = _string(table["name"], f"{label}: field 'name'")
    if not NAME_PATTERN.fullmatch(name):
        raise SuiteError(
            f"{label}: field 'name' must be letters, digits, '_', '-' or '.' "
            f"(it names the recording file), got {name!r}"
        )
    num = {
        k: _number(table[k], f"{label}: field {k!r}")
        for k in (*REQUIRED[1:], *DEFAULTS)
        if k not in ("dt", "engines", "frictions", "profiles")
    }
    try:
        scenario = Scenario.from_dimensionless(
            alpha=num["alpha"],
            Omega=num["Omega"],
            eta=num["eta"],
            mass=num["mass"],
            stiffness=num["stiffness"],
            mu_s=num["mu_s"],
            load=num["load"],
        )
    except ValueError as exc:
        raise SuiteError(f"{label}: {exc}") from None
    if not num["periods"] > 0:
        raise SuiteError(f"{label}: field 'periods' must be > 0, got {num['periods']!r}")
    engines = _choices(table["engines"], tuple(REGISTRY), f"{label}: field 'engines'")
    dts = _dts(table["dt"], scenario, engines or tuple(REGISTRY), label)
    x0, v0 = (
        None if table.get(k) is None else _number(table[k], f"{label}: field {k!r}")
        for k in ("x0", "v0")
    )
    return SuiteScenario(
        name=name,
        description=_string(table.get("description", ""), f"{label}: field 'description'"),
        scenario=scenario,
        periods=num["periods"],
        x0=x0,
        v0=v0,
        dts=dts,
        engines=engines,
        frictions=_choices(table["frictions"], FRICTION_MODES, f"{label}: field 'frictions'"),
        profiles=_choices(table["profiles"], PROFILES, f"{label}: field 'profiles'"),
    )


def _dts(value: Any, scenario: Scenario, engines: tuple[str, ...], label: str) -> tuple[float, ...]:
    """The steps, finest first; each within the bound of every engine that may run them."""
    where = f"{label}: field 'dt'"
    items = value if isinstance(value, list) else [value]
    if not items:
        raise SuiteError(f"{where} must list at least one step, got []")
    dt_max = min(REGISTRY[name].max_dt(scenario) for name in engines)
    dts = [_number(v, where) for v in items]
    for dt in dts:
        if not 0 < dt <= dt_max:
            raise SuiteError(
                f"{where} must be in (0, {dt_max:.3g}] s (the coarsest step the engines "
                f"accept for this scenario), got {dt!r}"
            )
    if len(set(dts)) != len(dts):
        raise SuiteError(f"{where} lists a step twice: {dts!r}")
    return tuple(sorted(dts))


def _choices(value: Any, valid: tuple[str, ...], where: str) -> tuple[str, ...] | None:
    if value is None:
        return None
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise SuiteError(f"{where} must be a non-empty list of names, got {value!r}")
    unknown = [v for v in value if v not in valid]
    if unknown:
        raise SuiteError(f"{where} must name entries of {sorted(valid)}, got {unknown[0]!r}")
    return tuple(value)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SuiteError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _string(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise SuiteError(f"{where} must be a string, got {value!r}")
    return value


def _reject_unknown(table: Mapping[str, Any], known: tuple[str, ...], where: str) -> None:
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise SuiteError(f"{where}: unknown field {unknown[0]!r} (known: {', '.join(known)})")
