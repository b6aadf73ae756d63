"""Box2D (pybox2d 2.3.10) adapter: the wiper block resting on a kinematic plate, in 2-D.

The model, in SI units (x along the plate, y up, plate top at y = 0):

- the plate is a wide *kinematic* box whose ``linearVelocity`` is set before every step to
  the secant (x_b(t + dt) - x_b(t)) / dt, the step-average velocity: Box2D integrates a
  kinematic body's position with it, so the plate lands on x_b at every step (to float32
  rounding: measured max |x_plate - x_b| = 2.7e-6 x_s on the stick-slip case; driven by
  the instantaneous velocity x_b'(t) it drifts 9.8e-3 x_s, 2.1e-5 m). A kinematic body
  has a velocity the contact solver sees, so it drags the block through friction: it is
  moved, not teleported;
- the block is a dynamic box of mass m with ``fixedRotation`` (it cannot tip: the paper's
  block has one degree of freedom plus the normal one), resting on the plate under gravity
  and the load P, applied as a force every step (Box2D clears forces after a step);
- the spring is the explicit force -k x at the position before the step (Box2D has no
  zero-length spring joint: a distance joint of length 0 has no direction). Box2D's step
  is semi-implicit Euler (velocities from forces, then positions with the new velocity),
  symplectic and stable for omega_n dt < 2 (0.0065 at dt = 1e-5);
- friction is the contact's Coulomb friction. Box2D mixes the two fixtures' coefficients
  into the contact's as sqrt(mu_A mu_B) when the contact is made; the contact's own
  ``friction`` can be set afterwards. Both fixtures get the coefficient the run starts
  with (sqrt(mu mu) is mu exactly in IEEE arithmetic), and a zero-length step at build time
  makes the contact before the first real step, so the switch can set it from step one.

Sizes: Box2D is tuned for bodies of 0.1 to 10 m (its contact slop is 5 mm and a polygon
has a 1 cm skin), so the block is a 10 cm box; with a fixed rotation and a flat contact the
size does not enter the dynamics. With a fixed rotation the two points of the box-on-box
manifold are redundant (the 2 x 2 normal block is singular) and Box2D solves one of them:
a single contact point, whose normal and tangent impulses / dt are the reported normal and
friction forces (exact to float32: N = m g + P to 1e-8 relative).

Everything in Box2D is float32: the block's mass (m to 6e-8 relative), positions,
velocities, coefficients and impulses. That sets the floor of what it can resolve: the
plate's float32 position is 2.7e-6 x_s off x_b on the stick-slip case, and the block
stuck on it moves with it exactly (no creep against the engine's plate, measured 0 over
20 periods of continuous stick; 5e-6 x_s against x_b).

Friction modes: ``"kinetic"`` and ``"static"`` keep one coefficient. ``"switch"``
emulates the paper's law (eqs. 1, 15) by setting ``contact.friction`` before each step
with a predictive check of the force needed to stick
(`engines.base.explicit_spring_switch`). Box2D has no mu_s != mu_k of its own.
"""

from __future__ import annotations

import sys
import warnings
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
from .settings import Setting, SettingsSpace, SettingValue

__all__ = [
    "SETTINGS",
    "TUNED_SETTINGS",
    "Box2DEngine",
    "Box2DModel",
    "build_model",
]

#: The block's side and the plate's thickness [m]: Box2D's length scale (see the module).
BLOCK_SIZE = 0.1

