"""Simbody (OpenSim 4.6) adapters: the wiper block on a plate with Simbody's two smooth
contact models, in double precision with an error-controlled integrator.

Both variants build an `opensim.Model` (y up, x along the plate) in which the block is a
body of mass m on a `PlanarJoint` (x, y and the rotation about z; the rotation is locked,
so the block cannot tip), the spring is a `SpringGeneralizedForce` -k x on the block's x
coordinate (rest length 0), and the load P a `PrescribedForce` -P along y. A run is
`Manager.integrate` to each step's end t = i dt in turn (one call per step of dt: the
error-controlled integrator takes as many internal steps inside it as its accuracy
needs, so dt is the sampling and the longest step, not a fixed step). The samples are
the integrator's state at those times, and the forces are the contact model's at that
state (exact for the sample, no momentum balance).

- ``simbody-hc``: the plate is a body on a `SliderJoint` whose coordinate is prescribed,
  x_b(t) = A sin(omega_b t) (`Sine` with ``setDefaultIsPrescribed``): it moves exactly on
  its path and drags the block through the contact. A `ContactSphere` on the block presses
  on a `ContactHalfSpace` fixed to the plate, under a `HuntCrossleyForce`: a compliant
  normal force k delta^1.5 (1 + 1.5 c delta') and Simbody's smooth friction, a function
  of the slip speed v: mu(v) = min(v / v_t, 1) (mu_d + 2 (mu_s - mu_d) / (1 + (v / v_t)^2))
  (static, dynamic, transition velocity v_t; viscous 0). There is no stick: a held block
  slides at the speed where mu(v) N is the friction it needs, up to ~v_t (a creep of
  ~v_t / 2 on average over a stick).
- ``simbody-ecf``: `ExponentialContactForce` (Simbody's exponential spring: an exponential
  normal force, and friction by a spring-damper to an anchor point on the plane that
  slides when the spring's force reaches mu N, with mu_s held until it slides and mu_k
  while sliding: a true static/kinetic law with an elastic stick). OpenSim accepts its
  contact plane only fixed in Ground, so the model is built in the plate's frame: the
  block's x coordinate is x - x_b(t), and the frame's acceleration is an inertial force
  -m x_b'' on the block, which with the spring's -k x_b(t) (the spring acts on the
  relative coordinate, -k (x - x_b), plus this) is one `PrescribedForce`
  (m omega_b^2 - k) A sin(omega_b t) along x. The plate is then exact by construction.

OpenSim logs each `Manager.integrate` at its ``Info`` level, to stdout and to an
``opensim.log`` file it opens in the working directory at its first message; its
process-wide `Logger` is switched ``Off`` where the adapters import OpenSim (`_opensim`:
the one engine-global setting they change, since setting a level back logs), so a run
prints and writes nothing.

Settings (`HC_SETTINGS`, `ECF_SETTINGS`): the ``"default"`` profile is OpenSim's defaults
(the `Manager`'s RungeKuttaMerson at Simbody's default accuracy 1e-3 -- the Manager sets
none; HuntCrossley's transition velocity 0.01 m/s; the exponential spring's parameters,
made for a person's foot on the floor) but for HuntCrossley's stiffness and dissipation,
which OpenSim leaves at 0 (no contact: the model must choose them); ``"tuned"`` the
changes of `HC_TUNED` and `ECF_TUNED`, each measured (their comments).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from reference import Scenario, Trajectory

from .base import Capabilities, Engine, RunSpec, Stepper, note_plate_tracking
from .settings import Setting, SettingsSpace, SettingValue

__all__ = [
    "ECF_SETTINGS",
    "ECF_TUNED",
    "HC_SETTINGS",
    "HC_TUNED",
    "INTEGRATOR_METHODS",
    "SimbodyExponential",
    "SimbodyHuntCrossley",
]

#: The block's sphere radius [m] (HuntCrossley): a wiper lip's scale. With the rotation
#: locked the radius enters only the normal stiffness.
SPHERE_RADIUS = 5e-3
#: Bracket [m] of the block's height search for the normal equilibrium (`_rest_height`).
_ECF_HEIGHT_BRACKET = (-1e-2, 1e-2)

#: The `Manager`'s integrators (`Manager.IntegratorMethod`'s names): every one takes an
#: accuracy here, and each gives a different run.
INTEGRATOR_METHODS = (
    "RungeKuttaMerson",
    "RungeKuttaFeldberg",
    "RungeKutta3",
    "RungeKutta2",
    "SemiExplicitEuler2",
    "Verlet",
    "CPodes",
    "ExplicitEuler",
)
#: The integrator's settings, the same in both variants. OpenSim's `Manager` makes a
#: RungeKuttaMerson and sets no accuracy: Simbody's integrators then use 1e-3 (and a
#: constraint tolerance a tenth of it).
_INTEGRATOR_SETTINGS = (
    Setting(
        "integrator_method",
        "RungeKuttaMerson",
        "the Manager's integrator (CPodes is implicit, the others explicit)",
        choices=INTEGRATOR_METHODS,
    ),
    Setting(
        "integrator_accuracy",
        1e-3,
        "the integrator's relative accuracy: it takes internal steps inside each dt until "
        "its error estimate is within it",
        low=1e-10,
        high=1e-1,
        log=True,
    ),
)

#: The settings an OpenSim user may change on the ``simbody-hc`` model. Defaults: a fresh
#: `HuntCrossleyForce`'s transition velocity, the Manager's integrator; the stiffness and
#: dissipation are the model's (OpenSim's 0 is no contact). OpenSim hands Simbody
#: E^(2/3), which Simbody halves between the two surfaces, so F = (4/3) sqrt(R)
#: (E^(2/3) / 2)^1.5 delta^1.5 (1 + 1.5 c delta'): E = 1e8 presses the sphere in by
#: 3.5e-5 m (0.017 x_s) under N = 0.70 N. Measured on the stick-slip case (tuned): the
#: normal force stays m g + P to 1e-12 with c = 0 and 2e-14 with c = 1; c = 0 / 1 / 10
#: give 5.77e-3 / 5.60e-3 / 5.78e-3 x_s and E = 1e7 / 1e9 (c = 1) 5.77e-3 / 5.76e-3:
#: neither matters much here, and neither is changed by the tuned profile.
HC_SETTINGS = SettingsSpace(
    Setting(
        "transition_velocity",
        0.01,
        "the slip speed at which the friction reaches mu_s N (below it the block creeps)",
        unit="m/s",
        low=1e-7,
        high=1.0,
        log=True,
    ),
    Setting(
        "stiffness",
        1e8,
        "the contact's Hertz stiffness E (OpenSim's default 0 is no contact; searched from "
        "1e6: at 1.7e5 the sphere sinks half its radius)",
        unit="N/m^2",
        low=1e6,
        high=1e11,
        log=True,
    ),
    Setting(
        "dissipation",
        1.0,
        "the contact's Hunt-Crossley dissipation c (OpenSim's default 0 is no damping)",
        unit="s/m",
        low=0.0,
        high=100.0,
    ),
    *_INTEGRATOR_SETTINGS,
)
#: ``simbody-hc`` ``"tuned"`` profile, its changes to `HC_SETTINGS`' defaults; measured on
#: the stick-slip case (2 periods, dt 1e-5, native), max |x - x_ref| / x_s: v_t 1e-2 /
#: 1e-3 / 1e-4 / 1e-5 m/s at OpenSim's default accuracy give 3.7e-2 / 8.3e-2 / 8.7e-2 /
#: 8.7e-2 (the smaller v_t, the stiffer the stick, and the default accuracy lets it ring);
#: at accuracy 1e-7, 3.7e-2 / 5.6e-3 / 5.4e-4 / 1.1e-2. A stick costs: the friction's slope
#: mu_s N / v_t makes a time constant m v_t / (mu_s N) (1.1e-6 s at v_t = 1e-3) that the
#: explicit integrator must resolve, so a held block integrates at 321 steps of dt a
#: second at v_t = 1e-3 and 52 at 1e-4 (1328 at OpenSim's 1e-2; the continuous-stick
#: case, loaded machine), and the creep is linear in v_t (6.1e-4 / 6.1e-5 x_s). v_t = 1e-3
#: is kept: 10 times OpenSim's default accuracy on the stick-slip case for 6 times less
#: than 1e-4 costs in a stick (``settings={"transition_velocity": 1e-4,
#: "integrator_accuracy": 1e-7}`` is the accurate one). (These notes called OpenSim's
#: default accuracy 1e-5; it is Simbody's 1e-3, and the figures "at the default" are at
#: 1e-3: the default profile's 3.7e-2 reproduces at 1e-3 in the tests.)
HC_TUNED: dict[str, SettingValue] = {"transition_velocity": 1e-3, "integrator_accuracy": 1e-7}

#: The settings an OpenSim user may change on the ``simbody-ecf`` model; the defaults are
#: a fresh `ExponentialContactForce`'s and the Manager's.
ECF_SETTINGS = SettingsSpace(
    Setting(
        "friction_elasticity",
        20000.0,
        "stiffness of the friction spring to the anchor point on the plane",
        unit="N/m",
        low=1e2,
        high=1e8,
        log=True,
    ),
    Setting(
        "friction_viscosity",
        282.842712474619,
        "damping of the friction spring (OpenSim's default is critical for 1 kg)",
        unit="N s/m",
        low=1e-3,
        high=1e5,
        log=True,
    ),
    Setting(
        "settle_velocity",
        0.01,
        "slip speed below which a sliding contact may settle to static",
        unit="m/s",
        low=1e-5,
        high=1.0,
        log=True,
    ),
    *_INTEGRATOR_SETTINGS,
)
#: ``simbody-ecf`` ``"tuned"`` profile, its changes to `ECF_SETTINGS`' defaults; measured on
#: the stick-slip case (2 periods, dt 1e-5, native), max |x - x_ref| / x_s: OpenSim's
#: defaults (friction elasticity 2e4 N/m, viscosity 282.8 N s/m -- critical for 1 kg, 46
#: times critical for the 0.47 g block --, Simbody's default accuracy 1e-3) give 1.26e-2;
#: accuracy 1e-7 alone 2.45e-2; the viscosity critical for the block, 2 sqrt(k_xy m),
#: 1.63e-2 (1.80e-2 at 1e-7); a stiffer anchor spring with critical viscosity at accuracy
#: 1e-7: k_xy 1e5 / 2e5 / 5e5 / 1e6 give 2.9e-3 / 1.4e-3 / 1.2e-3 / 3.8e-3 (2e5 at
#: accuracy 1e-6 / 1e-8: 3.8e-3 / 1.6e-3). The settle velocity stays at its 0.01 m/s:
#: 1e-3 gives 8.7e-2 and misses events, 0.1 gives 0.13. The viscosity below is
#: 2 sqrt(5e5 N/m x 4.7e-4 kg), critical for the wiper's block. (These notes called the
#: default accuracy 1e-5; it is Simbody's 1e-3, and "OpenSim's defaults" are at 1e-3: their
#: 1.26e-2 reproduces at 1e-3 in the tests.)
ECF_TUNED: dict[str, SettingValue] = {
    "friction_elasticity": 5e5,
    "friction_viscosity": 30.66,
    "integrator_accuracy": 1e-7,
}


def _opensim() -> Any:
    """The `opensim` module, its process-wide `Logger` switched ``Off``.

    OpenSim logs every `Manager.integrate` at its ``Info`` level to stdout and to an
    ``opensim.log`` it opens in the working directory at its first message. The level
    cannot be switched off for a run only: setting it back logs "Set log level to Info."
    (to both). So the first use switches it off for the process, and it stays off.
    """
    import opensim

    opensim.Logger.setLevel(opensim.Logger.Level_Off)
    return opensim


@dataclass
class _Model:
    """An OpenSim model ready to integrate, and how to read a sample off its state."""

    model: Any
    manager: Any
    state: Any
    #: The block's x and y coordinates (x relative to the plate for the ECF).
    x: Any
    y: Any
    #: The contact force element.
    contact: Any
    #: The plate's prescribed coordinate (HuntCrossley); None where the model is built in
    #: the plate's frame (the ECF: the block's x is then relative to the plate).
    plate: Any = None


def _block_on_planar_joint(model: Any, scenario: Scenario) -> tuple[Any, Any, Any]:
    """The block body on a `PlanarJoint` to Ground (rotation locked), its spring and load;
    returns the block body and its x and y coordinates."""
    opensim = _opensim()
    s = scenario
    # Rotation is locked: the inertia only has to be positive.
    block = opensim.Body("block", s.mass, opensim.Vec3(0), opensim.Inertia(1e-9, 1e-9, 1e-9))
    model.addBody(block)
    joint = opensim.PlanarJoint("planar", model.getGround(), block)
    model.addJoint(joint)
    rotation, x, y = (joint.upd_coordinates(i) for i in range(3))
    rotation.setDefaultLocked(True)
    spring = opensim.SpringGeneralizedForce(x.getName())
    spring.setStiffness(s.stiffness)
    spring.setRestLength(0.0)
    spring.setViscosity(0.0)
    model.addForce(spring)
    return block, x, y


def _manager(model: Any, state: Any, settings: Mapping[str, SettingValue]) -> Any:
    """A `Manager` with the integrator of ``settings`` started at ``state``."""
    opensim = _opensim()
    manager = opensim.Manager(model)
    manager.setIntegratorMethod(_integrator_method(settings["integrator_method"]))
    manager.setIntegratorAccuracy(settings["integrator_accuracy"])
    manager.initialize(state)
    return manager


def _integrator_method(name: SettingValue) -> int:
    """OpenSim's `Manager.IntegratorMethod` value of an integrator's name."""
    return int(getattr(_opensim().Manager, f"IntegratorMethod_{name}"))


def _integrator_in_force(manager: Any, settings: Mapping[str, SettingValue]) -> dict[str, Any]:
    """The integrator settings in force: the method read back from ``manager``; the
    accuracy as set (OpenSim's Python bindings do not expose the Manager's integrator)."""
    method = manager.getIntegratorMethod()
    name = next(n for n in INTEGRATOR_METHODS if _integrator_method(n) == method)
    return {"integrator_method": name, "integrator_accuracy": settings["integrator_accuracy"]}


class _SimbodyEngine(Engine):
    """What the two Simbody variants share: the run (`_SimbodyStepper`), the equilibrium
    height, the settings in force."""

    package = "opensim"
    distribution = "opensim"

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        model = self._build(spec)
        meta["settings"] = {
            **self._contact_in_force(model.contact),
            **_integrator_in_force(model.manager, spec.settings),
        }
        return _SimbodyStepper(spec, meta, model, self)

    @abstractmethod
    def _build(self, spec: RunSpec) -> _Model:
        """The variant's model of ``spec`` at its start (its contact from
        ``spec.settings``), its `Manager` initialised."""

    @abstractmethod
    def _contact_in_force(self, contact: Any) -> dict[str, float]:
        """The contact settings of the variant's space, read back from its force."""

    @abstractmethod
    def forces(self, model: _Model) -> tuple[float, float]:
        """Friction along x and normal force on the block [N] at the model's state."""

    @staticmethod
    def _rest_height(
        model: _Model, forces: Any, normal: float, bracket: tuple[float, float]
    ) -> float:
        """The block height where the contact's normal force is ``normal`` at rest (the
        normal force falls with height: bisection to double precision)."""
        lo, hi = bracket
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            model.y.setValue(model.state, mid)
            model.model.realizeDynamics(model.state)
            if forces(model)[1] > normal:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)


