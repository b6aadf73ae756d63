"""MuJoCo adapters: the wiper system on a real, actuated plate, two ways to model friction.

Both variants drive a heavy plate body on a slide joint with a ``pid`` actuator (position
and velocity setpoints plus a feedforward force) so that it follows x_b = A sin(omega_b t)
on the discrete path of MuJoCo's semi-implicit Euler step; the block is pulled to the
origin by a linear spring of stiffness k.

- ``mujoco-joint``: the block is a child body on a slide joint *relative to the plate*
  whose ``frictionloss`` is the dry-friction bound mu N; the spring is a fixed tendon over
  the plate and block joints, i.e. on the block's absolute position.
- ``mujoco-contact``: the block is a box on slide-x and slide-z joints resting on a plate
  box, pressed by gravity and a constant actuator force P; friction is MuJoCo's contact
  friction, the normal force the contact's.

MuJoCo has one friction coefficient. ``"kinetic"`` and ``"static"`` keep it constant and
run in C through `mujoco.rollout`; ``"switch"`` emulates the paper's law (eqs. 1, 15) in
a stepping loop: mu_s while stuck, mu_k while sliding, a stick beginning only where the
friction needed to stick is within the kinetic bound.

Settings (`JOINT_SETTINGS`, `CONTACT_SETTINGS`): MuJoCo's integrator, NoSlip sweeps and
the softness of the friction constraint (joint: the frictionloss row's ``solreffriction``
and ``solimpfriction``; contact: the contacts' ``solref`` and ``solimp``, which soften the
normal and the friction rows alike), the contact's cone and impratio; the defaults a new
MuJoCo user gets, the tuned changes in `JOINT_TUNED` and `CONTACT_TUNED`. A time constant
is MuJoCo's in seconds, or, where its ``_steps`` setting is above 0, that many steps of dt
(the tuned ones scale with the step).

A run in which MuJoCo warned that the simulation is unstable (`UNSTABLE_WARNINGS`) is a
failed run with MuJoCo's message: MuJoCo resets the state to the model's and steps on, so
the samples after the warning are not the system's (at alpha = 1e12 such a run looked
``ok`` with an error of 5e11 x_s).
"""

from __future__ import annotations

import math
import re
from abc import abstractmethod
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from reference import Scenario, Trajectory

from .base import Capabilities, Engine, PaperLawSwitch, RunSpec, Stepper, note_plate_tracking
from .settings import Setting, SettingsSpace, SettingValue

__all__ = [
    "CONES",
    "CONTACT_SETTINGS",
    "CONTACT_TUNED",
    "INTEGRATOR",
    "INTEGRATORS",
    "JOINT_SETTINGS",
    "JOINT_TUNED",
    "SLIP_CHECKS",
    "UNSTABLE_WARNINGS",
    "MujocoContact",
    "MujocoJoint",
    "joint_settings_in_force",
    "joint_trajectory",
    "observed_switch",
    "port_xml",
    "servo_without_pid",
]

FloatArray = NDArray[np.float64]

#: Ways to switch from mu_s to mu_k at the onset of a slide (see `_switch_loop`).
SLIP_CHECKS = ("redo", "predict")
#: Plate mass over block mass: heavy enough that the block's reaction barely moves it.
PLATE_MASS_RATIO = 1e4
#: Plate servo bandwidth times dt. Semi-implicit Euler keeps the critically damped servo
#: stable up to about 1; 0.2 leaves margin while the stiffness M (0.2/dt)^2 holds the
#: plate within ~1e-7 x_s of x_b under the block's reaction (measured).
PLATE_BANDWIDTH_DT = 0.2
#: A friction force within this relative distance of its bound counts as saturated
#: (sliding). The Newton solver and the NoSlip sweep clamp friction at the bound to
#: rounding; a held stick stays further from it than 1e-6 except at the instant it slips.
SATURATION_TOL = 1e-6
#: MuJoCo's warnings that the simulation is unstable: a NaN, an Inf or a value beyond
#: mjMAXVAL (1e10) in qpos, qvel, qacc or ctrl. MuJoCo counts them in ``MjData.warning``
#: and, unless told not to, resets the state and goes on; a run with any is failed.
UNSTABLE_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL")


#: MuJoCo's integrators by their MJCF names, in `mujoco.mjtIntegrator`'s order.
INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast", "discrete")
#: MuJoCo's friction cones by their MJCF names, in `mujoco.mjtCone`'s order.
CONES = ("pyramidal", "elliptic")
#: The impedance range MuJoCo clamps solimp's dmin and dmax to (mjMINIMP, mjMAXIMP).
IMPEDANCE_RANGE = (1e-4, 0.9999)

INTEGRATOR = Setting(
    "integrator", "Euler", "MuJoCo's numerical integrator (option integrator)", choices=INTEGRATORS
)
NOSLIP_ITERATIONS = Setting(
    "noslip_iterations",
    0,
    "the passes of the NoSlip solver, which re-solves the friction rows without their "
    "softness after the main solver (0 turns it off; MuJoCo takes any count >= 0)",
    low=0,
    high=100,
)


