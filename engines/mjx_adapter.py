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

Batched runs (`Engine.start_batch`, rule 22): runs on one model (cells of one eta that
differ in the plate's amplitude and frequency, and in their starts) step together in one
compiled scan (`_batch_scan`): `_step` vectorized over the runs by `jax.vmap`, the model
shared, the data stacked. The switch's control flow is the batch's, not vmapped (a
vmapped `lax.cond` runs both branches: a host call and a redone step every step): the
host is asked once in a step, where some run needs a decision, and decides for the runs
that do with each one's own `observed_switch` (`_host_decide_batch`); the step is redone
with mu_k N where some run slips, and kept for the others. Each run's samples are its run
alone's, bit for bit (tests/test_mjx_batch.py).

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
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from reference import Trajectory

from .base import BatchStepper, Capabilities, Engine, PaperLawSwitch, RunSpec, Stepper
from .mujoco_adapter import (
    INTEGRATOR,
    JOINT_SETTINGS,
    JOINT_TUNED,
    SATURATION_TOL,
    MujocoJoint,
    joint_settings_in_force,
    joint_trajectory,
    observed_switch,
    port_xml,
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


def _step(mx: Any, dx: Any, ctrl: Any, frictionloss: Any) -> Any:
    """One MJX step of ``dx`` with the plate controls ``ctrl`` and the block's
    frictionloss bound ``frictionloss`` [N]."""
    import jax

    mx = mx.replace(dof_frictionloss=mx.dof_frictionloss.at[1].set(frictionloss))
    new = _mjx().step(mx, dx.replace(ctrl=ctrl))
    # Under x64 MJX returns some integer fields wider than it was given them; the
    # scan's carry must keep its types.
    return jax.tree.map(lambda a, b: b.astype(a.dtype), dx, new)


def _outputs(dx: Any, stuck: Any) -> Any:
    """A step's outputs: the block's and the plate's positions and velocities, the
    friction (`thinned_samples`' rows), and the stick state."""
    import jax.numpy as jnp

    q, u = dx.qpos, dx.qvel
    return jnp.stack([q[0] + q[1], u[0] + u[1], q[0], u[0], dx.qfrc_constraint[1]]), stuck


def _saturated(friction: Any, bound: Any) -> Any:
    """Whether a step's friction reached its bound: the host is asked only where the step
    may end a phase, a stuck block whose friction saturated or a sliding one the step held
    off it (`_need_seen`'s test); elsewhere nothing can change."""
    import jax.numpy as jnp

    return jnp.abs(friction) >= bound * (1 - SATURATION_TOL)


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

    def constant(
        mx: Any, dx: Any, controls: Any, plate_accel: Any, stuck: Any, bounds: Any, key: Any
    ) -> Any:
        def body(dx: Any, ctrl: Any) -> Any:
            dx = _step(mx, dx, ctrl, mx.dof_frictionloss[1])
            return dx, _outputs(dx, stuck)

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
            taken = _step(mx, dx, ctrl, bound)
            friction, x_end = taken.qfrc_constraint[1], taken.qpos[0] + taken.qpos[1]
            stuck_next, redo = jax.lax.cond(
                stuck == _saturated(friction, bound), ask, keep, stuck, friction, x_end, accel
            )
            taken = jax.lax.cond(redo, lambda: _step(mx, dx, ctrl, bounds[1]), lambda: taken)
            return (taken, stuck_next), _outputs(taken, stuck_next)

        (dx, stuck), out = jax.lax.scan(body, (dx, stuck), (controls, plate_accel))
        return dx, stuck, out

    return jax.jit(switch if kind == "switch" else constant)


@functools.cache
def _batch_scan(kind: str) -> Callable[..., Any]:
    """`_scan` of a batch of runs on one model: the same steps of each run, every input
    and output with the batch as its axis (the data's leading axis, the controls' and
    plate accelerations' second: ``(CHUNK, runs, ...)``), the model shared.

    The step is `_step` vectorized over the runs (`jax.vmap`). The switch's control flow
    is the batch's: the host is asked once a step, where some run needs a decision
    (`_host_decide_batch`, given which runs do), and the step is taken again with mu_k N,
    for the runs that slip, where some run does -- so a step where no run may change
    phase costs one batched step, and no host call.
    """
    import jax
    import jax.numpy as jnp

    def select(mask: Any, new: Any, old: Any) -> Any:
        """``new``'s runs where ``mask``, ``old``'s elsewhere (leaves batched on axis 0)."""
        return jax.tree.map(
            lambda a, b: jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), a, b),
            new,
            old,
        )

    outputs = jax.vmap(_outputs)

    def constant(
        mx: Any, dx: Any, controls: Any, plate_accel: Any, stuck: Any, bounds: Any, keys: Any
    ) -> Any:
        step = jax.vmap(_step, in_axes=(None, 0, 0, None))

        def body(dx: Any, ctrl: Any) -> Any:
            dx = step(mx, dx, ctrl, mx.dof_frictionloss[1])
            return dx, outputs(dx, stuck)

        dx, out = jax.lax.scan(body, dx, controls)
        return dx, stuck, out

    def switch(
        mx: Any, dx: Any, controls: Any, plate_accel: Any, stuck: Any, bounds: Any, keys: Any
    ) -> Any:
        step = jax.vmap(_step, in_axes=(None, 0, 0, 0))
        result = jax.ShapeDtypeStruct((stuck.shape[0], 2), jnp.bool_)

        def ask(asks: Any, stuck: Any, friction: Any, x_end: Any, accel: Any) -> Any:
            return jax.pure_callback(
                _host_decide_batch, result, keys, asks, stuck, friction, x_end, accel
            )

        def keep(asks: Any, stuck: Any, friction: Any, x_end: Any, accel: Any) -> Any:
            return jnp.stack([stuck, jnp.zeros_like(stuck)], axis=1)

        def body(carry: Any, inputs: Any) -> Any:
            dx, stuck = carry
            ctrl, accel = inputs
            bound = jnp.where(stuck, bounds[:, 0], bounds[:, 1])
            taken = step(mx, dx, ctrl, bound)
            friction = taken.qfrc_constraint[:, 1]
            x_end = taken.qpos[:, 0] + taken.qpos[:, 1]
            asks = stuck == _saturated(friction, bound)
            decided = jax.lax.cond(jnp.any(asks), ask, keep, asks, stuck, friction, x_end, accel)
            stuck_next, redo = decided[:, 0], decided[:, 1]
            taken = jax.lax.cond(
                jnp.any(redo),
                lambda: select(redo, step(mx, dx, ctrl, bounds[:, 1]), taken),
                lambda: taken,
            )
            return (taken, stuck_next), outputs(taken, stuck_next)

        (dx, stuck), out = jax.lax.scan(body, (dx, stuck), (controls, plate_accel))
        return dx, stuck, out

    return jax.jit(switch if kind == "switch" else constant)


