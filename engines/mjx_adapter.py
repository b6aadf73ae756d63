"""MJX (MuJoCo XLA 3.17, JAX on the CPU) adapter: the ``mujoco-joint`` model stepped by JAX.

The model is `MujocoJoint`'s (``engines.mujoco_adapter``: the same MJCF, servo gains,
setpoints and initial state, so the two variants differ only in the engine that steps
them): a heavy plate on a slide joint servoed onto x_b = A sin(omega_b t), the block a
child body on a slide joint relative to the plate whose ``frictionloss`` is the dry
friction bound mu N, the spring a fixed tendon on the block's absolute position. Two
changes MJX needs, both measured to leave the C engine's trajectory as it was:

- MJX has no ``pid`` gain (``put_model`` raises NotImplementedError), so the plate's
  ``pid`` actuator (inputs position, velocity, feedforward) becomes the three actuators it
  sums: ``position`` (kp), ``velocity`` (kv) and ``motor`` (the feedforward), fed the same
  three control columns. Measured: the plate tracks x_b to 1.9e-7 x_s in float64 (the C
  engine's ``pid``: ~1e-7);
- MJX ignores ``noslip_iterations`` (it has no NoSlip solver; ``put_model`` accepts the
  option and does nothing with it), so it is not one of MJX's settings and the tuned
  profile is mujoco-joint's without its one NoSlip sweep. Measured in continuous stick (20
  periods, ``static``): MJX creeps 7.04e-5 x_s with or without it, exactly the C
  engine's creep with ``noslip_iterations = 0`` (7.04e-5, to 7 digits), where the C
  engine with its NoSlip sweep holds to 3e-18 x_s. That creep is what MJX can do: the
  frictionloss row is a soft constraint.

Stepping: `mujoco.mjx.step` inside a jitted `jax.lax.scan` over chunks of `CHUNK` steps
(one compilation per model structure, friction kind and precision, reused by every run
and horizon). A run steps whole chunks from the MJX data it carries between calls:
the steps of the last chunk past the last sample asked are kept for the next `advance`
(`_MjxStepper`), so a run in chunks is the one-shot run, bit for bit. Friction is the
frictionloss constraint force on the block's joint (``qfrc_constraint``), the friction
the step applied; the first sample repeats the first step's.

Friction modes: ``"kinetic"`` and ``"static"`` keep ``dof_frictionloss``. ``"switch"``
emulates the paper's law (eqs. 1, 15) in the scan the way ``mujoco-joint`` does: each
step is taken with the current bound, and what it shows is handed to `PaperLawSwitch`
on the host (`jax.pure_callback`): a stuck block whose friction saturated at mu_s N
slips, and the step is taken again with mu_k N (the state before the step is still in
hand: JAX's data are immutable); a sliding block that the step stopped (friction off the
mu_k N bound) is granted the stick where the force to hold it, m x_b'' + k x, is within
F_k, else it slides on reversed.

Settings (`SETTINGS`): those of mujoco-joint's MuJoCo has and MJX honours (the integrators
``put_model`` takes, the frictionloss row's solref and solimp) and MJX's own, the precision:
JAX computes in float32 unless told otherwise (what a new MJX user gets, and both
profiles'); ``settings={"precision": "float64"}`` runs the same under ``jax.enable_x64``
(the README has the comparison).
"""

from __future__ import annotations

import contextlib
import functools
import io
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from reference import Trajectory

from .base import Capabilities, Engine, PaperLawSwitch, RunSpec, Stepper, note_plate_tracking
from .mujoco_adapter import (
    INTEGRATOR,
    JOINT_SETTINGS,
    JOINT_TUNED,
    SATURATION_TOL,
    MujocoJoint,
    joint_settings_in_force,
    observed_switch,
    port_xml,
    thinned_samples,
)
from .settings import Setting, SettingsSpace, SettingValue

__all__ = ["CHUNK", "PRECISIONS", "SETTINGS", "TUNED_SETTINGS", "MjxEngine"]

