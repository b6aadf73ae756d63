"""Engine adapters: the same wiper system built in each physics engine.

`REGISTRY` maps a variant name to its adapter; tests and the CLI iterate it.
"""

from __future__ import annotations

from .base import FRICTION_MODES, PROFILES, Capabilities, Engine, Run, RunSpec
from .box2d_adapter import Box2DEngine
from .bullet_adapter import BulletEngine
from .dart_adapter import DartEngine
from .drake_adapter import DrakeContinuous, DrakeDiscrete
from .mjwarp_adapter import MujocoWarp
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
REGISTRY["mujoco-warp"] = MujocoWarp()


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
    "PROFILES",
    "REGISTRY",
    "Capabilities",
    "Engine",
    "Run",
    "RunSpec",
    "get",
]
