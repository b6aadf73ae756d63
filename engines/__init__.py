"""Engine adapters: the same wiper system built in each physics engine.

`REGISTRY` maps a variant name to its adapter; tests and the CLI iterate it. Besides the
built-in adapters it holds every plug-in: an `Engine` subclass that an installed package
names in the ``stickslip.engines`` entry-point group (`PLUGIN_GROUP`), under the
variant's name -- in the package's pyproject.toml::

    [project.entry-points."stickslip.engines"]
    my-engine = "my_package.adapter:MyEngine"

A plug-in that cannot be loaded, is not an `Engine`, or whose name differs from its entry
point's or is taken is left out with a `PluginWarning` that says why.
"""

from __future__ import annotations

import importlib.metadata
import warnings

from .base import FRICTION_MODES, PROFILES, Capabilities, Engine, Run, RunSpec
from .box2d_adapter import Box2DEngine
from .bullet_adapter import BulletEngine
from .dart_adapter import DartEngine
from .drake_adapter import DrakeContinuous, DrakeDiscrete
from .mjx_adapter import MjxEngine
from .mujoco_adapter import MujocoContact, MujocoJoint
from .physx_adapter import PhysxEngine
from .pymunk_adapter import PymunkEngine

REGISTRY: dict[str, Engine] = {}
REGISTRY["mujoco-joint"] = MujocoJoint()
REGISTRY["mujoco-contact"] = MujocoContact()
REGISTRY["pymunk"] = PymunkEngine()
REGISTRY["pybullet"] = BulletEngine()
REGISTRY["dart"] = DartEngine()
REGISTRY["drake-continuous"] = DrakeContinuous()
REGISTRY["drake-discrete"] = DrakeDiscrete()
REGISTRY["box2d"] = Box2DEngine()
REGISTRY["physx"] = PhysxEngine()
REGISTRY["mjx"] = MjxEngine()

#: The entry-point group a package registers its engine adapters under.
PLUGIN_GROUP = "stickslip.engines"
#: The variants that came from plug-ins, and the distribution that brought each.
PLUGINS: dict[str, str] = {}


class PluginWarning(UserWarning):
    """An engine plug-in was left out (the message says which and why)."""


def _load_plugins() -> None:
    """Add every loadable plug-in of `PLUGIN_GROUP` to `REGISTRY` (module docstring)."""
    for point in importlib.metadata.entry_points(group=PLUGIN_GROUP):
        source = f"engine plug-in {point.name!r} ({point.value})"
        try:
            loaded = point.load()
            engine = loaded() if isinstance(loaded, type) else loaded
        except Exception as exc:  # a broken plug-in must not take the others down
            problem = f"cannot be loaded: {type(exc).__name__}: {exc}"
        else:
            problem = _plugin_problem(point.name, engine)
        if problem:
            warnings.warn(f"{source} left out: {problem}", PluginWarning, stacklevel=2)
            continue
        REGISTRY[point.name] = engine
        PLUGINS[point.name] = point.dist.name if point.dist is not None else point.value


def _plugin_problem(name: str, engine: object) -> str:
    """Why ``engine`` cannot be registered as ``name``, or ``""``."""
    if name in REGISTRY:
        return f"the name {name!r} is taken by {type(REGISTRY[name]).__name__}"
    if not isinstance(engine, Engine):
        return f"it is a {type(engine).__name__}, not an engines.Engine (or a subclass of it)"
    if getattr(engine, "name", None) != name:
        return f"its name is {getattr(engine, 'name', None)!r}, its entry point's {name!r}"
    return ""


_load_plugins()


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
    "FRICTION_MODES",
    "PLUGINS",
    "PLUGIN_GROUP",
    "PROFILES",
    "REGISTRY",
    "Capabilities",
    "Engine",
    "PluginWarning",
    "Run",
    "RunSpec",
    "get",
]
