"""The Box2D adapter against the exact reference: issue 14's bars and the friction law.

Every run here is the real engine at dt = 1e-5 (the bars' step) unless a check is about
dt; each case is a few thousand to ~1.4e5 steps (a fraction of a second to ~2 s each).
Box2D computes in float32, so "exact" below means to single-precision rounding.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from engine_cases import (
    CONTINUOUS_STICK,
    REVERSAL,
    STICK_SLIP,
    assert_coulomb_forces,
    creep_xs,
    event_kinds,
    first_breakaway,
    max_error_xs,
    reference_kinds,
    run_in_fresh_process,
    solution,
)

from compare.events import segment
from engines.box2d_adapter import SETTINGS, Box2DEngine, _box2d
from reference import STICK, Scenario, Trajectory

DT = 1e-5
ENGINE = Box2DEngine()
if not ENGINE.available():
    pytest.skip("box2d is not installed (pip install -e '.[box2d]')", allow_module_level=True)
#: The same with one coefficient (eta = 1): the engine's own friction is then the
#: paper's law, no switch involved.
ONE_COEFFICIENT = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=1.0)
#: Relative speed under which a sample is at rest, as a fraction of the speed scale
#: max(A omega_b, x_s omega_n). Box2D's stick leaves the relative velocity exactly 0
#: (measured: the block takes the plate's float32 velocity); a slide sample is at least
#: one step of friction deceleration away (measured 1.5e-3 of the scale).
REST_FRACTION = 1e-5
#: Box2D's impulses are float32 (relative rounding 6e-8): measured N = m g + P to 1.0e-8
#: and |f| = F_k to 3.8e-8 relative. Tolerance 1e-6: a few float32 ulps of the sums.
FORCE_RTOL = 1e-6


@pytest.fixture(scope="module")
def stick_slip() -> dict[str, Trajectory]:
    return {
        profile: ENGINE.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT, profile=profile)
        for profile in ("default", "tuned")
    }


@pytest.mark.parametrize("profile", ["default", "tuned"])
def test_stick_slip_accuracy(stick_slip: dict[str, Trajectory], profile: str) -> None:
    """Issue 14's bar is 0.02 x_s; measured 1.32e-3 x_s in both profiles (the switch's
    first-order error, as for pymunk, PyBullet and DART: one coefficient errs 1.2e-5 x_s,
    below). Asserted to 10 % of the measurement."""
    err = max_error_xs(STICK_SLIP, stick_slip[profile])
    assert 0.9 * 1.32e-3 < err < 1.1 * 1.32e-3, f"max |x - x_ref| = {err:.3g} x_s"


def test_stick_slip_error_is_first_order_in_dt(stick_slip: dict[str, Trajectory]) -> None:
    """dt = 1e-4 (386 steps): measured 1.95e-2 x_s, 14.7x the 1e-5 figure (first order,
    the transition steps' share growing with dt). Bars: 10x to 20x."""
    coarse = ENGINE.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=10 * DT)
    ratio = max_error_xs(STICK_SLIP, coarse) / max_error_xs(STICK_SLIP, stick_slip["tuned"])
    assert 10 < ratio < 20, ratio


@pytest.mark.parametrize("profile", ["default", "tuned"])
def test_stick_slip_events_kind_for_kind(stick_slip: dict[str, Trajectory], profile: str) -> None:
    traj = stick_slip[profile]
    assert event_kinds(traj) == reference_kinds(STICK_SLIP, traj)


def test_plate_is_dragged_on_its_prescribed_path(stick_slip: dict[str, Trajectory]) -> None:
    """The kinematic plate moved by its step-average velocity lands on x_b every step to
    float32 rounding: measured 2.7e-6 x_s (the position ~6 mm in float32, accumulated
    over 3853 steps). Bar 1e-5 x_s. Its reported velocity is the one Box2D solved the
    contact with (the secant, in float32), so the block is dragged, not placed."""
    s = STICK_SLIP
    for traj in stick_slip.values():
        assert traj.meta["plate_tracking_error_xs"] < 1e-5
        secant = np.diff(s.plate_position(traj.t)) / DT
        np.testing.assert_allclose(traj.v_b[1:], secant, rtol=0, atol=1e-6 * np.max(secant))


def test_friction_and_normal_forces(stick_slip: dict[str, Trajectory]) -> None:
    """The contact point's impulses / dt: F_k against the relative velocity in every slide,
    within F_s in sticks, N = m g + P (to `FORCE_RTOL`), and relative rest in sticks
    exactly. The case slides 91 % of its samples and sticks 9 %."""
    traj = stick_slip["tuned"]
    sliding = assert_coulomb_forces(traj, rtol=FORCE_RTOL, rest_fraction=REST_FRACTION)
    assert sliding.sum() > 0.5 * len(traj.t) and (~sliding).sum() > 0.05 * len(traj.t)
    assert np.all(traj.v_rel[~sliding][1:] == 0.0)


def test_breakaway_at_the_static_bound(stick_slip: dict[str, Trajectory]) -> None:
    """From rest the block holds until the force needed exceeds F_s: the largest friction
    before the first slip is measured 0.99865 F_s (the needed force grows 6.6e-3 F_s a
    step there) and the first sliding sample is 1.8 dt after the reference's slip (the
    step that contains it). Bars: above 1 - 1e-2 (about one step's growth), at most F_s,
    and within 2 dt."""
    traj = stick_slip["tuned"]
    t_slip, held = first_breakaway(traj, REST_FRACTION)
    ref = solution(STICK_SLIP, float(traj.t[-1])).events[0]
    assert ref.kind == "slip"
    assert 1 - 1e-2 < held <= 1 + FORCE_RTOL, held
    assert 0 < t_slip - ref.t <= 2 * DT, (t_slip, ref.t)


