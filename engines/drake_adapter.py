"""Drake adapters: the wiper block on an actuated plate, point contact, two time models.

The model (SI units, x along the plate, z up, plate top at z = 0), one `MultibodyPlant`:

- the plate is a heavy body (`PLATE_MASS_RATIO` block masses) on a prismatic-x joint from
  the world, driven by a joint actuator: a PD servo on x_b(t), x_b'(t) plus the
  feedforward M x_b''(t). All three come from Drake's `Sine` source (exact derivatives),
  the servo is Drake's `PidController` (no integral term): the whole drive is C++ systems;
- the block (mass m, a sphere of radius `SPHERE_RADIUS`) sits on a massless carriage:
  a prismatic-x joint from the world carries the spring (`PrismaticSpring`, stiffness k,
  rest at x = 0: the spring acts on the block's absolute position), a prismatic-z joint
  on the carriage gives the block its normal freedom, and an actuator on it applies the
  load P downwards (gravity adds m g). The block cannot rotate;
- contact is Drake's compliant point contact between the sphere and a plate box (the
  geometries carry no hydroelastic properties, so Drake's default contact model,
  hydroelastic with fallback, falls back to point contact: measured the same run as
  ``"point"``, bit for bit); the block starts at the penetration where the contact
  carries N = m g + P at rest, so nothing rings at t = 0.

Two variants:

- ``drake-continuous``: ``time_step = 0``. Contact forces are a function of the state
  (Hunt-Crossley normal force, a regularised Stribeck friction) integrated by Drake's
  error-controlled integrators. Drake's Stribeck curve is mu(s) = mu_s step5(s) for the
  slip speed s = |v_rel| / v_s below the stiction tolerance v_s, a smooth descent from
  mu_s to mu_k for 1 <= s <= 3 and mu_k beyond (step5 is the quintic smoothstep; the
  stick law was measured to follow it, see `test_drake_adapter.py`). So mu_s != mu_k is
  native (``"native"``), but a "stick" is a creep at the slip speed that carries the
  needed friction: |v_rel| = v_s step5^-1(|f| / F_s), up to v_s. And the law is the
  *classic* Coulomb law, not the paper's: the curve depends on the slip speed alone, so a
  block that comes to rest gets mu_s whatever it was doing, and sticks where the force
  needed lies within F_s. The paper's law (eq. 15) sticks at the end of a slide only
  within F_k and reverses where F_k < |f| <= F_s; in such cases drake-continuous departs
  from the reference by the two laws' difference, whatever its settings (measured on the
  suite's stick-slip case, alpha 3, Omega 0.4, 4 periods: 0.156 x_s from the paper's law,
  1.0e-3 x_s from an event-located classic-law integrator; integrator accuracy 1e-8 and
  1e-9 give the same 0.156).
- ``drake-discrete``: ``time_step = dt``. Friction is a velocity-level constraint in the
  discrete contact solver; Drake's discrete models use the dynamic coefficient only, so
  mu_s != mu_k cannot be represented (``"static"`` sets the dynamic coefficient to mu_s).

Samples are taken every dt (``Simulator.AdvanceTo(k dt)`` for every k, whatever
``record_every`` is, so a thinned run is the same run). The friction and normal force are
the tangential and normal components of the point-pair contact force on the block from
the plant's contact results (in discrete mode: those of the step that ended at the
sample; the sample at t = 0 reports the rest load and no friction).

Settings (`CONTINUOUS_SETTINGS`, `DISCRETE_SETTINGS`) are fields of Drake's own
`MultibodyPlantConfig` and, for the continuous variant, of its `SimulatorConfig`, with
their names and defaults, set by the plant's setters and `ApplySimulatorConfig`.
"""

from __future__ import annotations

import re
from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from reference import Scenario, Trajectory

from .base import Capabilities, Engine, RunSpec, Stepper, note_plate_tracking
from .settings import Setting, SettingsSpace, SettingValue

__all__ = [
    "CONTINUOUS_SETTINGS",
    "CONTINUOUS_TUNED",
    "DISCRETE_SETTINGS",
    "DISCRETE_TUNED",
    "DrakeContinuous",
    "DrakeDiscrete",
]

FloatArray = NDArray[np.float64]

