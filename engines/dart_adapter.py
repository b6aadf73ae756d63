"""DART (dartpy 6.20) adapter: the wiper block resting on a velocity-driven plate.

The model, in SI units (x along the plate, y up, gravity (0, -g, 0), plate top at y = 0):

- the plate is a skeleton with a prismatic joint along x from the world whose actuator
  type is ``VELOCITY``: DART treats such a joint as kinematic (the contact impulses do not
  move it) and integrates its position with the commanded velocity. The command before
  every step is the secant (x_b(t + dt) - x_b(t)) / dt, so the plate lands on x_b at
  every step (measured tracking error max |x_plate - x_b| / x_s = 3e-18, rounding) and
  still drags the block through contact friction. ``SERVO`` (a velocity motor
  constraint) tracks to 2e-11 x_s, the same run otherwise; the plate's mass does not
  enter (measured: 1 kg and 1 t give the same trajectory bit for bit);
- the block is a skeleton on a `TranslationalJoint2D` in the XY plane (x and y
  translation, no rotation: the paper's block has one degree of freedom and must not
  tip), a box with collision resting on a box on the plate, pressed by gravity and the
  load P (a joint force on the y DoF, set before every step: `World.step` clears forces
  and commands after each step);
- the spring is -k x on the block's x DoF (rest position 0). ``"tuned"`` applies it as a
  joint force set before each step from the current position (setting ``spring =
  "force"``); ``"default"`` uses DART's own spring element
  (``setSpringStiffness``/``setRestPosition``, ``"joint"``), what a new user reaches for.
  DART integrates joint springs implicitly (the force acts at the position the step ends
  at, -k (x + dt v*)), which damps the oscillation numerically by
  zeta = k dt / (2 m omega_n) (3e-3 at dt = 1e-5: measured 3 % amplitude lost in two
  free natural periods, none with the applied force). On the stick-slip case at
  dt = 1e-5 that is 2.4e-2 x_s of error against 1.3e-3 x_s (1e-4: 0.20 against
  1.9e-2 x_s);
- friction is the contact's Coulomb friction. DART combines two shapes' coefficients
  with the *minimum* (measured with plate/block coefficients 0.5/0.4, 0.4/0.5, 2/0.4:
  the bound is 0.4 N every time; the source, ``ContactSurface.cpp``, takes
  ``std::min``), so both shapes get the coefficient in force. Its "primary"/"secondary"
  coefficients are two tangent *directions*, not static and kinetic: DART has one
  Coulomb coefficient, no mu_s != mu_k.

DART steps semi-implicit Euler: forces give the unconstrained velocity, the contact LCP
adds the impulses, positions are integrated with the new velocity. The position after a
step is therefore already the one its velocity leads to (no lag to correct, unlike
Chipmunk), and the reported friction and normal forces are the block's generalized
constraint forces (`Skeleton.getConstraintForces`: the contact impulses of the step / dt,
summed over the box's contact points) -- the friction on the x DoF, the normal force on
the y DoF. In a stick the friction equals the force needed to stick,
m (s - v*) / dt, to 5e-14 F_s (measured), and the normal force is m g + P to rounding.

Friction modes: ``"kinetic"`` and ``"static"`` keep one coefficient. ``"switch"``
emulates the paper's law (eqs. 1, 15) by switching both shapes' coefficient before each
step with a predictive check of the force needed to stick (see `_switch_rule`).

Measured (tuned, switch, dt = 1e-5): 1.3e-3 x_s on the stick-slip case over two periods
(1.9e-2 at dt = 1e-4), exactly 0 creep over 20 periods of continuous stick, the
reference's events kind for kind (also the 126 stick phases of the wiper period);
~8e4 steps/s through the adapter against ~1e5 for the bare loop (a shared machine: the
figures vary by 2x between runs). The stepping loop talks to the `DegreeOfFreedom`
handles: ~0.1 us a call against ~3 us for the same `Joint` methods.

Found in dartpy 6.20 and worked around (both are modelling findings):

- `TranslationalJoint2D.setZXPlane` (and ``setYZPlane``) report the new axes but the
  joint keeps moving in the XY plane (its relative Jacobian stays x, y); the model uses
  the XY plane with gravity along -y;
- the default primary LCP solver (Dantzig) fails on this model's contacts (with the
  fallback removed, no impulse is applied from the first step): the 2-D block has no z
  DoF, so the contacts' z friction rows are empty and the LCP matrix is singular (with a
  3-DoF `TranslationalJoint` block it solves). A default
  `World` then falls back silently to its secondary PGS solver, whose answer is exact
  here (friction at mu N to rounding, no creep); with the fallback removed the block
  falls through the plate. Both profiles keep this default (see `TUNED_SETTINGS`).

Not a setting: DART's contact error reduction (ERP), a static of ``ContactConstraint``
(global to the process, and not bound in dartpy 6.20).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from reference import Scenario, Trajectory

from .base import Capabilities, Engine, PaperLawSwitch, RunSpec, Stepper, note_plate_tracking
from .settings import Setting, SettingsSpace, SettingValue

__all__ = ["SETTINGS", "TUNED_SETTINGS", "DartEngine", "DartModel", "build_model"]

#: The ``lcp_solver`` choices by DART's type names of the primary and secondary solver.
_LCP_SOLVERS = {
    ("DantzigBoxedLcpSolver", "PgsBoxedLcpSolver"): "dantzig_pgs",
    ("PgsBoxedLcpSolver", None): "pgs",
}

#: Block size and plate thickness [m]. Without rotation and with a flat contact the sizes
#: do not enter the dynamics; 1 cm is a wiper lip's scale.
BLOCK_SIZE = 1e-2
#: Plate mass [kg]. The VELOCITY-actuated plate is kinematic, so its mass does not enter
#: (measured: 1 kg and 1000 kg give bit-identical runs); it only has to be positive.
PLATE_MASS = 1.0

#: The settings a dartpy user may change on this model, with a new `World`'s values (read
#: back in `tests/test_dart_adapter.py`) and, for the spring, DART's own joint spring.
SETTINGS = SettingsSpace(
    Setting(
        "spring",
        "joint",
        "the spring -k x: 'joint' (DART's joint spring, integrated implicitly) or 'force' "
        "(a joint force set before each step from the position)",
        choices=("joint", "force"),
    ),
    Setting(
        "lcp_solver",
        "dantzig_pgs",
        "the contacts' boxed LCP solvers: 'dantzig_pgs' (Dantzig, falling back to PGS "
        "where it fails: here every step) or 'pgs' alone (measured: the same run at "
        "dt = 1e-5, a failed one at 1e-4); Dantzig alone, which fails here, is not offered",
        choices=("dantzig_pgs", "pgs"),
    ),
    Setting(
        "pgs_max_iteration",
        30,
        "the PGS solver's iterations (PgsBoxedLcpSolverOption.mMaxIteration)",
        low=1,
        high=1000,
    ),
    Setting(
        "collision_detector",
        "fcl",
        "the collision detector (FCL with primitive shapes, DART's, ODE's or Bullet's)",
        choices=("fcl", "dart", "ode", "bullet"),
    ),
    Setting("split_impulse", False, "position correction by split impulses"),
    Setting("deactivation", True, "sleeping: bodies slower than DART's thresholds are put to rest"),
)

#: Settings of the ``"tuned"`` profile; ``"default"`` keeps `dart.simulation.World()`'s
#: and DART's joint spring. Only the spring model changes; every other option was measured
#: on the stick-slip case (switch, dt = 1e-5, 2 periods) and left at its default:
#:
#: - collision detector: FCL with primitive shapes (the default); DART's and ODE's
#:   detectors give bit-identical runs, FCL with mesh shapes is 1.5x slower, Bullet lets
#:   the block sink 1.5e-7 m and its normal force alternates between 0 and 2x (m g + P);
#: - LCP solver: Dantzig, falling back to PGS (the default). Dantzig fails here (see the
#:   module notes), so the default's numbers are PGS's. PGS as the only solver
#:   gives the same run at dt = 1e-5, 1.4x faster, but at dt = 1e-4 it reports failure
#:   from the first step and DART zeroes the impulses (the block falls through the plate;
#:   more iterations do not help); as the fallback its answer is taken. Dantzig alone
#:   drops the block at once. A 3-DoF `TranslationalJoint` block lets Dantzig solve
#:   (alone still 6e-2 x_s of error), but with the fallback the block sinks 4e-11 m, N
#:   varies by 5e-6 relative and the stick creeps 2e-8 x_s, against exactly 0 and the
#:   same 1.3e-3 x_s with the 2-D block;
#: - split impulse, the matrix-free contact solver: bit-identical (nothing penetrates:
#:   the block rests at y = h / 2 exactly);
#: - deactivation (sleeping, on by default): bit-identical, also over a full surface
#:   period of the paper's wiper case (1.4e5 steps, slow plate reversals).
TUNED_SETTINGS: dict[str, SettingValue] = {
    # The applied force -k x (symplectic Euler, energy-conserving) instead of DART's
    # implicit joint spring (numerically damped): 1.3e-3 against 2.4e-2 x_s at dt = 1e-5.
    "spring": "force",
}


@dataclass
class DartModel:
    """The built world and the joints and aspects a stepping loop needs."""

    world: Any
    plate_joint: Any
    block: Any
    block_joint: Any
    #: The block's and the plate's `DynamicsAspect` (both carry the coefficient in force).
    aspects: tuple[Any, Any]
    #: ``"force"`` (-k x applied before each step) or ``"joint"`` (DART's joint spring).
    spring: str
    #: The `DegreeOfFreedom` handles the loop talks to: the plate's, the block's x and y.
    dofs: tuple[Any, Any, Any]


def _box(body: Any, size: list[float], offset: list[float], mu: float) -> Any:
    """A box shape on ``body`` that collides, with friction coefficient ``mu``."""
    import dartpy as dart

    node = body.createShapeNode(dart.dynamics.BoxShape(size))
    node.setRelativeTranslation(offset)
    node.createCollisionAspect()
    aspect = node.createDynamicsAspect()
    aspect.setFrictionCoeff(mu)
    return aspect


def build_model(spec: RunSpec) -> DartModel:
    """The plate, block and spring of ``spec.scenario`` in a fresh world.

    The world has ``spec.settings`` (`_configure`), the block the state of the run's
    start and the coefficient of ``spec.friction`` (the one a switch starts with); the
    plate's velocity command and the load are left for the stepping loop to set.
    """
    import dartpy as dart

    s, h = spec.scenario, BLOCK_SIZE
    world = dart.simulation.World()
    world.setTimeStep(spec.dt)
    _configure(world, spec.settings)
    world.setGravity([0.0, -s.gravity, 0.0])

    plate = dart.dynamics.Skeleton("plate")
    plate_joint, plate_body = plate.createPrismaticJointAndBodyNodePair()
    plate_joint.setAxis([1.0, 0.0, 0.0])
    plate_joint.setActuatorType(dart.dynamics.ActuatorType.VELOCITY)
    plate_body.setMass(PLATE_MASS)
    # Wide enough that the block stays over the plate however far the plate moves.
    width = 4.0 * (s.amplitude + 20.0 * s.x_s) + 4.0 * h
    plate_aspect = _box(plate_body, [width, h, 10 * h], [0.0, -h / 2, 0.0], spec.mu_start)
    plate_joint.setPosition(0, float(s.plate_position(0.0)))
    plate_joint.setVelocity(0, float(s.plate_velocity(0.0)))

    block = dart.dynamics.Skeleton("block")
    block_joint, block_body = block.createTranslationalJoint2DAndBodyNodePair()
    block_joint.setXYPlane()  # DoF 0 = x, DoF 1 = y (the only plane that works, see above)
    block_body.setMass(s.mass)
    block_aspect = _box(block_body, [h, h, h], [0.0, 0.0, 0.0], spec.mu_start)
    block_joint.setPositions([spec.x0, h / 2])
    block_joint.setVelocities([spec.v0, 0.0])
    spring = str(spec.settings["spring"])
    if spring == "joint":
        block_joint.setSpringStiffness(0, s.stiffness)
        block_joint.setRestPosition(0, 0.0)

    world.addSkeleton(plate)
    world.addSkeleton(block)
    dofs = (plate.getDof(0), block.getDof(0), block.getDof(1))
    aspects = (block_aspect, plate_aspect)
    return DartModel(world, plate_joint, block, block_joint, aspects, spring, dofs)


def _configure(world: Any, settings: Mapping[str, SettingValue]) -> None:
    """Give a new ``world`` the solver settings of ``settings``. A new world has Dantzig
    with a PGS fallback; for PGS alone its PGS solver becomes the primary one (dartpy 6.20
    binds no constructor of either)."""
    import dartpy as dart

    solver = world.getConstraintSolver()
    pgs = solver.getSecondaryBoxedLcpSolver()
    pgs.setOption(dart.constraint.PgsBoxedLcpSolverOption(settings["pgs_max_iteration"]))
    if settings["lcp_solver"] == "pgs":
        solver.setSecondaryBoxedLcpSolver(None)
        solver.setBoxedLcpSolver(pgs)
    detector = str(settings["collision_detector"]).upper()
    world.setCollisionDetector(getattr(dart.simulation.CollisionDetectorType, detector))
    solver.setSplitImpulseEnabled(settings["split_impulse"])
    deactivation = world.getDeactivationOptions()
    deactivation.mEnabled = settings["deactivation"]
    world.setDeactivationOptions(deactivation)


def _unconstrained_velocity(spec: RunSpec, spring: str) -> Callable[[float, float], float]:
    """v*(x, v): the block's velocity after a step's forces, before the contact impulse.

    With the applied force, m (v* - v) = -dt k x. DART's joint spring acts at the end
    position, m (v* - v) = -dt k (x + dt v*). The contact impulse then acts on the mass m
    alone (in a stick the friction equals m (s - v*) / dt to 5e-14 F_s, measured for
    both).
    """
    m, k, dt = spec.scenario.mass, spec.scenario.stiffness, spec.dt
    if spring == "joint":
        implicit = m + dt * dt * k
        return lambda x, v: (m * v - dt * k * x) / implicit
    ratio = dt * k / m
    return lambda x, v: v - ratio * x


def _switch_rule(spec: RunSpec, spring: str) -> Callable[[float, float, float, float], float]:
    """The rule that picks the coefficient before each step (mode ``"switch"``).

    The decision is `PaperLawSwitch`'s, on what DART will do in the step: the spring and
    load are known forces and the plate velocity s is commanded, so the friction that
    keeps the block on the plate through the step is exactly F_need = m (s - v*) / dt (see
    `_unconstrained_velocity`), and the one that holds a stick through the next step, from
    the position x + s dt and velocity s this step ends with, is
    F_hold = m (s_next - v*(x + s dt, s)) / dt (eq. 15's m x_b'' + k x, discretised).

    Returns
    -------
    callable
        ``rule(x, v, s, s_next) -> mu``: the block's position and velocity before the
        step, the plate velocity of this step and of the next one.
    """
    m_dt, dt = spec.scenario.mass / spec.dt, spec.dt
    v_star = _unconstrained_velocity(spec, spring)
    law = PaperLawSwitch(spec)

    def rule(x: float, v: float, s: float, s_next: float) -> float:
        return law.coefficient(m_dt * (s - v_star(x, v)), m_dt * (s_next - v_star(x + s * dt, s)))

    return rule


def _plate_commands(scenario: Scenario, dt: float, first: int, count: int) -> list[float]:
    """Secant plate velocities of the ``count`` steps from step ``first`` on."""
    t = np.arange(first, first + count + 1, dtype=np.float64) * dt
    return (np.diff(scenario.plate_position(t)) / dt).tolist()


class DartEngine(Engine):
    """The wiper system in DART 6.20 (dartpy): contact friction on a velocity-driven plate."""

    name = "dart"
    package = "dartpy"
    distribution = "dartpy"
    settings_space = SETTINGS
    tuned_settings = TUNED_SETTINGS
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static", "switch"),
        normal_force=True,
        stick_flag=False,
        notes=(
            "DART has one Coulomb coefficient per shape (a contact uses the minimum; "
            "'primary'/'secondary' are tangent directions, not static/kinetic); "
            "mu_s != mu_k only by the emulated 'switch' (coefficient changed between "
            "steps by a predictive check of the paper's law). The plate's velocity is "
            "prescribed exactly (VELOCITY actuator). Friction and normal force are the "
            "block's generalized contact constraint forces. The Dantzig LCP solver fails "
            "on this 2-D model every step; DART's PGS fallback solves it. Default profile: "
            "DART's implicit joint spring (numerically damped); tuned: an applied -k x."
        ),
    )

    @contextmanager
    def _bare_loop(self, spec: RunSpec) -> Iterator[Callable[[], None]]:
        """Bare dartpy on this adapter's model: the same model, start and plate drive as
        `simulate`, stepped by the loop a dartpy user writes on the DoF handles (plate
        command, load, spring force for the tuned profile, `World.step`); nothing is read
        or recorded, no coefficient is switched."""
        s = spec.scenario
        model = build_model(spec)
        commands = _plate_commands(s, spec.dt, 0, spec.steps)

        def loop() -> None:
            (plate, block_x, block_y), step = model.dofs, model.world.step
            load, k, applied = -s.load, s.stiffness, model.spring == "force"
            for command in commands:
                plate.setCommand(command)
                block_y.setForce(load)
                if applied:
                    block_x.setForce(-k * block_x.getPosition())
                step()

        yield loop

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _DartStepper(spec, meta)


class _DartStepper(Stepper):
    """A DART run in progress: the world, the switch's state and the samples so far."""

    def __init__(self, spec: RunSpec, meta: dict[str, Any]) -> None:
        self.spec, self.meta = spec, meta
        self.model = build_model(spec)
        self.records = 0
        self.rule = _switch_rule(spec, self.model.spring) if spec.friction == "switch" else None
        self.mu, self.switches = spec.mu_start, 0
        plate = self.model.dofs[0]
        # x, v, x_plate, v_plate, friction, normal of each sample; the start's forces are
        # the first step's (filled in by `trajectory`)
        self.out = [[spec.x0, spec.v0, plate.getPosition(), plate.getVelocity(), 0.0, 0.0]]
        #: The first sample where DART's LCP solver failed (a failed run), or None.
        self.solver_failed_at: float | None = None

    def advance(self, records: int) -> None:
        spec, model = self.spec, self.model
        s, dt, every = spec.scenario, spec.dt, spec.record_every
        first, stop = self.records * every, records * every
        commands = _plate_commands(s, dt, first, stop - first + 1)  # one ahead for the rule

        (plate, block_x, block_y), block = model.dofs, model.block
        step, aspects = model.world.step, model.aspects
        load, k, applied = -s.load, s.stiffness, model.spring == "force"
        rule, mu, switches, out = self.rule, self.mu, self.switches, self.out
        x = out[-1][0]
        for r in range(records - self.records):
            for i in range(r * every, (r + 1) * every):
                if rule is not None:
                    mu_next = rule(x, block_x.getVelocity(), commands[i], commands[i + 1])
                    if mu_next != mu:
                        for aspect in aspects:
                            aspect.setFrictionCoeff(mu_next)
                        mu, switches = mu_next, switches + 1
                plate.setCommand(commands[i])
                block_y.setForce(load)
                if applied:
                    block_x.setForce(-k * x)
                step()
                x = block_x.getPosition()
            f_x, f_y = block.getConstraintForces().tolist()
            if f_y == 0.0 and self.solver_failed_at is None:
                # contacts found, no normal impulse: the solver failed and DART zeroed them
                if model.world.getLastCollisionResult().getNumContacts():
                    self.solver_failed_at = (self.records + r + 1) * every * dt
            out.append(
                [x, block_x.getVelocity(), plate.getPosition(), plate.getVelocity(), f_x, f_y]
            )
        self.records, self.mu, self.switches = records, mu, switches

    def trajectory(self) -> Trajectory:
        spec, meta, model = self.spec, self.meta, self.model
        s, every = spec.scenario, spec.record_every
        out = np.array(self.out)
        # The start has no step yet: it repeats the forces of the first recorded step.
        out[0, 4:] = out[1, 4:]
        t = np.arange(0, self.records * every + 1, every, dtype=np.float64) * spec.dt
        meta["settings"] = _settings(model, spec.settings)
        note_plate_tracking(meta, s, out[:, 2], s.plate_position(t))
        if self.rule is not None:
            meta["coefficient_switches"] = self.switches
        if self.solver_failed_at is not None:
            return Trajectory.failed(
                s,
                f"the LCP solver failed at t = {self.solver_failed_at:.6g} s: DART set the "
                "contact impulses to zero (it logs 'Primary LCP solver failed to find a "
                "solution')",
                meta=meta,
            )
        return Trajectory(
            scenario=s,
            t=t,
            x=out[:, 0].copy(),
            v=out[:, 1].copy(),
            x_b=out[:, 2].copy(),
            v_b=out[:, 3].copy(),
            friction=out[:, 4].copy(),
            normal=out[:, 5].copy(),
            meta=meta,
        )


def _settings(model: DartModel, settings: Mapping[str, SettingValue]) -> dict[str, Any]:
    """The settings in force, read back from the world (the spring from the model; the PGS
    iterations, which DART does not report, are the point's)."""
    world = model.world
    solver = world.getConstraintSolver()
    secondary = solver.getSecondaryBoxedLcpSolver()
    types = (solver.getBoxedLcpSolver().getType(), secondary and secondary.getType())
    return {
        "spring": model.spring,
        "lcp_solver": _LCP_SOLVERS[types],
        "pgs_max_iteration": settings["pgs_max_iteration"],
        "collision_detector": world.getCollisionDetector().getType(),
        "split_impulse": solver.isSplitImpulseEnabled(),
        "deactivation": world.getDeactivationOptions().mEnabled,
    }