class _SimbodyStepper(Stepper):
    """A Simbody run in progress: the `Manager` integrating from its own state, one call to
    each step's end, and the samples so far."""

    def __init__(
        self, spec: RunSpec, meta: dict[str, Any], model: _Model, engine: _SimbodyEngine
    ) -> None:
        self.spec, self.meta, self.model, self.engine = spec, meta, model, engine
        self.records = 0
        s = spec.scenario
        friction, normal = engine.forces(model)
        x_b0, v_b0 = float(s.plate_position(0.0)), float(s.plate_velocity(0.0))
        #: x, v, x_b, v_b, friction, normal: a (6, samples) array per advance.
        self.rec = [np.array([[spec.x0], [spec.v0], [x_b0], [v_b0], [friction], [normal]])]

    def advance(self, records: int) -> None:
        s, dt, every = self.spec.scenario, self.spec.dt, self.spec.record_every
        model, engine = self.model, self.engine
        n_rec = records - self.records
        first = self.records * every
        rec = np.empty((6, n_rec))
        integrate, x = model.manager.integrate, model.x
        for r in range(n_rec):
            for i in range(first + r * every + 1, first + (r + 1) * every + 1):
                state = integrate(i * dt)
            t = i * dt
            model.state = state
            friction, normal = engine.forces(model)
            xr, vr = x.getValue(state), x.getSpeedValue(state)
            if model.plate is None:  # the plate's frame: the plate is x_b(t) itself
                x_b, v_b = float(s.plate_position(t)), float(s.plate_velocity(t))
                xr, vr = xr + x_b, vr + v_b
            else:
                x_b, v_b = model.plate.getValue(state), model.plate.getSpeedValue(state)
            rec[:, r] = (xr, vr, x_b, v_b, friction, normal)
        self.records = records
        self.rec.append(rec)

    def trajectory(self) -> Trajectory:
        spec, meta = self.spec, self.meta
        rec = np.concatenate(self.rec, axis=1)
        t = np.arange(0, self.records * spec.record_every + 1, spec.record_every, dtype=np.float64)
        t *= spec.dt
        note_plate_tracking(meta, spec.scenario, rec[2], spec.scenario.plate_position(t))
        meta["normal_min"], meta["normal_max"] = float(rec[5].min()), float(rec[5].max())
        return Trajectory(
            scenario=spec.scenario,
            t=t,
            x=rec[0],
            v=rec[1],
            x_b=rec[2],
            v_b=rec[3],
            friction=rec[4],
            normal=rec[5],
            meta=meta,
        )


