"""PyBullet adapter: the wiper block resting on a velocity-driven plate, contact friction.

The model, in SI units (x along the plate, z up, plate top at z = 0), built in a private
``p.DIRECT`` physics client per run (disconnected at the end, so runs are independent and
deterministic):

- the plate is a Featherstone multibody: a base fixed to the world and one heavy box link
  (`PLATE_MASS_RATIO` block masses) on a prismatic x joint. Its velocity motor
  (``VELOCITY_CONTROL``, a maximum force far above what the plate needs) is given the
  secant (x_b(t + dt) - x_b(t)) / dt before every step. Bullet solves the motor row for
  the new joint velocity and then integrates the position with it, so the plate lands on
  x_b(t + dt): measured tracking error max |x_plate - x_b| = 3e-18 x_s (rounding) on the
  stick-slip case. It is a real dynamic body, so the contact sees its velocity and it drags
  the block through friction;
- the block is a second multibody: a fixed base, a massless link on a prismatic z joint
  and the block box (mass m) on a prismatic x joint, so it has exactly the paper's degree
  of freedom plus the normal one, and cannot tip. PyBullet gives every joint of a new
  multibody a velocity motor with target 0 that holds it (measured: a 1 kN force did not
  move a 1 kg link at dt = 1e-3), so both block motors are switched off (maximum force 0);
- gravity acts on the block, and the load P and the spring force -k x are applied as one
  external force each step (`applyExternalForce`; PyBullet clears it after the step).
  The explicit spring force is evaluated at the position before the step and Bullet's
  step is semi-implicit Euler (velocity first, then the position with the new velocity),
  which is symplectic and stable for omega_n dt < 2 (here 0.0065 at dt = 1e-5). Measured
  on a frictionless oscillation over 20 natural periods: amplitude kept to 4e-6, the
  phase error 3.5e-3 x_s is the scheme's first-order offset (omega_n dt / 2);
- friction is Bullet's contact friction (``lateralFriction``). Bullet multiplies the two
  bodies' coefficients (measured: 1.0 x 0.4, 0.5 x 0.8 and 2.0 x 0.2 all slide with
  |f| / N = 0.4 to 1e-12), so the plate's is 1 and the block's is the coefficient in force.

The block starts resting at its contact equilibrium: PyBullet lets a contact sink by the
contact slop (``m_linearSlop = 1e-5`` m, set by its physics server) before it pushes back,
so the block's z joint starts at -`CONTACT_SLOP`. Started at z = 0 it falls through the
slop for 11 steps at dt = 1e-5 with no normal (and no friction) force, then lands with a
normal force spike of 8.0 N (11 N); from the slop depth N = m g + P to 4e-12 relative
(measured in every step of the stick-slip case).

After a step the block's joint position is already the one consistent with its velocity
(no lag to correct, unlike Chipmunk): in a stick the block sits on the plate to rounding.
The reported plate state is the engine's own (joint position and velocity), so the
relative velocity in a stick is exactly 0. The friction force is read from the contact
points (`getContactPoints`: the two lateral friction forces along their directions, with
the sign flipped to give the force on the block; Bullet reports the force on the plate),
the normal force is the sum of the points' normal forces.

Settings (`SETTINGS`): the solver's (`setPhysicsEngineParameter`) and the links'
damping (`changeDynamics`), with PyBullet's names and a new client's values.

Friction modes: ``"kinetic"`` and ``"static"`` keep one coefficient. ``"switch"`` emulates
the paper's law (eqs. 1, 15) by switching the block's coefficient with
``changeDynamics(lateralFriction=...)`` before each step, with a predictive check of the
force needed to stick (`engines.base.explicit_spring_switch`). Bullet has no mu_s != mu_k
of its own.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from reference import Scenario, Trajectory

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
    "CONTACT_SLOP",
    "SETTINGS",
    "TUNED_SETTINGS",
    "BulletEngine",
    "BulletModel",
    "build_model",
]

#: Half size of the block's cube [m]. With no rotation and a flat contact the size does not
#: enter the dynamics; 1 cm is a wiper lip's scale.
BLOCK_HALF = 1e-2
#: Half thickness and half width of the plate [m].
PLATE_HALF_Y_Z = (0.05, 0.01)
#: Plate mass over block mass. Measured: 1e2, 1e4 and 1e6 give the same trajectories (the
#: motor row and the contact rows converge together); 1e4 keeps the plate heavy.
PLATE_MASS_RATIO = 1e4
#: The plate motor's maximum force over the largest force the plate needs (its inertia at
#: peak acceleration plus the static friction bound): the motor never saturates.
PLATE_FORCE_MARGIN = 1e3
#: PyBullet's contact slop [m] (`PhysicsServerCommandProcessor` sets ``m_linearSlop``; the
#: getter does not report it): the rest penetration of a resting contact, measured 1.0e-5.
CONTACT_SLOP = 1e-5

#: PyBullet's constraint solvers (``constraintSolverType``: the ``CONSTRAINT_SOLVER_*``
#: constants, by their lower-case suffix).
CONSTRAINT_SOLVERS = ("lcp_si", "lcp_pgs", "lcp_dantzig")
#: The links' velocity damping a new multibody has: btMultiBody's 0.04f, a float literal
#: (measured: changeDynamics with 0.04 changes the run, with float32(0.04) it does not).
MULTIBODY_DAMPING = 0.03999999910593033

#: The settings a PyBullet user may change on this model, with a new client's values:
#: numSolverIterations is read back (`getPhysicsEngineParameters`); the others are not
#: reported by PyBullet and are those its physics server sets (contactERP 0.08,
#: frictionERP 0.2, warmStartingFactor 0.1, the sequential-impulse solver, cone friction)
#: and btMultiBody's damping; setting each to its declared value gives a new client's run
#: bit for bit (the golden runs; measured where changing it shows: contactERP 0 and 0.8,
#: enableConeFriction 0, linearDamping 0.04 in double precision all change the run).
#: ``fixedTimeStep`` is the run's dt; erp (non-contact), solverResidualThreshold and
#: numSubSteps are not declared (no joint constraint here; the explicit spring force is
#: applied once per ``stepSimulation``, so sub-steps would break its timing).
SETTINGS = SettingsSpace(
    Setting("numSolverIterations", 50, "solver sweeps over the constraint rows", low=1, high=1000),
    Setting(
        "constraintSolverType",
        "lcp_si",
        "the constraint solver: sequential impulse, or an MLCP with PGS or Dantzig "
        "(measured: lcp_pgs diverges here, lcp_dantzig gives lcp_si's run)",
        choices=CONSTRAINT_SOLVERS,
    ),
    Setting("contactERP", 0.08, "contact error reduction per step", low=0.0, high=1.0),
    Setting("frictionERP", 0.2, "friction error reduction per step", low=0.0, high=1.0),
    Setting("enableConeFriction", True, "implicit cone friction (false: pyramid rows)"),
    Setting(
        "warmStartingFactor",
        0.1,
        "share of the last step's impulses to start from",
        low=0.0,
        high=1.0,
    ),
    Setting(
        "linearDamping",
        MULTIBODY_DAMPING,
        "every link's drag m v (d + d |v|), a term the paper's system lacks",
        low=0.0,
        high=1.0,
    ),
    Setting(
        "angularDamping",
        MULTIBODY_DAMPING,
        "every link's rotational drag (no effect here: the links cannot rotate)",
        low=0.0,
        high=1.0,
    ),
)
#: The settings given to `setPhysicsEngineParameter` (the others go to `changeDynamics`).
ENGINE_PARAMETERS = tuple(name for name in SETTINGS if not name.endswith("Damping"))

#: The ``"tuned"`` profile's changes to `SETTINGS`. Bullet's multibody damping is a drag
#: m v (d + d |v|) on every link, d = 0.04 by default, which the paper's system does not
#: have. Measured at dt = 1e-5: a frictionless spring oscillation loses 0.80 % of its
#: amplitude in 20 natural periods with the default, 4e-6 with 0; one coefficient
#: (eta = 1, where the engine's friction is the paper's law) errs 5.1e-4 x_s with the
#: default, 1.2e-5 x_s with 0. On the stick-slip case the switch's first-order error
#: dominates and the drag happens to cancel a little of it (1.22e-3 against 1.32e-3 x_s).
#: The angular damping goes with it (no effect: the links do not rotate).
#:
#: The solver settings keep their defaults. Measured on the stick-slip case (dt 1e-5 and
#: 1e-4) and the reversal case (dt 1e-5), every one of these gives the defaults'
#: trajectories to 1e-6 relative or better: numSolverIterations 1, 10, 50 (default), 100;
#: solverResidualThreshold 0 (default 1e-7); enableConeFriction 0 and 1; frictionERP 0
#: (default 0.2); contactERP and erp 0; warmStartingFactor 0 and 1 (default 0.1);
#: contactSlop 0 (block started at z = 0). One resting contact of constant normal force
#: against a motor-held plate is solved exactly in the first solver sweep; restitution
#: is 0 by default.
TUNED_SETTINGS: dict[str, SettingValue] = {"linearDamping": 0.0, "angularDamping": 0.0}


@contextmanager
def _silenced(fd: int) -> Iterator[None]:
    """File descriptor ``fd`` (1 or 2) points at /dev/null inside the block: for what
    PyBullet's C++ prints there (C's buffers are flushed there before it is restored)."""
    (sys.stdout if fd == 1 else sys.stderr).flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), fd)
            yield
            ctypes.CDLL(None).fflush(None)
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _pybullet() -> Any:
    """The pybullet module, imported with its "pybullet build time" banner silenced.

    The banner is a C ``printf`` to stderr at import, which would land in the middle of a
    CLI's progress bar; it goes to /dev/null (`_silenced`).
    """
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    with _silenced(2):
        import pybullet
    return pybullet


@dataclass
class BulletModel:
    """The connected physics client, the two multibodies a stepping loop needs and the
    plate motor's maximum force."""

    client: int
    plate: int
    block: int
    plate_max_force: float

    #: Link indices: the plate box, the block's z carrier and the block box.
    PLATE_LINK = 0
    BLOCK_Z = 0
    BLOCK_X = 1