#: Steps per compiled scan. 200 keeps the padding of a short run small and lets the cost
#: table's 200- and 2000-step timings (`compare.cost.measure`) difference whole chunks;
#: a chunk's dispatch (~1 ms) is ~10 % of its steps at ~2e4 steps/s.
CHUNK = 200
#: Floating-point precisions of the JAX computation.
PRECISIONS = ("float32", "float64")
#: The integrators MJX steps: MuJoCo's but implicit (``put_model`` raises
#: NotImplementedError) and discrete (``put_model`` takes it, ``step`` raises).
INTEGRATORS = ("Euler", "RK4", "implicitfast")

#: MJX's settings on mujoco-joint's model: MuJoCo's that MJX honours (`JOINT_SETTINGS`
#: without noslip_iterations; the integrators it has) and its precision.
SETTINGS = SettingsSpace(
    replace(
        INTEGRATOR,
        choices=INTEGRATORS,
        meaning="MJX's integrator (MuJoCo's but implicit and discrete, which MJX has not)",
    ),
    *(s for name, s in JOINT_SETTINGS.items() if name.startswith(("solref", "solimp"))),
    Setting(
        "precision",
        "float32",
        "JAX's floating-point precision: float32 (JAX's default) or float64 (jax.enable_x64)",
        choices=PRECISIONS,
    ),
)
#: The ``"tuned"`` profile: mujoco-joint's changes (`JOINT_TUNED`, each measured there)
#: that MJX has; measured in MJX as a whole, 1.233e-3 x_s of error on the stick-slip case
#: at dt = 1e-5 (float32; tests/test_mjx_adapter.py). Not changed, measured: float64 gives
#: the same error (1.233e-3 x_s, README), and its scans compile again (30-60 s each);
#: Euler stays, as in C MuJoCo: with the tuned rest, over the stick-slip case's first 2800
#: steps (kinetic, against its one-coefficient system) 1.33e-3 x_s against 2.8e-2 (RK4)
#: and 3.0e-3 (implicitfast).
TUNED_SETTINGS: dict[str, SettingValue] = {
    name: value for name, value in JOINT_TUNED.items() if name in SETTINGS
}

#: The model MJX steps is mujoco-joint's.
_JOINT = MujocoJoint()
#: The host decisions of the switch runs in progress, by key (`_host_decide`). The jitted
#: scan is compiled once and calls one module-level callback; each run registers its own
#: law under a fresh key when it starts and removes it when it is closed.
_DECIDERS: dict[int, Callable[[Any, Any, Any, Any], Any]] = {}


def _mjx() -> Any:
    """The `mujoco.mjx` module, imported without the two lines it prints to stdout when
    the optional Warp backend is absent ("Failed to import warp: ..."), which would land
    in a CLI's output."""
    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx
    return mjx


def _precision(precision: str) -> contextlib.AbstractContextManager[Any]:
    """The JAX precision context of a run: float64 under ``jax.enable_x64``."""
    import jax

    return jax.enable_x64(precision == "float64")