def _host_decide(key: Any, stuck: Any, friction: Any, x_end: Any, plate_accel: Any) -> Any:
    """The switch's callback from the scan: the decision of the run registered as ``key``."""
    return _DECIDERS[int(key)](stuck, friction, x_end, plate_accel)


def _host_decide_batch(
    keys: Any, asks: Any, stuck: Any, friction: Any, x_end: Any, plate_accel: Any
) -> Any:
    """The switch's callback from the batch's scan: for each run that ``asks``, the
    decision of its own law (`_host_decide`), and for the others what they keep (their
    stick state, no redo)."""
    decided = np.zeros((len(keys), 2), dtype=np.bool_)
    decided[:, 0] = stuck
    for k in np.flatnonzero(asks):
        decided[k] = _host_decide(keys[k], stuck[k], friction[k], x_end[k], plate_accel[k])
    return decided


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

    def _start_batch(
        self, specs: Sequence[RunSpec], metas: Sequence[dict[str, Any]]
    ) -> BatchStepper:
        return _MjxBatchStepper(specs, metas)


class _Model:
    """The model of a run (or of a batch's runs: one model) on the MJX device, and what
    its runs need besides: the MuJoCo model, the JAX dtype of the run's precision, the
    settings in force and the compiled chunk of steps."""

    def __init__(self, spec: RunSpec) -> None:
        import jax.numpy as jnp
        import mujoco

        self.precision = str(spec.settings["precision"])
        with _precision(self.precision):
            self.model = mujoco.MjModel.from_xml_string(port_xml(spec))
            self.mx = _mjx().put_model(self.model)
            self.dtype = jnp.float64 if self.precision == "float64" else jnp.float32
        in_force = joint_settings_in_force(
            spec.settings,
            integrator=self.mx.opt.integrator,
            noslip_iterations=0,  # MJX has no NoSlip solver
            solref=np.asarray(self.mx.dof_solref[1]),
            solimp=np.asarray(self.mx.dof_solimp[1]),
        )
        self.settings = {k: v for k, v in in_force.items() if k in SETTINGS}
        self.scan = _scan("switch" if spec.friction == "switch" else "constant")

    def data(self, spec: RunSpec, meta: dict[str, Any]) -> Any:
        """The MJX data of ``spec``'s initial state (run on this model); writes the
        settings in force into ``meta``."""
        import mujoco

        with _precision(self.precision):
            data = mujoco.MjData(self.model)
            qpos0, qvel0, _ = _JOINT.initial_qpos_qvel(self.model, spec)
            data.qpos[:], data.qvel[:] = qpos0, qvel0
            dx = _mjx().put_data(self.model, data)
        meta["settings"] = dict(self.settings)
        meta["settings"]["precision"] = str(dx.qpos.dtype)
        return dx