def _coefficients(spec: RunSpec) -> tuple[float, float]:
    """(static, kinetic) of a run: mu_s, mu_k for ``"native"``, one coefficient else."""
    s = spec.scenario
    if spec.friction == "native":
        return s.mu_s, s.mu_k
    return spec.mu_start, spec.mu_start


class SimbodyHuntCrossley(_SimbodyEngine):
    """The wiper system in Simbody: a sphere on a half-space on a prescribed slider plate,
    HuntCrossley contact with its own static/dynamic friction."""

    name = "simbody-hc"
    settings_space = HC_SETTINGS
    tuned_settings = HC_TUNED
    capabilities = Capabilities(
        native_static_kinetic=True,
        friction_modes=("native", "kinetic", "static"),
        normal_force=True,
        stick_flag=False,
        notes=(
            "HuntCrossley friction is a smooth function of the slip speed (mu_s reached at "
            "the transition velocity v_t): there is no stick, a held block creeps at the "
            "speed (below v_t) where mu(v) N is the friction it needs; OpenSim's default "
            "v_t = 0.01 m/s creeps 6e-3 x_s in a stick and hides sticks from the event "
            "extraction; the tuned 1e-3 m/s needs integrator accuracy 1e-7 and ~10 "
            "integrator steps per dt in a stick. mu_s is granted at any speed below v_t "
            "(the classic law at a reversal, not eq. 15). Compliant Hunt-Crossley normal "
            "contact."
        ),
    )

    def forces(self, model: _Model) -> tuple[float, float]:
        model.model.realizeDynamics(model.state)
        values = model.contact.getRecordValues(model.state)
        # Records: the plate's force and torque, then the block's (force X, Y at 6, 7).
        return float(values.get(6)), float(values.get(7))

    def _build(self, spec: RunSpec) -> _Model:
        opensim = _opensim()
        s, settings = spec.scenario, spec.settings
        model = opensim.Model()
        model.setGravity(opensim.Vec3(0, -s.gravity, 0))
        plate = opensim.Body("plate", 1.0, opensim.Vec3(0), opensim.Inertia(1, 1, 1))
        model.addBody(plate)
        slider = opensim.SliderJoint("slider", model.getGround(), plate)
        model.addJoint(slider)
        plate_x = slider.updCoordinate()
        plate_x.setPrescribedFunction(opensim.Sine(s.amplitude, s.omega_b, 0.0, 0.0))
        plate_x.setDefaultIsPrescribed(True)
        block, x, y = _block_on_planar_joint(model, s)
        # The half-space's normal is its frame's -x: turned to +y, the plate's top at y = 0.
        floor = opensim.ContactHalfSpace(
            opensim.Vec3(0), opensim.Vec3(0, 0, -math.pi / 2), plate, "floor"
        )
        ball = opensim.ContactSphere(SPHERE_RADIUS, opensim.Vec3(0), block, "ball")
        model.addContactGeometry(floor)
        model.addContactGeometry(ball)
        contact = opensim.HuntCrossleyForce()
        contact.setStiffness(settings["stiffness"])
        contact.setDissipation(settings["dissipation"])
        mu_s, mu_k = _coefficients(spec)
        contact.setStaticFriction(mu_s)
        contact.setDynamicFriction(mu_k)
        contact.setViscousFriction(0.0)
        contact.setTransitionVelocity(settings["transition_velocity"])
        contact.addGeometry("floor")
        contact.addGeometry("ball")
        model.addForce(contact)
        _add_load(model, block, opensim.Constant(0.0), s)
        state = model.initSystem()
        built = _Model(model, None, state, x, y, contact, plate=plate_x)
        x.setValue(state, spec.x0)
        x.setSpeedValue(state, spec.v0)
        bracket = (SPHERE_RADIUS / 2, SPHERE_RADIUS)
        y.setValue(state, self._rest_height(built, self.forces, s.normal_force, bracket))
        y.setSpeedValue(state, 0.0)
        built.manager = _manager(model, state, settings)
        return built

    def _contact_in_force(self, contact: Any) -> dict[str, float]:
        return {
            "transition_velocity": float(contact.getTransitionVelocity()),
            "stiffness": float(contact.getStiffness()),
            "dissipation": float(contact.getDissipation()),
        }