@functools.cache
def _scan(kind: str) -> Callable[..., Any]:
    """The jitted chunk of steps of friction ``kind`` (``"constant"`` or ``"switch"``),
    made once per process (JAX keys its compilations on the model's structure, the
    shapes and the precision).

    ``scan(mx, dx, controls, plate_accel, stuck, bounds, key) -> (dx, stuck, outputs)``:
    the MJX model and data, one chunk of plate controls (rows of position, velocity,
    feedforward) and the plate's acceleration at the end of each step, whether the block
    starts the chunk stuck, the two frictionloss values (mu_s N, mu_k N) and, for the
    switch, the key of the run's host decision (`_host_decide`); outputs per step are the
    block's and the plate's positions and velocities, the friction and the stick state.
    """
    import jax
    import jax.numpy as jnp

    mjx = _mjx()

    def step(mx: Any, dx: Any, ctrl: Any, frictionloss: Any) -> Any:
        mx = mx.replace(dof_frictionloss=mx.dof_frictionloss.at[1].set(frictionloss))
        new = mjx.step(mx, dx.replace(ctrl=ctrl))
        # Under x64 MJX returns some integer fields wider than it was given them; the
        # scan's carry must keep its types.
        return jax.tree.map(lambda a, b: b.astype(a.dtype), dx, new)

    def outputs(dx: Any, stuck: Any) -> Any:
        q, u = dx.qpos, dx.qvel
        return jnp.stack([q[0] + q[1], u[0] + u[1], q[0], u[0], dx.qfrc_constraint[1]]), stuck

    def constant(
        mx: Any, dx: Any, controls: Any, plate_accel: Any, stuck: Any, bounds: Any, key: Any
    ) -> Any:
        def body(dx: Any, ctrl: Any) -> Any:
            dx = step(mx, dx, ctrl, mx.dof_frictionloss[1])
            return dx, outputs(dx, stuck)

        dx, out = jax.lax.scan(body, dx, controls)
        return dx, stuck, out

    def switch(
        mx: Any, dx: Any, controls: Any, plate_accel: Any, stuck: Any, bounds: Any, key: Any
    ) -> Any:
        result = jax.ShapeDtypeStruct((2,), jnp.bool_)

        def ask(stuck: Any, friction: Any, x_end: Any, accel: Any) -> Any:
            return jax.pure_callback(_host_decide, result, key, stuck, friction, x_end, accel)

        def keep(stuck: Any, friction: Any, x_end: Any, accel: Any) -> Any:
            return jnp.stack([stuck, False])

        def body(carry: Any, inputs: Any) -> Any:
            dx, stuck = carry
            ctrl, accel = inputs
            bound = jnp.where(stuck, bounds[0], bounds[1])
            taken = step(mx, dx, ctrl, bound)
            friction, x_end = taken.qfrc_constraint[1], taken.qpos[0] + taken.qpos[1]
            # The host is asked only where the step may end a phase: a stuck block whose
            # friction reached its bound, or a sliding one the step held off it
            # (`_need_seen`'s saturation test); elsewhere nothing can change.
            saturated = jnp.abs(friction) >= bound * (1 - SATURATION_TOL)
            stuck_next, redo = jax.lax.cond(
                stuck == saturated, ask, keep, stuck, friction, x_end, accel
            )
            taken = jax.lax.cond(redo, lambda: step(mx, dx, ctrl, bounds[1]), lambda: taken)
            return (taken, stuck_next), outputs(taken, stuck_next)

        (dx, stuck), out = jax.lax.scan(body, (dx, stuck), (controls, plate_accel))
        return dx, stuck, out

    return jax.jit(switch if kind == "switch" else constant)


def _host_decide(key: Any, stuck: Any, friction: Any, x_end: Any, plate_accel: Any) -> Any:
    """The switch's callback from the scan: the decision of the run registered as ``key``."""
    return _DECIDERS[int(key)](stuck, friction, x_end, plate_accel)


class MjxEngine(Engine):
    """The ``mujoco-joint`` model in MJX (JAX on the CPU): joint dry friction."""

    name = "mjx"
    package = "mujoco.mjx"
    distribution = "mujoco-mjx"
    settings_space = SETTINGS
    tuned_settings = TUNED_SETTINGS
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static", "switch"),
        normal_force=False,
        stick_flag=False,
        notes=(
            "MuJoCo's joint frictionloss under JAX: one coefficient, mu_s != mu_k only by "
            "switching frictionloss in the scan ('switch'). MJX has no NoSlip solver, so a "
            "stick creeps (7e-5 x_s over 20 periods, where C MuJoCo holds exactly), and no "
            "pid actuator (the plate servo is position + velocity + motor). float32 by "
            "default. Each new model structure compiles first (~15-40 s)."
        ),
    )

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _MjxStepper(spec, meta)