def _softness_settings(solref: str, solimp: str, rows: str) -> tuple[Setting, ...]:
    """The settings of a constraint's softness, MuJoCo's ``solref`` and ``solimp`` of the
    ``rows`` (named by their MJCF attributes ``solref``, ``solimp``): the time constant
    solref[0] in seconds or in steps of dt, and the impedances solimp[0:2] (dmin, dmax).

    The damping ratio solref[1] (1) and solimp's width (1 mm), midpoint and power stay at
    MuJoCo's defaults: the tuned profiles did not change them.
    """
    low, high = IMPEDANCE_RANGE
    return (
        Setting(
            f"{solref}_timeconst",
            0.02,
            f"the time constant of the {rows}, {solref}[0] (smaller: stiffer; MuJoCo's "
            "refsafe raises one under 2 dt to 2 dt; MuJoCo takes any > 0)",
            unit="s",
            low=1e-6,
            high=1.0,
            log=True,
        ),
        Setting(
            f"{solref}_timeconst_steps",
            0.0,
            f"the time constant {solref}[0] as this many steps of dt, in place of "
            f"{solref}_timeconst, where above 0 (0: off; refsafe raises one under 2 to 2)",
            low=0.0,
            high=100.0,
        ),
        Setting(
            f"{solimp}_dmin",
            0.9,
            f"the impedance of the {rows} at zero violation, {solimp}[0] (nearer 1: harder)",
            low=low,
            high=high,
        ),
        Setting(
            f"{solimp}_dmax",
            0.95,
            f"the impedance of the {rows} at full violation, {solimp}[1] (nearer 1: harder)",
            low=low,
            high=high,
        ),
    )


#: The settings of ``mujoco-joint`` (and of MJX's and MuJoCo Warp's ports of its model).
JOINT_SETTINGS = SettingsSpace(
    INTEGRATOR,
    NOSLIP_ITERATIONS,
    *_softness_settings("solreffriction", "solimpfriction", "frictionloss row"),
)
#: ``mujoco-joint``'s ``"tuned"`` profile: its changes to `JOINT_SETTINGS`' defaults.
JOINT_TUNED: dict[str, SettingValue] = {
    # One NoSlip sweep re-solves the friction row without regularisation, which removes
    # the creep of the soft frictionloss constraint during a stick (0.213 x_s over 20
    # periods of continuous stick at dt = 1e-5 with the defaults; the plate's own tracking
    # error, 1.3e-7 x_s, with the tuned profile: tests/test_mujoco_adapter.py).
    "noslip_iterations": 1,
    # Friction rows are first order: solref[0] is the decay time of a residual slip
    # velocity, here the shortest refsafe allows (2 dt); solimp 0.99 is the impedance,
    # close to a hard constraint. The tuned profile as a whole: 1.23e-3 x_s of error on
    # the stick-slip case at dt = 1e-5, against 3.05 x_s with MuJoCo's defaults.
    "solreffriction_timeconst_steps": 2.0,
    "solimpfriction_dmin": 0.99,
    "solimpfriction_dmax": 0.99,
    # Not changed, measured: Euler (MuJoCo's default) is kept, every other integrator is
    # less accurate here: with the changes above, over a surface period of the stick-slip
    # case at dt = 1e-5 (switch), 1.23e-3 x_s (Euler) against 2.1e-2 (RK4), 3.8e-3
    # (implicit, implicitfast) and 1.9e-2 (discrete).
}

#: The settings of ``mujoco-contact``.
CONTACT_SETTINGS = SettingsSpace(
    INTEGRATOR,
    Setting("cone", "pyramidal", "the contact friction cone (option cone)", choices=CONES),
    Setting(
        "impratio",
        1.0,
        "the friction-to-normal impedance ratio of elliptic cones: above 1 the friction "
        "rows are harder than the normal row (MuJoCo takes any > 0)",
        low=0.1,
        high=1000.0,
        log=True,
    ),
    NOSLIP_ITERATIONS,
    *_softness_settings("solref", "solimp", "contact's normal and friction rows"),
)
#: ``mujoco-contact``'s ``"tuned"`` profile: its changes to `CONTACT_SETTINGS`' defaults.
CONTACT_TUNED: dict[str, SettingValue] = {
    # Elliptic cones (MuJoCo's recommended model; pyramidal measured the same); impratio
    # 100 makes the friction rows 100x harder than the normal row (3 % smaller error than
    # 1); one NoSlip sweep cuts the creep of a held stick from 6e-7 to 5e-8 x_s (the
    # plate's tracking error).
    "cone": "elliptic",
    "impratio": 100.0,
    "noslip_iterations": 1,
    # Contact time constant 5 dt, critically damped, impedance 0.99. MuJoCo's convex
    # contact model lifts a sliding block (normal velocity ~ mu |v_rel|), so it hops at
    # every slip onset: stiffer contacts (2-4 dt) hop harder and spike the normal force
    # (to 150x N at 2 dt), softer ones (>= 6 dt) lag; 5 dt measured the smallest error on
    # the stick-slip case (1.6e-2 x_s).
    "solref_timeconst_steps": 5.0,
    "solimp_dmin": 0.99,
    "solimp_dmax": 0.99,
    # Not changed, measured as for mujoco-joint: Euler, 1.42e-2 x_s against 0.109 (RK4),
    # 1.94e-2 (implicit, implicitfast) and 1.64e-2 (discrete).
}


def _timeconst(settings: Mapping[str, SettingValue], solref: str, dt: float) -> float:
    """The time constant [s] the settings give solref[0]: ``_timeconst_steps`` steps of
    ``dt`` where above 0, else ``_timeconst``."""
    steps = float(settings[f"{solref}_timeconst_steps"])
    return steps * dt if steps > 0 else float(settings[f"{solref}_timeconst"])


