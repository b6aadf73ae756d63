"""PhysX 5 (SAPIEN 3.0) adapter: a sphere block on a kinematic plate, on the CPU.

The model, in SI units (x along the plate, z up, plate top at z = 0), built in a fresh
`sapien.Scene` with its own ``PhysxCpuSystem`` per run:

- the plate is a wide box on a *kinematic* rigid body, moved by
  ``set_kinematic_target`` to x_b(t + dt) before every step. PhysX gives a kinematic body
  with a target the velocity that reaches it in the step (the secant), so it lands on x_b
  (to float32 rounding: measured max |x_plate - x_b| = 1.1e-7 x_s on the stick-slip case)
  and the contact solver sees that velocity: the plate drags the block. Setting its pose
  instead would teleport it (no velocity: the block would not be dragged);
- the block is a dynamic sphere of mass m whose y translation and all three rotations are
  locked (``set_locked_motion_axes``): it has the paper's degree of freedom x plus the
  normal one, and cannot roll. A sphere on a box is one contact point; a box block makes a
  four-point patch (``block_shape="box"``, kept to measure against, see below);
- gravity acts on the block, and the spring force -k x (at the position before the step)
  and the load P are applied with ``add_force_torque`` every step (PhysX clears applied
  forces after a step). PhysX's step is semi-implicit Euler (velocities from forces, the
  contact solve, then positions with the new velocity), symplectic and stable for
  omega_n dt < 2 (0.0065 at dt = 1e-5);
- friction is PhysX's: one `PhysxMaterial(static, dynamic, restitution 0)` shared by the
  plate and the block (PhysX averages two materials' coefficients; equal ones give
  themselves).

PhysX computes in float32 (mass, positions, velocities, impulses). SAPIEN's contact
reports carry the normal impulse only, so the reported friction is the block's x momentum
balance over the step, f = m (v_new - v_old) / dt + k x_old (the spring force the step
applied), and the normal force the contact points' impulses / dt (N = m g + P to 1e-7).

Friction modes: ``"native"`` gives PhysX mu_s and mu_k as they are. PhysX's friction is
the *classic* Coulomb law: every step its friction rows try to hold the contact within
mu_s N and fall back to mu_k N only when that fails, so a sliding block that comes to
rest sticks wherever the force to stick is within F_s -- where the paper's law (eq. 15)
sticks only within F_k and otherwise slides on reversed. On cases without such stops it
is the paper's law (the stick-slip case); on the reversal case it sticks twice where the
reference reverses (measured 0.29 x_s off). ``"kinetic"`` and ``"static"`` keep one
coefficient. ``"switch"`` emulates the paper's law by changing the material's two
coefficients together before each step with a predictive check of the force needed to
stick (`engines.base.explicit_spring_switch`); PhysX applies a material change from the next step.

Settings (`SETTINGS`): the ``"default"`` profile is SAPIEN's defaults, in particular the
TGS solver; ``"tuned"`` the PGS solver with four velocity iterations (`TUNED_SETTINGS`).
The finding a PhysX user wants: TGS breaks static friction early. Measured on the
stick-slip case at dt = 1e-5 (native): with TGS the held block lets go at 0.875 F_s (16
steps, 0.16 ms, before the reference's slip), 5.2e-2 x_s of error; with PGS it holds to
0.9975 F_s and errs 3.0e-3 x_s. A box block (a four-point patch) breaks early
too (see the adapter's tests).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from reference import Trajectory

from .base import (
    Capabilities,
    Engine,
    RunSpec,
    Stepper,
    explicit_spring_switch,
    note_plate_tracking,
)
from .settings import Setting, SettingsSpace

__all__ = [
    "BLOCK_SHAPES",
    "SETTINGS",
    "TUNED_SETTINGS",
    "PhysxEngine",
    "PhysxModel",
    "build_model",
]

#: The block's diameter (sphere) or side (box), and the plate's thickness [m]. With the
#: rotations locked and a flat contact the size does not enter the dynamics; 1 cm is a
#: wiper lip's scale (and PhysX's default contact offset).
BLOCK_SIZE = 1e-2
#: Block shapes: a sphere (one contact point, the registry's) or a box (a 4-point patch).
BLOCK_SHAPES = ("sphere", "box")

#: The settings a SAPIEN user may change on this model: the scene's solver switches
#: (`PhysxSceneConfig`, read by a system when it is made) and the block's solver passes and
#: sleep threshold (`PhysxRigidDynamicComponent`). The defaults are SAPIEN's, as a fresh
#: config and a fresh body read them back (PhysX keeps the threshold in float32).
SETTINGS = SettingsSpace(
    Setting(
        "enable_tgs",
        True,
        "PhysX's solver: TGS (temporal Gauss-Seidel, SAPIEN's default) if true, else PGS "
        "(projected Gauss-Seidel)",
    ),
    Setting(
        "solver_position_iterations",
        10,
        "the block's position passes per step (PhysX takes 1 to 255; searched to 64, past "
        "any effect measured here)",
        low=1,
        high=64,
    ),
    Setting(
        "solver_velocity_iterations",
        1,
        "the block's velocity passes per step (PhysX takes 0 to 255; searched from 1 to 64, "
        "past any effect measured here)",
        low=1,
        high=64,
    ),
    Setting(
        "enable_pcm",
        True,
        "persistent contact manifolds (contacts kept and refreshed across steps) if true",
    ),
    Setting(
        "enable_friction_every_iteration",
        True,
        "friction rows solved in every solver pass if true, else only in the last ones",
    ),
    Setting(
        "sleep_threshold",
        0.004999999888241291,
        "mass-normalised kinetic energy below which PhysX may put the block to sleep",
        unit="m^2/s^2",
        low=0.0,
        high=1.0,
    ),
)
#: The settings of `SETTINGS` PhysX reads from the scene config, and those of the block.
SCENE_SETTINGS = ("enable_tgs", "enable_pcm", "enable_friction_every_iteration")
BODY_SETTINGS = ("solver_position_iterations", "solver_velocity_iterations", "sleep_threshold")

#: The ``"tuned"`` profile's changes to `SETTINGS`' defaults.
TUNED_SETTINGS: dict[str, bool | int] = {
    # Measured on the stick-slip case at dt = 1e-5 (native, velocity iterations 4): the
    # Gauss-Seidel PGS solver holds static friction to 0.9975 F_s and errs 3.0e-3 x_s; TGS
    # lets go at 0.875 F_s, 5.2e-2 x_s of error, whatever its iterations (velocity 1, 4 and
    # 16 the same; position 4 and 30: 0.91 and 0.84 F_s).
    "enable_tgs": False,
    # Measured with PGS on the stick-slip case: velocity iterations 1 give 4.5e-3 x_s and a
    # breakaway at 0.9985 F_s three steps late, 4 give 3.0e-3 x_s at 0.9975 F_s, 16 the
    # same as 4.
    "solver_velocity_iterations": 4,
    # Not changed, measured: PCM off gives the same trajectory; friction every iteration
    # off is worse with PGS (4.1e-3 x_s). Position iterations 4, 10 and 20 are the same
    # with 4 velocity iterations (30: worse, 7.6e-3 x_s with 1). The sleep threshold makes
    # no difference: a block on a plate moved by a kinematic target never sleeps (measured
    # on a stick on a plate slower than the sleep speed, 0.6 s: the same with threshold 0
    # and the default).
}


@dataclass
class PhysxModel:
    """The scene, its PhysX system, the two rigid bodies and the shared material."""

    scene: Any
    system: Any
    plate: Any
    block: Any
    material: Any
    #: The plate's constant z (its pose target keeps it).
    plate_z: float


def _material_coefficients(spec: RunSpec) -> tuple[float, float]:
    """(static, dynamic) of the material a run starts with: mu_s, mu_k as they are for
    ``"native"``, one coefficient for the others (a switch starts stuck, at mu_s)."""
    s = spec.scenario
    if spec.friction == "native":
        return s.mu_s, s.mu_k
    return spec.mu_start, spec.mu_start


def _scene_config(spec: RunSpec) -> Any:
    """A fresh `PhysxSceneConfig` with the scenario's gravity and the scene settings of
    ``spec.settings`` (`SCENE_SETTINGS`)."""
    from sapien import physx

    config = physx.PhysxSceneConfig()
    config.gravity = np.array([0.0, 0.0, -spec.scenario.gravity], dtype=np.float32)
    for key in SCENE_SETTINGS:
        setattr(config, key, spec.settings[key])
    return config


def build_model(spec: RunSpec, block_shape: str = "sphere") -> PhysxModel:
    """The plate and block of ``spec.scenario`` in a fresh scene.

    SAPIEN reads its scene settings from a process-wide config when a system is made; the
    run's config is set for that moment only and the previous one restored, so no run
    changes what the next (or a user's own scene) gets.
    """
    import sapien
    from sapien import physx

    s = spec.scenario
    h = BLOCK_SIZE
    previous = physx.get_scene_config()
    physx.set_scene_config(_scene_config(spec))
    try:
        system = physx.PhysxCpuSystem()
    finally:
        physx.set_scene_config(previous)
    scene = sapien.Scene([system])
    scene.set_timestep(spec.dt)
    material = physx.PhysxMaterial(*_material_coefficients(spec), 0.0)

    # Long enough that the block stays over the plate however far the plate moves.
    half_x = 2.0 * (s.amplitude + 20.0 * s.x_s) + 2.0 * h
    plate = physx.PhysxRigidDynamicComponent()
    plate.attach(physx.PhysxCollisionShapeBox(half_size=[half_x, 5 * h, h / 2], material=material))
    plate.kinematic = True
    plate_entity = sapien.Entity()
    plate_entity.add_component(plate)
    plate_entity.set_pose(sapien.Pose([float(s.plate_position(0.0)), 0.0, -h / 2]))
    scene.add_entity(plate_entity)

    block = physx.PhysxRigidDynamicComponent()
    if block_shape == "sphere":
        block.attach(physx.PhysxCollisionShapeSphere(radius=h / 2, material=material))
    else:
        block.attach(physx.PhysxCollisionShapeBox(half_size=[h / 2] * 3, material=material))
    block.mass = s.mass
    block.set_locked_motion_axes([False, True, False, True, True, True])
    for key in BODY_SETTINGS:
        setattr(block, key, spec.settings[key])
    block_entity = sapien.Entity()
    block_entity.add_component(block)
    block_entity.set_pose(sapien.Pose([spec.x0, 0.0, h / 2]))
    scene.add_entity(block_entity)
    block.set_linear_velocity([spec.v0, 0.0, 0.0])
    return PhysxModel(scene, system, plate, block, material, -h / 2)


def _normal_force(system: Any, dt: float) -> float:
    """The sum of the contact points' impulses / dt now (SAPIEN reports only their normal
    part)."""
    return (
        sum(float(np.linalg.norm(p.impulse)) for c in system.get_contacts() for p in c.points) / dt
    )


class PhysxEngine(Engine):
    """The wiper system in PhysX 5 through SAPIEN 3: contact friction of a sphere on a
    plate moved by a kinematic target.

    Parameters
    ----------
    block_shape : {"sphere", "box"}
        The block's collision shape: one contact point (the registry's) or a four-point
        box patch, kept to measure against.
    """

    name = "physx"
    package = "sapien"
    distribution = "sapien"
    settings_space = SETTINGS
    tuned_settings = TUNED_SETTINGS
    capabilities = Capabilities(
        native_static_kinetic=True,
        friction_modes=("native", "kinetic", "static", "switch"),
        normal_force=True,
        stick_flag=False,
        notes=(
            "PhysX's own mu_s != mu_k ('native') is the classic Coulomb law: a block that "
            "comes to rest sticks wherever the force to stick is within F_s, where the "
            "paper's law (eq. 15) slides on past F_k ('switch' emulates the paper's law). "
            "SAPIEN's default TGS solver (and a box's 4-point contact) let static friction "
            "go early (0.875 F_s measured); the tuned profile uses PGS. Single precision. "
            "Friction is read from the block's momentum balance (SAPIEN's contact reports "
            "carry only normal impulses). No stick flag."
        ),
    )

    def __init__(self, block_shape: str = "sphere") -> None:
        if block_shape not in BLOCK_SHAPES:
            raise ValueError(
                f"block_shape must be one of {list(BLOCK_SHAPES)}, got {block_shape!r}"
            )
        self.block_shape = block_shape

    @contextmanager
    def _bare_loop(self, spec: RunSpec) -> Iterator[Callable[[], None]]:
        """Bare PhysX on this adapter's model: the same model, start and plate drive as
        `simulate`, stepped by the loop a SAPIEN user writes (plate target, spring and
        load force from the block's pose, ``scene.step``); nothing is recorded, no
        coefficient is switched."""
        import sapien

        s, dt = spec.scenario, spec.dt
        model = build_model(spec, self.block_shape)
        t = np.arange(spec.steps + 1, dtype=np.float64) * dt
        targets = [sapien.Pose([x, 0.0, model.plate_z]) for x in s.plate_position(t[1:])]
        torque = np.zeros(3, dtype=np.float32)

        def loop() -> None:
            plate, block, step = model.plate, model.block, model.scene.step
            k, load = s.stiffness, s.load
            for target in targets:
                plate.set_kinematic_target(target)
                x = float(block.entity_pose.p[0])
                block.add_force_torque(np.array([-k * x, 0.0, -load], np.float32), torque)
                step()

        yield loop

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _PhysxStepper(spec, meta, self.block_shape)


class _PhysxStepper(Stepper):
    """A PhysX run in progress: the scene, the state the next step starts from (the
    block's x and v before it, the last plate velocity, the coefficient in force) and the
    samples so far, one array per `advance`."""

    def __init__(self, spec: RunSpec, meta: dict[str, Any], block_shape: str) -> None:
        self.spec, self.meta, self.block_shape = spec, meta, block_shape
        self.model = build_model(spec, block_shape)
        self.records = 0
        s, block = spec.scenario, self.model.block
        # The steps start from the engine's own (float32) state; sample 0 is the spec's.
        self.x, self.v = float(block.entity_pose.p[0]), float(block.linear_velocity[0])
        self.s_prev, self.friction = float(s.plate_velocity(0.0)), 0.0
        self.rule = explicit_spring_switch(spec) if spec.friction == "switch" else None
        self.mu, self.switches = spec.mu_start, 0
        x_b0, v_b0 = float(s.plate_position(0.0)), float(s.plate_velocity(0.0))
        #: x, v, plate x and v, friction, normal: a (6, samples) array per advance.
        self.rec = [np.array([[spec.x0], [spec.v0], [x_b0], [v_b0], [0.0], [0.0]])]
        #: x_b(t) at the samples, one array per advance (for the plate tracking error).
        self.x_b = [np.array([x_b0])]

    def advance(self, records: int) -> None:
        import sapien

        s, dt, every = self.spec.scenario, self.spec.dt, self.spec.record_every
        first, n_rec = self.records * every, records - self.records
        t = np.arange(first, records * every + 1, dtype=np.float64) * dt
        x_b = s.plate_position(t)
        plate_v = (np.diff(x_b) / dt).tolist()
        targets = x_b[1:].tolist()

        model = self.model
        plate, block, material, step = model.plate, model.block, model.material, model.scene.step
        pose, z = sapien.Pose, model.plate_z
        k, m, load = s.stiffness, s.mass, s.load
        torque = np.zeros(3, dtype=np.float32)
        rule, mu, switches = self.rule, self.mu, self.switches
        x, v, s_prev, friction = self.x, self.v, self.s_prev, self.friction

        rec = np.empty((6, n_rec))  # x, v, x_b, v_b, friction, normal
        for r in range(n_rec):
            for i in range(r * every, (r + 1) * every):
                s_i = plate_v[i]
                if rule is not None:
                    mu_next = rule(x, v, s_i, s_prev)
                    if mu_next != mu:
                        material.set_static_friction(mu_next)
                        material.set_dynamic_friction(mu_next)
                        mu, switches = mu_next, switches + 1
                    s_prev = s_i
                plate.set_kinematic_target(pose([targets[i], 0.0, z]))
                block.add_force_torque(np.array([-k * x, 0.0, -load], np.float32), torque)
                step()
                x_new = float(block.entity_pose.p[0])
                v_new = float(block.linear_velocity[0])
                friction = m * (v_new - v) / dt + k * x
                x, v = x_new, v_new
            rec[:, r] = (
                x,
                v,
                float(plate.entity_pose.p[0]),
                float(plate.linear_velocity[0]),
                friction,
                _normal_force(model.system, dt),
            )
        self.mu, self.switches = mu, switches
        self.x, self.v, self.s_prev, self.friction = x, v, s_prev, friction
        self.records = records
        self.rec.append(rec)
        self.x_b.append(x_b[every::every])

    def trajectory(self) -> Trajectory:
        s, spec, meta = self.spec.scenario, self.spec, self.meta
        every = spec.record_every
        rec = np.concatenate(self.rec, axis=1)
        # The start has no step yet: it repeats the forces of the first recorded step.
        rec[4:, 0] = rec[4:, 1]
        note_plate_tracking(meta, s, rec[2], np.concatenate(self.x_b))
        meta["normal_min"], meta["normal_max"] = float(rec[5].min()), float(rec[5].max())
        config, block = self.model.system.config, self.model.block
        meta["settings"] = {
            **{key: bool(getattr(config, key)) for key in SCENE_SETTINGS},
            "solver_position_iterations": int(block.solver_position_iterations),
            "solver_velocity_iterations": int(block.solver_velocity_iterations),
            "sleep_threshold": float(block.sleep_threshold),
        }
        meta["block_shape"], meta["block_mass"] = self.block_shape, float(block.mass)
        if self.rule is not None:
            meta["coefficient_switches"] = self.switches
        return Trajectory(
            scenario=s,
            t=np.arange(0, self.records * every + 1, every, dtype=np.float64) * spec.dt,
            x=rec[0],
            v=rec[1],
            x_b=rec[2],
            v_b=rec[3],
            friction=rec[4],
            normal=rec[5],
            meta=meta,
        )