def _add_load(model: Any, block: Any, along_x: Any, scenario: Scenario) -> None:
    """The load -P along y on the block, with ``along_x`` (an OpenSim `Function` of t)."""
    opensim = _opensim()
    load = opensim.PrescribedForce("load", block)
    load.setForceFunctions(along_x, opensim.Constant(-scenario.load), opensim.Constant(0.0))
    model.addForce(load)


class SimbodyExponential(_SimbodyEngine):
    """The wiper system in Simbody's exponential spring contact (`ExponentialContactForce`),
    built in the plate's frame."""

    name = "simbody-ecf"
    settings_space = ECF_SETTINGS
    tuned_settings = ECF_TUNED
    capabilities = Capabilities(
        native_static_kinetic=True,
        friction_modes=("native", "kinetic", "static"),
        normal_force=True,
        stick_flag=False,
        notes=(
            "Static/kinetic friction through an elastic anchor: a stick is a stiff "
            "spring-damper to a point on the plane, so the held block moves by its "
            "force / elasticity. OpenSim accepts the contact plane only fixed in Ground: "
            "the model is built in the plate's frame with the inertial force -m x_b'' "
            "added. Exponential (not Hertzian) normal force."
        ),
    )

    def forces(self, model: _Model) -> tuple[float, float]:
        model.model.realizeDynamics(model.state)
        contact, state = model.contact, model.state
        return float(contact.getFrictionForce(state).get(0)), float(
            contact.getNormalForce(state).get(1)
        )

    def _build(self, spec: RunSpec) -> _Model:
        opensim = _opensim()
        s, settings = spec.scenario, spec.settings
        model = opensim.Model()
        model.setGravity(opensim.Vec3(0, -s.gravity, 0))
        block, x, y = _block_on_planar_joint(model, s)
        # The contact plane's normal is its frame's z: turned to Ground's +y.
        plane = opensim.Transform(
            opensim.Rotation(-math.pi / 2, opensim.CoordinateAxis(0)), opensim.Vec3(0)
        )
        contact = opensim.ExponentialContactForce(plane, block, opensim.Vec3(0))
        mu_s, mu_k = _coefficients(spec)
        contact.setInitialMuStatic(mu_s)
        contact.setInitialMuKinetic(mu_k)
        contact.setFrictionElasticity(settings["friction_elasticity"])
        contact.setFrictionViscosity(settings["friction_viscosity"])
        contact.setSettleVelocity(settings["settle_velocity"])
        model.addForce(contact)
        # The plate frame's inertial force -m x_b'' and the part -k x_b of the spring's
        # -k x that the relative coordinate x - x_b leaves out.
        drive = opensim.Sine((s.mass * s.omega_b**2 - s.stiffness) * s.amplitude, s.omega_b, 0, 0)
        _add_load(model, block, drive, s)
        state = model.initSystem()
        built = _Model(model, None, state, x, y, contact)
        x.setValue(state, spec.x0 - float(s.plate_position(0.0)))
        x.setSpeedValue(state, spec.v0 - float(s.plate_velocity(0.0)))
        y.setValue(
            state, self._rest_height(built, self.forces, s.normal_force, _ECF_HEIGHT_BRACKET)
        )
        y.setSpeedValue(state, 0.0)
        contact.resetAnchorPoint(state)
        built.manager = _manager(model, state, settings)
        return built

    def _contact_in_force(self, contact: Any) -> dict[str, float]:
        return {
            "friction_elasticity": float(contact.getFrictionElasticity()),
            "friction_viscosity": float(contact.getFrictionViscosity()),
            "settle_velocity": float(contact.getSettleVelocity()),
        }
