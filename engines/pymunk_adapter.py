"""pymunk (Chipmunk2D) adapter: the wiper block resting on a kinematic plate.

The model, in SI units (x along the plate, y up, plate top at y = 0):

- the plate is a wide *kinematic* box whose velocity is set before every step to the
  secant (x_b(t + dt) - x_b(t)) / dt, so its position after each step is x_b exactly;
- the block is a dynamic box of mass m with infinite moment (it cannot tip or rock: the
  paper's block has one degree of freedom), resting on the plate under gravity and the
  load P, applied as a force every step (Chipmunk clears forces after a step);
- the spring is a `pymunk.DampedSpring` (rest length 0, damping 0) from a static anchor
  at the block's centre height: with rest length 0 its force is exactly -k (x, y);
- friction is the contact's Coulomb friction. Chipmunk multiplies the two shapes'
  coefficients, so the plate's is 1 and the block's is the coefficient in force.

Chipmunk integrates positions with the velocity of the previous step, then solves the
new velocity against forces evaluated at that position. After a step, the position
consistent with the solved velocity (the one the next step's forces act at, and the one
that tracks the plate exactly during a stick) is ``position + velocity * dt``. The
``"tuned"`` profile reports that position and starts the block from ``x0 - v0 * dt`` so
that it is x0 at t = 0 (setting ``position_readout = "solved"``); the ``"default"``
profile does what a new user does -- start at ``position = x0`` and report
``body.position`` (``"body"``) -- which lags one step (measured on the
stick-slip case at dt = 1e-5: 4.7e-3 x_s of error against 1.3e-3 x_s, and an apparent
creep of 1.3e-2 x_s in continuous stick against ~1e-16 x_s). The reported
velocities are the solved ones: the mean velocities of the step just taken, so the
reported plate velocity is the secant the plate moved with (the relative velocity is
exactly 0 in a stick).

Friction modes: ``"kinetic"`` and ``"static"`` keep one coefficient. ``"switch"``
emulates the paper's law (eqs. 1, 15) by switching the block's coefficient before each
step with a predictive check of the force needed to stick (see `_switch_rule`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from reference import Trajectory

from .base import Capabilities, Engine, PaperLawSwitch, RunSpec, Stepper
from .settings import Setting, SettingsSpace

__all__ = [
    "SETTINGS",
    "SWITCH_CHECKS",
    "TUNED_SETTINGS",
    "PymunkEngine",
    "PymunkModel",
    "build_model",
]

#: Block and plate thickness, and the block's width [m]. With an infinite moment and a
#: flat contact the sizes do not enter the dynamics; 1 cm is a wiper lip's scale.
BLOCK_SIZE = 1e-2

#: The settings a pymunk user may change on this model; the defaults are `pymunk.Space()`'s
#: (Chipmunk keeps 0.1 and (1 - 0.1)^60 in single precision: the values read back).
SETTINGS = SettingsSpace(
    Setting("iterations", 10, "solver passes per step over the contact", low=1, high=200),
    Setting(
        "collision_slop",
        0.10000000149011612,
        "overlap allowed before the position bias pushes shapes apart",
        unit="m",
        low=1e-12,
        high=1.0,
        log=True,
    ),
    Setting(
        "collision_bias",
        0.0017970074436457143,
        "fraction of an overlap left after one second of correction",
        low=1e-9,
        high=1.0,
        log=True,
    ),
    Setting(
        "position_readout",
        "body",
        "the position reported after a step: 'body' "
        "(body.position, one step behind the solved velocity) or 'solved' "
        "(position + velocity dt, where the next step's forces act)",
        choices=("body", "solved"),
    ),
)

#: The ``"tuned"`` profile's changes to `SETTINGS`' defaults.
TUNED_SETTINGS: dict[str, float | str] = {
    # The default slop (0.1, pixel scale) lets shapes overlap by 10 cm -- ten block sizes
    # -- before the position bias acts; 1e-9 m is far below any length of the problem
    # (x_s ~ 2 mm). Measured: no effect on these runs (the block never sinks), but with
    # the default a penetration up to 10 cm would go uncorrected.
    "collision_slop": 1e-9,
    # The position consistent with the solved velocity (module docstring): 1.3e-3 x_s of
    # error on the stick-slip case at dt = 1e-5 against 4.7e-3, creep ~1e-16 against 1.3e-2.
    "position_readout": "solved",
    # Not changed, measured: iterations 1, 10 (default) and 20, and SolverMode.AUTO give
    # the same trajectories (one persistent, warm-started contact); AUTO is slower.
}

#: How `"switch"` decides a transition: ``"predictive"`` (the force needed to stick,
#: computed before the step) or ``"velocity"`` (the relative velocity after the last step:
#: the plain test, kept to measure against; it grants mu_s at every stop of the block).
SWITCH_CHECKS = ("predictive", "velocity")

#: Relative velocity below which the plain velocity test calls the block stuck, as a
#: fraction of the plate's peak speed. Chipmunk's stick leaves the relative velocity at
#: rounding level (~1e-16 of it), a slide step at least a dt of friction acceleration.
VELOCITY_TEST_TOLERANCE = 1e-9


@dataclass
class PymunkModel:
    """The built space and the bodies and shape a stepping loop needs."""

    space: Any
    plate: Any
    block: Any
    block_shape: Any


def _lead(spec: RunSpec) -> float:
    """How far ahead of ``body.position`` the reported position is read, in seconds of
    velocity: dt for the solved position, 0 for ``body.position``."""
    return spec.dt if spec.settings["position_readout"] == "solved" else 0.0


def build_model(spec: RunSpec) -> PymunkModel:
    """The plate, block and spring of ``spec.scenario`` in a fresh space.

    The space has ``spec.settings``, the block the state of the run's
    start and the coefficient of ``spec.friction`` (the one a switch starts with); the
    plate's velocity is left for the stepping loop to set before each step.
    """
    import pymunk

    scenario = spec.scenario
    space = pymunk.Space()
    space.iterations = spec.settings["iterations"]
    space.collision_slop = spec.settings["collision_slop"]
    space.collision_bias = spec.settings["collision_bias"]
    space.gravity = (0.0, -scenario.gravity)

    h = BLOCK_SIZE
    # Wide enough that the block stays over the plate however far the plate moves.
    width = 4.0 * (scenario.amplitude + 20.0 * scenario.x_s) + 4.0 * h
    plate = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    plate.position = (float(scenario.plate_position(0.0)), -h / 2)
    plate_shape = pymunk.Poly.create_box(plate, (width, h))
    plate_shape.friction = 1.0  # Chipmunk multiplies coefficients: the block's rules

    block = pymunk.Body(scenario.mass, math.inf)
    block.position = (spec.x0 - spec.v0 * _lead(spec), h / 2)
    block.velocity = (spec.v0, 0.0)
    block_shape = pymunk.Poly.create_box(block, (h, h))
    block_shape.friction = spec.mu_start

    spring = pymunk.DampedSpring(
        space.static_body, block, (0.0, h / 2), (0.0, 0.0), 0.0, scenario.stiffness, 0.0
    )
    space.add(plate, plate_shape, block, block_shape, spring)
    return PymunkModel(space, plate, block, block_shape)


def _switch_rule(spec: RunSpec, check: str) -> Callable[[float, float, float, float], float]:
    """The rule that picks the block's coefficient before each step (mode ``"switch"``).

    With ``check="predictive"`` the decision is `PaperLawSwitch`'s, on what Chipmunk will
    do in the step: the spring impulse is explicit and the plate velocity known, so the
    friction force that keeps the block on the plate through the step is exactly
    F_need = m (s - v) / dt + k q (q = p + v dt, where the step's forces act; s the
    plate's step velocity), and the one that holds a stick from the end of the step is
    F_hold = k q + m (s - s_prev) / dt.

    With ``check="velocity"`` the block counts as stuck after any step that ends at
    relative rest, and the new coefficient applies from the next step.

    Returns
    -------
    callable
        ``rule(p, v, s, s_prev) -> mu``: the block's position and velocity before the
        step, the plate velocity of this step and of the last one.
    """
    sc = spec.scenario
    m_dt, k, dt = sc.mass / spec.dt, sc.stiffness, spec.dt
    mu_s, mu_k = sc.mu_s, sc.mu_k
    v_tol = VELOCITY_TEST_TOLERANCE * max(sc.amplitude * sc.omega_b, sc.x_s * sc.omega_n)
    law = PaperLawSwitch(spec)

    def predictive(p: float, v: float, s: float, s_prev: float) -> float:
        kq = k * (p + v * dt)
        return law.coefficient(m_dt * (s - v) + kq, kq + m_dt * (s - s_prev))

    def velocity(p: float, v: float, s: float, s_prev: float) -> float:
        return mu_s if abs(v - s_prev) <= v_tol else mu_k

    return predictive if check == "predictive" else velocity


class PymunkEngine(Engine):
    """The wiper system in pymunk 7 (Chipmunk2D): contact friction on a kinematic plate.

    Parameters
    ----------
    switch_check : {"predictive", "velocity"}
        How friction mode ``"switch"`` detects transitions (see `_switch_rule`); the registry
        holds the predictive one, the other is there to measure against.
    """

    name = "pymunk"
    package = "pymunk"
    distribution = "pymunk"
    settings_space = SETTINGS
    tuned_settings = TUNED_SETTINGS
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static", "switch"),
        normal_force=True,
        stick_flag=False,
        notes=(
            "Chipmunk has one friction coefficient per shape (a contact uses their "
            "product); mu_s != mu_k only by switching the block's coefficient between "
            "steps ('switch'). No stick flag: the reported friction is the contact impulse "
            "/ dt."
        ),
    )

    def __init__(self, switch_check: str = "predictive") -> None:
        if switch_check not in SWITCH_CHECKS:
            raise ValueError(
                f"switch_check must be one of {list(SWITCH_CHECKS)}, got {switch_check!r}"
            )
        self.switch_check = switch_check

    @contextmanager
    def _bare_loop(self, spec: RunSpec) -> Iterator[Callable[[], None]]:
        """Bare pymunk on this adapter's model: the same model, start and plate drive as
        `simulate`, stepped by the loop a pymunk user writes with the public API (plate
        velocity, load, ``space.step``); nothing is read or recorded, no coefficient is
        switched."""
        s, dt = spec.scenario, spec.dt
        model = build_model(spec)
        t = np.arange(spec.steps + 1, dtype=np.float64) * dt
        plate_v = (np.diff(s.plate_position(t)) / dt).tolist()

        def loop() -> None:
            plate, block, step, load = model.plate, model.block, model.space.step, (0.0, -s.load)
            for v_plate in plate_v:
                plate.velocity = (v_plate, 0.0)
                block.force = load
                step(dt)

        yield loop

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _PymunkStepper(spec, meta, self.switch_check)


class _PymunkStepper(Stepper):
    """A pymunk run in progress: the space, the switch's state and the samples so far.

    The hot loop talks to Chipmunk through pymunk's own cffi layer (`pymunk.cp`): the
    Python properties cost more than a step. The contact impulses of each chunk are
    appended by pymunk's batch iterator into one C array (2 floats per recorded step).
    """

    def __init__(self, spec: RunSpec, meta: dict[str, Any], switch_check: str) -> None:
        self.spec, self.meta = spec, meta
        self.model = build_model(spec)
        self.records = 0
        # the samples' x and v, an array per advance (a look rebuilds the run: no list of floats)
        self.x, self.v = [np.array([spec.x0])], [np.array([spec.v0])]
        self.jx: list[np.ndarray] = []  # contact impulses (x, y) per chunk of records
        self.secant: list[np.ndarray] = []  # plate velocity of each recorded step
        self.lost = ""
        lead = _lead(spec)
        # the state the switch rule reads before each step, and the coefficient in force
        self.p_now, self.v_now = spec.x0 - spec.v0 * lead, spec.v0
        self.s_prev = float(spec.scenario.plate_velocity(0.0))
        self.mu, self.switches = spec.mu_start, 0
        self.rule = _switch_rule(spec, switch_check) if spec.friction == "switch" else None
        if self.rule is not None:
            meta["switch_check"] = switch_check

    def advance(self, records: int) -> None:
        from pymunk import cp, ffi

        s, spec, every = self.spec.scenario, self.spec, self.spec.record_every
        first, n_rec = self.records * every, records - self.records
        t = np.arange(first, records * every + 1, dtype=np.float64) * spec.dt
        secant = np.diff(s.plate_position(t)) / spec.dt
        plate_v = secant.tolist()
        impulses = ffi.gc(cp.pmFloatArrayNew(2 * n_rec + 2), cp.pmFloatArrayFree)
        batch = ffi.new("pmBatchedData *")
        batch.fields = cp.TOTAL_IMPULSE
        batch.floatArray = impulses
        each_arbiter = cp.cpSpaceEachCachedArbiter
        collect = ffi.addressof(cp, "pmSpaceArbiterIteratorFuncBatched")
        set_velocity, set_force = cp.cpBodySetVelocity, cp.cpBodySetForce
        get_position, get_velocity = cp.cpBodyGetPosition, cp.cpBodyGetVelocity
        set_friction = cp.cpShapeSetFriction
        model = self.model
        plate, block = model.plate._body, model.block._body
        shape, cspace, step = model.block_shape._shape, model.space._space, model.space.step
        load = (0.0, -s.load)
        dt, lead = spec.dt, _lead(spec)
        x: list[float] = []
        v: list[float] = []
        rule = self.rule
        if rule is not None:
            mu, switches = self.mu, self.switches
            p_now, v_now, s_prev = self.p_now, self.v_now, self.s_prev
            for r in range(n_rec):
                for i in range(r * every, (r + 1) * every):
                    s_i = plate_v[i]
                    mu_next = rule(p_now, v_now, s_i, s_prev)
                    if mu_next != mu:
                        set_friction(shape, mu_next)
                        mu = mu_next
                        switches += 1
                    set_velocity(plate, (s_i, 0.0))
                    set_force(block, load)
                    step(dt)
                    p_now, v_now, s_prev = get_position(block).x, get_velocity(block).x, s_i
                each_arbiter(cspace, collect, batch)
                x.append(p_now + v_now * lead)
                v.append(v_now)
            self.mu, self.switches = mu, switches
            self.p_now, self.v_now, self.s_prev = p_now, v_now, s_prev
        else:
            for r in range(n_rec):
                for i in range(r * every, (r + 1) * every):
                    set_velocity(plate, (plate_v[i], 0.0))
                    set_force(block, load)
                    step(dt)
                p_vec, v_now = get_position(block), get_velocity(block).x
                each_arbiter(cspace, collect, batch)
                x.append(p_vec.x + v_now * lead)
                v.append(v_now)
        self.records = records
        self.x.append(np.array(x))
        self.v.append(np.array(v))
        if impulses.num != 2 * n_rec and not self.lost:
            self.lost = (
                f"contact lost: {impulses.num // 2} contact records for {n_rec} recorded steps"
            )
        j = np.frombuffer(ffi.buffer(impulses.arr, 8 * impulses.num), dtype=np.float64)
        self.jx.append(j.copy())
        self.secant.append(secant[every - 1 :: every])

    def trajectory(self) -> Trajectory:
        s, spec, meta = self.spec.scenario, self.spec, self.meta
        space = self.model.space
        meta["settings"] = {
            "iterations": space.iterations,
            "collision_slop": space.collision_slop,
            "collision_bias": space.collision_bias,
            "position_readout": spec.settings["position_readout"],
        }
        if self.rule is not None:
            meta["coefficient_switches"] = self.switches
        if self.lost:
            return Trajectory.failed(s, self.lost, meta=meta)
        j = np.concatenate(self.jx)
        jx, jy = j[0::2], j[1::2]
        side = np.where(jy < 0.0, -1.0, 1.0)  # the impulse on the block pushes it up
        friction, normal = side * jx / spec.dt, np.abs(jy) / spec.dt
        every = spec.record_every
        t_rec = np.arange(0, self.records * every + 1, every, dtype=np.float64) * spec.dt
        v_b = np.concatenate([s.plate_velocity(t_rec[:1]), *self.secant])
        return Trajectory(
            scenario=s,
            t=t_rec,
            x=np.concatenate(self.x),
            v=np.concatenate(self.v),
            x_b=s.plate_position(t_rec),
            v_b=v_b,
            # The start has no step yet: it repeats the forces of the first recorded step.
            friction=np.concatenate([friction[:1], friction]),
            normal=np.concatenate([normal[:1], normal]),
            meta=meta,
        )
