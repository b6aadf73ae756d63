"""Settings files: a user's own engine settings, run as a third profile named after the file.

One table per engine variant, holding settings its adapter declares
(`engines.Engine.settings_space`; ``stickslip settings ENGINE`` lists them) and,
optionally, the step these runs take::

    # my-gripper.toml -- runs as profile "my-gripper" beside "default" and "tuned"
    [mujoco-joint]
    dt = 2e-4                  # optional: this profile's step [s]; else the run's --dt
    noslip_iterations = 10
    impratio = 10.0

    [pymunk]
    iterations = 20

A setting left out keeps the engine's default (what a new user gets), so a file says what
the user changed. ``stickslip tune`` writes ``best.toml`` in this format.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from engines import PROFILES, SettingValue, get
from engines.base import check_profile_name

from .engine_runs import SettingsProfile
from .files import InputError, read_toml

__all__ = ["format_settings", "load_settings", "parse_settings", "toml_value"]

#: The key of a table that is the profile's step, not an engine setting.
DT_KEY = "dt"


def load_settings(path: str | Path) -> SettingsProfile:
    """Read and validate a settings file (the module docstring's format); the profile is
    named after the file's stem.

    Raises
    ------
    InputError
        (``field = "settings"``) naming the file, the table and the setting: an
        unreadable or malformed file, a stem that cannot name a profile, a table that is
        not a registered variant, a setting its adapter does not declare or a value out
        of its range, a dt that is not a time > 0.
    """
    path = Path(path)
    data = read_toml(path, "settings file", _SettingsError)
    return parse_settings(data, name=path.stem, source=str(path))


def parse_settings(data: Mapping[str, Any], *, name: str, source: str) -> SettingsProfile:
    """Validate an already parsed settings file (see `load_settings`)."""
    try:
        check_profile_name(name)
    except ValueError as exc:
        raise _SettingsError(
            f"{source}: the file's name {name!r} names its profile: {exc}"
            + (" (rename the file)" if name not in PROFILES else "")
        ) from None
    if not data:
        raise _SettingsError(f"{source}: no engine table (e.g. [pymunk] iterations = 20)")
    settings: dict[str, dict[str, SettingValue]] = {}
    dts: dict[str, float] = {}
    for variant, table in data.items():
        at = f"{source}: [{variant}]"
        try:
            engine = get(variant)
        except ValueError as exc:
            raise _SettingsError(f"{at}: {exc}") from None
        if not isinstance(table, dict):
            raise _SettingsError(f"{at} must be a table of settings, got {table!r}")
        values = {k: v for k, v in table.items() if k != DT_KEY}
        try:
            point = engine.settings_space.point(values, owner=variant)
        except ValueError as exc:
            raise _SettingsError(f"{at}: {exc}") from None
        settings[variant] = {k: point[k] for k in values}
        if DT_KEY in table:
            dts[variant] = _dt(table[DT_KEY], at)
    return SettingsProfile(name, source, settings, dts)


def _dt(value: Any, at: str) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):
        raise _SettingsError(f"{at}: dt must be a step > 0 s, got {value!r}")
    return float(value)


class _SettingsError(InputError):
    """A settings file's problem (``field = "settings"``)."""

    def __init__(self, message: str) -> None:
        super().__init__(message, field="settings")


def toml_value(value: SettingValue) -> str:
    """A setting's value as TOML writes it (``true``, ``20``, ``1e-09``, ``"solved"``).

    >>> [toml_value(v) for v in (True, 20, 1e-9, 0.25, "solved")]
    ['true', '20', '1e-09', '0.25', '"solved"']
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: JSON's escapes are TOML's
    return repr(value)  # the shortest text that reads back as the same number


def format_settings(
    settings: Mapping[str, Mapping[str, SettingValue]],
    dts: Mapping[str, float],
    *,
    comment: str = "",
) -> str:
    """A settings file of ``settings`` per variant (with its dt where ``dts`` has one),
    read back by `load_settings` to the same values; ``comment`` heads it, line by line."""
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    for variant, values in settings.items():
        lines += ["", f"[{variant}]"]
        if variant in dts:
            lines.append(f"{DT_KEY} = {toml_value(dts[variant])}")
        lines += [f"{name} = {toml_value(value)}" for name, value in values.items()]
    return "\n".join(lines).lstrip("\n") + "\n"