#: The settings a Box2D user may change on this model: the iterations of ``World.Step``,
#: the world's solver switches and the block's sleep (a new `b2World`'s and `b2Body`'s
#: values, read back in `tests/test_box2d_adapter.py`). The iterations have no default in
#: Box2D (``Step`` takes them; pybox2d's examples use 6 and 2 or 10 and 10): theirs are the
#: 8 and 3 the Box2D manual recommends. Measured on the stick-slip case at dt = 1e-5 (two
#: periods, tuned): (6, 2), (20, 10) and position iterations 0 give the trajectory of
#: (8, 3) to the last bit (one warm-started contact point against a kinematic plate is
#: solved in the first pass), one velocity iteration differs by 2.8e-8 x_s (float32
#: rounding). Box2D's tolerances (linear slop, polygon skin) are compile-time constants.
SETTINGS = SettingsSpace(
    Setting(
        "velocity_iterations",
        8,
        "velocity solver passes per step (Box2D has no default: its manual's 8)",
        low=1,
        high=100,
    ),
    Setting(
        "position_iterations",
        3,
        "position correction passes per step (Box2D has no default: its manual's 3)",
        low=0,
        high=100,
    ),
    Setting("warmStarting", True, "the contact solver starts from the last step's impulses"),
    Setting("continuousPhysics", True, "time of impact sub-steps against tunnelling"),
    Setting("subStepping", False, "one time-of-impact event per step (a debugging aid)"),
    Setting(
        "sleepingAllowed",
        True,
        "the block may sleep (Box2D stops an island slower than 0.01 m/s for 0.5 s)",
    ),
)

#: The ``"tuned"`` profile's changes to `SETTINGS`. Box2D puts an island to sleep when all
#: its bodies, the kinematic plate included, have moved slower than 0.01 m/s for 0.5 s,
#: and zeroes their velocities; the block wakes on the next step from rest, so friction
#: has to pull it back to the plate's speed in one step. Measured on
#: a stick on a slow plate (alpha 0.5, Omega 0.01: peak speed 6.9e-3 m/s) at dt = 1e-5: at
#: t = 0.4997 s the block's velocity drops to 0 and the friction jumps to 0.82 F_s for one
#: step (the stick needs 0.06 F_s there), and breaks the stick where the plate is faster
#: than F_s dt / m. The world's ``allowSleeping = False`` (``doSleep``) does not prevent it
#: in pybox2d 2.3.10 (measured: the same sleep at the same step); the body's
#: ``sleepingAllowed = False`` does. Warm starting, continuous physics and sub-stepping
#: keep their defaults (on, on, off): they do not enter a single resting contact.
TUNED_SETTINGS: dict[str, SettingValue] = {"sleepingAllowed": False}


def _box2d() -> Any:
    """The Box2D module, imported without the three DeprecationWarnings its SWIG layer
    raises at import on Python 3.11+ ("builtin type SwigPyPacked has no __module__
    attribute", and the same for SwigPyObject and swigvarlink): a warning of the engine's
    build, not of a run, that would otherwise show in a user's test or warning output."""
    if "Box2D" in sys.modules:
        return sys.modules["Box2D"]
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", r"builtin type \w+ has no __module__", DeprecationWarning)
        import Box2D
    return Box2D


#: The settings that are `b2World` attributes.
_WORLD_SETTINGS = ("warmStarting", "continuousPhysics", "subStepping")


def _iterations(spec: RunSpec) -> tuple[int, int]:
    """The velocity and position iterations ``World.Step`` takes in this run."""
    settings = spec.settings
    return int(settings["velocity_iterations"]), int(settings["position_iterations"])


@dataclass
class Box2DModel:
    """The built world, its two bodies and which side of the contact the block is on."""

    world: Any
    plate: Any
    block: Any
    #: +1 when the block is the contact's body B (Box2D's impulses act on B as given),
    #: -1 when it is body A, times the sign of the contact normal's y component.
    side: float


