"""MuJoCo Warp (mujoco-warp 4.0 on Warp's CPU device) adapter: the ``mujoco-joint`` model
stepped by MuJoCo Warp's kernels.

The model is `MujocoJoint`'s (``engines.mujoco_adapter``: the same MJCF, servo gains,
setpoints and initial state, so the variants differ only in the engine that steps them):
a heavy plate on a slide joint servoed onto x_b = A sin(omega_b t), the block a child body
on a slide joint relative to the plate whose ``frictionloss`` is the dry friction bound
mu N, the spring a fixed tendon on the block's absolute position. One change MuJoCo Warp
needs, MJX's too: it has no ``pid`` gain (``put_model`` raises NotImplementedError), so the
plate's ``pid`` actuator becomes the position, velocity and motor actuators it sums
(`servo_without_pid`).

Settings: mujoco-joint's (`JOINT_SETTINGS`: MuJoCo Warp has every integrator and the NoSlip
solver, though not NoSlip under the discrete integrator, a failed run with its message).
Euler stays, as in C MuJoCo: with the tuned rest, over the stick-slip case's first 1000
steps (kinetic, against its one-coefficient system, dt = 1e-5) 9.5e-4 x_s against 2.8e-2
(RK4) and 2.6e-3 (implicit, implicitfast).
Profiles: ``tuned`` is mujoco-joint's (Euler, frictionloss ``solref`` 2 dt and ``solimp``
0.99, one NoSlip sweep; each measured in C MuJoCo, see `JOINT_TUNED`), measured here
in MuJoCo Warp as a whole and for NoSlip alone. As a whole: 1.227e-3 x_s of error on the
stick-slip case's first 2800 steps at dt = 1e-5, against 3.046 x_s with MuJoCo's defaults
(``default``, far too soft for a 0.47 g block). NoSlip: unlike MJX, MuJoCo Warp has a NoSlip
solver, so the sweep stays: in continuous stick (one surface period of alpha 1.2, Omega
0.8, ``static``, dt = 1e-5) the block creeps 8.6e-10 x_s with it (float32 rounding; C
MuJoCo: 2e-18) and 7.04e-5 x_s without it (C MuJoCo without it: the same 7.04e-5, MJX's
figure).

Stepping: one `mujoco_warp.step` per step in a Python loop inside
``warp.ScopedDevice("cpu")`` (CUDA graph capture, MuJoCo Warp's fast path, is CUDA only),
the control row written before it and the state read back after it. A step is ~125
kernel launches, each costing Python's launch overhead, so a run goes at ~200 steps/s
whatever the model's size; the same launches step many worlds at once (``nworld``), which
`MujocoWarp.world_steps_per_second` measures. The first run in a process loads the
compiled kernels (3.3 s for a whole first run, measured on the loaded machine); the first
run on a machine compiles them (84 s there), into Warp's kernel cache (``$WARP_CACHE_PATH``,
else the user cache directory, ``~/.cache/warp/<version>`` on Linux; 5.5 MB), which every
later process reuses. Nothing else is written.

Batched runs (`Engine.start_batch`, rule 22): the runs of a batch (cells of one eta that
differ in the plate's amplitude and frequency, and in their starts) are the worlds of one
data, stepped by the same launches: the plate's controls a row a world, and the block's
``dof_frictionloss`` a row a world (a model field MuJoCo Warp batches:
``put_model(batch_sizes=...)``, its kernels reading row ``worldid % rows``). The switch
decides for each world by its run's own `observed_switch`; where some world slips, every
world goes back to the state saved before the step and takes it again, those that slip
with mu_k N, the others with their bound (one launch steps every world, not some). Each
run's samples are its run alone's, bit for bit (a world's float32 step reads its own rows
only; tests/test_mjwarp_batch.py), and a run alone is a batch of one world. Measured by
``python -m compare.bench.batch_speed --engine mujoco-warp --steps 500`` (`switch`, build
included, medians of 3, on the shared 2-core machine): a batch of 8 states steps 615
state-steps/s against 81 one at a time (7.6x), one of 24 states 1.81e3 against 79 (22.9x):
a step costs about the same launches for 1 to 24 worlds.

Friction is the frictionloss constraint force on the block's joint (``qfrc_constraint``),
the friction the step applied; sample k is the state after k steps with the friction of
step k, and the first sample repeats the first step's.

Friction modes: ``"kinetic"`` and ``"static"`` keep ``dof_frictionloss``. ``"switch"``
emulates the paper's law (eqs. 1, 15) the way ``mujoco-joint`` does, by the decisions of
`observed_switch` (MJX's too) on what each step showed: a stuck block whose friction
saturated at mu_s N slips, and the step is taken again with mu_k N from the state saved
before it; a sliding block the step stopped is granted the stick where the force to hold
it, m x_b'' + k x, is within F_k, else it slides on reversed.

Precision: MuJoCo Warp computes in float32 (its only precision).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import sys
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from reference import Scenario, Trajectory

from .base import BatchStepper, Capabilities, Engine, PaperLawSwitch, RunSpec, Stepper
from .mujoco_adapter import (
    JOINT_SETTINGS,
    JOINT_TUNED,
    SATURATION_TOL,
    MujocoJoint,
    joint_settings_in_force,
    joint_trajectory,
    observed_switch,
    port_xml,
)

__all__ = ["MujocoWarp"]

#: The model MuJoCo Warp steps is mujoco-joint's.
_JOINT = MujocoJoint()


@functools.cache
def _warp() -> tuple[Any, Any]:
    """`warp` and `mujoco_warp`, Warp initialised without its greeting (printed to stdout
    at Warp's log level INFO) and without the native "CUDA driver not found" warning it
    writes to file descriptor 2 on a machine without a GPU: either would land in a CLI's
    output."""
    import warp as wp

    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null, _quiet(wp):
            os.dup2(null.fileno(), 2)
            wp.init()
            import mujoco_warp

            ctypes.CDLL(None).fflush(None)
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return wp, mujoco_warp


@contextlib.contextmanager
def _quiet(wp: Any) -> Iterator[None]:
    """Warp's log level at WARNING for the block, as it was afterwards: Warp prints a line
    for every module it compiles or loads at level INFO (its default), on a run's first
    steps."""
    level = wp.config.log_level
    wp.config.log_level = wp.LOG_WARNING
    try:
        yield
    finally:
        wp.config.log_level = level


class _World:
    """The MuJoCo Warp model and data of runs on the CPU device: one world per run of
    ``specs`` (their model is the first's: `Engine.start_batch` checked they share it),
    each from its run's start, with its own row of ``dof_frictionloss`` (a model field
    MuJoCo Warp batches per world, ``put_model(batch_sizes=...)``); and the host views a
    stepping loop writes and reads."""

    def __init__(self, specs: Sequence[RunSpec]) -> None:
        import mujoco

        wp, mjw = _warp()
        self.wp, self.mjw = wp, mjw
        mjm = mujoco.MjModel.from_xml_string(port_xml(specs[0]))
        mjd = mujoco.MjData(mjm)
        qpos, qvel, _ = _JOINT.initial_qpos_qvel(mjm, specs[0])
        mjd.qpos[:], mjd.qvel[:] = qpos, qvel
        nworld = len(specs)
        with self.on_cpu():
            self.m = mjw.put_model(mjm, batch_sizes={"dof_frictionloss": nworld})
            # no overflow warnings printed from the kernels ("Nan, Inf or huge value in
            # QACC ..."): a diverged run is a failed run (rule 10), not a line in the output
            self.m.opt.warn_overflow = 0
            self.d = mjw.put_data(mjm, mjd, nworld=nworld)
        #: Host views of the device arrays (the CPU device shares its memory with numpy).
        self.ctrl = self.d.ctrl.numpy()
        self.frictionloss = self.m.dof_frictionloss.numpy()
        self.qpos, self.qvel = self.d.qpos.numpy(), self.d.qvel.numpy()
        self.qfrc = self.d.qfrc_constraint.numpy()
        for k, spec in enumerate(specs[1:], start=1):
            self.qpos[k], self.qvel[k], _ = _JOINT.initial_qpos_qvel(mjm, spec)
        #: What a step starts from (`save`, `restore`): the state and the solver warmstart.
        self._state = (self.d.qpos, self.d.qvel, self.d.qacc_warmstart, self.d.time)
        self._saved = [wp.empty_like(a) for a in self._state]

    def on_cpu(self) -> contextlib.ExitStack:
        """The context MuJoCo Warp runs in: Warp's CPU device, Warp quiet (`_quiet`)."""
        stack = contextlib.ExitStack()
        stack.enter_context(self.wp.ScopedDevice("cpu"))
        stack.enter_context(_quiet(self.wp))
        return stack

    def save(self) -> None:
        """Keep what the next step starts from, for `restore`."""
        for kept, now in zip(self._saved, self._state, strict=True):
            self.wp.copy(kept, now)

    def restore(self) -> None:
        """Back to the state `save` kept: a step from it is the step taken from there."""
        for kept, now in zip(self._saved, self._state, strict=True):
            self.wp.copy(now, kept)

    def step(self, ctrl: Any) -> None:
        """One step of every world with the control row(s) ``ctrl`` (one row, or one a
        world)."""
        self.ctrl[:] = ctrl
        self.mjw.step(self.m, self.d)


class MujocoWarp(Engine):
    """The ``mujoco-joint`` model in MuJoCo Warp on the CPU: joint dry friction, float32."""

    name = "mujoco-warp"
    package = "mujoco_warp"
    distribution = "mujoco-warp"
    settings_space = JOINT_SETTINGS
    tuned_settings = JOINT_TUNED
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static", "switch"),
        normal_force=False,
        stick_flag=False,
        notes=(
            "MuJoCo's joint frictionloss in MuJoCo Warp (float32, Warp's CPU device): one "
            "coefficient, mu_s != mu_k only by switching frictionloss between steps "
            "('switch'). No pid actuator (the plate servo is position + velocity + motor). "
            "~200 steps/s on the CPU (Python launch overhead, the same for many worlds at "
            "once); the first run on a machine compiles Warp's kernels (~45-85 s)."
        ),
    )

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _WarpStepper(spec, meta)

    def _start_batch(
        self, specs: Sequence[RunSpec], metas: Sequence[dict[str, Any]]
    ) -> BatchStepper:
        return _WarpBatchStepper(specs, metas)

    def world_steps_per_second(
        self, scenario: Scenario, *, t_end: float, dt: float, nworld: int, profile: str = "tuned"
    ) -> float:
        """World-steps per second of the bare engine stepping ``nworld`` copies of the run
        at once (MuJoCo Warp's batched worlds), for the batched speed-up against one world:
        the run's model, start and plate controls (``kinetic``), one control write and one
        `mujoco_warp.step` a step for all worlds, nothing read back; the model's build and
        the first step (which loads, or on a first run compiles, the kernels) not timed.

        Raises
        ------
        ValueError
            For ``nworld`` not an integer >= 1, or arguments out of range as `run_spec`.
        """
        if isinstance(nworld, bool) or not isinstance(nworld, int) or nworld < 1:
            raise ValueError(f"nworld must be an integer >= 1, got {nworld!r}")
        spec = self.run_spec(scenario, t_end=t_end, dt=dt, friction="kinetic", profile=profile)
        world = _World([spec] * nworld)
        control = _JOINT.controls(spec.scenario, spec.dt, 0, spec.steps + 1)
        with world.on_cpu():
            world.step(control[0])
            world.wp.synchronize()
            start = time.perf_counter()
            for row in control[1:]:
                world.step(row)
            world.wp.synchronize()
            elapsed = time.perf_counter() - start
        return spec.steps * nworld / elapsed


