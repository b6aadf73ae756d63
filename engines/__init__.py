"""Engine adapters: the same wiper system built in each physics engine.

`REGISTRY` maps a variant name to its adapter; tests and the CLI iterate it. Besides the
built-in adapters it holds every plug-in: an `Engine` subclass that an installed package
names in the ``stickslip.engines`` entry-point group (`PLUGIN_GROUP`), under the
variant's name -- in the package's pyproject.toml::

    [project.entry-points."stickslip.engines"]
    my-engine = "my_package.adapter:MyEngine"

A plug-in that cannot be loaded, is not an `Engine`, or whose name differs from its entry
point's or is taken is left out with a `PluginWarning` that says why. Plug-ins are
loaded at the first look into `REGISTRY`.
"""

from __future__ import annotations

import importlib.metadata
import warnings
from collections.abc import Iterator, Mapping

from .base import FRICTION_MODES, PROFILES, BatchRun, Capabilities, Engine, Run, RunSpec
from .box2d_adapter import Box2DEngine
from .bullet_adapter import BulletEngine
from .dart_adapter import DartEngine
from .drake_adapter import DrakeContinuous, DrakeDiscrete
from .mjwarp_adapter import MujocoWarp
from .mjx_adapter import MjxEngine
from .mujoco_adapter import MujocoContact, MujocoJoint
from .newton_adapter import NewtonEngine
from .physx_adapter import PhysxEngine
from .pymunk_adapter import PymunkEngine
from .settings import Setting, SettingsSpace, SettingValue
from .simbody_adapter import SimbodyExponential, SimbodyHuntCrossley

#: The adapters that ship with stickslip, by variant name.
BUILT_IN: dict[str, Engine] = {}
BUILT_IN["mujoco-joint"] = MujocoJoint()
BUILT_IN["mujoco-contact"] = MujocoContact()
BUILT_IN["pymunk"] = PymunkEngine()
BUILT_IN["pybullet"] = BulletEngine()
BUILT_IN["dart"] = DartEngine()
BUILT_IN["drake-continuous"] = DrakeContinuous()
BUILT_IN["drake-discrete"] = DrakeDiscrete()
BUILT_IN["box2d"] = Box2DEngine()
BUILT_IN["physx"] = PhysxEngine()
BUILT_IN["mjx"] = MjxEngine()
BUILT_IN["simbody-hc"] = SimbodyHuntCrossley()
BUILT_IN["simbody-ecf"] = SimbodyExponential()
BUILT_IN["newton"] = NewtonEngine()
BUILT_IN["mujoco-warp"] = MujocoWarp()

#: The entry-point group a package registers its engine adapters under.
PLUGIN_GROUP = "stickslip.engines"


class PluginWarning(UserWarning):
    """An engine plug-in was left out (the message says which and why)."""


class Registry(Mapping[str, Engine]):
    """Every engine variant by name: the built-in adapters, then the plug-ins.

    The plug-ins are loaded at the first look into the registry, not when `engines` is
    imported: a plug-in's module imports `engines.base`, and so `engines`, as it loads.
    """

    def __init__(self, built_in: dict[str, Engine]) -> None:
        self._engines = dict(built_in)
        self._plugins: dict[str, str] | None = None

    def _loaded(self) -> dict[str, Engine]:
        if self._plugins is None:
            self._plugins = {}
            for name, engine, distribution in _plugins(self._engines):
                self._engines[name] = engine
                self._plugins[name] = distribution
        return self._engines

    def __getitem__(self, name: str) -> Engine:
        return self._loaded()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._loaded())

    def __len__(self) -> int:
        return len(self._loaded())

    @property
    def plugins(self) -> dict[str, str]:
        """The variants that came from plug-ins, and the distribution that brought each."""
        self._loaded()
        return dict(self._plugins or {})


def _plugins(taken: dict[str, Engine]) -> Iterator[tuple[str, Engine, str]]:
    """Every loadable plug-in of `PLUGIN_GROUP` as (name, engine, distribution); the
    others warned about (module docstring)."""
    for point in importlib.metadata.entry_points(group=PLUGIN_GROUP):
        source = f"engine plug-in {point.name!r} ({point.value})"
        try:
            loaded = point.load()
            engine = loaded() if isinstance(loaded, type) else loaded
        except Exception as exc:  # a broken plug-in must not take the others down
            problem = f"cannot be loaded: {type(exc).__name__}: {exc}"
        else:
            problem = _plugin_problem(point.name, engine, taken)
        if problem:
            warnings.warn(f"{source} left out: {problem}", PluginWarning, stacklevel=4)
            continue
        yield point.name, engine, point.dist.name if point.dist is not None else point.value


def _plugin_problem(name: str, engine: object, taken: dict[str, Engine]) -> str:
    """Why ``engine`` cannot be registered as ``name``, or ``""``."""
    if name in taken:
        return f"the name {name!r} is taken by {type(taken[name]).__name__}"
    if not isinstance(engine, Engine):
        return f"it is a {type(engine).__name__}, not an engines.Engine (or a subclass of it)"
    if getattr(engine, "name", None) != name:
        return f"its name is {getattr(engine, 'name', None)!r}, its entry point's {name!r}"
    return ""


REGISTRY = Registry(BUILT_IN)


def get(name: str) -> Engine:
    """The adapter registered as ``name``.

    Raises
    ------
    ValueError
        When ``name`` is not registered; the message lists the valid names.
    """
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"engine must be one of {sorted(REGISTRY)}, got {name!r}") from None


__all__ = [
    "BUILT_IN",
    "FRICTION_MODES",
    "PLUGIN_GROUP",
    "PROFILES",
    "REGISTRY",
    "BatchRun",
    "Capabilities",
    "Engine",
    "PluginWarning",
    "Registry",
    "Run",
    "RunSpec",
    "Setting",
    "SettingValue",
    "SettingsSpace",
    "get",
]