@pytest.mark.parametrize("profile", ["default", "tuned"])
def test_one_coefficient_matches_the_reference(profile: str) -> None:
    """eta = 1, friction "kinetic": no emulation, only Box2D. Measured 1.21e-5 x_s in both
    profiles (as PyBullet's undamped semi-implicit Euler); bar 10 % above."""
    s = ONE_COEFFICIENT
    traj = ENGINE.simulate(s, t_end=2 * s.period_b, dt=DT, friction="kinetic", profile=profile)
    assert max_error_xs(s, traj) < 1.33e-5
    assert event_kinds(traj) == reference_kinds(s, traj)


def test_continuous_stick_creep() -> None:
    """Issue 14's bar, 1e-4 x_s over 20 surface periods: measured exactly 0 against the
    engine's plate (the block moves with the plate's float32 velocity to the last bit) and
    5.0e-6 x_s against x_b (the plate's float32 position). Bars 1e-12 and 1e-5 x_s."""
    s = CONTINUOUS_STICK
    traj = ENGINE.simulate(s, t_end=20 * s.period_b, dt=DT)
    assert creep_xs(traj) < 1e-12
    assert creep_xs(traj, prescribed=True) < 1e-5


def test_reversal_follows_the_papers_law() -> None:
    """Where a slide ends with |f| between eta and 1 the block slides on (eq. 15): the
    switch keeps the reference's events, error measured 7.8e-4 x_s (bar 1e-3)."""
    s = REVERSAL
    traj = ENGINE.simulate(s, t_end=s.period_b, dt=DT)
    assert event_kinds(traj) == reference_kinds(s, traj)
    assert max_error_xs(s, traj) < 1e-3


def test_wiper_stick_phases() -> None:
    """Section 5's wiper over one surface period (1.4e5 steps, ~2 s): 126 stick phases,
    those of the reference."""
    s = Scenario.wiper()
    traj = ENGINE.simulate(s, t_end=s.period_b, dt=DT)
    expected = sum(p.kind == "stick" for p in solution(s, float(traj.t[-1])).phases)
    assert len(segment(traj).runs(STICK)) == expected


def test_default_profile_sleeps_on_a_slow_plate() -> None:
    """Box2D's sleep (the default) zeroes the bodies' velocities after 0.5 s slower than
    0.01 m/s: on a stick on a slow plate (peak speed 6.9e-3 m/s) block and plate stop dead
    at t = 0.4997 s (measured: both velocities exactly 0 where the plate moves at
    6.8e-3 m/s) and the next step's friction, pulling the block back to the plate's
    speed, is 0.82 F_s, where the stick needs at most alpha (1 - Omega^2) F_s = 0.49995 F_s
    (the tuned profile's maximum, measured to 1e-6). Bars: a stop in (0.49, 0.51) s and a
    friction above 0.8 F_s in the default; at most 0.5 F_s (1 + 1e-5) in the tuned run."""
    s = Scenario.from_dimensionless(alpha=0.5, Omega=0.01, eta=2 / 3)
    assert s.amplitude * s.omega_b < 0.01  # below Box2D's sleep tolerance
    runs = {p: ENGINE.simulate(s, t_end=0.51, dt=DT, profile=p) for p in ("default", "tuned")}
    slept = runs["default"]
    stopped = (slept.v == 0.0) & (np.abs(s.plate_velocity(slept.t)) > 6e-3)
    assert stopped.sum() == 1 and 0.49 < slept.t[stopped][0] < 0.51
    assert np.max(np.abs(slept.friction)) > 0.8 * s.F_s
    need = s.alpha * (1 - s.Omega**2)
    assert np.max(np.abs(runs["tuned"].friction)) <= need * s.F_s * (1 + 1e-5)


def test_a_run_prints_and_writes_nothing(tmp_path: Path) -> None:
    """In a fresh process (the engine imported there first), with every warning shown: no
    output (the SWIG layer's import-time DeprecationWarnings are silenced), and nothing
    written in the working directory."""
    done = run_in_fresh_process("box2d", tmp_path)
    assert done.returncode == 0, done.stderr
    assert (done.stdout, done.stderr) == ("", "")
    assert list(tmp_path.iterdir()) == []


def test_declared_defaults_are_box2ds() -> None:
    """The declared switches are a new `b2World`'s and a new dynamic body's, read back;
    the iterations have no default in Box2D (``World.Step`` takes them), so theirs are the
    8 and 3 of the Box2D manual."""
    world = _box2d().b2World(gravity=(0.0, -9.81))
    body = world.CreateDynamicBody(position=(0.0, 0.0))
    defaults = SETTINGS.defaults()
    for name in ("warmStarting", "continuousPhysics", "subStepping"):
        assert getattr(world, name) == defaults[name], name
    assert body.sleepingAllowed == defaults["sleepingAllowed"]
    assert (defaults["velocity_iterations"], defaults["position_iterations"]) == (8, 3)


def test_changed_settings_reach_box2d() -> None:
    """Changed settings are the engine's: the world's switches read back in
    meta["settings"], and one velocity iteration changes the run (measured 2.8e-8 x_s in
    5 ms of the stick-slip case: float32 rounding; more iterations change nothing)."""
    s, t_end = STICK_SLIP, 5e-3
    point = {"velocity_iterations": 1, "warmStarting": False, "continuousPhysics": False}
    point |= {"subStepping": True}
    default = ENGINE.simulate(s, t_end=t_end, dt=DT, profile="default")
    changed = ENGINE.simulate(s, t_end=t_end, dt=DT, profile="changed", settings=point)
    assert changed.ok and changed.meta["settings"] == SETTINGS.point(point)
    assert default.meta["settings"] == SETTINGS.defaults()
    assert not np.array_equal(changed.x, default.x)
