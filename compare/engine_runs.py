"""Engine runs: which engine variant, friction mode, profile and step a comparison runs.

`EngineRun` is the one description of an engine run that the suite, the atlas and the
command line share, and `EngineRun.validate` the one check of it; `installed_engines` is
the one check of a list of engine names, `expand` the one way a request ("these engines,
these modes, these profiles, these steps") becomes runs, `no_repeats` the one refusal of
a value given twice, and `headline` picks what a person sees first of each engine. Every
problem is an `InputError` whose ``field`` names the argument (``engines``, ``friction``,
``profile``, ``dt``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from engines import (
    FRICTION_MODES,
    PROFILES,
    REGISTRY,
    BatchRun,
    Engine,
    Run,
    SettingValue,
    get,
)
from reference import RunInfo, Scenario, Trajectory

from .files import InputError

__all__ = [
    "EngineRun",
    "SettingsProfile",
    "expand",
    "headline",
    "installed_engines",
    "no_repeats",
    "seconds",
]


@dataclass(frozen=True)
class EngineRun:
    """One engine configuration: variant, friction mode, profile and step.

    Attributes
    ----------
    variant : str
        The engine variant, a name of `engines.REGISTRY` (e.g. ``"mujoco-joint"``).
    friction : str
        The friction mode, one of the variant's ``capabilities.friction_modes``.
    profile : str
        ``"default"`` (what a new user of the engine gets), ``"tuned"``, or the name of
        a user's settings (a settings file's, a tune trial's).
    dt : float
        The engine step [s].
    settings : tuple of (name, value) pairs, optional
        The user's settings of a profile of their own (the engine's defaults for the rest);
        None for a built-in profile. Not part of the run's identity: one name, one point.
    """

    variant: str
    friction: str
    profile: str = "tuned"
    dt: float = 1e-5
    settings: tuple[tuple[str, SettingValue], ...] | None = field(
        default=None, repr=False, compare=False
    )

    @property
    def settings_point(self) -> dict[str, SettingValue] | None:
        """`settings` as the ``settings=`` of `engines.Engine.simulate` (None: the profile's)."""
        return None if self.settings is None else dict(self.settings)

    @classmethod
    def of(cls, run: RunInfo) -> EngineRun:
        """The configuration a trajectory's provenance records."""
        return cls(run.variant, run.friction, run.profile, run.dt)

    @property
    def engine(self) -> Engine:
        """The adapter of `variant`."""
        return REGISTRY[self.variant]

    @property
    def title(self) -> str:
        """The run's name for people, e.g. ``pymunk · switch · tuned · 1e-5 s``."""
        parts = (self.variant, self.friction, self.profile)
        return " · ".join([*(p for p in parts if p), seconds(self.dt)])

    @property
    def slug(self) -> str:
        """The run's name as a *source* of rows and recordings (beside ``"reference"``),
        safe in file names, e.g. ``pymunk_switch_tuned_1e-05``; empty fields are left out.

        dt is written as the shortest text that reads back as the same float (`repr`), so
        two runs that differ only in dt never share a name, however close their steps:

        >>> EngineRun("pymunk", "switch", dt=1.0000001e-5).slug
        'pymunk_switch_tuned_1.0000001e-05'
        """
        parts = (self.variant, self.friction, self.profile, repr(float(self.dt)))
        return "_".join(p for p in parts if p)

    @property
    def columns(self) -> dict[str, str | float]:
        """The configuration as the columns of a result row: variant, friction, profile and
        dt (a user's settings are the profile's, named by it)."""
        return {"variant": self.variant, "friction": self.friction, "profile": self.profile,
                "dt": self.dt}  # fmt: skip

    def validate(self, scenario: Scenario) -> None:
        """Check that the run can be made on ``scenario``: the variant is registered and
        installed, and the engine's own check (`engines.Engine.run_spec`) accepts the
        friction mode, the profile and dt (at most ``engine.max_dt(scenario)``).

        Raises
        ------
        InputError
            ``field`` names the argument (the engine's messages begin with it).
        """
        installed_engines([self.variant])
        try:
            self.engine.run_spec(
                scenario,
                t_end=scenario.period_n,
                dt=self.dt,
                friction=self.friction,
                profile=self.profile,
                settings=self.settings_point,
            )
        except ValueError as exc:
            raise InputError(str(exc), field=str(exc).split(" ", 1)[0]) from None

    def start(self, scenario: Scenario, *, x0: float | None = None, v0: float | None = None) -> Run:
        """Start a resumable run of the engine on ``scenario`` at t = 0 (`engines.Engine.start`)."""
        return self.engine.start(
            scenario,
            dt=self.dt,
            x0=x0,
            v0=v0,
            friction=self.friction,
            profile=self.profile,
            settings=self.settings_point,
        )

    def start_batch(
        self, states: Sequence[tuple[Scenario, float | None, float | None]]
    ) -> BatchRun:
        """Start resumable runs of the engine, one per (scenario, x0, v0) of ``states``,
        stepped together (`engines.Engine.start_batch`; the engine must batch: `batched`)."""
        return self.engine.start_batch(
            states,
            dt=self.dt,
            friction=self.friction,
            profile=self.profile,
            settings=self.settings_point,
        )

    @property
    def batched(self) -> bool:
        """Whether the engine steps several runs together (`engines.Engine.batched`)."""
        return self.engine.batched

    def simulate(
        self,
        scenario: Scenario,
        *,
        t_end: float,
        x0: float | None = None,
        v0: float | None = None,
    ) -> Trajectory:
        """Run the engine on ``scenario`` from t = 0 to ``t_end`` (`engines.Engine.simulate`)."""
        return self.engine.simulate(
            scenario,
            t_end=t_end,
            dt=self.dt,
            x0=x0,
            v0=v0,
            friction=self.friction,
            profile=self.profile,
            settings=self.settings_point,
        )


@dataclass(frozen=True)
class SettingsProfile:
    """A user's profile of settings per engine variant (`compare.settings_file` reads
    one from a settings file).

    Attributes
    ----------
    name : str
        The profile's name (the file's stem), beside ``"default"`` and ``"tuned"``.
    source : str
        Where it came from (the path), for messages.
    settings : mapping
        Per variant, the settings the file gives (checked against the declared space).
    dts : mapping
        Per variant, the step [s] the file gives, where it gives one.
    """

    name: str
    source: str
    settings: Mapping[str, Mapping[str, SettingValue]]
    dts: Mapping[str, float]

    def runs(self, variant: str, frictions: Sequence[str], dts: Sequence[float]) -> list[EngineRun]:
        """The runs of this profile on ``variant`` in each of ``frictions``: at the
        file's step where it gives one, else at each of ``dts``; none for a variant the
        file does not name."""
        if variant not in self.settings:
            return []
        point = tuple(self.settings[variant].items())
        steps = [self.dts[variant]] if variant in self.dts else list(dts)
        return [
            EngineRun(variant, friction, self.name, dt, settings=point)
            for friction in frictions
            for dt in steps
        ]


def seconds(value: float) -> str:
    """A duration the way people write it: ``1e-5 s``, ``3e-5 s``, ``0.01 s``, ``4.82e-6 s``.

    >>> seconds(1e-5), seconds(3e-05), seconds(0.01), seconds(4.815966e-06), seconds(0.25)
    ('1e-5 s', '3e-5 s', '0.01 s', '4.82e-6 s', '0.25 s')
    """
    if not math.isfinite(value) or value == 0 or 1e-3 <= abs(value) < 1e3:
        return f"{value:.3g} s"
    mantissa, exponent = f"{value:.2e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)} s"


def headline(runs: Sequence[EngineRun]) -> list[EngineRun]:
    """Each variant's headline run among ``runs``: the tuned profile, the mode closest to
    the paper's law (`engines.Engine.default_friction`: native, else the switch) and the
    finest dt -- or, where the runs lack it, the one closest to it in that order of
    priority. One per variant, in the order the variants first appear.

    >>> runs = [EngineRun("pymunk", "kinetic"), EngineRun("pymunk", "switch", dt=3e-5),
    ...         EngineRun("pymunk", "switch", "default"), EngineRun("pymunk", "switch")]
    >>> headline(runs)
    [EngineRun(variant='pymunk', friction='switch', profile='tuned', dt=1e-05)]
    """

    def rank(run: EngineRun) -> tuple[bool, bool, float]:
        engine = REGISTRY.get(run.variant)
        paper_law = engine is not None and run.friction == engine.default_friction
        return (run.profile != "tuned", not paper_law, run.dt)

    best: dict[str, EngineRun] = {}
    for run in runs:
        if run.variant not in best or rank(run) < rank(best[run.variant]):
            best[run.variant] = run
    return list(best.values())


def installed_engines(names: Sequence[str] | None = None) -> tuple[str, ...]:
    """The engine variants ``names``, checked and without repeats; by default every
    installed one, in registry order.

    Raises
    ------
    InputError
        (``field = "engines"``) for a name that is not registered (the message lists the
        valid ones) or an engine that is not installed (it names the package to install).
    """
    if names is None:
        return tuple(n for n, e in REGISTRY.items() if e.available())
    for name in names:
        try:
            engine = get(name)
        except ValueError as exc:
            raise InputError(str(exc), field="engines") from None
        if not engine.available():
            raise InputError(
                f"engine {name!r} is not installed (pip install {engine.distribution})",
                field="engines",
            )
    return tuple(dict.fromkeys(names))


def expand(
    variants: Sequence[str],
    *,
    frictions: Sequence[str] | Literal["all", "default"] = "all",
    profiles: Sequence[str] = PROFILES,
    dts: Sequence[float],
    settings: Sequence[SettingsProfile] = (),
) -> tuple[list[EngineRun], list[tuple[str, str]]]:
    """Every run of ``variants`` x friction modes x ``profiles`` x ``dts``.

    Parameters
    ----------
    variants : sequence of str
        Registered engine variants (see `installed_engines`).
    frictions : sequence of str, "all" or "default"
        The friction modes to run where a variant has them; ``"all"``: every mode of each
        variant; ``"default"``: each variant's `Engine.default_friction` (native, else the
        emulated switch).
    profiles : sequence of str
        Profiles: built-in ones, run in the order of `engines.PROFILES`, and names of
        ``settings`` (the user's profiles run only where named here or ``profiles`` is
        all the built-in ones).
    dts : sequence of float
        Steps [s], in the order given.
    settings : sequence of SettingsProfile
        The user's profiles, run after the built-in ones on the variants they name (at
        their own dt where they give one).

    Returns
    -------
    runs : list of EngineRun
        In the order variant, friction (the variant's own order of modes), profile, dt.
    skipped : list of (variant, friction)
        Requested modes a variant does not have.

    Raises
    ------
    InputError
        For a profile or friction mode that no engine has (``field`` ``"profile"`` or
        ``"friction"``), or a variant, step or profile given twice (``"engines"``,
        ``"dt"``, ``"settings"``: each run would be made twice).
    """
    no_repeats(variants, "engines")
    no_repeats(dts, "dt")
    no_repeats([p.name for p in settings], "settings")
    _known(profiles, (*PROFILES, *(p.name for p in settings)), "profile")
    everything = set(PROFILES) <= set(profiles)
    own = [p for p in settings if everything or p.name in profiles]
    if not isinstance(frictions, str):
        _known(frictions, FRICTION_MODES, "friction")
    runs: list[EngineRun] = []
    skipped: list[tuple[str, str]] = []
    for variant in variants:
        engine = REGISTRY[variant]
        modes = engine.capabilities.friction_modes
        if frictions == "all":
            wanted: Sequence[str] = modes
        elif frictions == "default":
            wanted = [engine.default_friction]
        else:
            wanted = frictions
            skipped += [(variant, f) for f in frictions if f not in modes]
        for friction in (m for m in modes if m in wanted):
            for profile in (p for p in PROFILES if p in profiles):
                runs.extend(EngineRun(variant, friction, profile, dt) for dt in dts)
        wanted_here = [m for m in modes if m in wanted]
        for mine in own:
            runs.extend(mine.runs(variant, wanted_here, dts))
    return runs, skipped


def no_repeats(values: Iterable[Any], field: str) -> None:
    """Refuse a value that ``values`` holds twice.

    >>> no_repeats([1e-5, 3e-5, 1e-5], "dt")
    Traceback (most recent call last):
    ...
    compare.files.InputError: dt lists 1e-05 twice

    Raises
    ------
    InputError
        Naming ``field`` and the first repeated value.
    """
    seen: set[Any] = set()
    for value in values:
        if value in seen:
            raise InputError(f"{field} lists {value!r} twice", field=field)
        seen.add(value)


def _known(names: Sequence[str], valid: Sequence[str], field: str) -> None:
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise InputError(f"{field} must be one of {list(valid)}, got {unknown[0]!r}", field=field)