class _MjxStepper(Stepper):
    """An MJX run in progress: the model, the MJX data after the steps taken, the outputs
    of every step so far.

    The engine steps whole chunks of `CHUNK` steps from its own data (one compiled scan
    per chunk), so it runs ahead of its last sample by up to ``CHUNK - 1`` steps: a call to
    `advance` takes the chunks up to the one holding its last step, and the next call takes
    its samples from the steps already taken first. The chunks a run takes, and what each
    is given, are thus the same however it is advanced.
    """

    def __init__(self, spec: RunSpec, meta: dict[str, Any]) -> None:
        import mujoco

        self.spec, self.meta = spec, meta
        self.precision = precision = str(spec.settings["precision"])
        with _precision(precision):
            import jax.numpy as jnp

            mjx = _mjx()
            model = mujoco.MjModel.from_xml_string(port_xml(spec))
            data = mujoco.MjData(model)
            qpos0, qvel0, _ = _JOINT.initial_qpos_qvel(model, spec)
            data.qpos[:], data.qvel[:] = qpos0, qvel0
            self.mx, self.dx = mjx.put_model(model), mjx.put_data(model, data)
            self.dtype = jnp.float64 if precision == "float64" else jnp.float32
            in_force = joint_settings_in_force(
                spec.settings,
                integrator=self.mx.opt.integrator,
                noslip_iterations=0,  # MJX has no NoSlip solver
                solref=np.asarray(self.mx.dof_solref[1]),
                solimp=np.asarray(self.mx.dof_solimp[1]),
            )
            meta["settings"] = {k: v for k, v in in_force.items() if k in SETTINGS}
            meta["settings"]["precision"] = str(self.dx.qpos.dtype)
            s = spec.scenario
            self.bounds = jnp.asarray([s.F_s, s.F_k], dtype=self.dtype)
            self.stuck = jnp.asarray(PaperLawSwitch(spec).stuck)
            self.key = next(k for k in range(len(_DECIDERS) + 1) if k not in _DECIDERS)
            self.jkey = jnp.asarray(self.key)
        self.scan = _scan("switch" if spec.friction == "switch" else "constant")
        _DECIDERS[self.key] = observed_switch(spec)
        self.outs: list[np.ndarray] = []  # per chunk: the 5 outputs of each step taken
        self.flags: list[np.ndarray] = []  # per chunk: the stick state after each step
        self.steps = 0  # steps of the samples asked for (those taken may run ahead)

    def advance(self, records: int) -> None:
        import jax.numpy as jnp

        s, dt = self.spec.scenario, self.spec.dt
        self.steps = records * self.spec.record_every
        with _precision(self.precision):
            for c in range(len(self.outs), -(-self.steps // CHUNK)):
                first = c * CHUNK
                controls = _JOINT.controls(s, dt, first, CHUNK)
                t_end_of_step = np.arange(first + 1, first + CHUNK + 1, dtype=np.float64) * dt
                plate_accel = -(s.omega_b**2) * s.plate_position(t_end_of_step)
                self.dx, self.stuck, (out, flag) = self.scan(
                    self.mx,
                    self.dx,
                    jnp.asarray(controls, dtype=self.dtype),
                    jnp.asarray(plate_accel, dtype=self.dtype),
                    self.stuck,
                    self.bounds,
                    self.jkey,
                )
                self.outs.append(np.asarray(out, dtype=np.float64))
                self.flags.append(np.asarray(flag))

    def trajectory(self) -> Trajectory:
        spec, meta = self.spec, self.meta
        s, steps = spec.scenario, self.steps
        t, rec = thinned_samples(spec, np.concatenate(self.outs)[:steps])
        note_plate_tracking(meta, s, rec[2], s.plate_position(t))
        meta["chunk"] = CHUNK
        if spec.friction == "switch":
            held = np.concatenate(self.flags)[:steps]
            meta["coefficient_switches"] = int(np.count_nonzero(np.diff(held.astype(np.int8))))
        return Trajectory(
            scenario=s,
            t=t,
            x=rec[0].copy(),
            v=rec[1].copy(),
            x_b=rec[2].copy(),
            v_b=rec[3].copy(),
            friction=rec[4].copy(),
            meta=meta,
        )

    def close(self) -> None:
        """Remove the run's host decision from `_DECIDERS`."""
        _DECIDERS.pop(self.key, None)