#: Plate mass over block mass: the block's reaction (<= F_s = 0.42 N) barely moves it.
PLATE_MASS_RATIO = 1e4
#: Plate servo bandwidth times dt (critically damped PD). The feedforward carries the
#: motion; the servo only corrects the reaction and the integration error. 0.2 keeps the
#: explicit discrete update stable (semi-implicit Euler: up to ~1); measured tracking
#: max|x_plate - x_b| ~1e-7 x_s (continuous, RK3) on the stick-slip case at dt = 1e-5.
PLATE_BANDWIDTH_DT = 0.2
#: Block sphere radius and plate box half sizes [m]. Point contact between a sphere and a
#: box: one contact point under the sphere's centre, the normal along z; with the block's
#: rotation locked the sizes do not enter the dynamics.
SPHERE_RADIUS = 5e-3
PLATE_HALF_Y_Z = (0.05, 0.05)
#: Penetration [m] at which the rest load is probed (continuous contact force is linear in
#: the penetration at rest, so one probe gives the rest penetration exactly).
PROBE_DEPTH = 1e-6
#: `SimulatorConfig`'s integration schemes (`GetIntegrationSchemes`) but ``"cenic"``, which
#: refuses this model (it needs every body to have mass; the block's carriage has none).
INTEGRATION_SCHEMES = (
    "bogacki_shampine3",
    "explicit_euler",
    "implicit_euler",
    "radau1",
    "radau3",
    "runge_kutta2",
    "runge_kutta3",
    "runge_kutta5",
    "semi_explicit_euler",
    "velocity_implicit_euler",
)

#: Settings both variants have (`MultibodyPlantConfig` fields).
STICTION_TOLERANCE = Setting(
    "stiction_tolerance",
    1e-4,
    "friction regularisation speed: continuous mode's Stribeck stiction speed v_s (a "
    "stick creeps below it; smaller is stiffer and slower); in discrete mode that of "
    "'tamsi' and 'lagged' ('sap' measured to ignore it); Drake accepts any speed > 0",
    unit="m/s",
    low=1e-8,
    high=1e-2,
    log=True,
)
PENETRATION_ALLOWANCE = Setting(
    "penetration_allowance",
    1e-3,
    "penetration the plant's default contact stiffness and dissipation are sized for "
    "(Drake accepts any length > 0)",
    unit="m",
    low=1e-8,
    high=1e-1,
    log=True,
)
CONTACT_MODEL = Setting(
    "contact_model",
    "hydroelastic_with_fallback",
    "contact model; the geometries have no hydroelastic properties, so both choices are "
    "point contact ('hydroelastic', which needs them, is not offered)",
    choices=("point", "hydroelastic_with_fallback"),
)

#: The ``drake-continuous`` settings: `MultibodyPlantConfig` and `SimulatorConfig` fields
#: with their defaults (`tests/test_drake_adapter.py` reads them back from fresh objects).
CONTINUOUS_SETTINGS = SettingsSpace(
    STICTION_TOLERANCE,
    Setting(
        "integration_scheme",
        "runge_kutta3",
        "the integrator (Drake's scheme names)",
        choices=INTEGRATION_SCHEMES,
    ),
    Setting(
        "accuracy",
        1e-4,
        "target accuracy of an error-controlled integrator (Drake accepts any > 0)",
        low=1e-10,
        high=1e-1,
        log=True,
    ),
    Setting(
        "use_error_control",
        True,
        "error-controlled steps; false: fixed steps of at most dt (the sampling)",
    ),
    PENETRATION_ALLOWANCE,
    CONTACT_MODEL,
)
#: The ``drake-continuous`` settings that are `SimulatorConfig` fields (the others are
#: `MultibodyPlantConfig`'s).
SIMULATOR_FIELDS = ("integration_scheme", "accuracy", "use_error_control")

#: The ``drake-discrete`` settings: `MultibodyPlantConfig` fields with their defaults.
DISCRETE_SETTINGS = SettingsSpace(
    Setting(
        "discrete_contact_approximation",
        "lagged",
        "the discrete contact model, and so the solver: 'tamsi' (the TAMSI solver) or one "
        "of SAP's approximations 'sap', 'similar', 'lagged'",
        choices=("tamsi", "sap", "similar", "lagged"),
    ),
    STICTION_TOLERANCE,
    PENETRATION_ALLOWANCE,
    CONTACT_MODEL,
    Setting(
        "sap_near_rigid_threshold",
        1.0,
        "SAP's near-rigid regime threshold (0 turns it off; Drake allows larger values, uncommon)",
        low=0.0,
        high=1.0,
    ),
)