def _softness_xml(settings: Mapping[str, SettingValue], solref: str, solimp: str, dt: float) -> str:
    """The MJCF attributes ``solref`` and ``solimp`` (by those names) of the settings."""
    timeconst = _timeconst(settings, solref, dt)
    dmin, dmax = settings[f"{solimp}_dmin"], settings[f"{solimp}_dmax"]
    return f'{solref}="{timeconst!r} 1" {solimp}="{dmin!r} {dmax!r} 0.001"'


def _softness_in_force(
    settings: Mapping[str, SettingValue], solref: str, solimp: str, ref: Any, imp: Any
) -> dict[str, SettingValue]:
    """The softness settings in force, read back from an engine's solref row ``ref`` and
    solimp row ``imp`` (the ``_steps`` setting is the adapter's: its time constant shows in
    ``_timeconst``)."""
    return {
        f"{solref}_timeconst": float(ref[0]),
        f"{solref}_timeconst_steps": settings[f"{solref}_timeconst_steps"],
        f"{solimp}_dmin": float(imp[0]),
        f"{solimp}_dmax": float(imp[1]),
    }


def joint_settings_in_force(
    settings: Mapping[str, SettingValue],
    *,
    integrator: int,
    noslip_iterations: int,
    solref: Any,
    solimp: Any,
) -> dict[str, SettingValue]:
    """`JOINT_SETTINGS` in force in an engine that steps ``mujoco-joint``'s model (C
    MuJoCo, MJX, MuJoCo Warp), from what it holds: its integrator (a `mujoco.mjtIntegrator`
    value), NoSlip count and the block joint's frictionloss solref and solimp rows."""
    return {
        "integrator": INTEGRATORS[int(integrator)],
        "noslip_iterations": int(noslip_iterations),
        **_softness_in_force(settings, "solreffriction", "solimpfriction", solref, solimp),
    }


@dataclass(frozen=True)
class _Layout:
    """Where the recorded quantities live in MuJoCo's state and sensor vectors."""

    qpos: int  # offset of qpos in the full-physics state
    qvel: int  # offset of qvel
    nstate: int