def _plate_max_force(scenario: Scenario) -> float:
    inertia = PLATE_MASS_RATIO * scenario.mass * scenario.amplitude * scenario.omega_b**2
    return PLATE_FORCE_MARGIN * (inertia + scenario.F_s)


def _multibody(
    p: Any,
    client: int,
    masses: list[float],
    shapes: list[int],
    positions: list[list[float]],
    axes: list[list[float]],
) -> int:
    """A fixed-base multibody: a chain of prismatic links with the given masses, collision
    shapes (-1 for none), joint frame offsets and axes."""
    n = len(masses)
    return int(
        p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=-1,
            basePosition=[0.0, 0.0, 0.0],
            linkMasses=masses,
            linkCollisionShapeIndices=shapes,
            linkVisualShapeIndices=[-1] * n,
            linkPositions=positions,
            linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
            linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
            linkParentIndices=list(range(n)),
            linkJointTypes=[p.JOINT_PRISMATIC] * n,
            linkJointAxis=axes,
            physicsClientId=client,
        )
    )


def build_model(spec: RunSpec) -> BulletModel:
    """The plate and block of ``spec.scenario`` in a fresh ``DIRECT`` physics client.

    The client has ``spec.settings`` and ``fixedTimeStep = spec.dt``; the
    plate is at x_b(0) with velocity x_b'(0), the block at the run's start resting on it
    with the coefficient of ``spec.friction`` (the one a switch starts with). The caller
    owns the client and must disconnect it.
    """
    p = _pybullet()

    s = spec.scenario
    client = int(p.connect(p.DIRECT))
    kw = {"physicsClientId": client}
    p.setGravity(0.0, 0.0, -s.gravity, **kw)
    with _silenced(1):  # another solver than the default prints its name to stdout
        p.setPhysicsEngineParameter(fixedTimeStep=spec.dt, **_engine_parameters(p, spec), **kw)

    # Long enough that the block stays over the plate however far the plate moves.
    half_x = 2.0 * (s.amplitude + 20.0 * s.x_s) + 4.0 * BLOCK_HALF
    py, pz = PLATE_HALF_Y_Z
    plate_box = p.createCollisionShape(p.GEOM_BOX, halfExtents=[half_x, py, pz], **kw)
    plate = _multibody(
        p, client, [PLATE_MASS_RATIO * s.mass], [plate_box], [[0.0, 0.0, -pz]], [[1.0, 0.0, 0.0]]
    )
    block_box = p.createCollisionShape(p.GEOM_BOX, halfExtents=[BLOCK_HALF] * 3, **kw)
    block = _multibody(
        p,
        client,
        [0.0, s.mass],
        [-1, block_box],
        [[0.0, 0.0, 0.0], [0.0, 0.0, BLOCK_HALF]],
        [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
    )
    model = BulletModel(client, plate, block, _plate_max_force(s))

    p.changeDynamics(plate, model.PLATE_LINK, lateralFriction=1.0, **kw)  # product: block's rules
    p.changeDynamics(block, model.BLOCK_X, lateralFriction=spec.mu_start, **kw)
    for body, link in ((plate, model.PLATE_LINK), (block, model.BLOCK_Z), (block, model.BLOCK_X)):
        p.changeDynamics(body, link, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, **kw)
        p.changeDynamics(
            body,
            link,
            linearDamping=spec.settings["linearDamping"],
            angularDamping=spec.settings["angularDamping"],
            **kw,
        )
    for joint in (model.BLOCK_Z, model.BLOCK_X):  # the default motors would hold the block
        p.setJointMotorControl2(block, joint, p.VELOCITY_CONTROL, force=0.0, **kw)

    xb, vb = float(s.plate_position(0.0)), float(s.plate_velocity(0.0))
    p.resetJointState(plate, model.PLATE_LINK, xb, vb, **kw)
    p.resetJointState(block, model.BLOCK_Z, -CONTACT_SLOP, 0.0, **kw)
    p.resetJointState(block, model.BLOCK_X, spec.x0, spec.v0, **kw)
    return model


def _engine_parameters(p: Any, spec: RunSpec) -> dict[str, Any]:
    """The `setPhysicsEngineParameter` keywords of ``spec.settings`` (the solver by its
    constant, the flag as an integer)."""
    values: dict[str, Any] = {name: spec.settings[name] for name in ENGINE_PARAMETERS}
    solver = str(values["constraintSolverType"]).upper()
    values["constraintSolverType"] = getattr(p, f"CONSTRAINT_SOLVER_{solver}")
    values["enableConeFriction"] = int(values["enableConeFriction"])
    return values


def _contact_forces(p: Any, model: BulletModel) -> tuple[float, float, int]:
    """Friction on the block along x, normal force and number of contact points now."""
    friction = normal = 0.0
    points = p.getContactPoints(model.plate, model.block, physicsClientId=model.client)
    for point in points:
        # (.., 9 normalForce, 10 lateralFriction1, 11 its direction, 12, 13 the second):
        # the lateral forces are those on body A (the plate).
        friction -= point[10] * point[11][0] + point[12] * point[13][0]
        normal += point[9]
    return friction, normal, len(points)


class BulletEngine(Engine):
    """The wiper system in PyBullet (Bullet 3 multibodies): contact friction on a plate
    driven by a velocity motor."""

    name = "pybullet"
    package = "pybullet"
    distribution = "pybullet"
    settings_space = SETTINGS
    tuned_settings = TUNED_SETTINGS
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static", "switch"),
        normal_force=True,
        stick_flag=False,
        notes=(
            "Bullet has one friction coefficient per body (a contact uses their product); "
            "mu_s != mu_k only by emulation: 'switch' changes the block's lateralFriction "
            "between steps with a predictive check of the force needed to stick. No stick "
            "flag: the reported friction and normal force are the contact points' forces."
        ),
    )

    @contextmanager
    def _bare_loop(self, spec: RunSpec) -> Iterator[Callable[[], None]]:
        """Bare PyBullet on this adapter's model: the same model, start and plate drive as
        `simulate`, stepped by the loop a PyBullet user writes (plate motor target, spring
        and load force from the block's joint state, ``stepSimulation``); nothing is
        recorded, no coefficient is switched. The client is disconnected on exit."""
        p = _pybullet()

        s, dt = spec.scenario, spec.dt
        model = build_model(spec)
        try:
            t = np.arange(spec.steps + 1, dtype=np.float64) * dt
            plate_v = (np.diff(s.plate_position(t)) / dt).tolist()

            def loop() -> None:
                cid, plate, block = model.client, model.plate, model.block
                k, load, fmax = s.stiffness, s.load, model.plate_max_force
                x = spec.x0
                for v_plate in plate_v:
                    p.setJointMotorControl2(
                        plate,
                        0,
                        p.VELOCITY_CONTROL,
                        targetVelocity=v_plate,
                        force=fmax,
                        physicsClientId=cid,
                    )
                    p.applyExternalForce(
                        block,
                        1,
                        [-k * x, 0.0, -load],
                        [0.0, 0.0, 0.0],
                        p.LINK_FRAME,
                        physicsClientId=cid,
                    )
                    p.stepSimulation(physicsClientId=cid)
                    x = p.getJointState(block, 1, physicsClientId=cid)[0]

            yield loop
        finally:
            p.disconnect(physicsClientId=model.client)

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _BulletStepper(spec, meta)