#: ``drake-continuous`` ``"tuned"`` profile; measured on the suite's native-stick-slip case
#: (alpha 3, Omega 0.5, 2 periods, dt = 1e-5, max|x - x_ref| / x_s, this machine), where
#: the paper's law and Drake's classic one coincide (every slide end there needs more than
#: F_s to stick). Against Drake's own law the setting holds elsewhere too: 1.0e-3 x_s from
#: a classic-law integrator at alpha 3, Omega 0.4 over 4 periods, where the paper's law
#: differs by 0.156 x_s (see the module docstring).
#:
#: - v_s sets the error floor: 3.0e-3 at the default 1e-4 m/s (RK3 at 1e-6 .. 1e-7,
#:   Radau3 at 1e-8 agree), 7.4e-4 at 1e-5 m/s. The slip onset is late because the
#:   Stribeck peak mu_s sits at |v_rel| = v_s; the error shrinks about as sqrt(v_s).
#: - Smaller v_s makes the stick stiff (friction slope up to 1.9 F_s / v_s): RK3 needs
#:   ~220 k steps for 38 ms at v_s = 1e-5 (~600 s per simulated second); at 1e-6 it did not
#:   finish in 60 s. So v_s = 1e-5 is the cheapest setting below 1e-3 x_s.
#: - Accuracy at v_s = 1e-5: RK3 1e-6 loses the stick (3.9e-2), 1e-7 converged (7.4e-4;
#:   1e-8 7.5e-4). Implicit Euler 1e-6: 1.7e-2 in 17 k steps; Radau3 at 1e-6 did not
#:   finish in 3 min (Newton on the stiff stick). Explicit RK3 (the default scheme) at
#:   1e-7 is kept.
#: - Creep during a held stick (alpha 1.2, Omega 0.8, one period, max|x - x_plate|):
#:   1.03e-3, 1.03e-4, 1.03e-5 x_s at v_s = 1e-3, 1e-4, 1e-5 -- linear in v_s, zero mean.
#:   That period costs 650 k steps (28 s) at the tuned v_s: a stick is the stiffest phase.
#: - Contact stiffness 1e6 N/m, dissipation 1 s/m instead of the defaults: no change
#:   (8.3e-2 vs 8.4e-2 at default accuracy): the normal force stays N, so the defaults
#:   (sized by ``penetration_allowance``) stay; so does the contact model (both choices
#:   are point contact here, the same run bit for bit).
CONTINUOUS_TUNED: dict[str, SettingValue] = {"stiction_tolerance": 1e-5, "accuracy": 1e-7}
#: ``drake-discrete`` ``"tuned"`` profile; measured on the stick-slip case (2 periods,
#: dt = 1e-5, max|x - x_ref| / x_s against the reference with mu_s = mu_k, modes
#: ``"kinetic"`` / ``"static"``):
#:
#: - approximation (Drake's default is lagged, SAP solver): lagged 1.7e-3 / 1.2e-3,
#:   tamsi 1.7e-3 / 2.4e-4 at 2.5x the speed; sap 8.6e-2 / 1.8e-1 and similar
#:   4.6e-2 / 1.0e-1 kick the block off the plate at every slip (normal force up to 110 N
#:   against N = 0.70 N). TAMSI is kept.
#: - stiction tolerance (TAMSI regularises friction below it): 1e-4 (default) 1.7e-3 /
#:   2.4e-4, 1e-5 1.4e-3 / 1.7e-4, 1e-6 1.4e-3 / 1.7e-4: 1e-6 is kept.
#: - point contact stiffness 1e6 .. 1e8 N/m and dissipation 10 s/m (set on the geometries
#:   in place of the defaults ``penetration_allowance`` sizes): no change (to 3 digits):
#:   the normal force stays N (no normal motion couples in), so the defaults stay; so do
#:   the contact model (point contact either way) and ``sap_near_rigid_threshold`` (not
#:   used by TAMSI).
DISCRETE_TUNED: dict[str, SettingValue] = {
    "discrete_contact_approximation": "tamsi",
    "stiction_tolerance": 1e-6,
}
#: Steps of the rest settle of the discrete variant (the rest penetration is reached to
#: ~1e-8 relative within 1 ms of default contact dynamics: 100 steps at dt = 1e-5).
SETTLE_STEPS = 400