def _law(spec: RunSpec) -> tuple[np.ndarray, bool, int]:
    """A run's switch: its two frictionloss bounds (mu_s N, mu_k N), whether it starts
    stuck (`PaperLawSwitch`) and the key of its host decision (`observed_switch`), which
    it holds in `_DECIDERS` until it is closed (`_release`)."""
    s = spec.scenario
    key = next(k for k in range(len(_DECIDERS) + 1) if k not in _DECIDERS)
    _DECIDERS[key] = observed_switch(spec)
    return np.array([s.F_s, s.F_k]), PaperLawSwitch(spec).stuck, key


def _chunk_inputs(spec: RunSpec, chunk: int) -> tuple[np.ndarray, np.ndarray]:
    """The plate controls (rows of position, velocity, feedforward) of the ``chunk``-th
    chunk of a run, and the plate's acceleration at the end of each of its steps."""
    s, dt = spec.scenario, spec.dt
    first = chunk * CHUNK
    controls = _JOINT.controls(s, dt, first, CHUNK)
    t_end_of_step = np.arange(first + 1, first + CHUNK + 1, dtype=np.float64) * dt
    return controls, -(s.omega_b**2) * s.plate_position(t_end_of_step)


def _trajectory(
    spec: RunSpec, meta: dict[str, Any], outs: list[np.ndarray], flags: list[np.ndarray], steps: int
) -> Trajectory:
    """The trajectory of a run's first ``steps`` steps from its chunks' outputs (``outs``:
    the 5 outputs of each step; ``flags``: the stick state after each)."""
    held = np.concatenate(flags)[:steps]
    return joint_trajectory(spec, meta, np.concatenate(outs)[:steps], held, chunk=CHUNK)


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
        import jax
        import jax.numpy as jnp

        self.spec, self.meta = spec, meta
        self.model = _Model(spec)
        data = self.model.data(spec, meta)
        bounds, stuck, self.key = _law(spec)
        with _precision(self.model.precision):
            self.bounds = jnp.asarray(bounds, dtype=self.model.dtype)
            self.jkey = jnp.asarray(self.key)
            # the carry committed to the device, as the scan returns it: else the second
            # chunk's arguments differ in placement and the scan compiles again (4-5 s)
            self.dx, self.stuck = jax.device_put((data, jnp.asarray(stuck)), jax.devices()[0])
        self.outs: list[np.ndarray] = []  # per chunk: the 5 outputs of each step taken
        self.flags: list[np.ndarray] = []  # per chunk: the stick state after each step
        self.steps = 0  # steps of the samples asked for (those taken may run ahead)

    def advance(self, records: int) -> None:
        import jax.numpy as jnp

        model, dtype = self.model, self.model.dtype
        self.steps = records * self.spec.record_every
        with _precision(model.precision):
            for c in range(len(self.outs), -(-self.steps // CHUNK)):
                controls, plate_accel = _chunk_inputs(self.spec, c)
                self.dx, self.stuck, (out, flag) = model.scan(
                    model.mx,
                    self.dx,
                    jnp.asarray(controls, dtype=dtype),
                    jnp.asarray(plate_accel, dtype=dtype),
                    self.stuck,
                    self.bounds,
                    self.jkey,
                )
                self.outs.append(np.asarray(out, dtype=np.float64))
                self.flags.append(np.asarray(flag))

    def trajectory(self) -> Trajectory:
        return _trajectory(self.spec, self.meta, self.outs, self.flags, self.steps)

    def close(self) -> None:
        """Remove the run's host decision from `_DECIDERS`."""
        _DECIDERS.pop(self.key, None)


def _lanes(runs: int) -> int:
    """The lanes of a batch of ``runs`` runs: the next power of two up to 8, then the next
    multiple of 8. Each batch size compiles its own scan (~15-40 s), so a sweep's batches
    of 33..40 states (8 cells of 4 or 5 states: the sliding cycle exists in some) share one
    compilation, and copies of a run fill at most 7 lanes above 8.

    >>> [_lanes(n) for n in (1, 3, 4, 5, 8, 9, 33, 40)]
    [1, 4, 4, 8, 8, 16, 40, 40]
    """
    return 1 << (runs - 1).bit_length() if runs <= 8 else -(-runs // 8) * 8


class _MjxBatchStepper(BatchStepper):
    """MJX runs on one model stepped together (rule 22): `_MjxStepper`'s chunks of every
    run, one compiled scan a chunk for them all (`_batch_scan`), the data of the runs
    stacked along a leading axis and the model shared. Each run's steps are its own run's,
    as `_MjxStepper` takes them: the same inputs, the same host decisions (its own law's,
    `_host_decide_batch`)."""

    def __init__(self, specs: Sequence[RunSpec], metas: Sequence[dict[str, Any]]) -> None:
        import jax
        import jax.numpy as jnp

        self.specs, self.metas = tuple(specs), tuple(metas)
        self.model = _Model(specs[0])  # one model: `start_batch` checked it
        data = [self.model.data(spec, meta) for spec, meta in zip(specs, metas, strict=True)]
        laws = [_law(spec) for spec in specs]
        self.keys = [key for _, _, key in laws]
        # the batch's lanes: its runs, then copies of the first up to `_lanes` (a copy
        # changes no step of the others: it asks the host, and redoes, where run 0 does)
        self.lanes = [*range(len(specs)), *[0] * (_lanes(len(specs)) - len(specs))]
        with _precision(self.model.precision):
            self.dx = jax.tree.map(lambda *runs: jnp.stack(runs), *(data[k] for k in self.lanes))
            self.bounds = jnp.asarray(
                np.stack([laws[k][0] for k in self.lanes]), dtype=self.model.dtype
            )
            self.stuck = jnp.asarray([laws[k][1] for k in self.lanes])
            self.jkeys = jnp.asarray([self.keys[k] for k in self.lanes])
            # the carry committed to the device, as the scan returns it: else the second
            # chunk's inputs differ from the first's in their sharding, and it compiles again
            self.dx, self.stuck = jax.device_put((self.dx, self.stuck), jax.devices()[0])
        self.scan = _batch_scan("switch" if specs[0].friction == "switch" else "constant")
        # per chunk: (steps, runs, 5) outputs, in the run's precision (float32 halves the
        # memory of a batch's long runs; widening them is exact), and (steps, runs) stick states
        self.outs: list[np.ndarray] = []
        self.flags: list[np.ndarray] = []
        self.steps = 0

    def advance(self, records: int) -> None:
        import jax.numpy as jnp

        model, dtype = self.model, self.model.dtype
        self.steps = records * self.specs[0].record_every
        with _precision(model.precision):
            for c in range(len(self.outs), -(-self.steps // CHUNK)):
                inputs = [_chunk_inputs(spec, c) for spec in self.specs]
                controls = np.stack([inputs[k][0] for k in self.lanes], axis=1)
                plate_accel = np.stack([inputs[k][1] for k in self.lanes], axis=1)
                self.dx, self.stuck, (out, flag) = self.scan(
                    model.mx,
                    self.dx,
                    jnp.asarray(controls, dtype=dtype),
                    jnp.asarray(plate_accel, dtype=dtype),
                    self.stuck,
                    self.bounds,
                    self.jkeys,
                )
                self.outs.append(np.asarray(out))
                self.flags.append(np.asarray(flag))

    def trajectory(self, index: int) -> Trajectory:
        meta = self.metas[index]
        meta["batch"] = len(self.specs)
        outs = [out[:, index] for out in self.outs]
        flags = [flag[:, index] for flag in self.flags]
        return _trajectory(self.specs[index], meta, outs, flags, self.steps)

    def close(self) -> None:
        """Remove the runs' host decisions from `_DECIDERS`."""
        for key in self.keys:
            _DECIDERS.pop(key, None)
