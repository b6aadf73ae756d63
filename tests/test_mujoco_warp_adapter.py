"""The MuJoCo Warp adapter against the exact reference, and against C MuJoCo on its model.

MuJoCo Warp on the CPU steps ~200 times a second (~70 on the loaded shared machine), so
the cases are short: 2800 steps of the stick-slip case (its first slip, two reversals, a
stick and the next slip), one surface period of the continuous stick, 1600 steps of the
reversal case, all at dt = 1e-5 (float32, MuJoCo Warp's only precision). The first run
on a machine compiles Warp's kernels (84 s on the loaded machine, into Warp's kernel
cache); later processes load them in a few seconds.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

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
    run_in_fresh_process,
    sliding_samples,
    solution,
)
from mujoco import rollout

from engines.mjwarp_adapter import MujocoWarp, _warp
from engines.mujoco_adapter import INTEGRATORS, JOINT_SETTINGS, MujocoJoint, port_xml
from reference import Trajectory

DT = 1e-5
ENGINE = MujocoWarp()
if not ENGINE.available():
    pytest.skip("mujoco-warp is not installed (pip install -e '.[warp]')", allow_module_level=True)
JOINT = MujocoJoint()
#: Steps of the stick-slip runs: past the reference's slip (step 141), reversals (689,
#: 1441), stick (2409) and second slip (2624).
STICK_SLIP_STEPS = 2800
#: Relative speed under which a sample is at rest, as a fraction of the speed scale
#: max(A omega_b, x_s omega_n): a held block is at relative rest exactly (NoSlip), a slide
#: sample is at least 0.128 of it away (measured).
REST_FRACTION = 1e-4
#: float32 friction: measured |f| = F_k to 2.9e-8 relative in every slide; 1e-6 is a few
#: float32 ulps.
FRICTION_RTOL = 1e-6


@pytest.fixture(scope="module")
def stick_slip() -> Trajectory:
    return ENGINE.simulate(STICK_SLIP, t_end=STICK_SLIP_STEPS * DT, dt=DT)


def test_stick_slip_accuracy(stick_slip: Trajectory) -> None:
    """Issue 14's bar, 0.02 x_s (tuned, switch, float32): measured 1.2266e-3 x_s over the
    2800 steps, C MuJoCo's mujoco-joint figure (1.2e-3) and MJX's (1.233e-3 over two
    periods): float32 does not limit it at dt = 1e-5. Asserted to 10 %, with the events."""
    traj = stick_slip
    assert traj.run.friction == "switch" and traj.meta["precision"] == "float32"
    err = max_error_xs(STICK_SLIP, traj)
    assert 0.9 * 1.2266e-3 < err < 1.1 * 1.2266e-3, err
    assert event_kinds(traj) == reference_kinds(STICK_SLIP, traj)
    assert event_kinds(traj) == ["slip", "reversal", "reversal", "stick", "slip"]
    # two slips redone with mu_k, one stick granted: three coefficient changes
    assert (traj.meta["redone_steps"], traj.meta["coefficient_switches"]) == (2, 3)


def test_friction_and_breakaway(stick_slip: Trajectory) -> None:
    """The frictionloss force: F_k against the relative velocity in every slide (to
    `FRICTION_RTOL`), within F_s throughout; from rest the block holds to 0.99868 F_s
    (measured; the needed force grows 6.6e-3 F_s a step) and slips 1.8 dt after the
    reference, as in MJX. Bands: 1e-3 F_s, at most F_s, within 2 dt."""
    s, traj = STICK_SLIP, stick_slip
    sliding = sliding_samples(traj, REST_FRACTION)
    np.testing.assert_allclose(
        traj.friction[sliding], -np.sign(traj.v_rel[sliding]) * s.F_k, rtol=FRICTION_RTOL
    )
    assert np.max(np.abs(traj.friction)) <= s.F_s * (1 + FRICTION_RTOL)
    t_slip, held = first_breakaway(traj, REST_FRACTION)
    assert abs(held - 0.99868) < 1e-3, held
    ref = solution(s, float(traj.t[-1])).events[0]
    assert 0 < t_slip - ref.t <= 2 * DT


def test_default_profile_is_mujocos_soft_friction() -> None:
    """MuJoCo's default friction constraint is far too soft for a 0.47 g block, in MuJoCo
    Warp as in C and MJX: measured 0.5098 x_s of error over the stick-slip case's first 700
    steps (its slip and first slide; 3.046 x_s over 2800, as MJX's over two periods), and
    the first reversal lost. Band 10 %."""
    s = STICK_SLIP
    traj = ENGINE.simulate(s, t_end=700 * DT, dt=DT, profile="default")
    err = max_error_xs(s, traj)
    assert 0.9 * 0.5098 < err < 1.1 * 0.5098, err
    assert event_kinds(traj) != reference_kinds(s, traj)


def _c_creep(spec_steps: int, noslip: int) -> float:
    """Creep of C MuJoCo on MuJoCo Warp's model of the continuous stick (``static``,
    ``noslip_iterations`` set) over ``spec_steps`` steps: max |x - x_plate| / x_s."""
    s = CONTINUOUS_STICK
    spec = ENGINE.run_spec(s, t_end=spec_steps * DT, dt=DT, friction="static")
    model = mujoco.MjModel.from_xml_string(port_xml(spec))
    model.opt.noslip_iterations = noslip
    qpos, qvel, _ = JOINT.initial_qpos_qvel(model, spec)
    state = np.zeros(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    state[1:3], state[3:5] = qpos, qvel
    control = JOINT.controls(s, DT, 0, spec.steps)
    states, _ = rollout.rollout(model, mujoco.MjData(model), state, control[None])
    return float(np.max(np.abs(states[0][:, 2])) / s.x_s)  # the block's joint is relative


def test_stick_holds_with_noslip() -> None:
    """Continuous stick, one surface period (1204 steps, tuned, static): MuJoCo Warp has a
    NoSlip solver (MJX has none), and with the tuned profile's sweep the block holds to
    8.6e-10 x_s (float32 rounding; C MuJoCo on the same model: 2e-18), where the soft
    frictionloss row alone creeps 7.04e-5 x_s (C MuJoCo without NoSlip, computed here; MuJoCo
    Warp without it measured the same, 7.045e-5). Bars: 1e-8 x_s (issue 14's is 1e-4), and
    the NoSlip-less creep at least 1e3 times larger."""
    s = CONTINUOUS_STICK
    traj = ENGINE.simulate(s, t_end=1204 * DT, dt=DT, friction="static")
    creep = creep_xs(traj)
    assert creep < 1e-8, creep
    assert _c_creep(1204, noslip=1) < 1e-12
    assert _c_creep(1204, noslip=0) > 1e3 * max(creep, 1e-12)
    assert traj.meta["plate_tracking_error_xs"] < 1e-6  # float32 plate: 3.5e-7 measured


def test_reversal_follows_the_papers_law() -> None:
    """Where a slide ends with |f| between eta and 1 the block slides on (eq. 15): over
    the reversal case's first 1600 steps (its slip and both such reversals) the switch
    keeps the reference's events, error measured 7.55e-4 x_s (bar 1e-3)."""
    s = REVERSAL
    traj = ENGINE.simulate(s, t_end=1600 * DT, dt=DT)
    assert event_kinds(traj) == reference_kinds(s, traj) == ["slip", "reversal", "reversal"]
    assert max_error_xs(s, traj) < 1e-3


def test_batched_worlds_share_the_launches() -> None:
    """A MuJoCo Warp step on the CPU is its ~125 kernel launches' Python overhead, so many
    worlds step in about the time of one: measured (medians of 3 on the loaded machine,
    100 steps) 119 world-steps/s for 1 world, 2.1e3 for 16, 6.8e3 for 64, 2.1e4 for 256
    and 6.7e4 for 1024 (16, 52, 164 and 509 times one). Bar: 16 worlds at least 5 times
    one (the shared machine's load varies between the timings)."""
    rates = {
        n: ENGINE.world_steps_per_second(STICK_SLIP, t_end=40 * DT, dt=DT, nworld=n)
        for n in (1, 16)
    }
    assert rates[16] > 5 * rates[1], rates
    with pytest.raises(ValueError, match="nworld must be an integer >= 1"):
        ENGINE.world_steps_per_second(STICK_SLIP, t_end=40 * DT, dt=DT, nworld=0)


def test_a_run_prints_and_writes_nothing(tmp_path: Path) -> None:
    """Warp prints a greeting and a line per kernel module it loads, and its native
    library a "CUDA driver not found" warning to stderr on a machine without a GPU; a run
    in a fresh process prints none of them, and writes nothing in its working directory
    (the kernels go to Warp's kernel cache, below)."""
    done = run_in_fresh_process("mujoco-warp", tmp_path)
    assert done.returncode == 0, done.stderr
    assert (done.stdout, done.stderr) == ("", "")
    assert list(tmp_path.iterdir()) == []


def test_a_run_that_diverges_prints_nothing(tmp_path: Path) -> None:
    """MuJoCo Warp's kernels print a line when a world's acceleration is not finite; a run
    that diverges (x0 = 1e36 m: the spring force overflows float32) fails "non-finite
    state" and prints nothing, in a fresh process."""
    code = (
        "import warnings; warnings.simplefilter('ignore')\n"
        "from engines import REGISTRY; from reference import Scenario\n"
        "s = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)\n"
        "traj = REGISTRY['mujoco-warp'].simulate(s, t_end=1e-4, dt=1e-5, x0=1e36, v0=0.0)\n"
        "assert traj.message == 'non-finite state (diverged)', traj.message\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=False
    )
    assert done.returncode == 0, done.stderr
    assert (done.stdout, done.stderr) == ("", "")


def test_kernels_are_in_warps_cache() -> None:
    """The compiled kernels are in Warp's kernel cache, ``$WARP_CACHE_PATH`` or else the
    user's cache directory (``$XDG_CACHE_HOME/warp/<version>``, by default
    ``~/.cache/warp/<version>`` on Linux), where every later process loads them."""
    import warp as wp

    ENGINE.simulate(STICK_SLIP, t_end=2 * DT, dt=DT)
    cache = Path(wp.config.kernel_cache_dir)
    user_cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "warp"
    root = Path(os.environ.get("WARP_CACHE_PATH", user_cache)).resolve()
    assert cache.resolve() == root / wp.config.version
    assert any(cache.glob("wp_*"))


#: A fresh MuJoCo model with MuJoCo's defaults: a body on a slide joint with dry friction.
FRESH_MJCF = """<mujoco>{option}<worldbody><body>
  <joint type="slide" frictionloss="1"/><geom size="1" mass="1"/>
</body></worldbody></mujoco>"""


def _put(option: str = "") -> Any:
    """MuJoCo Warp's model (on the CPU device) of the fresh MuJoCo model with ``option``."""
    wp, mjw = _warp()
    with wp.ScopedDevice("cpu"):
        return mjw.put_model(mujoco.MjModel.from_xml_string(FRESH_MJCF.format(option=option)))


def test_declared_defaults_are_mujoco_warps() -> None:
    """MuJoCo Warp declares mujoco-joint's settings, whose defaults are what it makes of a
    fresh MuJoCo model (in float32, its precision), and it takes every integrator."""
    assert ENGINE.settings_space is JOINT_SETTINGS
    m = _put()
    solref, solimp = m.dof_solref.numpy()[0, 0], m.dof_solimp.numpy()[0, 0]
    held = {
        "integrator": INTEGRATORS[m.opt.integrator],
        "noslip_iterations": m.opt.noslip_iterations,
        "solreffriction_timeconst": float(solref[0]),
        "solreffriction_timeconst_steps": 0.0,  # the adapter's: off
        "solimpfriction_dmin": float(solimp[0]),
        "solimpfriction_dmax": float(solimp[1]),
    }
    defaults = ENGINE.settings_space.defaults()
    as_float32 = {
        k: float(np.float32(v)) if isinstance(v, float) else v for k, v in defaults.items()
    }
    assert as_float32 == held
    for index, word in enumerate(INTEGRATORS):
        assert _put(f'<option integrator="{word}"/>').opt.integrator == index


def test_changed_settings_reach_mujoco_warp() -> None:
    """Changed settings are what MuJoCo Warp's model holds (read back into
    ``meta["settings"]``, in float32) and change the run; a time constant in steps is that
    many dt. (A changed integrator loads other kernels, compiled on a first run: not run
    here.)"""
    changed = {
        "noslip_iterations": 2,
        "solreffriction_timeconst": 5e-3,
        "solimpfriction_dmin": 0.5,
        "solimpfriction_dmax": 0.6,
    }
    assert_float32_settings_reach(ENGINE, changed, steps=100, dt=DT)