class _BulletStepper(Stepper):
    """A PyBullet run in progress: the physics client, the switch's state, the samples so
    far. `close` disconnects the client."""

    def __init__(self, spec: RunSpec, meta: dict[str, Any]) -> None:
        self.p = _pybullet()
        self.spec, self.meta = spec, meta
        self.model = build_model(spec)
        s = spec.scenario
        self.records = 0
        self.rule = explicit_spring_switch(spec) if spec.friction == "switch" else None
        self.mu, self.switches = spec.mu_start, 0
        self.x, self.v, self.s_prev = spec.x0, spec.v0, float(s.plate_velocity(0.0))
        # x, v, x_b, v_b, friction, normal of each sample; the start's forces are the
        # first step's (filled in by `trajectory`)
        self.rec: list[list[float]] = [
            [spec.x0, spec.v0, float(s.plate_position(0.0)), float(s.plate_velocity(0.0)),
             0.0, 0.0]
        ]  # fmt: skip
        self.points_min = np.inf

    def advance(self, records: int) -> None:
        p, spec, model = self.p, self.spec, self.model
        s, dt, every = spec.scenario, spec.dt, spec.record_every
        first = self.records * every
        t = np.arange(first, records * every + 1, dtype=np.float64) * dt
        plate_v = (np.diff(s.plate_position(t)) / dt).tolist()

        cid, plate, block = model.client, model.plate, model.block
        bx, pl = model.BLOCK_X, model.PLATE_LINK
        k, load, fmax = s.stiffness, s.load, model.plate_max_force
        velocity_control, link_frame = p.VELOCITY_CONTROL, p.LINK_FRAME
        motor, push, step = p.setJointMotorControl2, p.applyExternalForce, p.stepSimulation
        joint_state, dynamics = p.getJointState, p.changeDynamics
        origin = [0.0, 0.0, 0.0]
        rule, mu, switches = self.rule, self.mu, self.switches
        x, v, s_prev = self.x, self.v, self.s_prev
        rec, points_min = self.rec, self.points_min
        for r in range(records - self.records):
            for i in range(r * every, (r + 1) * every):
                s_i = plate_v[i]
                if rule is not None:
                    mu_next = rule(x, v, s_i, s_prev)
                    if mu_next != mu:
                        dynamics(block, bx, lateralFriction=mu_next, physicsClientId=cid)
                        mu, switches = mu_next, switches + 1
                    s_prev = s_i
                motor(
                    plate, pl, velocity_control, targetVelocity=s_i, force=fmax, physicsClientId=cid
                )
                push(block, bx, [-k * x, 0.0, -load], origin, link_frame, physicsClientId=cid)
                step(physicsClientId=cid)
                x, v = joint_state(block, bx, physicsClientId=cid)[:2]
            xb, vb = joint_state(plate, pl, physicsClientId=cid)[:2]
            friction, normal, points = _contact_forces(p, model)
            rec.append([x, v, xb, vb, friction, normal])
            points_min = min(points_min, points)
        self.records, self.mu, self.switches = records, mu, switches
        self.x, self.v, self.s_prev, self.points_min = x, v, s_prev, points_min

    def trajectory(self) -> Trajectory:
        p, spec, meta = self.p, self.spec, self.meta
        s, every = spec.scenario, spec.record_every
        rec = np.array(self.rec).T  # x, v, x_b, v_b, friction, normal
        # The start has no step yet: it repeats the forces of the first recorded step.
        rec[4:, 0] = rec[4:, 1]
        t = np.arange(0, self.records * every + 1, every, dtype=np.float64) * spec.dt
        x_b, normal = rec[2], rec[5]
        note_plate_tracking(meta, s, x_b, s.plate_position(t))
        meta["normal_min"], meta["normal_max"] = float(normal.min()), float(normal.max())
        meta["contact_points_min"] = int(self.points_min)
        # PyBullet reads back only the iterations of these; the rest are the point's
        read = p.getPhysicsEngineParameters(physicsClientId=self.model.client)
        meta["settings"] = {**spec.settings, "numSolverIterations": read["numSolverIterations"]}
        if self.rule is not None:
            meta["coefficient_switches"] = self.switches
        return Trajectory(
            scenario=s,
            t=t,
            x=rec[0].copy(),
            v=rec[1].copy(),
            x_b=x_b.copy(),
            v_b=rec[3].copy(),
            friction=rec[4].copy(),
            normal=normal.copy(),
            meta=meta,
        )

    def close(self) -> None:
        self.p.disconnect(physicsClientId=self.model.client)