@dataclass
class _Model:
    """The built diagram and the plant handles a run reads and sets."""

    diagram: Any
    plant: Any
    plate_joint: Any
    x_joint: Any
    z_joint: Any
    block_index: Any


def _vec(*values: float) -> Any:
    """A float vector for pydrake (typed Any: the stubs' array annotations are stricter than
    numpy's own types)."""
    return np.array(values, dtype=np.float64)


def _friction(scenario: Scenario, mode: str) -> tuple[float, float]:
    """(static, dynamic) coefficients Drake gets for a friction mode."""
    if mode == "native":
        return scenario.mu_s, scenario.mu_k
    mu = scenario.mu_k if mode == "kinetic" else scenario.mu_s
    return mu, mu


def _config_name(member: Any) -> str:
    """The `MultibodyPlantConfig` string of a plant enum member: ``kHydroelasticWithFallback``
    is ``"hydroelastic_with_fallback"``, ``kTamsi`` is ``"tamsi"``."""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", member.name[1:]).lower()


def _member(enum: Any, name: str) -> Any:
    """The plant enum member of a `MultibodyPlantConfig` string (`_config_name`'s inverse)."""
    return getattr(enum, "k" + name.title().replace("_", ""))


def _build(
    scenario: Scenario,
    *,
    time_step: float,
    dt: float,
    friction: tuple[float, float],
    settings: Mapping[str, SettingValue],
) -> _Model:
    """The plant, plate drive and load of ``scenario`` in one diagram, the plant with the
    plant settings of ``settings`` (set by the plant's setters that `MultibodyPlantConfig`'s
    fields name: the config's own `AddMultibodyPlant` logs a deprecation warning for TAMSI
    that the setter does not)."""
    from pydrake.geometry import AddContactMaterial, Box, ProximityProperties, Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import (
        AddMultibodyPlantSceneGraph,
        ContactModel,
        CoulombFriction,
        DiscreteContactApproximation,
    )
    from pydrake.multibody.tree import (
        PrismaticJoint,
        PrismaticSpring,
        SpatialInertia,
        UnitInertia,
    )
    from pydrake.systems.controllers import PidController
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder, ConstantVectorSource, Gain, Multiplexer, Sine

    s = scenario
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step)
    plant.set_contact_model(_member(ContactModel, str(settings["contact_model"])))
    plant.set_stiction_tolerance(settings["stiction_tolerance"])
    plant.set_penetration_allowance(settings["penetration_allowance"])
    if "discrete_contact_approximation" in settings:
        approximation = str(settings["discrete_contact_approximation"])
        plant.set_discrete_contact_approximation(
            _member(DiscreteContactApproximation, approximation)
        )
        plant.set_sap_near_rigid_threshold(settings["sap_near_rigid_threshold"])
    mass = PLATE_MASS_RATIO * s.mass
    plate_instance = plant.AddModelInstance("plate")
    block_instance = plant.AddModelInstance("block")
    origin = _vec(0.0, 0.0, 0.0)
    plate = plant.AddRigidBody(
        "plate", plate_instance, SpatialInertia(mass, origin, UnitInertia(1.0, 1.0, 1.0))
    )
    carriage = plant.AddRigidBody(
        "carriage", block_instance, SpatialInertia(0.0, origin, UnitInertia(0.0, 0.0, 0.0))
    )
    # The rotational inertia never enters (no rotational freedom); a sphere's, for form.
    r2 = 0.4 * SPHERE_RADIUS**2
    block = plant.AddRigidBody(
        "block", block_instance, SpatialInertia(s.mass, origin, UnitInertia(r2, r2, r2))
    )
    x_axis, z_axis = _vec(1.0, 0.0, 0.0), _vec(0.0, 0.0, 1.0)
    world = plant.world_frame()
    plate_joint = plant.AddJoint(PrismaticJoint("plate_x", world, plate.body_frame(), x_axis))
    x_joint = plant.AddJoint(PrismaticJoint("block_x", world, carriage.body_frame(), x_axis))
    z_joint = plant.AddJoint(
        PrismaticJoint("block_z", carriage.body_frame(), block.body_frame(), z_axis)
    )
    plant.AddJointActuator("plate", plate_joint)
    plant.AddJointActuator("load", z_joint)
    plant.AddForceElement(PrismaticSpring(x_joint, 0.0, s.stiffness))

    def proximity() -> Any:
        props = ProximityProperties()
        AddContactMaterial(friction=CoulombFriction(*friction), properties=props)
        return props

    py, pz = PLATE_HALF_Y_Z
    px = 2.0 * s.amplitude + 20.0 * s.x_s + 1.0  # the plate's travel plus the block's
    plant.RegisterCollisionGeometry(
        plate,
        RigidTransform(_vec(0.0, 0.0, -pz)),
        Box(2 * px, 2 * py, 2 * pz),
        "plate",
        proximity(),
    )
    plant.RegisterCollisionGeometry(
        block,
        RigidTransform(_vec(0.0, 0.0, SPHERE_RADIUS)),
        Sphere(SPHERE_RADIUS),
        "block",
        proximity(),
    )
    plant.Finalize()

    sine = builder.AddSystem(Sine(s.amplitude, s.omega_b, 0.0, 1))
    desired = builder.AddSystem(Multiplexer([1, 1]))
    builder.Connect(sine.get_output_port(0), desired.get_input_port(0))
    builder.Connect(sine.get_output_port(1), desired.get_input_port(1))
    wc = PLATE_BANDWIDTH_DT / dt
    servo: Any = builder.AddSystem(
        PidController(_vec(mass * wc * wc), _vec(0.0), _vec(2.0 * mass * wc))
    )
    builder.Connect(
        plant.get_state_output_port(plate_instance), servo.get_input_port_estimated_state()
    )
    builder.Connect(desired.get_output_port(0), servo.get_input_port_desired_state())
    feedforward = builder.AddSystem(Gain(mass, 1))
    builder.Connect(sine.get_output_port(2), feedforward.get_input_port())
    drive = builder.AddSystem(Adder(2, 1))
    builder.Connect(servo.get_output_port_control(), drive.get_input_port(0))
    builder.Connect(feedforward.get_output_port(), drive.get_input_port(1))
    builder.Connect(drive.get_output_port(), plant.get_actuation_input_port(plate_instance))
    load = builder.AddSystem(ConstantVectorSource(_vec(-s.load)))
    builder.Connect(load.get_output_port(), plant.get_actuation_input_port(block_instance))
    return _Model(builder.Build(), plant, plate_joint, x_joint, z_joint, block.index())