def build_model(spec: RunSpec) -> Box2DModel:
    """The plate, block and contact of ``spec.scenario`` in a fresh world.

    The world and block have ``spec.settings``; the plate is at x_b(0) moving with
    x_b'(0), the block at the run's start resting on it with the coefficient of
    ``spec.friction`` (the one a switch starts with). A zero-length step makes the contact
    (no time passes, nothing moves).

    Raises
    ------
    RuntimeError
        When the zero-length step does not make exactly one touching contact.
    """
    Box2D = _box2d()

    s = spec.scenario
    h = BLOCK_SIZE
    world = Box2D.b2World(gravity=(0.0, -s.gravity))
    for name in _WORLD_SETTINGS:
        setattr(world, name, spec.settings[name])
    # Wide enough that the block stays over the plate however far the plate moves.
    width = 4.0 * (s.amplitude + 20.0 * s.x_s) + 4.0 * h
    plate = world.CreateKinematicBody(position=(float(s.plate_position(0.0)), -h / 2))
    plate.linearVelocity = (float(s.plate_velocity(0.0)), 0.0)
    plate.CreatePolygonFixture(box=(width / 2, h / 2), friction=spec.mu_start)
    # Both polygons have a skin of b2_polygonRadius: the block rests where the skins touch.
    skin = 2.0 * Box2D.b2_polygonRadius
    block = world.CreateDynamicBody(position=(spec.x0, h / 2 + skin), fixedRotation=True)
    block.CreatePolygonFixture(box=(h / 2, h / 2), density=s.mass / h**2, friction=spec.mu_start)
    block.linearVelocity = (spec.v0, 0.0)
    block.sleepingAllowed = spec.settings["sleepingAllowed"]
    world.Step(0.0, *_iterations(spec))
    contacts = world.contacts
    if len(contacts) != 1 or not contacts[0].touching:
        raise RuntimeError(f"expected one touching plate-block contact, got {len(contacts)}")
    contact = contacts[0]
    on_b = 1.0 if contact.fixtureB.body.type == Box2D.b2_dynamicBody else -1.0
    normal_y = float(contact.worldManifold.normal[1])
    return Box2DModel(world, plate, block, on_b * np.sign(normal_y))


class Box2DEngine(Engine):
    """The wiper system in Box2D 2.3 (pybox2d): contact friction on a kinematic plate."""

    name = "box2d"
    package = "Box2D"
    distribution = "box2d"
    settings_space = SETTINGS
    tuned_settings = TUNED_SETTINGS
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static", "switch"),
        normal_force=True,
        stick_flag=False,
        notes=(
            "A 2-D engine with one friction coefficient per contact (Box2D mixes the "
            "fixtures' as sqrt(mu_A mu_B)); mu_s != mu_k only by setting contact.friction "
            "between steps ('switch'). Single precision throughout (mass, positions, "
            "impulses): the plate's position is ~3e-6 x_s off x_b. The default profile "
            "lets the island sleep, which zeroes the block's velocity on a plate slower "
            "than 0.01 m/s. No stick flag: friction is the contact impulse / dt."
        ),
    )

    @contextmanager
    def _bare_loop(self, spec: RunSpec) -> Iterator[Callable[[], None]]:
        """Bare Box2D on this adapter's model: the same model, start and plate drive as
        `simulate`, stepped by the loop a Box2D user writes (plate velocity, spring and
        load force, ``World.Step``); nothing is recorded, no coefficient is switched."""
        s, dt = spec.scenario, spec.dt
        model = build_model(spec)
        t = np.arange(spec.steps + 1, dtype=np.float64) * dt
        plate_v = (np.diff(s.plate_position(t)) / dt).tolist()

        def loop() -> None:
            plate, block, step = model.plate, model.block, model.world.Step
            k, load, (vel_it, pos_it) = s.stiffness, s.load, _iterations(spec)
            for v_plate in plate_v:
                plate.linearVelocity = (v_plate, 0.0)
                block.ApplyForceToCenter((-k * block.position[0], -load), True)
                step(dt, vel_it, pos_it)

        yield loop

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _Box2DStepper(spec, meta)


