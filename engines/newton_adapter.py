"""NVIDIA Newton (1.8, on Warp's CPU device) adapter: a sphere block on a kinematic plate.

The model, in SI units (x along the plate, z up, plate top at z = 0), built in a fresh
`newton.ModelBuilder` per run and finalized on Warp's ``"cpu"`` device:

- the plate is a wide box on a *kinematic* body (``add_body(is_kinematic=True)``). Newton's
  solvers do not move a kinematic body: they copy its pose and velocity through the step
  (XPBD's ``copy_kinematic_body_state``, SemiImplicit's integrator passes it on), and the
  user writes both. Before every step the plate gets the secant velocity
  (x_b(t + dt) - x_b(t)) / dt in ``body_qd`` (linear part first), and after it the pose
  x_b(t + dt) in ``body_q`` (float32: measured max |x_plate - x_b| = 1.1e-7 x_s). The
  contact solvers see that velocity: XPBD adds the kinematic body's surface motion
  v_plate dt to the friction constraint's slip, SemiImplicit's penalty friction acts on the
  relative velocity. So the plate drags the block through friction; written as a pose
  alone (``plate_drive="pose"``, kept to measure against) it is teleported, and the block is
  not dragged at all (see the adapter's tests): the contact is found anew each step, so
  the friction sees a plate at rest. (Read in Newton 1.8.0's source:
  ``newton/_src/solvers/solver.py``, ``integrate_bodies``: "Kinematic bodies are
  user-prescribed and pass through unchanged"; ``newton/_src/solvers/xpbd/kernels.py``,
  the rigid contact kernel: "Add only prescribed kinematic surface motion here". Newton's
  conveyor example writes a kinematic body's joint coordinates and runs ``eval_fk``; for a
  root body on its free joint that writes the same ``body_q`` and ``body_qd``.)
- the block is a free sphere of mass m with zero inertia, which Newton stores as a zero
  inverse inertia: no friction torque can turn it (the rotations are locked, the paper's
  block has the degree of freedom x plus the normal one). Newton's inertia validation
  would "correct" a zero inertia to 1e-6 kg m^2 (a sphere of 5 mm radius that rolls), so the
  model is finalized without it. Its shapes have zero density: the mass is m exactly;
- gravity acts on the block; the spring force -k x (at the position before the step) and
  the load P are written into ``state.body_f`` before every step. The integrators are
  semi-implicit Euler (velocities from forces, then positions), stable for omega_n dt < 2;
- friction is Newton's one coefficient per shape, ``model.shape_material_mu`` (the solvers
  average the two shapes' values; both get the same one). Newton has no mu_s != mu_k.

Newton computes in float32. The friction is read from the block's x momentum balance
over the step, f = m (v_new - v_old) / dt + k x_old (the spring force the step applied).

Friction modes: ``"kinetic"`` and ``"static"`` keep one coefficient. ``"switch"``
emulates the paper's law (eqs. 1, 15) by writing ``shape_material_mu`` before each step
with a predictive check of the force needed to stick (`engines.base.explicit_spring_switch`).

Settings (`SETTINGS`): the solver, ``SolverXPBD`` (the default: Newton's basic examples
default to it, so it is what a new user gets) or ``SolverSemiImplicit`` (setting
``solver = "semi_implicit"``, kept to measure against), whose penalty friction
``min(kf |v_rel|, mu N)`` cannot hold a stick: it creeps; XPBD's iterations, contact
relaxation and weighting; the shapes' penalty gains, which only SemiImplicit reads. The
``"default"`` profile is Newton's defaults; ``"tuned"`` the changes of `TUNED_SETTINGS`
(each measured there).

Warp compiles each kernel module on first use and caches the binaries (by default in
``~/.cache/warp/<version>``, ``WARP_CACHE_PATH`` or ``wp.config.kernel_cache_dir``
elsewhere). Measured: a first run on an empty cache takes 30 s, a first run in a fresh
process with the cache filled 4.6 s (loading the modules), a run after that ~0.2 s to
build. Warp's log output (its start banner, the module loads) is silenced while a run
builds and steps, the log level restored after; its native CUDA-driver warning once, at
Warp's start (`_start_warp`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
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
    "PLATE_DRIVES",
    "SETTINGS",
    "SOLVERS",
    "TUNED_SETTINGS",
    "NewtonEngine",
    "NewtonModel",
    "build_model",
]

#: The block's diameter and the plate's thickness [m]. With the rotations locked and a flat
#: contact the size does not enter the dynamics; 1 cm is a wiper lip's scale.
BLOCK_SIZE = 1e-2
#: Solvers: Newton's XPBD (the registry's) and its SemiImplicit penalty solver.
SOLVERS = ("xpbd", "semi_implicit")
#: How the plate is moved: its velocity and pose (a kinematic body that drags), or its pose
#: alone (a teleported one, kept to show that it does not drag).
PLATE_DRIVES = ("velocity", "pose")

#: The settings of `SETTINGS` each solver reads (the solver's own, then the shapes').
XPBD_SETTINGS = ("iterations", "rigid_contact_relaxation", "rigid_contact_con_weighting")
SHAPE_SETTINGS = ("ke", "kd", "kf")

#: The settings a Newton user may change on this model: the solver, XPBD's settings (the
#: defaults of `SolverXPBD`'s signature) and the shapes' penalty gains, which only
#: SemiImplicit reads (`ModelBuilder.ShapeConfig`'s defaults; Newton stores them in
#: float32, where these defaults are exact).
SETTINGS = SettingsSpace(
    Setting(
        "solver",
        "xpbd",
        "Newton's solver: XPBD (position-based) or SemiImplicit (penalty contact)",
        choices=SOLVERS,
    ),
    Setting(
        "iterations",
        2,
        "XPBD's constraint passes per step (XPBD only; Newton takes any count, searched to 64)",
        low=1,
        high=64,
    ),
    Setting(
        "rigid_contact_relaxation",
        0.8,
        "XPBD's scale of each contact correction (XPBD only; above 1 over-relaxes)",
        low=0.05,
        high=2.0,
    ),
    Setting(
        "rigid_contact_con_weighting",
        True,
        "XPBD divides a body's contact corrections by its number of contacts if true (XPBD only)",
    ),
    Setting(
        "ke",
        2500.0,
        "the contact's penalty stiffness (SemiImplicit only)",
        unit="N/m",
        low=10.0,
        high=1e7,
        log=True,
    ),
    Setting(
        "kd",
        100.0,
        "the contact's penalty damping (SemiImplicit only)",
        unit="N s/m",
        low=1e-3,
        high=1e4,
        log=True,
    ),
    Setting(
        "kf",
        1000.0,
        "the friction's viscous gain: friction min(kf |v_rel|, mu N) (SemiImplicit only)",
        unit="N s/m",
        low=1e-1,
        high=1e5,
        log=True,
    ),
)

#: The ``"tuned"`` profile's changes to `SETTINGS`' defaults.
TUNED_SETTINGS: dict[str, SettingValue] = {
    # XPBD, measured on the stick-slip case at dt = 1e-5 (switch, 2 surface periods):
    # relaxation 1.0 errs 1.33e-3 x_s against the default's 1.81e-2, holds static friction
    # to 0.99997 F_s (default 0.960: it lets go 4 steps early) and slides at F_k to 1.7e-4
    # (median; default 3.9e-3 above it), and cuts the creep of a continuous stick from
    # 2.9e-4 to 1.4e-6 x_s over 2 periods.
    "rigid_contact_relaxation": 1.0,
    # Not changed, measured: with relaxation 1.0, 4 iterations give the same trajectory as
    # 2; with 0.8, 4 and 8 iterations give 1.9e-3 and 1.3e-3 x_s (relaxation 1.0 is the
    # cheaper way). Contact weighting off makes no difference (1.81e-2 x_s). The solver
    # stays XPBD (SemiImplicit cannot hold a stick, see the adapter's tests), and with it
    # the shapes' gains are not read. SemiImplicit's friction gain kf (default 1000 N s/m,
    # above the explicit bound 2 m / dt = 94) was measured at 90 and 47 N s/m on the first
    # 0.3 surface period: 5.7e-2 and 6.1e-2 x_s against the default's 5.5e-2 (no better: a
    # viscous friction F = kf v_rel slides at 0.4 N / kf, mm/s, whatever kf).
}


@dataclass
class NewtonModel:
    """The finalized model, its solver, two states, the collision pipeline and contacts,
    and numpy views of the arrays a step reads and writes (Warp's CPU arrays share their
    memory with ``numpy()``)."""

    model: Any
    solver: Any
    states: list[Any]
    control: Any
    pipeline: Any
    contacts: Any
    #: Per state: body_q (bodies x 7), body_qd (bodies x 6), body_f (bodies x 6) views.
    q: list[np.ndarray]
    qd: list[np.ndarray]
    f: list[np.ndarray]
    #: The shapes' friction coefficients (a view of ``model.shape_material_mu``).
    mu: np.ndarray


#: Body indices in the model (the order `build_model` adds them in).
PLATE, BLOCK = 0, 1


@contextmanager
def _warp_quiet() -> Iterator[None]:
    """Warp's log level at errors only for the block (its start banner and module-load
    lines), restored after; Warp started first if it was not (`_start_warp`)."""
    import warp as wp

    previous = wp.config.log_level
    wp.config.log_level = wp.LOG_ERROR
    try:
        _start_warp()
        yield
    finally:
        wp.config.log_level = previous


def _start_warp() -> None:
    """Start Warp's runtime once per process, its native library's stderr silenced while
    it does: on a machine without a GPU it writes "Warp CUDA warning: Could not find or
    load the NVIDIA CUDA driver" there whatever the log level (the runs use the CPU
    device, so the warning says nothing about them). File descriptor 2 is pointed at
    /dev/null for the call and restored after."""
    import ctypes
    import os
    import sys

    import warp as wp
    from warp._src import context

    if context.runtime is not None:
        return
    sys.stderr.flush()
    saved, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 2)
    try:
        wp.init()
        ctypes.CDLL(None).fflush(None)  # what the C library buffered goes to /dev/null
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


def _solver(model: Any, settings: Mapping[str, Any]) -> Any:
    """A fresh solver on ``model``: the one ``settings`` names, with its settings."""
    import newton

    if settings["solver"] == "xpbd":
        return newton.solvers.SolverXPBD(model, **{key: settings[key] for key in XPBD_SETTINGS})
    return newton.solvers.SolverSemiImplicit(model)


def build_model(spec: RunSpec) -> NewtonModel:
    """The plate and block of ``spec.scenario`` in a fresh model on Warp's CPU device
    with ``spec.settings``, the block at (x0, v0), the plate at x_b(0); no step taken."""
    import newton
    import warp as wp

    s, h = spec.scenario, BLOCK_SIZE
    with wp.ScopedDevice("cpu"):
        builder = newton.ModelBuilder(gravity=(0.0, 0.0, -s.gravity))
        cfg = newton.ModelBuilder.ShapeConfig(
            mu=spec.mu_start, density=0.0, **{key: spec.settings[key] for key in SHAPE_SETTINGS}
        )
        # Long enough that the block stays over the plate however far the plate moves.
        half_x = 2.0 * (s.amplitude + 20.0 * s.x_s) + 2.0 * h
        plate_x = float(s.plate_position(0.0))
        plate = builder.add_body(
            xform=wp.transform(wp.vec3(plate_x, 0.0, -h / 2), wp.quat_identity()),
            is_kinematic=True,
            label="plate",
        )
        builder.add_shape_box(plate, hx=half_x, hy=5 * h, hz=h / 2, cfg=cfg)
        block = builder.add_body(
            xform=wp.transform(wp.vec3(spec.x0, 0.0, h / 2), wp.quat_identity()),
            mass=s.mass,
            lock_inertia=True,
            label="block",
        )
        builder.add_shape_sphere(block, radius=h / 2, cfg=cfg)
        model = builder.finalize(skip_validation_inertia=True)
        states = [model.state(), model.state()]
        pipeline = newton.CollisionPipeline(model)
        contacts = pipeline.contacts()
        built = NewtonModel(
            model=model,
            solver=_solver(model, spec.settings),
            states=states,
            control=model.control(),
            pipeline=pipeline,
            contacts=contacts,
            q=[_view(st.body_q) for st in states],
            qd=[_view(st.body_qd) for st in states],
            f=[_view(st.body_f) for st in states],
            mu=_view(model.shape_material_mu),
        )
    built.qd[0][BLOCK, 0] = spec.v0
    built.qd[0][PLATE, 0] = float(s.plate_velocity(0.0))
    return built


def _view(array: Any) -> np.ndarray:
    """A numpy view of a Warp array on the CPU device (the same memory: a write through
    it is what the next kernel launch reads)."""
    view: np.ndarray = array.numpy()
    return view


class NewtonEngine(Engine):
    """The wiper system in NVIDIA Newton on Warp's CPU device: contact friction of a
    sphere on a kinematic plate.

    Parameters
    ----------
    plate_drive : {"velocity", "pose"}
        How the plate is moved each step: its velocity and pose (the registry's: the
        contact solver sees the plate move and it drags the block), or its pose alone (a
        teleport, kept to measure against).
    """

    name = "newton"
    package = "newton"
    distribution = "newton"
    settings_space = SETTINGS
    tuned_settings = TUNED_SETTINGS
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static", "switch"),
        normal_force=False,
        stick_flag=False,
        notes=(
            "Newton's XPBD solver on Warp's CPU device, single precision; one friction "
            "coefficient per shape ('switch' emulates the paper's law). The kinematic plate "
            "drags the block only through the velocity written with its pose each step. "
            "Friction is read from the block's momentum balance; no normal force, no stick "
            "flag. ~500-1000 steps/s: slow, left out of compare unless named."
        ),
    )

    def __init__(self, plate_drive: str = "velocity") -> None:
        if plate_drive not in PLATE_DRIVES:
            raise ValueError(
                f"plate_drive must be one of {list(PLATE_DRIVES)}, got {plate_drive!r}"
            )
        self.plate_drive = plate_drive

    @contextmanager
    def _bare_loop(self, spec: RunSpec) -> Iterator[Callable[[], None]]:
        """Bare Newton on this adapter's model: the same model, start and plate drive as
        `simulate`, stepped by the loop a Newton user writes (plate velocity and pose,
        spring and load force, ``collide``, ``step``, swap states); nothing recorded, no
        coefficient switched."""
        s, dt = spec.scenario, spec.dt
        with _warp_quiet():
            nm = build_model(spec)
            x_b = s.plate_position(np.arange(spec.steps + 1, dtype=np.float64) * dt)
            plate_v = (np.diff(x_b) / dt).tolist()
            targets = x_b[1:].tolist()

            def loop() -> None:
                k, load = s.stiffness, s.load
                collide, step, contacts = nm.pipeline.collide, nm.solver.step, nm.contacts
                a = 0
                for i in range(spec.steps):
                    q, qd, f = nm.q[a], nm.qd[a], nm.f[a]
                    qd[PLATE, 0] = plate_v[i]
                    f[BLOCK, 0], f[BLOCK, 2] = -k * q[BLOCK, 0], -load
                    collide(nm.states[a], contacts)
                    step(nm.states[a], nm.states[1 - a], nm.control, contacts, dt)
                    a = 1 - a
                    nm.q[a][PLATE, 0] = targets[i]

            yield loop

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _NewtonStepper(spec, meta, self.plate_drive)


class _NewtonStepper(Stepper):
    """A Newton run in progress: the model, which of its two states is current, the state
    the next step starts from (the block's x and v before it, the last plate velocity, the
    coefficient in force) and the samples so far, one array per `advance`."""

    def __init__(self, spec: RunSpec, meta: dict[str, Any], drive: str) -> None:
        self.spec, self.meta, self.drive = spec, meta, drive
        with _warp_quiet():
            self.model = build_model(spec)
        self.current, self.records = 0, 0
        s, q, qd = spec.scenario, self.model.q[0], self.model.qd[0]
        # The steps start from the engine's own (float32) state; sample 0 is the spec's.
        self.x, self.v = float(q[BLOCK, 0]), float(qd[BLOCK, 0])
        self.s_prev, self.friction = float(s.plate_velocity(0.0)), 0.0
        self.rule = explicit_spring_switch(spec) if spec.friction == "switch" else None
        self.mu, self.switches = spec.mu_start, 0
        x_b0, v_b0 = float(s.plate_position(0.0)), float(s.plate_velocity(0.0))
        #: x, v, plate x and v, friction: a (5, samples) array per advance.
        self.rec = [np.array([[spec.x0], [spec.v0], [x_b0], [v_b0], [0.0]])]
        #: x_b(t) at the samples, one array per advance (for the plate tracking error).
        self.x_b = [np.array([x_b0])]

    def advance(self, records: int) -> None:
        s, dt, every = self.spec.scenario, self.spec.dt, self.spec.record_every
        first, n_rec = self.records * every, records - self.records
        t = np.arange(first, records * every + 1, dtype=np.float64) * dt
        x_b = s.plate_position(t)
        plate_v = (np.diff(x_b) / dt).tolist()
        targets = x_b[1:].tolist()

        nm, drive_velocity = self.model, self.drive == "velocity"
        collide, step, contacts, control = (
            nm.pipeline.collide,
            nm.solver.step,
            nm.contacts,
            nm.control,
        )
        k, m, load = s.stiffness, s.mass, s.load
        rule, mu, switches, a = self.rule, self.mu, self.switches, self.current
        x, v, s_prev, friction = self.x, self.v, self.s_prev, self.friction

        rec = np.empty((5, n_rec))  # x, v, x_b, v_b, friction
        with _warp_quiet():
            for r in range(n_rec):
                for i in range(r * every, (r + 1) * every):
                    s_i = plate_v[i]
                    if rule is not None:
                        mu_next = rule(x, v, s_i, s_prev)
                        if mu_next != mu:
                            nm.mu[:] = mu_next
                            mu, switches = mu_next, switches + 1
                        s_prev = s_i
                    q, qd, f = nm.q[a], nm.qd[a], nm.f[a]
                    qd[PLATE, 0] = s_i if drive_velocity else 0.0
                    f[BLOCK, 0], f[BLOCK, 2] = -k * x, -load
                    collide(nm.states[a], contacts)
                    step(nm.states[a], nm.states[1 - a], control, contacts, dt)
                    a = 1 - a
                    q, qd = nm.q[a], nm.qd[a]
                    q[PLATE, 0] = targets[i]
                    x_new, v_new = float(q[BLOCK, 0]), float(qd[BLOCK, 0])
                    friction = m * (v_new - v) / dt + k * x
                    x, v = x_new, v_new
                rec[:, r] = (x, v, float(q[PLATE, 0]), float(qd[PLATE, 0]), friction)
        self.mu, self.switches, self.current = mu, switches, a
        self.x, self.v, self.s_prev, self.friction = x, v, s_prev, friction
        self.records = records
        self.rec.append(rec)
        self.x_b.append(x_b[every::every])

    def trajectory(self) -> Trajectory:
        s, spec, meta = self.spec.scenario, self.spec, self.meta
        every = spec.record_every
        rec = np.concatenate(self.rec, axis=1)
        # The start has no step yet: it repeats the friction of the first recorded step.
        rec[4, 0] = rec[4, 1]
        note_plate_tracking(meta, s, rec[2], np.concatenate(self.x_b))
        meta["settings"] = _settings_in_force(self.model)
        meta["plate_drive"] = self.drive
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
            meta=meta,
        )


def _settings_in_force(nm: NewtonModel) -> dict[str, SettingValue]:
    """The settings the solver in force reads, read back from it: XPBD's own (it reads
    no shape gains), or SemiImplicit's shape gains (the block's shape; the plate's are
    the same)."""
    import newton

    solver = nm.solver
    if isinstance(solver, newton.solvers.SolverXPBD):
        return {
            "solver": "xpbd",
            "iterations": int(solver.iterations),
            "rigid_contact_relaxation": float(solver.rigid_contact_relaxation),
            "rigid_contact_con_weighting": bool(solver.rigid_contact_con_weighting),
        }
    model, block_shape = nm.model, nm.model.body_shapes[BLOCK][0]
    gains = {key: getattr(model, f"shape_material_{key}") for key in SHAPE_SETTINGS}
    return {"solver": "semi_implicit"} | {
        key: float(gain.numpy()[block_shape]) for key, gain in gains.items()
    }
