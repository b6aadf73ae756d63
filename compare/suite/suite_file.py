"""Suite files: the scenarios a comparison runs, read from TOML and validated.

A suite file holds an optional ``name``, a ``[defaults]`` table and an array of
``[[scenario]]`` tables. Each scenario is the physical system, each quantity given one
way -- in SI units, or by the paper's dimensionless group for it (section 3):

=================  ====================  ==========================================
quantity           SI field              or the paper's group
=================  ====================  ==========================================
plate amplitude    ``amplitude`` A [m]   ``alpha`` = A / x_s
plate frequency    ``frequency`` f [Hz]  ``Omega`` = 2 pi f / omega, omega = sqrt(k/m)
kinetic friction   ``mu_k``              ``eta`` = mu_k / mu_s
=================  ====================  ==========================================

with x_s = mu_s (m g + P) / k (g = 9.81 m/s^2). Giving both ways of one quantity, or
neither, is an error. The block, spring and load -- ``mass`` m [kg], ``stiffness`` k
[N/m], ``mu_s`` and ``load`` P [N], the normal load besides the weight -- default to the
paper's wiper blade (section 5: 4.7e-4 kg, 200 N/m, 0.6, 0.7 N)::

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

    [[scenario]]
    name = "my-blade"     # a system of one's own, in SI units
    mass = 0.002          # [kg]
    stiffness = 500.0     # [N/m]
    mu_s = 0.8
    mu_k = 0.5
    load = 1.5            # [N]
    amplitude = 0.01      # [m]
    frequency = 2.0       # [Hz]

Every problem is reported as a `SuiteError` naming the file, the scenario and the field.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from engines import FRICTION_MODES, PROFILES, REGISTRY
from reference import Scenario
from reference.scenario import WIPER

from ..files import InputError, read_toml

__all__ = [
    "Suite",
    "SuiteError",
    "SuiteScenario",
    "default_suite_path",
    "load_suite",
    "parse_suite",
    "scenario_suite",
]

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
#: The quantities a scenario gives one way each: (SI field, the paper's group, quantity).
ALTERNATIVES = (
    ("amplitude", "alpha", "the plate amplitude"),
    ("frequency", "Omega", "the plate frequency"),
    ("mu_k", "eta", "the kinetic friction"),
)
ONE_WAY = tuple(key for pair in ALTERNATIVES for key in pair[:2])
OPTIONAL = ("description", "x0", "v0")
SCENARIO_FIELDS = ("name", *ONE_WAY, *OPTIONAL, *DEFAULTS)
#: The scenario fields that are numbers (``dt`` is a list of them, checked on its own).
NUMBERS = (*ONE_WAY, "x0", "v0", "periods", "mass", "stiffness", "mu_s", "load")
TOP_LEVEL = ("name", "description", "defaults", "scenario")


class SuiteError(InputError):
    """A suite file that cannot be read or does not describe valid scenarios."""


def in_file(key: str) -> str:
    """How a suite file's messages name a field: ``field 'alpha'``."""
    return f"field {key!r}"


@dataclass(frozen=True)
class _At:
    """Where errors are: a label (file, scenario; empty for the command line) and the
    way fields are named in them (``field 'alpha'``, or a flag ``--alpha``)."""

    label: str
    spell: Callable[[str], str] = in_file

    def error(self, text: str, key: str | None = None) -> SuiteError:
        return SuiteError(f"{self.label}: {text}" if self.label else text, field=key)

    def field(self, key: str, text: str) -> SuiteError:
        """An error about field ``key``; ``text`` follows its name (``must be ...``)."""
        return self.error(f"{self.spell(key)} {text}", key)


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
        """The scenario's defining numbers, flat (NaN for a default initial state): the
        paper's groups and the SI system (``amplitude`` [m], ``frequency`` [Hz], ...)."""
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
            "mu_k": s.mu_k,
            "amplitude": s.amplitude,
            "frequency": s.omega_b / (2.0 * math.pi),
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
        or out of range, or a quantity is given both ways or not at all; the message names
        the file, the scenario and the field.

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
    top = _At(source)
    _reject_unknown(data, TOP_LEVEL, _At(f"{source}: top level"))
    name = _string(data.get("name", Path(source).stem), top, "name")
    description = _string(data.get("description", ""), top, "description")
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise top.error(f"[defaults] must be a table, got {defaults!r}")
    _reject_unknown(defaults, tuple(DEFAULTS), _At(f"{source}: [defaults]"))
    tables = data.get("scenario")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise top.error("expected at least one [[scenario]] table")
    scenarios = []
    for i, table in enumerate(tables, start=1):
        label = f"{source}: scenario #{i}"
        if isinstance(table.get("name"), str):
            label += f" {table['name']!r}"
        scenarios.append(_scenario({**DEFAULTS, **defaults, **table}, _At(label)))
    seen: set[str] = set()
    for sc in scenarios:
        if sc.name in seen:
            raise top.error(f"scenario name {sc.name!r} is used twice")
        seen.add(sc.name)
    return Suite(name, description, tuple(scenarios), source)