class _Box2DStepper(Stepper):
    """A Box2D run in progress: the world, the switch's state and the samples so far.

    The block's x and v before the next step, the plate velocity of the last step and
    the coefficient in force carry over from one `advance` to the next, so a run advanced
    in chunks takes the one-shot run's steps in its order.
    """

    def __init__(self, spec: RunSpec, meta: dict[str, Any]) -> None:
        s = spec.scenario
        self.spec, self.meta = spec, meta
        self.model = build_model(spec)
        self.rule = explicit_spring_switch(spec) if spec.friction == "switch" else None
        self.mu, self.switches = spec.mu_start, 0
        self.x, self.v, self.s_prev = spec.x0, spec.v0, float(s.plate_velocity(0.0))
        #: Recorded intervals taken so far.
        self.records = 0
        # One row per sample: x, v, x_b, v_b, and friction, normal (the start's: the first
        # recorded step's, filled in by `trajectory`).
        self.rows = [(spec.x0, spec.v0, float(s.plate_position(0.0)), self.s_prev)]
        self.forces: list[tuple[float, float]] = []
        #: Where the contact was found lost (a failed run), or "" while it holds.
        self.lost = ""

    def advance(self, records: int) -> None:
        spec = self.spec
        s, dt, every = spec.scenario, spec.dt, spec.record_every
        first = self.records * every  # steps taken so far
        t = np.arange(first, records * every + 1, dtype=np.float64) * dt
        plate_v = (np.diff(s.plate_position(t)) / dt).tolist()

        model = self.model
        world, plate, block = model.world, model.plate, model.block
        step, (vel_it, pos_it) = world.Step, _iterations(spec)
        k, load, rule = s.stiffness, s.load, self.rule
        mu, switches = self.mu, self.switches
        x, v, s_prev = self.x, self.v, self.s_prev
        rows, forces = self.rows, self.forces
        for r in range(self.records + 1, records + 1):
            for i in range((r - 1) * every - first, r * every - first):
                s_i = plate_v[i]
                if rule is not None:
                    mu_next = rule(x, v, s_i, s_prev)
                    if mu_next != mu:
                        for contact in world.contacts:
                            contact.friction = mu_next
                        mu, switches = mu_next, switches + 1
                    s_prev = s_i
                plate.linearVelocity = (s_i, 0.0)
                block.ApplyForceToCenter((-k * x, -load), True)
                step(dt, vel_it, pos_it)
                x = block.position[0]
                if rule is not None:  # the constant modes need v only where they record
                    v = block.linearVelocity[0]
            v = block.linearVelocity[0]
            contacts = world.contacts
            if len(contacts) != 1 or not contacts[0].touching:
                t_lost = float(t[r * every - first])
                self.meta["contact_lost_at"] = t_lost
                self.lost = f"contact lost at t = {t_lost:.6g} s"
                break
            points = contacts[0].manifold.points
            tangent = sum(point.tangentImpulse for point in points)
            normal = sum(point.normalImpulse for point in points)
            rows.append((x, v, plate.position[0], plate.linearVelocity[0]))
            forces.append((model.side * tangent / dt, abs(normal) / dt))
            self.records = r
        self.mu, self.switches = mu, switches
        self.x, self.v, self.s_prev = x, v, s_prev

    def trajectory(self) -> Trajectory:
        spec, meta = self.spec, self.meta
        s, every = spec.scenario, spec.record_every
        if self.lost:
            return Trajectory.failed(s, self.lost, meta=meta)
        t = np.arange(0, self.records * every + 1, every, dtype=np.float64) * spec.dt
        # The start has no step yet: it repeats the forces of the first recorded step.
        rec = np.vstack([np.array(self.rows).T, np.array(self.forces[:1] + self.forces).T])
        note_plate_tracking(meta, s, rec[2], s.plate_position(t))
        # the iterations are the run's (Box2D keeps none); the switches read back
        world = self.model.world
        meta["settings"] = {
            **spec.settings,
            **{name: bool(getattr(world, name)) for name in _WORLD_SETTINGS},
            "sleepingAllowed": bool(self.model.block.sleepingAllowed),
        }
        if self.rule is not None:
            meta["coefficient_switches"] = self.switches
        return Trajectory(
            scenario=s,
            t=t,
            x=rec[0].copy(),
            v=rec[1].copy(),
            x_b=rec[2].copy(),
            v_b=rec[3].copy(),
            friction=rec[4].copy(),
            normal=rec[5].copy(),
            meta=meta,
        )
