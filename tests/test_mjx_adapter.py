"""The MJX adapter against the exact reference, and against C MuJoCo on the same model.

Every MJX run here is float32 (the registry's precision) at dt = 1e-5, so the session
compiles two scans (the constant-friction one and the switch's, ~30-60 s each on the
shared machine) and reuses them; a run then takes ~0.3-3 s. float64 costs two more
compilations and is measured, not run here: it gives the same figures (module docstring
of `engines.mjx_adapter`, and the README). The C MuJoCo runs check the model conversion.
"""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest
from engine_cases import (
    CONTINUOUS_STICK,
    REVERSAL,
    STICK_SLIP,
    assert_float32_settings_reach,
    creep_xs,
    event_kinds,
    first_breakaway,
    max_error_xs,
    reference_kinds,
    sliding_samples,
    solution,
)
from mujoco import rollout

from engines.base import RunSpec
from engines.mjx_adapter import INTEGRATORS, MjxEngine, _mjx
from engines.mujoco_adapter import INTEGRATORS as MUJOCO_INTEGRATORS
from engines.mujoco_adapter import JOINT_SETTINGS, MujocoJoint, port_xml
from reference import Scenario, Trajectory

DT = 1e-5
ENGINE = MjxEngine()
if not ENGINE.available():
    pytest.skip("mujoco-mjx is not installed (pip install -e '.[mjx]')", allow_module_level=True)
JOINT = MujocoJoint()
#: Relative speed under which a sample is at rest, as a fraction of the speed scale
#: max(A omega_b, x_s omega_n): a held block creeps at up to 4.2e-5 of it (the soft
#: frictionloss row, no NoSlip); a slide sample is at least 7.5e-3 of it away (measured).
REST_FRACTION = 1e-4
#: float32 friction: measured |f| = F_k to 2.9e-8 relative in every slide; 1e-6 is a few
#: float32 ulps.
FRICTION_RTOL = 1e-6


@pytest.fixture(scope="module")
def stick_slip() -> dict[str, Trajectory]:
    return {
        profile: ENGINE.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT, profile=profile)
        for profile in ("default", "tuned")
    }


def test_stick_slip_accuracy(stick_slip: dict[str, Trajectory]) -> None:
    """Issue 14's bar, 0.02 x_s (tuned, switch, float32): measured 1.233e-3 x_s, that of
    C MuJoCo's mujoco-joint (1.2e-3; float64 MJX gives 1.233e-3 too). Asserted to 10 %."""
    traj = stick_slip["tuned"]
    assert traj.run.friction == "switch"
    err = max_error_xs(STICK_SLIP, traj)
    assert 0.9 * 1.233e-3 < err < 1.1 * 1.233e-3, err
    assert event_kinds(traj) == reference_kinds(STICK_SLIP, traj)


def test_default_profile_is_mujocos_soft_friction(stick_slip: dict[str, Trajectory]) -> None:
    """MuJoCo's default friction constraint is far too soft for a 0.47 g block, in MJX as
    in C: measured 3.046 x_s of error (C mujoco-joint: 3.05) and the events lost. Band
    10 %."""
    traj = stick_slip["default"]
    err = max_error_xs(STICK_SLIP, traj)
    assert 0.9 * 3.046 < err < 1.1 * 3.046, err
    assert event_kinds(traj) != reference_kinds(STICK_SLIP, traj)


@pytest.mark.parametrize(("mode", "measured"), [("kinetic", 1.684e-3), ("static", 1.183e-4)])
def test_one_coefficient_modes(mode: str, measured: float) -> None:
    """Each against the one-coefficient system it simulates; float64 gives 1.677e-3 and
    1.115e-4 (measured): float32 costs under 6 % here. Asserted to 10 % with the events."""
    s = STICK_SLIP
    ref = s.replace(mu_s=s.mu_k) if mode == "kinetic" else s.replace(mu_k=s.mu_s)
    traj = ENGINE.simulate(s, t_end=2 * s.period_b, dt=DT, friction=mode)
    err = max_error_xs(ref, traj)
    assert 0.9 * measured < err < 1.1 * measured, err
    assert event_kinds(traj) == reference_kinds(ref, traj)


