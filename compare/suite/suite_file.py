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
    settings = ["my-gripper.toml"]   # optional: settings files, each a profile of its own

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

``settings`` names settings files (`compare.settings_file`; paths relative to the suite
file): each runs as a profile named after its file, beside ``default`` and ``tuned``, on
the engine variants it has tables for; a scenario's ``profiles`` filter may name it.

Every problem is reported as a `SuiteError` naming the file, the scenario and the field.

Bounds
------
Beyond these the numbers stop meaning anything, so a scenario past one is refused (each
message says the bound and why):

- ``alpha`` (or A / x_s from ``amplitude``), ``|x0|`` [x_s] and ``|v0|`` [x_s omega] at
  most `MAX_MAGNITUDE` = 1e6. The exact reference rounds like its state: measured against
  the independent integrator (`compare.event_located`), its position error is
  ~1.5e-13 x_s times the magnitude (1.5e-7 x_s at 1e6, far below any engine's error); the
  integrator itself fails at 1e8, so nothing checks the reference past ~1e7, and at 1e12
  the rounding (~0.2 x_s) is as large as the errors being measured.
- ``Omega`` (or 2 pi f / omega from ``frequency``) in `OMEGA_RANGE` = [1e-4, 1e4]: below,
  one plate period is more than 1e4 natural periods (2e5 steps at the coarsest step the
  engines take, T_n / 20) and the reference's event times, found through Omega t, lose
  ~eps / Omega of a natural period; above, one engine step spans hundreds of plate
  periods, and the reference is checked only to Omega = 1e2 (the independent integrator)
  and for missed zeros by dense sampling to 1e5.
- ``periods`` at most `MAX_PERIODS` = 1e6 (the reference keeps a row per event, about two
  a plate period at high Omega), and t_end long enough for one step of every ``dt`` but at
  most `MAX_STEPS` = 1e7 steps of the finest: an engine run's worker peaks at ~330 bytes
  a step (its samples, the reference on its grid, the metrics), 3.3 GB at the bound.
- ``name`` at most `MAX_NAME_LENGTH` characters: it names the recording ``NAME.rrd``,
  whose temporary file while it is written is ``.NAME.rrd.<32 hex>.partial``, and file
  systems take names of at most 255 bytes.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from engines import FRICTION_MODES, PROFILES, REGISTRY
from reference import Scenario
from reference.scenario import WIPER

from ..engine_runs import SettingsProfile
from ..files import InputError, read_toml
from ..settings_file import load_settings

__all__ = [
    "Suite",
    "SuiteError",
    "SuiteScenario",
    "default_suite_path",
    "load_suite",
    "parse_suite",
    "scenario_suite",
    "scenario_system",
]

#: A scenario name becomes a file name (its recording), so it is kept portable.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
#: The longest name: 255 bytes (NAME_MAX of ext4, XFS, btrfs, APFS, NTFS) less the 46
#: characters the recording's temporary file adds, ``.NAME.rrd.<32 hex>.partial``.
MAX_NAME_LENGTH = 255 - len("..rrd.") - 32 - len(".partial")
#: Largest alpha, |x0| [x_s] and |v0| [x_s omega] (the module's "Bounds").
MAX_MAGNITUDE = 1e6
#: The range of Omega (the module's "Bounds").
OMEGA_RANGE = (1e-4, 1e4)
#: Most plate periods of a scenario (the module's "Bounds").
MAX_PERIODS = 1e6
#: Most engine steps of a run, at the scenario's finest dt (the module's "Bounds").
MAX_STEPS = 10_000_000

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
#: The block, spring and load fields (the paper's wiper blade by default).
BLOCK = ("mass", "stiffness", "mu_s", "load")
SCENARIO_FIELDS = ("name", *ONE_WAY, *OPTIONAL, *DEFAULTS)
#: The scenario fields that are numbers (``dt`` is a list of them, checked on its own).
NUMBERS = (*ONE_WAY, "x0", "v0", "periods", "mass", "stiffness", "mu_s", "load")
TOP_LEVEL = ("name", "description", "settings", "defaults", "scenario")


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
    """A named, ordered collection of scenarios, the file it came from, and the user's
    settings profiles its runs take besides the built-in ones."""

    name: str
    description: str
    scenarios: tuple[SuiteScenario, ...]
    source: str
    settings: tuple[SettingsProfile, ...] = ()

    def with_settings(self, profiles: Sequence[SettingsProfile]) -> Suite:
        """This suite with the user's ``profiles`` too (e.g. ``--settings`` files).

        Raises
        ------
        SuiteError
            (``field = "settings"``) For a profile whose name the suite's, or another of
            ``profiles``, has (two points under one name).
        """
        return replace(self, settings=_one_file_per_profile((*self.settings, *profiles)))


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
    settings = _settings_files(data.get("settings", []), Path(source).parent, top)
    profiles = (*PROFILES, *(p.name for p in settings))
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
        scenarios.append(_scenario({**DEFAULTS, **defaults, **table}, _At(label), profiles))
    seen: set[str] = set()
    for sc in scenarios:
        if sc.name in seen:
            raise top.error(f"scenario name {sc.name!r} is used twice")
        seen.add(sc.name)
    return Suite(name, description, tuple(scenarios), source, settings)


def _settings_files(value: Any, folder: Path, at: _At) -> tuple[SettingsProfile, ...]:
    """The settings files of a suite's ``settings`` (a path or a list of them, relative to
    the suite file's ``folder``), read and validated; two of one name are refused."""
    paths = [value] if isinstance(value, str) else value
    if not isinstance(paths, list) or not all(isinstance(p, str) for p in paths):
        raise at.field(
            "settings", f"must be a settings file's path or a list of them, got {value!r}"
        )
    profiles = tuple(load_settings(folder / p) for p in paths)
    try:
        return _one_file_per_profile(profiles)
    except SuiteError as exc:
        raise at.error(str(exc), "settings") from None


def _one_file_per_profile(profiles: tuple[SettingsProfile, ...]) -> tuple[SettingsProfile, ...]:
    """``profiles``, refused (`SuiteError`, ``field = "settings"``) where two share a name:
    two points under one name."""
    names = [p.name for p in profiles]
    twice = next((n for n in names if names.count(n) > 1), None)
    if twice is not None:
        raise SuiteError(
            f"two settings files name the profile {twice!r} (rename one)", field="settings"
        )
    return profiles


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


def _scenario(
    table: Mapping[str, Any], at: _At, profiles: tuple[str, ...] = PROFILES
) -> SuiteScenario:
    _reject_unknown(table, SCENARIO_FIELDS, at)
    if "name" not in table:
        raise at.field("name", "is required")
    name = _string(table["name"], at, "name")
    if not NAME_PATTERN.fullmatch(name):
        raise at.field(
            "name",
            f"must be letters, digits, '_', '-' or '.' (it names the recording file), got {name!r}",
        )
    if len(name) > MAX_NAME_LENGTH:
        raise at.field(
            "name",
            f"must be at most {MAX_NAME_LENGTH} characters (it names the recording file, "
            f"and with its temporary file's 46 more it must fit in 255), got {len(name)}",
        )
    scenario, num = _checked_system(table, at)
    engines = _choices(table["engines"], tuple(REGISTRY), at, "engines")
    dts = _dts(table["dt"], scenario, engines or tuple(REGISTRY), at)
    _duration(num["periods"], scenario, dts, at)
    return SuiteScenario(
        name=name,
        description=_string(table.get("description", ""), at, "description"),
        scenario=scenario,
        periods=num["periods"],
        x0=num.get("x0"),
        v0=num.get("v0"),
        dts=dts,
        engines=engines,
        frictions=_choices(table["frictions"], FRICTION_MODES, at, "frictions"),
        profiles=_choices(table["profiles"], profiles, at, "profiles"),
    )


def scenario_system(fields: Mapping[str, Any], *, spell: Callable[[str], str]) -> Scenario:
    """The physical system of a scenario's fields alone (its name, duration and steps
    aside), checked as in a suite file; a message names the fields by ``spell``.

    Raises
    ------
    SuiteError
        As `load_suite`, for the system's fields.
    """
    return _checked_system({**DEFAULTS, **fields}, _At("", spell))[0]


def _checked_system(table: Mapping[str, Any], at: _At) -> tuple[Scenario, dict[str, float]]:
    """The system of a scenario's table, within the module's bounds, and its numbers."""
    num = {k: _number(table[k], at, k) for k in NUMBERS if table.get(k) is not None}
    scenario = _system(num, at)
    _bounded(scenario, num, at)
    return scenario, num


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
    _block_scales(num, at)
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


def _block_scales(num: Mapping[str, float], at: _At) -> None:
    """Refuse a block, spring and load whose scales -- the normal force N = m g + P, the
    unit of length x_s = mu_s N / k, the natural frequency omega = sqrt(k / m) -- are not
    finite positive numbers (overflow or underflow of valid fields; the fields' own ranges
    are the `Scenario`'s to check)."""
    m, k, mu_s, load = (num[key] for key in BLOCK)
    n = m * WIPER["gravity"] + load
    if not (m > 0 and k > 0 and mu_s > 0 and n > 0):
        return
    for what, value, unit in (
        ("the normal force N = m g + P", n, "N"),
        ("x_s = mu_s N / k", mu_s * n / k, "m"),
        ("omega = sqrt(k / m)", math.sqrt(k / m), "rad/s"),
    ):
        if not (math.isfinite(value) and value > 0):
            given = ", ".join(f"{at.spell(key)} = {num[key]:g}" for key in BLOCK)
            raise at.error(f"{what} must be a finite number > 0 {unit}, got {value:g} {unit} "
                           f"(from {given})")  # fmt: skip


def _bounded(scenario: Scenario, num: Mapping[str, float], at: _At) -> None:
    """Refuse magnitudes past the module's "Bounds", naming the field the user gave (an SI
    field is named with the group it makes)."""
    alpha, omega = scenario.alpha, scenario.Omega
    if not alpha <= MAX_MAGNITUDE:
        given = "alpha" if "alpha" in num else "amplitude"
        got = f"{alpha!r}" if given == "alpha" else f"{num[given]!r} m (alpha = {alpha:.3g})"
        raise at.field(
            given,
            f"must give alpha = A / x_s <= {MAX_MAGNITUDE:g} (beyond it the exact reference "
            f"rounds to ~1.5e-13 alpha x_s and nothing checks it), got {got}",
        )
    low, high = OMEGA_RANGE
    if not low <= omega <= high:
        given = "Omega" if "Omega" in num else "frequency"
        got = f"{omega!r}" if given == "Omega" else f"{num[given]!r} Hz (Omega = {omega:.3g})"
        raise at.field(
            given,
            f"must give Omega in [{low:g}, {high:g}] (outside it a plate period is over 1e4 "
            f"natural periods or one engine step spans many plate periods), got {got}",
        )
    for key, unit in (("x0", "x_s"), ("v0", "x_s omega")):
        if key in num and not abs(num[key]) <= MAX_MAGNITUDE:
            raise at.field(
                key,
                f"must be within +-{MAX_MAGNITUDE:g} [{unit}] (beyond it the exact reference "
                f"rounds to ~1.5e-13 of it in x_s and nothing checks it), got {num[key]!r}",
            )


def _duration(periods: float, scenario: Scenario, dts: tuple[float, ...], at: _At) -> None:
    """Refuse a duration with no step of some dt, or past `MAX_PERIODS` or `MAX_STEPS`."""
    if not 0 < periods <= MAX_PERIODS:
        raise at.field(
            "periods",
            f"must be > 0 and <= {MAX_PERIODS:g} (the exact reference keeps a row per event, "
            f"about two a plate period), got {periods!r}",
        )
    t_end = periods * scenario.period_b
    if t_end < dts[-1]:
        raise at.field(
            "periods",
            f"must give t_end = periods x T_b >= dt = {dts[-1]:g} s (one step of every dt), "
            f"got {periods!r} (t_end = {t_end:.3g} s)",
        )
    steps = t_end / dts[0]
    if not steps <= MAX_STEPS:
        raise at.field(
            "periods",
            f"must give at most {MAX_STEPS:.0e} steps of dt = {dts[0]:g} s a run (~330 bytes "
            f"of memory a step), got {periods!r} (t_end = {t_end:.3g} s, {steps:.3g} steps)",
        )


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