def scenario_suite(name: str, fields: Mapping[str, Any], *, spell: Callable[[str], str]) -> Suite:
    """A suite of one scenario given field by field (the command line), validated as in a
    suite file; a message names the fields by ``spell`` (e.g. as flags, ``--alpha``) and
    carries no file label.

    Raises
    ------
    SuiteError
        As `load_suite`; ``field`` is the field it is about.
    """
    scenario = _scenario({**DEFAULTS, **fields, "name": name}, _At("", spell))
    return Suite(name, "", (scenario,), "command line")


def _scenario(table: Mapping[str, Any], at: _At) -> SuiteScenario:
    _reject_unknown(table, SCENARIO_FIELDS, at)
    if "name" not in table:
        raise at.field("name", "is required")
    name = _string(table["name"], at, "name")
    if not NAME_PATTERN.fullmatch(name):
        raise at.field(
            "name",
            f"must be letters, digits, '_', '-' or '.' (it names the recording file), got {name!r}",
        )
    num = {k: _number(table[k], at, k) for k in NUMBERS if table.get(k) is not None}
    scenario = _system(num, at)
    if not num["periods"] > 0:
        raise at.field("periods", f"must be > 0, got {num['periods']!r}")
    engines = _choices(table["engines"], tuple(REGISTRY), at, "engines")
    return SuiteScenario(
        name=name,
        description=_string(table.get("description", ""), at, "description"),
        scenario=scenario,
        periods=num["periods"],
        x0=num.get("x0"),
        v0=num.get("v0"),
        dts=_dts(table["dt"], scenario, engines or tuple(REGISTRY), at),
        engines=engines,
        frictions=_choices(table["frictions"], FRICTION_MODES, at, "frictions"),
        profiles=_choices(table["profiles"], PROFILES, at, "profiles"),
    )


def _system(num: Mapping[str, float], at: _At) -> Scenario:
    """The physical system of a scenario's numbers, each quantity given one way: the SI
    field where it is given, else the paper's group (the wiper's block where none is)."""
    for si, group, quantity in ALTERNATIVES:
        if si in num and group in num:
            raise at.error(
                f"{at.spell(si)} = {num[si]:g} and {at.spell(group)} = {num[group]:g} both "
                f"give {quantity}; give one of them",
                si,
            )
        if si not in num and group not in num:
            raise at.error(f"{at.spell(si)} or {at.spell(group)} is required ({quantity})", si)
    if "frequency" in num and not num["frequency"] > 0:
        raise at.field("frequency", f"must be > 0 Hz, got {num['frequency']!r}")
    si_given = {
        "amplitude": num.get("amplitude"),
        "omega_b": None if "frequency" not in num else 2.0 * math.pi * num["frequency"],
        "mu_k": num.get("mu_k"),
    }
    try:  # the groups where given (else placeholders), then the SI fields replace theirs
        base = Scenario.from_dimensionless(
            alpha=num.get("alpha", 0.0),
            Omega=num.get("Omega", 1.0),
            eta=num.get("eta", 1.0),
            mass=num["mass"],
            stiffness=num["stiffness"],
            mu_s=num["mu_s"],
            load=num["load"],
        )
        return base.replace(**{k: v for k, v in si_given.items() if v is not None})
    except ValueError as exc:  # the reference's messages begin with the argument's name
        key, _, rest = str(exc).partition(" ")
        if key in SCENARIO_FIELDS:
            raise at.field(key, rest) from None
        if key == "normal_force":  # m g + P <= 0: the load is the field that can be negative
            text = f"= {num['load']:g} N leaves no positive normal force: {exc}"
            raise at.field("load", text) from None
        raise at.error(str(exc)) from None


def _dts(value: Any, scenario: Scenario, engines: tuple[str, ...], at: _At) -> tuple[float, ...]:
    """The steps, finest first; each within the bound of every engine that may run them."""
    items = value if isinstance(value, list) else [value]
    if not items:
        raise at.field("dt", "must list at least one step, got []")
    dt_max = min(REGISTRY[name].max_dt(scenario) for name in engines)
    dts = [_number(v, at, "dt") for v in items]
    for dt in dts:
        if not 0 < dt <= dt_max:
            raise at.field(
                "dt",
                f"must be in (0, {dt_max:.3g}] s (the coarsest step the engines accept for "
                f"this scenario), got {dt!r}",
            )
    if len(set(dts)) != len(dts):
        raise at.field("dt", f"lists a step twice: {dts!r}")
    return tuple(sorted(dts))


def _choices(value: Any, valid: tuple[str, ...], at: _At, key: str) -> tuple[str, ...] | None:
    if value is None:
        return None
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise at.field(key, f"must be a non-empty list of names, got {value!r}")
    unknown = [v for v in value if v not in valid]
    if unknown:
        raise at.field(key, f"must name entries of {sorted(valid)}, got {unknown[0]!r}")
    return tuple(value)


def _number(value: Any, at: _At, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise at.field(key, f"must be a finite number, got {value!r}")
    return float(value)


def _string(value: Any, at: _At, key: str) -> str:
    if not isinstance(value, str):
        raise at.field(key, f"must be a string, got {value!r}")
    return value


def _reject_unknown(table: Mapping[str, Any], known: tuple[str, ...], at: _At) -> None:
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise at.error(f"unknown field {unknown[0]!r} (known: {', '.join(known)})")