def test_friction_and_breakaway(stick_slip: dict[str, Trajectory]) -> None:
    """The frictionloss force: F_k against the relative velocity in every slide (to
    `FRICTION_RTOL`), within F_s throughout; from rest the block holds to 0.99852 F_s
    (measured; the needed force grows 6.6e-3 F_s a step) and slips 1.8 dt after the
    reference. Bands: 1e-3 F_s, at most F_s, within 2 dt."""
    s, traj = STICK_SLIP, stick_slip["tuned"]
    sliding = sliding_samples(traj, REST_FRACTION)
    np.testing.assert_allclose(
        traj.friction[sliding], -np.sign(traj.v_rel[sliding]) * s.F_k, rtol=FRICTION_RTOL
    )
    assert np.max(np.abs(traj.friction)) <= s.F_s * (1 + FRICTION_RTOL)
    t_slip, held = first_breakaway(traj, REST_FRACTION)
    assert abs(held - 0.99852) < 1e-3, held
    ref = solution(s, float(traj.t[-1])).events[0]
    assert 0 < t_slip - ref.t <= 2 * DT


def _c_creep(spec: RunSpec, noslip: int) -> float:
    """Creep of C MuJoCo on MJX's model of ``spec`` (``noslip_iterations`` set), over the
    spec's run: max |x - x_plate| / x_s."""
    s = spec.scenario
    model = mujoco.MjModel.from_xml_string(port_xml(spec))
    model.opt.noslip_iterations = noslip
    qpos, qvel, _ = JOINT.initial_qpos_qvel(model, spec)
    state = np.zeros(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    state[1:3], state[3:5] = qpos, qvel
    control = JOINT.controls(s, spec.dt, 0, spec.steps)
    states, _ = rollout.rollout(model, mujoco.MjData(model), state, control[None])
    return float(np.max(np.abs(states[0][:, 2])) / s.x_s)  # the block's joint is relative


def test_stick_creeps_without_noslip() -> None:
    """Continuous stick, 20 periods (tuned, static): MJX creeps 7.045e-5 x_s, below issue
    14's 1e-4 bar but not exact: MJX has no NoSlip solver. C MuJoCo on the same model
    without NoSlip creeps the same (7.0449e-5, float64 against MJX's float32: 6e-6
    relative apart), and with one NoSlip sweep holds to 3e-18 x_s. Bands: 1 % of the
    measurement, 1e-3 relative to C, 1e-12 with NoSlip."""
    s = CONTINUOUS_STICK
    traj = ENGINE.simulate(s, t_end=20 * s.period_b, dt=DT, friction="static")
    creep = creep_xs(traj)
    assert abs(creep / 7.045e-5 - 1) < 1e-2, creep
    spec = ENGINE.run_spec(s, t_end=20 * s.period_b, dt=DT, friction="static")
    assert abs(_c_creep(spec, noslip=0) / creep - 1) < 1e-3
    assert _c_creep(spec, noslip=1) < 1e-12


def test_servo_conversion_is_the_pid() -> None:
    """MJX has no pid gain; its position + velocity + motor actuators are the same servo:
    C MuJoCo on MJX's model (default profile: no NoSlip in either) gives mujoco-joint's
    trajectory to 2.1e-14 x_s (measured). Bar 1e-12 x_s."""
    s = STICK_SLIP
    spec = ENGINE.run_spec(s, t_end=2 * s.period_b, dt=DT, friction="kinetic", profile="default")
    model = mujoco.MjModel.from_xml_string(port_xml(spec))
    assert model.nu == 3 and "pid" not in port_xml(spec)
    qpos, qvel, _ = JOINT.initial_qpos_qvel(model, spec)
    state = np.zeros(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    state[1:3], state[3:5] = qpos, qvel
    control = JOINT.controls(s, DT, 0, spec.steps)
    states, _ = rollout.rollout(model, mujoco.MjData(model), state, control[None])
    x = states[0][:, 1] + states[0][:, 2]
    joint = JOINT.simulate(s, t_end=2 * s.period_b, dt=DT, friction="kinetic", profile="default")
    assert np.max(np.abs(x - joint.x[1:])) / s.x_s < 1e-12


def test_reversal_follows_the_papers_law() -> None:
    """Where a slide ends with |f| between eta and 1 the block slides on (eq. 15): the
    switch keeps the reference's events, error measured 8.2e-4 x_s (bar 1e-3)."""
    s = REVERSAL
    traj = ENGINE.simulate(s, t_end=s.period_b, dt=DT)
    assert event_kinds(traj) == reference_kinds(s, traj)
    assert max_error_xs(s, traj) < 1e-3


def test_import_prints_nothing() -> None:
    """`mujoco.mjx` prints two lines to stdout when Warp is absent; the adapter's import
    keeps them out of a CLI's output (fresh process, every warning shown)."""
    code = "from engines.mjx_adapter import _mjx; _mjx()"
    done = subprocess.run(
        [sys.executable, "-W", "default", "-c", code], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
    assert (done.stdout, done.stderr) == ("", "")


def test_bad_precision() -> None:
    with pytest.raises(ValueError, match="setting precision must be one of"):
        ENGINE.run_spec(
            STICK_SLIP, t_end=DT, dt=DT, profile="mine", settings={"precision": "float16"}
        )


def test_precision_is_recorded() -> None:
    """A float32 run says so; it leaves JAX's global precision (x64 off) as it was."""
    import jax

    s = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)
    traj = ENGINE.simulate(s, t_end=20 * DT, dt=DT, friction="kinetic")
    assert traj.meta["settings"]["precision"] == "float32"
    assert not jax.config.jax_enable_x64


#: A fresh MuJoCo model with MuJoCo's defaults: a body on a slide joint with dry friction.
FRESH_MJCF = """<mujoco>{option}<worldbody><body>
  <joint type="slide" frictionloss="1"/><geom size="1" mass="1"/>
</body></worldbody></mujoco>"""


def test_declared_defaults_are_mjxs() -> None:
    """The declared defaults are what MJX makes of a fresh MuJoCo model, at JAX's default
    precision (float32: the time constant 0.02 is float32's 0.02 there); MJX's integrators
    are those it steps (a step traced, not compiled: MuJoCo's but implicit, which
    ``put_model`` refuses, and discrete, which ``step`` does); and the one MuJoCo setting
    of mujoco-joint's MJX does not declare, noslip_iterations, MJX's model lacks."""
    import jax
    import jax.numpy as jnp

    mjx = _mjx()
    mx = mjx.put_model(mujoco.MjModel.from_xml_string(FRESH_MJCF.format(option="")))
    real = mx.dof_solref.dtype.type  # JAX's default precision
    held = {
        "integrator": MUJOCO_INTEGRATORS[int(mx.opt.integrator)],
        "solreffriction_timeconst": float(mx.dof_solref[0, 0]),
        "solreffriction_timeconst_steps": 0.0,  # the adapter's: off
        "solimpfriction_dmin": float(mx.dof_solimp[0, 0]),
        "solimpfriction_dmax": float(mx.dof_solimp[0, 1]),
        "precision": str(jnp.asarray(1.0).dtype),
    }
    defaults = ENGINE.settings_space.defaults()
    assert {k: float(real(v)) if isinstance(v, float) else v for k, v in defaults.items()} == held
    assert set(ENGINE.settings_space) - {"precision"} == set(JOINT_SETTINGS) - {"noslip_iterations"}
    assert not hasattr(mx.opt, "noslip_iterations")

    def step(model: mujoco.MjModel) -> None:
        m = mjx.put_model(model)
        jax.eval_shape(mjx.step, m, mjx.make_data(m))

    for word in MUJOCO_INTEGRATORS:
        model = mujoco.MjModel.from_xml_string(
            FRESH_MJCF.format(option=f'<option integrator="{word}"/>')
        )
        if word in INTEGRATORS:
            step(model)
        else:
            with pytest.raises(NotImplementedError):
                step(model)


def test_changed_settings_reach_mjx() -> None:
    """A changed frictionloss softness is what MJX's model holds (read back into
    ``meta["settings"]``, in float32) and changes the run; a time constant in steps is
    that many dt. (The integrator and precision are static to JAX: each would compile the
    scan again, 30-60 s, so they are not run here.)"""
    changed = {
        "solreffriction_timeconst": 5e-3,
        "solimpfriction_dmin": 0.5,
        "solimpfriction_dmax": 0.6,
    }
    assert_float32_settings_reach(ENGINE, changed, steps=300, dt=DT)