class _MujocoEngine(Engine):
    """The bookkeeping both variants share: controls, rollout, the switch loop, output."""

    package = "mujoco"
    distribution = "mujoco"

    def __init__(self, *, slip_check: str = "redo") -> None:
        if slip_check not in SLIP_CHECKS:
            raise ValueError(f"slip_check must be one of {list(SLIP_CHECKS)}, got {slip_check!r}")
        self.slip_check = slip_check

    # --- what a variant defines ---------------------------------------------------------

    #: Plate mass seen by the servo's feedforward (plate plus what it carries) / block mass.
    carried_mass_ratio: ClassVar[float]

    @abstractmethod
    def xml(
        self, scenario: Scenario, dt: float, settings: Mapping[str, SettingValue], mu: float
    ) -> str:
        """The MJCF model for one run: a point of the variant's `settings_space` at step
        ``dt``, friction coefficient ``mu``."""

    @abstractmethod
    def settings_in_force(
        self, model: Any, settings: Mapping[str, SettingValue]
    ) -> dict[str, SettingValue]:
        """The settings ``model`` (a compiled `mujoco.MjModel`) holds, read back from it."""

    @abstractmethod
    def set_mu(self, model: Any, scenario: Scenario, mu: float) -> None:
        """Change the friction coefficient of a compiled model in place."""

    @abstractmethod
    def initial_qpos_qvel(
        self, model: Any, spec: RunSpec
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """qpos, qvel and a solver warmstart (qacc) for the run's initial state."""

    @abstractmethod
    def block_state(self, qpos: FloatArray, qvel: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Absolute block position and velocity from stacked qpos, qvel rows."""

    @abstractmethod
    def forces(
        self, scenario: Scenario, x: FloatArray, sensordata: FloatArray
    ) -> tuple[FloatArray, FloatArray | None]:
        """Friction on the block and normal force (or None) from stacked sensor rows."""

    # --- the run --------------------------------------------------------------------------

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _MujocoStepper(self, spec, meta)

    @contextmanager
    def _bare_loop(self, spec: RunSpec) -> Iterator[Callable[[], None]]:
        """The bare engine on this adapter's model: the same model, initial state and
        controls as `simulate`, stepped the leanest way the mode allows -- one
        `mujoco.rollout` call for a constant friction, a Python loop of ``ctrl`` writes and
        `mujoco.mj_step` calls for ``"switch"`` (which must step in Python to change the
        friction between steps). Nothing is recorded."""
        import mujoco
        from mujoco import rollout

        s, dt = spec.scenario, spec.dt
        model = mujoco.MjModel.from_xml_string(self.xml(s, dt, spec.settings, spec.mu_start))
        data = mujoco.MjData(model)
        qpos, qvel, warm = self.initial_qpos_qvel(model, spec)
        control = self.controls(s, dt, 0, spec.steps)
        if spec.friction == "switch":
            data.qpos[:], data.qvel[:], data.qacc_warmstart[:] = qpos, qvel, warm

            def loop() -> None:
                ctrl, step = data.ctrl, mujoco.mj_step
                for row in control:
                    ctrl[:] = row
                    step(model, data)

        else:
            layout = _layout(model)
            state = np.zeros(layout.nstate)
            state[layout.qpos : layout.qpos + model.nq] = qpos
            state[layout.qvel : layout.qvel + model.nv] = qvel

            def loop() -> None:
                rollout.rollout(model, data, state, control[None], initial_warmstart=warm[None])

        yield loop

    def controls(self, scenario: Scenario, dt: float, first: int, nstep: int) -> FloatArray:
        """Plate servo inputs (position, velocity setpoints, feedforward) for the
        ``nstep`` steps from step ``first`` on.

        The setpoints are the discrete path of semi-implicit Euler through x_b(t_i): the
        velocity entering step i is the backward secant (x_b(t_i) - x_b(t_{i-1})) / dt
        (the exact x_b'(0) at i = 0), and the feedforward is the carried mass times the
        change of that velocity over the step, so a plate on the path stays on it.
        """
        lo = max(first - 1, 0)
        t = np.arange(lo, first + nstep + 1, dtype=np.float64) * dt
        xb = scenario.plate_position(t)
        vel = np.diff(xb) / dt  # entering steps lo + 1 .. first + nstep
        if first == 0:
            vel = np.concatenate([[float(scenario.plate_velocity(0.0))], vel])
        carried = self.carried_mass_ratio * scenario.mass
        ff = carried * np.diff(vel) / dt
        return np.column_stack([xb[first - lo : first - lo + nstep], vel[:-1], ff])

    @abstractmethod
    def _block_x(self, data: Any) -> float:
        """Absolute block position in a live MjData."""

    @abstractmethod
    def _friction_normal(self, scenario: Scenario, data: Any) -> tuple[float, float]:
        """Friction on the block and normal force of the last step, from a live MjData."""

    @abstractmethod
    def _normal(self, scenario: Scenario, data: Any) -> float:
        """The normal force the stick bound of the next step is scaled with."""

    def _trajectory(
        self,
        spec: RunSpec,
        meta: dict[str, Any],
        layout: _Layout,
        states: FloatArray,
        sensors: FloatArray,
    ) -> Trajectory:
        s = spec.scenario
        t = states[:, 0]
        qpos = states[:, layout.qpos : layout.qvel]
        qvel = states[:, layout.qvel : layout.qvel + (layout.qvel - layout.qpos)]
        x, v = self.block_state(qpos, qvel)
        friction, normal = self.forces(s, x, sensors)
        x_b, v_b = qpos[:, 0], qvel[:, 0]
        note_plate_tracking(meta, s, x_b, s.plate_position(t))
        if normal is not None:
            meta["normal_min"], meta["normal_max"] = float(normal.min()), float(normal.max())
        return Trajectory(
            s, t, x, v, x_b.copy(), v_b.copy(), friction, None, normal, None, meta=meta
        )


class _MujocoStepper(Stepper):
    """A MuJoCo run in progress: the model and data, the switch's state, the samples so far.

    Sample i is the state before step i with the sensors of step i (they describe the
    state it starts from), so the stepper runs one step ahead of its last sample: a call
    to `advance` takes the steps up to and including the one of its last sample, and the
    next call continues from the state that step left, with its warmstart.
    """

    def __init__(self, engine: _MujocoEngine, spec: RunSpec, meta: dict[str, Any]) -> None:
        import mujoco

        s = spec.scenario
        self.engine, self.spec, self.meta = engine, spec, meta
        self.model = mujoco.MjModel.from_xml_string(
            engine.xml(s, spec.dt, spec.settings, spec.mu_start)
        )
        meta["settings"] = engine.settings_in_force(self.model, spec.settings)
        self.data = mujoco.MjData(self.model)
        qpos0, qvel0, warm = engine.initial_qpos_qvel(self.model, spec)
        self.layout = _layout(self.model)
        layout = self.layout
        self.state = np.zeros(layout.nstate)  # before the next step
        self.state[layout.qpos : layout.qpos + self.model.nq] = qpos0
        self.state[layout.qvel : layout.qvel + self.model.nv] = qvel0
        self.warm = warm
        self.stepped = 0  # steps taken
        self.states: list[FloatArray] = []  # kept samples, chunk by chunk
        self.sensors: list[FloatArray] = []
        self.unstable = ""
        self.switch = spec.friction == "switch"
        if self.switch:
            self._start_switch()

    def advance(self, records: int) -> None:
        from mujoco import rollout

        spec, every = self.spec, self.spec.record_every
        first, stop = self.stepped, records * every + 1
        control = self.engine.controls(spec.scenario, spec.dt, first, stop - first)
        if self.switch:
            after, sensors = self._switch_loop(control)
        else:
            after, sensors = rollout.rollout(
                self.model,
                self.data,
                self.state,
                control[None],
                initial_warmstart=self.warm[None],
            )
            after, sensors = after[0], sensors[0]
            self.warm = self.data.qacc_warmstart.copy()
        self.unstable = self.unstable or _unstable(self.data)
        before = np.vstack([self.state, after[:-1]])  # the state each step starts from
        keep = slice((-first) % every, None, every)  # steps first .. stop - 1 on the grid
        self.states.append(before[keep])
        self.sensors.append(sensors[keep])
        self.state, self.stepped = after[-1].copy(), stop

    def trajectory(self) -> Trajectory:
        if self.unstable:
            return Trajectory.failed(self.spec.scenario, self.unstable, meta=self.meta)
        if self.switch:
            self.meta.update(self.counts)
        states, sensors = np.vstack(self.states), np.vstack(self.sensors)
        return self.engine._trajectory(self.spec, self.meta, self.layout, states, sensors)

    def _start_switch(self) -> None:
        """The switch loop's start: MuJoCo at the initial state (the sensors of it, for
        a first check), the law from the run's start, its coefficient set."""
        import mujoco

        model, data, s = self.model, self.data, self.spec.scenario
        spec_phys = mujoco.mjtState.mjSTATE_FULLPHYSICS
        mujoco.mj_setState(model, data, self.state, spec_phys)
        data.qacc_warmstart[:] = self.warm
        data.ctrl[:] = self.engine.controls(s, self.spec.dt, 0, 1)[0]
        mujoco.mj_forward(model, data)  # sensors of the initial state, for a first check
        self.law = PaperLawSwitch(self.spec)
        self.stuck = self.law.stuck
        self.engine.set_mu(model, s, s.mu_s if self.stuck else s.mu_k)
        self.counts = {"switch_slips": 0, "switch_sticks": 0, "redone_steps": 0}

    def _switch_loop(self, control: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Step with mu_s while stuck and mu_k while sliding: `PaperLawSwitch`'s decisions.

        - Stuck (bound mu_s N): with ``slip_check="redo"`` the step is taken and what it
          shows decides (`_need_seen`): a friction saturated at mu_s N means the need
          exceeded it, so the law's `~PaperLawSwitch.slips` holds and the slide begins
          in this step: the step is undone and taken again with mu_k. With ``"predict"``
          the need is predicted before the step -- the friction needed to stick at its
          end, m x_b'' + k x (eq. 6) -- and the step is taken with mu_k when it slips.
        - Sliding (bound mu_k N): MuJoCo holds the block once the friction it needs is
          within mu_k N, so the step shows that need (friction off the bound); with the
          friction needed to hold the stick from there, m x_b'' + k x, the law's
          `~PaperLawSwitch.sticks` grants the stick (bound raised to mu_s N) or calls the
          stop a reversal (the bound stays mu_k N).

        The static bound applies from the first instant of a run from relative rest.
        """
        import mujoco

        engine, model, data, spec = self.engine, self.model, self.data, self.spec
        s = spec.scenario
        m, k, w2 = s.mass, s.stiffness, s.omega_b**2
        amp, wb, dt = s.amplitude, s.omega_b, spec.dt
        nstep, first = len(control), self.stepped
        nstate = len(self.state)
        mu_s, mu_k = s.mu_s, s.mu_k
        spec_phys = mujoco.mjtState.mjSTATE_FULLPHYSICS
        states = np.empty((nstep, nstate))
        sensors = np.empty((nstep, model.nsensordata))
        redo = engine.slip_check == "redo"
        saved = np.empty(nstate)
        saved_warm = np.empty(model.nv)
        slips_, sticks_ = self.law.slips, self.law.sticks
        stuck = self.stuck
        counts = self.counts
        slips, sticks, redone = (
            counts["switch_slips"],
            counts["switch_sticks"],
            counts["redone_steps"],
        )
        set_mu, block_x, friction_normal = engine.set_mu, engine._block_x, engine._friction_normal
        ctrl, step, get, set_ = data.ctrl, mujoco.mj_step, mujoco.mj_getState, mujoco.mj_setState
        for j in range(nstep):
            i = first + j
            ctrl[:] = control[j]
            if stuck and redo:
                get(model, data, saved, spec_phys)
                saved_warm[:] = data.qacc_warmstart
            elif stuck:
                t1 = (i + 1) * dt
                x1 = block_x(data) + amp * (math.sin(wb * t1) - math.sin(wb * i * dt))
                if slips_(-m * w2 * amp * math.sin(wb * t1) + k * x1, engine._normal(s, data)):
                    set_mu(model, s, mu_k)
                    stuck, slips = False, slips + 1
            step(model, data)
            friction, normal = friction_normal(s, data)
            if stuck and slips_(_need_seen(friction, mu_s * normal), normal):
                stuck, slips = False, slips + 1
                set_mu(model, s, mu_k)
                if redo:
                    set_(model, data, saved, spec_phys)
                    data.qacc_warmstart[:] = saved_warm
                    step(model, data)
                    redone += 1
            elif not stuck:
                need = _need_seen(friction, mu_k * normal)
                if math.isfinite(need):  # the engine stopped the block: is the stick granted?
                    t1 = (i + 1) * dt
                    hold = -m * w2 * amp * math.sin(wb * t1) + k * block_x(data)
                    if sticks_(need, hold, normal):
                        stuck, sticks = True, sticks + 1
                        set_mu(model, s, mu_s)
            get(model, data, states[j], spec_phys)
            sensors[j] = data.sensordata
        self.stuck = stuck
        self.counts = {"switch_slips": slips, "switch_sticks": sticks, "redone_steps": redone}
        return states, sensors


def _layout(model: Any) -> _Layout:
    import mujoco

    size = mujoco.mj_stateSize
    qpos = size(model, mujoco.mjtState.mjSTATE_TIME)
    qvel = qpos + size(model, mujoco.mjtState.mjSTATE_QPOS)
    return _Layout(qpos, qvel, size(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))


def _unstable(data: Any) -> str:
    """MuJoCo's own report that a run went unstable (`UNSTABLE_WARNINGS` counted in
    ``data.warning``) in its words, with the count; empty when it did not."""
    import mujoco

    for name in UNSTABLE_WARNINGS:
        kind = getattr(mujoco.mjtWarning, name)
        stat = data.warning[int(kind)]
        if stat.number:
            text = mujoco.mju_warningText(kind, stat.lastinfo)
            count = f"{stat.number} warning" + ("s" if stat.number != 1 else "")
            return f"MuJoCo: {text} ({count})"
    return ""


def _need_seen(friction: float, bound: float) -> float:
    """The friction a step needed [N], as MuJoCo's step shows it against its ``bound``.

    Off the bound (below it by more than `SATURATION_TOL`) the solver held the block, and
    its friction is exactly what holding it needed. At the bound the friction saturated:
    the need exceeded the bound by an amount the step does not show, returned as an
    infinite force of the friction's sign.
    """
    if abs(friction) < bound * (1 - SATURATION_TOL):
        return friction
    return math.copysign(math.inf, friction)


def observed_switch(spec: RunSpec) -> Callable[[Any, Any, Any, Any], NDArray[np.bool_]]:
    """`PaperLawSwitch`'s decisions on what a step of ``mujoco-joint``'s model showed: the
    switch of the engines that step that model outside C MuJoCo (MJX, MuJoCo Warp).

    ``decide(stuck, friction, x_end, plate_accel) -> [stuck_next, redo]``: a stuck block
    whose step saturated its friction at mu_s N slips (``redo``: take the step again with
    mu_k N); a sliding block the step stopped (friction off the mu_k N bound, `_need_seen`)
    sticks if holding it from there, m x_b'' + k x (eq. 15), needs at most F_k. The
    arguments: the stick state the step was taken in, the frictionloss force it applied,
    the block's absolute position and the plate's acceleration at its end. A pure function
    of its arguments (the law's bounds are constants of the run).
    """
    s = spec.scenario
    law = PaperLawSwitch(spec)
    m, k = s.mass, s.stiffness

    def decide(stuck: Any, friction: Any, x_end: Any, plate_accel: Any) -> NDArray[np.bool_]:
        f = float(friction)
        if bool(stuck):
            slips = law.slips(_need_seen(f, s.F_s))
            return np.array([not slips, slips])
        need = _need_seen(f, s.F_k)
        hold = m * float(plate_accel) + k * float(x_end)
        return np.array([math.isfinite(need) and law.sticks(need, hold), False])

    return decide


def thinned_samples(
    spec: RunSpec, per_step: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(t, rows) of a run of ``mujoco-joint``'s model outside C MuJoCo (MJX, MuJoCo Warp)
    from its ``per_step`` (steps, 5) outputs -- x, v, x_b, v_b, friction after each step:
    every ``record_every``-th, the start in front (rule 6), whose friction repeats the
    first recorded step's (rule 7)."""
    s, every = spec.scenario, spec.record_every
    start = np.array(
        [spec.x0, spec.v0, float(s.plate_position(0.0)), float(s.plate_velocity(0.0)), 0.0]
    )
    rows = np.column_stack([start, per_step[every - 1 :: every].T])
    rows[4, 0] = rows[4, 1]
    t = np.arange(len(per_step) // every + 1, dtype=np.float64) * every * spec.dt
    return t, rows


def joint_trajectory(
    spec: RunSpec,
    meta: dict[str, Any],
    per_step: NDArray[np.floating[Any]],
    held: NDArray[np.bool_],
    **notes: Any,
) -> Trajectory:
    """The trajectory of a run of ``mujoco-joint``'s model outside C MuJoCo (MJX, MuJoCo
    Warp) from what each of its steps gave: ``per_step`` the (steps, 5) outputs of
    `thinned_samples` (float32 or float64: widened exactly), ``held`` the stick state
    after each step (for a ``"switch"`` run its changes are ``coefficient_switches``). Its
    ``meta`` gets the plate tracking (rule 8), then ``notes``, then the switches."""
    s = spec.scenario
    t, rec = thinned_samples(spec, per_step.astype(np.float64, copy=False))
    note_plate_tracking(meta, s, rec[2], s.plate_position(t))
    meta.update(notes)
    if spec.friction == "switch":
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


def servo_without_pid(xml: str) -> str:
    """``mujoco-joint``'s MJCF with its ``pid`` plate actuator (inputs position, velocity,
    feedforward) as the three actuators it sums: ``position`` (kp), ``velocity`` (kv) and
    ``motor`` (the feedforward), fed the same three control columns -- for the engines
    without a pid gain (MJX's and MuJoCo Warp's ``put_model`` raise NotImplementedError).
    C MuJoCo gives the same trajectory on both (2.1e-14 x_s, ``tests/test_mjx_adapter.py``).

    Raises
    ------
    ValueError
        When ``xml`` has no single ``pid`` actuator with joint, kp and kv to convert.
    """
    pids = re.findall(r"<pid\b[^>]*/>", xml)
    if len(pids) != 1:
        raise ValueError(
            f"expected one <pid .../> plate actuator in mujoco-joint's MJCF, got {pids}"
        )
    gains = dict(re.findall(r'\b(kp|kv|joint)="([^"]*)"', pids[0]))
    if set(gains) != {"kp", "kv", "joint"}:
        raise ValueError(f"the plate's pid actuator lacks joint, kp or kv: {pids[0]}")
    joint = gains["joint"]
    servo = (
        f'<position joint="{joint}" kp="{gains["kp"]}"/>'
        f'<velocity joint="{joint}" kv="{gains["kv"]}"/>'
        f'<motor joint="{joint}"/>'
    )
    return xml.replace(pids[0], servo)


def port_xml(spec: RunSpec) -> str:
    """``mujoco-joint``'s MJCF of ``spec`` for the engines that step its model outside C
    MuJoCo (MJX, MuJoCo Warp): the pid plate actuator as the actuators it sums
    (`servo_without_pid`), and the `JOINT_SETTINGS` of ``spec.settings`` -- a port's own
    settings (MJX's precision) are not MuJoCo's, and those of MuJoCo's a port does not
    declare (MJX's noslip_iterations: it has no NoSlip solver) stay at MuJoCo's defaults.

    Raises
    ------
    ValueError
        When mujoco-joint's model has no single ``pid`` actuator to convert.
    """
    mujocos = JOINT_SETTINGS.point({k: v for k, v in spec.settings.items() if k in JOINT_SETTINGS})
    return servo_without_pid(MujocoJoint().xml(spec.scenario, spec.dt, mujocos, spec.mu_start))


def _plate_xml(scenario: Scenario, dt: float) -> tuple[str, str]:
    """Plate inertial and pid actuator attributes, both scaled to the block and dt."""
    mass = PLATE_MASS_RATIO * scenario.mass
    wc = PLATE_BANDWIDTH_DT / dt
    inertial = f'<inertial pos="0 0 0" mass="{mass!r}" diaginertia="1 1 1"/>'
    actuator = (
        f'<pid name="plate" joint="plate" kp="{mass * wc * wc!r}" kv="{2 * mass * wc!r}"'
        ' input="pos vel ff"/>'
    )
    return inertial, actuator


class MujocoJoint(_MujocoEngine):
    """Block on a slide joint relative to the plate, dry friction as joint ``frictionloss``."""

    name = "mujoco-joint"
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static", "switch"),
        normal_force=False,
        stick_flag=False,
        notes=(
            "One friction coefficient (frictionloss = mu N); mu_s != mu_k only by switching "
            "frictionloss at run time. The normal force is implicit (no contact)."
        ),
    )
    settings_space = JOINT_SETTINGS
    tuned_settings = JOINT_TUNED
    # The plate row of the mass matrix carries the block too.
    carried_mass_ratio = PLATE_MASS_RATIO + 1.0

    def xml(
        self, scenario: Scenario, dt: float, settings: Mapping[str, SettingValue], mu: float
    ) -> str:
        s = scenario
        inertial, actuator = _plate_xml(s, dt)
        option = (
            f'<option timestep="{dt!r}" integrator="{settings["integrator"]}" '
            f'noslip_iterations="{settings["noslip_iterations"]}"/>'
        )
        friction = _softness_xml(settings, "solreffriction", "solimpfriction", dt)
        return f"""<mujoco model="wiper-joint">
  {option}
  <worldbody>
    <body name="plate">
      <joint name="plate" type="slide" axis="1 0 0"/>
      {inertial}
      <body name="block">
        <joint name="block" type="slide" axis="1 0 0" frictionloss="{mu * s.normal_force!r}"
               {friction}/>
        <inertial pos="0 0 0" mass="{s.mass!r}" diaginertia="1e-9 1e-9 1e-9"/>
        <site name="block"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="spring" stiffness="{s.stiffness!r}" springlength="0">
      <joint joint="plate" coef="1"/>
      <joint joint="block" coef="1"/>
    </fixed>
  </tendon>
  <actuator>{actuator}</actuator>
  <sensor><accelerometer name="block_acc" site="block"/></sensor>
</mujoco>"""

    def settings_in_force(
        self, model: Any, settings: Mapping[str, SettingValue]
    ) -> dict[str, SettingValue]:
        return joint_settings_in_force(
            settings,
            integrator=model.opt.integrator,
            noslip_iterations=model.opt.noslip_iterations,
            solref=model.dof_solref[1],
            solimp=model.dof_solimp[1],
        )

    def set_mu(self, model: Any, scenario: Scenario, mu: float) -> None:
        model.dof_frictionloss[1] = mu * scenario.normal_force

    def initial_qpos_qvel(
        self, model: Any, spec: RunSpec
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = spec.scenario
        xb, vb = float(s.plate_position(0.0)), float(s.plate_velocity(0.0))
        return np.array([xb, spec.x0 - xb]), np.array([vb, spec.v0 - vb]), np.zeros(model.nv)

    def block_state(self, qpos: FloatArray, qvel: FloatArray) -> tuple[FloatArray, FloatArray]:
        return qpos[:, 0] + qpos[:, 1], qvel[:, 0] + qvel[:, 1]

    def forces(
        self, scenario: Scenario, x: FloatArray, sensordata: FloatArray
    ) -> tuple[FloatArray, FloatArray | None]:
        # The frictionloss force is the block row of qfrc_constraint: m a = f - k x, with
        # a the block's absolute acceleration as MuJoCo's accelerometer reports it.
        return scenario.mass * sensordata[:, 0] + scenario.stiffness * x, None

    def _block_x(self, data: Any) -> float:
        return float(data.qpos[0] + data.qpos[1])

    def _friction_normal(self, scenario: Scenario, data: Any) -> tuple[float, float]:
        return float(data.qfrc_constraint[1]), scenario.normal_force

    def _normal(self, scenario: Scenario, data: Any) -> float:
        return scenario.normal_force


class MujocoContact(_MujocoEngine):
    """Block box resting on the plate box, dry friction as MuJoCo contact friction."""

    name = "mujoco-contact"
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static", "switch"),
        normal_force=True,
        stick_flag=False,
        notes=(
            "One friction coefficient per geom (the contact takes the larger); mu_s != mu_k "
            "only by switching geom_friction at run time. Soft contacts: the block sinks "
            "into the plate and the normal force spikes at slip onsets."
        ),
    )
    settings_space = CONTACT_SETTINGS
    tuned_settings = CONTACT_TUNED
    carried_mass_ratio = PLATE_MASS_RATIO
    #: Block and plate half sizes [m]: the block deep enough that MuJoCo's default soft
    #: contact (centimetres of penetration under a 0.7 N load on 0.47 g) cannot sink it
    #: through, the plate long enough for the plate amplitude plus the block's travel.
    BLOCK_HALF = (0.01, 0.01, 0.1)
    PLATE_HALF_Y_Z = (0.05, 0.1)

    def xml(
        self, scenario: Scenario, dt: float, settings: Mapping[str, SettingValue], mu: float
    ) -> str:
        s = scenario
        inertial, actuator = _plate_xml(s, dt)
        bx, by, bz = self.BLOCK_HALF
        py, pz = self.PLATE_HALF_Y_Z
        px = 2 * s.amplitude + 20 * s.x_s + 1.0
        option = (
            f'<option timestep="{dt!r}" integrator="{settings["integrator"]}" '
            f'cone="{settings["cone"]}" impratio="{settings["impratio"]!r}" '
            f'noslip_iterations="{settings["noslip_iterations"]}"/>'
        )
        contact = _softness_xml(settings, "solref", "solimp", dt)
        return f"""<mujoco model="wiper-contact">
  {option}
  <worldbody>
    <body name="plate">
      <joint name="plate" type="slide" axis="1 0 0"/>
      {inertial}
      <geom name="plate" type="box" size="{px!r} {py!r} {pz!r}" pos="0 0 {-pz!r}"
            friction="{mu!r} 0.005 0.0001" {contact}/>
    </body>
    <body name="block">
      <joint name="block_x" type="slide" axis="1 0 0" stiffness="{s.stiffness!r}"/>
      <joint name="block_z" type="slide" axis="0 0 1"/>
      <geom name="block" type="box" size="{bx!r} {by!r} {bz!r}" pos="0 0 {bz!r}"
            mass="{s.mass!r}" friction="{mu!r} 0.005 0.0001" {contact}/>
    </body>
  </worldbody>
  <actuator>
    {actuator}
    <motor name="load" joint="block_z"/>
  </actuator>
  <sensor><contact name="contact" body1="plate" body2="block" data="force" reduce="netforce"/>
  </sensor>
</mujoco>"""

    def controls(self, scenario: Scenario, dt: float, first: int, nstep: int) -> FloatArray:
        """The plate servo inputs and the load P pressing the block down."""
        plate = super().controls(scenario, dt, first, nstep)
        return np.column_stack([plate, np.full(nstep, -scenario.load)])

    def settings_in_force(
        self, model: Any, settings: Mapping[str, SettingValue]
    ) -> dict[str, SettingValue]:
        opt, block = model.opt, 1  # the block's geom (the plate's has the same softness)
        return {
            "integrator": INTEGRATORS[opt.integrator],
            "cone": CONES[opt.cone],
            "impratio": float(opt.impratio),
            "noslip_iterations": int(opt.noslip_iterations),
            **_softness_in_force(
                settings, "solref", "solimp", model.geom_solref[block], model.geom_solimp[block]
            ),
        }

    def set_mu(self, model: Any, scenario: Scenario, mu: float) -> None:
        model.geom_friction[:, 0] = mu

    def initial_qpos_qvel(
        self, model: Any, spec: RunSpec
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The block settled on the plate under gravity and P (soft contacts sink in)."""
        import mujoco
        from mujoco import rollout

        s = spec.scenario
        data = mujoco.MjData(model)
        layout = _layout(model)
        # The rest penetration does not depend on the step, so the block settles for 20
        # contact time constants (critically damped: a residual ~1e-7) in 400 steps of
        # tc / 20, the plate's servo off (its gains are tuned to dt; nothing pushes it).
        dt = model.opt.timestep
        timeconst = max(model.geom_solref[0, 0], 2 * dt)
        bias = model.actuator_biasprm[0].copy()
        model.opt.timestep, model.actuator_biasprm[0] = timeconst / 20, 0.0
        control = np.array([[0.0, 0.0, 0.0, -s.load]])
        states, _ = rollout.rollout(model, data, np.zeros(layout.nstate), control[None], nstep=400)
        model.opt.timestep, model.actuator_biasprm[0] = dt, bias
        z = states[0, -1, layout.qpos + 2]
        xb, vb = float(s.plate_position(0.0)), float(s.plate_velocity(0.0))
        qpos, qvel = np.array([xb, spec.x0, z]), np.array([vb, spec.v0, 0.0])
        data.qpos[:], data.qvel[:] = qpos, qvel
        data.ctrl[:] = self.controls(s, model.opt.timestep, 0, 1)[0]
        mujoco.mj_forward(model, data)
        return qpos, qvel, data.qacc.copy()

    def block_state(self, qpos: FloatArray, qvel: FloatArray) -> tuple[FloatArray, FloatArray]:
        return qpos[:, 1], qvel[:, 1]

    def forces(
        self, scenario: Scenario, x: FloatArray, sensordata: FloatArray
    ) -> tuple[FloatArray, FloatArray | None]:
        # Net contact force of the plate on the block in the world frame (x, y, z).
        return sensordata[:, 0].copy(), sensordata[:, 2].copy()

    def _block_x(self, data: Any) -> float:
        return float(data.qpos[1])

    def _friction_normal(self, scenario: Scenario, data: Any) -> tuple[float, float]:
        return float(data.sensordata[0]), float(data.sensordata[2])

    def _normal(self, scenario: Scenario, data: Any) -> float:
        return float(data.sensordata[2])