class _WarpStepper(Stepper):
    """A MuJoCo Warp run in progress: a batch of one world (`_WarpBatchStepper`)."""

    def __init__(self, spec: RunSpec, meta: dict[str, Any]) -> None:
        self.runs = _WarpBatchStepper([spec], [meta], batch=False)

    def advance(self, records: int) -> None:
        self.runs.advance(records)

    def trajectory(self) -> Trajectory:
        return self.runs.trajectory(0)


class _WarpBatchStepper(BatchStepper):
    """MuJoCo Warp runs in progress, one world each in one `_World` (rule 22): the model
    and data after the steps taken, each run's switch state and the outputs of every step
    so far.

    It steps one step at a time from its own data, so a run in chunks is the one-shot run.
    A step is one `mujoco_warp.step` of every world, each with its run's plate controls
    and frictionloss; the switch decides for each world by its run's own `observed_switch`,
    asked only where the step may end a phase (as MJX's batch: a stuck block whose
    friction saturated, or a sliding one held off its bound). Where some run slips,
    every world goes back to the state saved before the step and takes it again, the runs
    that slip with mu_k N, the others with the bound they had: a world's step depends on
    its own data only, so theirs is the same step again, bit for bit
    (tests/test_mjwarp_batch.py).
    """

    def __init__(
        self, specs: Sequence[RunSpec], metas: Sequence[dict[str, Any]], *, batch: bool = True
    ) -> None:
        self.specs, self.metas, self.batch = tuple(specs), tuple(metas), batch
        self.world = _World(specs)
        m = self.world.m
        in_force = joint_settings_in_force(
            specs[0].settings,
            integrator=m.opt.integrator,
            noslip_iterations=m.opt.noslip_iterations,
            solref=m.dof_solref.numpy()[0, 1],
            solimp=m.dof_solimp.numpy()[0, 1],
        )
        for meta in metas:
            meta["settings"] = dict(in_force)
        self.switch = specs[0].friction == "switch"
        #: Each run's frictionloss bounds (mu_s N, mu_k N), stick state and decisions.
        self.bounds = np.array([(s.scenario.F_s, s.scenario.F_k) for s in specs])
        self.stuck = np.array([PaperLawSwitch(spec).stuck for spec in specs])
        self.decide = [observed_switch(spec) for spec in specs]
        self.outs: list[np.ndarray] = []  # per advance: (steps, runs, 5) outputs, float32
        self.flags: list[np.ndarray] = []  # per advance: (steps, runs) stick states
        self.steps = 0  # steps taken
        self.redone = np.zeros(len(specs), dtype=np.int64)  # steps redone, per run

    def advance(self, records: int) -> None:
        specs, world = self.specs, self.world
        dt = specs[0].dt
        stop = records * specs[0].record_every
        first, nstep = self.steps, stop - self.steps
        control = np.stack([_JOINT.controls(s.scenario, dt, first, nstep) for s in specs], axis=1)
        t_end_of_step = np.arange(first + 1, stop + 1, dtype=np.float64) * dt
        plate_accel = np.stack(
            [-(s.scenario.omega_b**2) * s.scenario.plate_position(t_end_of_step) for s in specs],
            axis=1,
        )
        out = np.empty((nstep, len(specs), 5), dtype=np.float32)
        flag = np.empty((nstep, len(specs)), dtype=bool)
        qpos, qvel, frc = world.qpos, world.qvel, world.qfrc
        with world.on_cpu():
            for j in range(nstep):
                if self.switch:
                    bound = np.where(self.stuck, self.bounds[:, 0], self.bounds[:, 1])
                    world.frictionloss[:, 1] = bound
                    if self.stuck.any():
                        world.save()
                world.step(control[j])
                if self.switch:
                    redo = self._decide(bound, plate_accel[j])
                    if redo.any():  # a slip in this step: take it again with mu_k N
                        world.restore()
                        world.frictionloss[redo, 1] = self.bounds[redo, 1]
                        world.step(control[j])
                        self.redone += redo
                out[j, :, 0] = qpos[:, 0] + qpos[:, 1]
                out[j, :, 1] = qvel[:, 0] + qvel[:, 1]
                out[j, :, 2] = qpos[:, 0]
                out[j, :, 3] = qvel[:, 0]
                out[j, :, 4] = frc[:, 1]
                flag[j] = self.stuck
        self.outs.append(out)
        self.flags.append(flag)
        self.steps = stop

    def _decide(self, bound: np.ndarray, plate_accel: np.ndarray) -> np.ndarray:
        """The switch's decisions on the step just taken with frictionloss ``bound``
        (per run), the plate's accelerations at its end given: each run's stick state
        updated, and the runs whose step is to be redone (a slip)."""
        world = self.world
        friction = world.qfrc[:, 1]
        x_end = world.qpos[:, 0] + world.qpos[:, 1]
        # `_need_seen`'s test of saturation (a NaN saturates: a stuck run asks, and slips)
        saturated = ~(np.abs(friction) < bound * (1 - SATURATION_TOL))
        redo = np.zeros(len(self.specs), dtype=bool)
        for k in np.flatnonzero(self.stuck == saturated):
            decided = self.decide[k](self.stuck[k], friction[k], float(x_end[k]), plate_accel[k])
            self.stuck[k], redo[k] = decided
        return redo

    def trajectory(self, index: int) -> Trajectory:
        spec, meta = self.specs[index], self.metas[index]
        notes: dict[str, Any] = {"precision": "float32"}
        if self.switch:
            notes["redone_steps"] = int(self.redone[index])
        if self.batch:
            notes["batch"] = len(self.specs)
        per_step = np.concatenate([out[:, index] for out in self.outs])
        held = np.concatenate([flag[:, index] for flag in self.flags])
        return joint_trajectory(spec, meta, per_step, held, **notes)