def _contact_force(model: _Model, plant_context: Any) -> FloatArray:
    """The contact force on the block (world frame), zero when out of contact."""
    results = model.plant.get_contact_results_output_port().Eval(plant_context)
    if results.num_point_pair_contacts() == 0:
        return np.zeros(3)
    info = results.point_pair_contact_info(0)
    force = np.asarray(info.contact_force())  # applied on body B
    return force if info.bodyB_index() == model.block_index else -force


def _set_state(model: _Model, plant_context: Any, spec: RunSpec, z: float) -> None:
    """Plate on x_b(0) with x_b'(0), block at (x0, z) with (v0, 0)."""
    s = spec.scenario
    model.plate_joint.set_translation(plant_context, float(s.plate_position(0.0)))
    model.plate_joint.set_translation_rate(plant_context, float(s.plate_velocity(0.0)))
    model.x_joint.set_translation(plant_context, spec.x0)
    model.x_joint.set_translation_rate(plant_context, spec.v0)
    model.z_joint.set_translation(plant_context, z)
    model.z_joint.set_translation_rate(plant_context, 0.0)


def _plant_settings(plant: Any, spec: RunSpec) -> dict[str, SettingValue]:
    """The point's plant settings in force: read back from the plant where it has a getter
    (contact model, discrete approximation, SAP threshold), the point's values where Drake
    reads none back (stiction tolerance, penetration allowance)."""
    readers = {
        "contact_model": lambda: _config_name(plant.get_contact_model()),
        "discrete_contact_approximation": lambda: _config_name(
            plant.get_discrete_contact_approximation()
        ),
        "sap_near_rigid_threshold": plant.get_sap_near_rigid_threshold,
    }
    return {
        name: readers[name]() if name in readers else value
        for name, value in spec.settings.items()
        if name not in SIMULATOR_FIELDS
    }


