"""Declared settings: the space of an engine's settings that a run may take a point of.

Each adapter declares its settings as a `SettingsSpace` of `Setting` s (name, type, range
or choices, the default a new user of the engine gets, unit, one line of meaning). Its
``"default"`` profile is the space's defaults, its ``"tuned"`` profile the defaults with
the adapter's measured changes (`engines.Engine.tuned_settings`), and any other point is a
run's ``settings=`` (a user's settings file, a trial of ``stickslip tune``). `SettingsSpace.point`
is the one check of a point: an unknown setting, a value of the wrong type or out of
range is a `ValueError` naming the setting, what it takes and the value.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["Setting", "SettingValue", "SettingsSpace"]

SettingValue = bool | int | float | str


@dataclass(frozen=True)
class Setting:
    """One setting of an engine: what it is, what it takes, what a new user gets.

    Attributes
    ----------
    name : str
        Its name in settings files and ``settings=`` points (the engine's own name where
        it has one, e.g. ``"noslip_iterations"``).
    default : bool, int, float or str
        What a new user of the engine gets; its type is the setting's type.
    meaning : str
        One line: what it does to the run.
    unit : str
        Of a number (``"s"``, ``"m"``; empty where it has none).
    low, high : float, optional
        The closed range of a number.
    choices : tuple of str
        The values of a text setting.
    log : bool
        A number best searched on a log scale (it spans decades).
    """

    name: str
    default: SettingValue
    meaning: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    log: bool = False

    def __post_init__(self) -> None:
        numeric = self.kind in (int, float)
        if numeric != (self.low is not None and self.high is not None):
            raise TypeError(f"setting {self.name!r}: a number needs low and high, only a number")
        if (self.kind is str) != bool(self.choices):
            raise TypeError(f"setting {self.name!r}: a text setting needs choices, only text")
        self.check(self.default)

    @property
    def kind(self) -> type:
        """The setting's type: that of its default (bool, int, float or str)."""
        return type(self.default)

    @property
    def takes(self) -> str:
        """What the setting takes, in words: ``an integer in [1, 100]``, ``one of [...]``."""
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return f"one of {list(self.choices)}"
        noun = "an integer" if self.kind is int else "a number"
        unit = f" {self.unit}" if self.unit else ""
        return f"{noun} in [{self.low:g}, {self.high:g}]{unit}"

    def check(self, value: Any) -> SettingValue:
        """``value`` as this setting's type (an integer is a float where a float is taken).

        Raises
        ------
        ValueError
            Naming the setting, what it takes and the value, for a value of another type,
            out of range, not finite, or not one of the choices.
        """
        kind = self.kind
        ok = (
            isinstance(value, bool)
            if kind is bool
            else isinstance(value, str) and value in self.choices
            if kind is str
            else isinstance(value, int) and not isinstance(value, bool)
            if kind is int
            else isinstance(value, (int, float)) and not isinstance(value, bool)
        )
        if ok and kind in (int, float):
            assert self.low is not None and self.high is not None
            ok = math.isfinite(value) and self.low <= value <= self.high
        if not ok:
            raise ValueError(f"setting {self.name} must be {self.takes}, got {value!r}")
        return kind(value)


class SettingsSpace(Mapping[str, Setting]):
    """An engine's declared settings, by name, in the order declared.

    >>> space = SettingsSpace(Setting("iterations", 10, "solver passes", low=1, high=100))
    >>> space.defaults(), space.point({"iterations": 20})
    ({'iterations': 10}, {'iterations': 20})
    """

    def __init__(self, *settings: Setting) -> None:
        self._settings = {s.name: s for s in settings}
        if len(self._settings) != len(settings):
            raise TypeError("two settings share a name")

    def __getitem__(self, name: str) -> Setting:
        return self._settings[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._settings)

    def __len__(self) -> int:
        return len(self._settings)

    def defaults(self) -> dict[str, SettingValue]:
        """The point a new user of the engine gets: every setting at its default."""
        return {name: s.default for name, s in self._settings.items()}

    def point(
        self, values: Mapping[str, Any], *, owner: str = "this engine"
    ) -> dict[str, SettingValue]:
        """The full point with ``values`` in place of the defaults, each checked.

        Raises
        ------
        ValueError
            For a name the space does not have (naming ``owner``, the engine, and the
            settings it has) or a value its setting does not take (`Setting.check`).
        """
        unknown = [name for name in values if name not in self._settings]
        if unknown:
            raise ValueError(
                f"setting {unknown[0]} is not a setting of {owner}, which has "
                f"{list(self._settings) or 'none'}"
            )
        point = self.defaults()
        point.update({name: self._settings[name].check(v) for name, v in values.items()})
        return point