class _DrakeEngine(Engine):
    """The run both variants share: build, start at rest on the contact, sample every dt."""

    package = "pydrake"
    distribution = "drake"

    #: Continuous (0) or discrete (dt) plant.
    discrete: ClassVar[bool]

    def _model(self, spec: RunSpec, scenario: Scenario | None = None) -> _Model:
        """The diagram for one run (of ``scenario`` in place of the run's, where given)."""
        return _build(
            spec.scenario if scenario is None else scenario,
            time_step=spec.dt if self.discrete else 0.0,
            dt=spec.dt,
            friction=_friction(spec.scenario, spec.friction),
            settings=spec.settings,
        )

    @abstractmethod
    def _rest_z(self, model: _Model, spec: RunSpec) -> float:
        """Block z at which the contact carries N at rest."""

    @abstractmethod
    def _configure(
        self, simulator: Any, model: _Model, spec: RunSpec, meta: dict[str, Any]
    ) -> None:
        """The simulator settings of ``spec.settings`` (and the settings in force, read back
        from the plant and the simulator where Drake reports them, into
        ``meta["settings"]``)."""

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _DrakeStepper(self, spec, meta)


class _DrakeStepper(Stepper):
    """A Drake run in progress: the simulator (its integrator state carried from call to
    call by `Simulator.AdvanceTo`) and the samples so far."""

    def __init__(self, engine: _DrakeEngine, spec: RunSpec, meta: dict[str, Any]) -> None:
        from pydrake.systems.analysis import Simulator

        self.engine, self.spec, self.meta = engine, spec, meta
        self.model = engine._model(spec)
        z0 = engine._rest_z(self.model, spec)
        self.simulator = Simulator(self.model.diagram)
        context = self.simulator.get_mutable_context()
        self.plant_context = self.model.plant.GetMyMutableContextFromRoot(context)
        _set_state(self.model, self.plant_context, spec, z0)
        engine._configure(self.simulator, self.model, spec, meta)
        self.simulator.Initialize()
        self.records = 0
        self.state: list[FloatArray] = []  # plate x, block x, block z, then their rates
        self.force: list[FloatArray] = []
        self._sample()
        if engine.discrete:
            self.force[0] = _vec(0.0, 0.0, spec.scenario.normal_force)  # no step has run yet

    def _sample(self) -> None:
        self.state.append(self.model.plant.GetPositionsAndVelocities(self.plant_context))
        self.force.append(_contact_force(self.model, self.plant_context))

    def advance(self, records: int) -> None:
        dt, every, advance = self.spec.dt, self.spec.record_every, self.simulator.AdvanceTo
        # every dt, whatever record_every is, so that a thinned run is the same run
        for k in range(self.records * every + 1, records * every + 1):
            advance(k * dt)
            if k % every == 0:
                self._sample()
        self.records = records

    def trajectory(self) -> Trajectory:
        if not self.engine.discrete:
            integrator = self.simulator.get_integrator()
            self.meta["integrator_steps"] = integrator.get_num_steps_taken()
        return _trajectory(self.spec, self.meta, np.array(self.state), np.array(self.force))


def _trajectory(
    spec: RunSpec, meta: dict[str, Any], state: FloatArray, force: FloatArray
) -> Trajectory:
    s = spec.scenario
    every = spec.record_every
    t = np.arange(0, (len(state) - 1) * every + 1, every, dtype=np.float64) * spec.dt
    note_plate_tracking(meta, s, state[:, 0], s.plate_position(t))
    normal = force[:, 2].copy()
    meta["normal_min"], meta["normal_max"] = float(normal.min()), float(normal.max())
    return Trajectory(
        s,
        t,
        state[:, 1].copy(),
        state[:, 4].copy(),
        state[:, 0].copy(),
        state[:, 3].copy(),
        force[:, 0].copy(),
        None,
        normal,
        None,
        meta=meta,
    )


class DrakeContinuous(_DrakeEngine):
    """Continuous plant (time_step = 0): Stribeck friction, error-controlled integration."""

    name = "drake-continuous"
    discrete = False
    settings_space = CONTINUOUS_SETTINGS
    tuned_settings = CONTINUOUS_TUNED
    capabilities = Capabilities(
        native_static_kinetic=True,
        friction_modes=("native", "kinetic", "static"),
        normal_force=True,
        stick_flag=False,
        notes=(
            "mu_s != mu_k natively (Stribeck curve over the stiction tolerance v_s), but "
            "with the classic Coulomb law: a block coming to rest gets mu_s, so where the "
            "paper's law reverses (F_k < force to stick <= F_s, eq. 15) Drake sticks, and its "
            "error there is the laws' difference, not its accuracy. A stick is a creep: the "
            "friction is a steep function of the slip speed below v_s, so a held block "
            "slides at |v_rel| = v_s step5^-1(|f| / F_s) <= v_s. Compliant "
            "point contact; the plate follows x_b through a PD servo with feedforward (not "
            "prescribed exactly). Slow: the stiff stick needs ~1e5 integrator steps per "
            "period at the tuned v_s = 1e-5 m/s."
        ),
    )

    def _rest_z(self, model: _Model, spec: RunSpec) -> float:
        """The compliant normal force is k times the penetration at rest: probe it once."""
        context = model.diagram.CreateDefaultContext()
        plant_context = model.plant.GetMyMutableContextFromRoot(context)
        _set_state(model, plant_context, spec, -PROBE_DEPTH)
        normal = _contact_force(model, plant_context)[2]
        return -PROBE_DEPTH * spec.scenario.normal_force / normal

    def _configure(
        self, simulator: Any, model: _Model, spec: RunSpec, meta: dict[str, Any]
    ) -> None:
        """`ApplySimulatorConfig` with the point's `SimulatorConfig` fields, where they are
        not the defaults: it replaces the integrator, and the new one lacks the initial
        step target (1e-4 s) of the one a new `Simulator` has (measured: the same run at
        dt <= 1e-4, another at dt = 4.8e-4), so the defaults keep a new user's integrator."""
        from pydrake.systems.analysis import (
            ApplySimulatorConfig,
            ExtractSimulatorConfig,
            SimulatorConfig,
        )

        config = {name: spec.settings[name] for name in SIMULATOR_FIELDS}
        if config != {name: CONTINUOUS_SETTINGS[name].default for name in SIMULATOR_FIELDS}:
            ApplySimulatorConfig(SimulatorConfig(**config), simulator)
        if simulator.get_integrator().get_fixed_step_mode():
            # Drake reads back no scheme of a fixed-step integrator (it aborts), no accuracy
            in_force: dict[str, Any] = {**config, "accuracy": None, "use_error_control": False}
        else:
            read = ExtractSimulatorConfig(simulator)
            in_force = {name: getattr(read, name) for name in SIMULATOR_FIELDS}
        in_force |= _plant_settings(model.plant, spec)
        meta["settings"] = {name: in_force[name] for name in spec.settings}


class DrakeDiscrete(_DrakeEngine):
    """Discrete plant (time_step = dt): friction as a constraint, dynamic coefficient only."""

    name = "drake-discrete"
    discrete = True
    settings_space = DISCRETE_SETTINGS
    tuned_settings = DISCRETE_TUNED
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static"),
        normal_force=True,
        stick_flag=False,
        notes=(
            "Discrete mode ignores the static coefficient: Drake's discrete contact solvers "
            'use the dynamic one only, so mu_s != mu_k is not represented ("static" sets '
            "the dynamic coefficient to mu_s). Compliant point contact; the plate follows "
            "x_b through a PD servo with feedforward (not prescribed exactly)."
        ),
    )

    def _rest_z(self, model: _Model, spec: RunSpec) -> float:
        """Settle the block on a plate at rest: the discrete contact force at rest depends on
        the solver, so the rest penetration is found by stepping, not probed."""
        from pydrake.systems.analysis import Simulator

        still_s = spec.scenario.replace(amplitude=0.0)
        still = self._model(spec, still_s)
        simulator = Simulator(still.diagram)
        plant_context = still.plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        rest = replace(spec, scenario=still_s, x0=0.0, v0=0.0, friction="kinetic", record_every=1)
        _set_state(still, plant_context, rest, 0.0)
        simulator.AdvanceTo(SETTLE_STEPS * spec.dt)
        return float(still.z_joint.get_translation(plant_context))

    def _configure(
        self, simulator: Any, model: _Model, spec: RunSpec, meta: dict[str, Any]
    ) -> None:
        meta["settings"] = _plant_settings(model.plant, spec)
        meta["discrete_contact_solver"] = _config_name(model.plant.get_discrete_contact_solver())
