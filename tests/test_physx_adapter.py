"""The PhysX (SAPIEN) adapter against the exact reference: issue 14's bars, PhysX's own
static/kinetic friction, and what its solver and contact shape do to static friction.

Every run here is the real engine at dt = 1e-5 (the bars' step); each case is a few
thousand to ~2.4e4 steps (~0.2 to ~1.5 s each). PhysX computes in float32, so "exact"
below means to single-precision rounding.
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

from compare.classic_law import classic_law_stops
from engines.physx_adapter import BODY_SETTINGS, SCENE_SETTINGS, SETTINGS, PhysxEngine
from reference import Scenario, Trajectory

DT = 1e-5
ENGINE = PhysxEngine()
if not ENGINE.available():
    pytest.skip("sapien is not installed (pip install -e '.[physx]')", allow_module_level=True)
BOX = PhysxEngine(block_shape="box")
#: The same with one coefficient (eta = 1): the engine's own friction is then the
#: paper's law, no switch involved.
ONE_COEFFICIENT = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=1.0)
#: Relative speed under which a sample is at rest, as a fraction of the speed scale
#: max(A omega_b, x_s omega_n). PhysX's stick is not exact in float32: the plate's
#: velocity is its target's float32 position difference / dt (measured 4.5e-5 m/s off the
#: secant) and the held block jitters with it, up to 3.6e-4 of the scale (tuned; 9.3e-4
#: default); a slide sample is at least one step of friction deceleration away (~3e-3).
REST_FRACTION = 1e-3
#: The friction is the block's momentum balance m (v_new - v_old) / dt + k x_old from
#: float32 velocities (a velocity ulp ~1.2e-7 m/s is 2e-5 F_k): measured |f| = F_k to
#: 2.3e-5 relative in every slide. The normal force is the contact's impulse / dt: m g + P
#: to 7.4e-8.
FRICTION_RTOL = 5e-5
NORMAL_RTOL = 1e-6


@pytest.fixture(scope="module")
def stick_slip() -> dict[str, Trajectory]:
    """The stick-slip case in PhysX's own friction (``native``), both profiles."""
    return {
        profile: ENGINE.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT, profile=profile)
        for profile in ("default", "tuned")
    }


@pytest.mark.parametrize(
    ("profile", "measured"),
    # PGS with 4 velocity iterations; SAPIEN's default TGS, which lets go early.
    [("tuned", 3.03e-3), ("default", 5.19e-2)],
)
def test_stick_slip_accuracy(
    stick_slip: dict[str, Trajectory], profile: str, measured: float
) -> None:
    """Issue 14's bar is 0.02 x_s (tuned, native): measured 3.03e-3 x_s. The default's
    TGS solver breaks static friction early and misses the bar: 5.19e-2 x_s. Asserted to
    10 % of the measurement."""
    traj = stick_slip[profile]
    assert traj.run.friction == "native"
    err = max_error_xs(STICK_SLIP, traj)
    assert 0.9 * measured < err < 1.1 * measured, f"max |x - x_ref| = {err:.3g} x_s"
    assert (err < 0.02) == (profile == "tuned")


@pytest.mark.parametrize("profile", ["default", "tuned"])
def test_stick_slip_events_kind_for_kind(stick_slip: dict[str, Trajectory], profile: str) -> None:
    traj = stick_slip[profile]
    assert event_kinds(traj) == reference_kinds(STICK_SLIP, traj)


@pytest.mark.parametrize(
    ("engine", "profile", "held", "early"),
    [
        # PGS, a sphere: holds to the bound, lets go 2.8 steps after the reference.
        (ENGINE, "tuned", 0.99754, -2.8),
        # TGS (SAPIEN's default), a sphere: lets go at 0.875 F_s, 16 steps early.
        (ENGINE, "default", 0.87507, 16.2),
        # A box (a four-point patch): early with either solver.
        (BOX, "tuned", 0.93880, 7.2),
        (BOX, "default", 0.80524, 26.2),
    ],
)
def test_breakaway_from_rest(engine: PhysxEngine, profile: str, held: float, early: float) -> None:
    """The finding a PhysX user wants: how much static friction holds before the first
    slip (largest |friction| / F_s before it, see `first_breakaway`) and how many steps
    before the reference's slip the block lets go. Bands: the measured friction to 1e-3
    F_s (the float32 momentum balance is good to ~1e-5) and the timing to one step."""
    traj = engine.simulate(STICK_SLIP, t_end=3e-3, dt=DT, profile=profile)
    t_slip, got = first_breakaway(traj, REST_FRACTION)
    ref = solution(STICK_SLIP, 3e-3).events[0]
    assert ref.kind == "slip"
    assert abs(got - held) < 1e-3, got
    assert got <= 1.0
    assert abs((ref.t - t_slip) / DT - early) <= 1.0, (ref.t - t_slip) / DT


def test_box_block_is_worse_than_a_sphere() -> None:
    """A box's four contact points share the normal force unevenly (measured 0.990 .. 1.008
    N with PGS) and break static friction at 0.94 F_s (above): 2.16e-2 x_s of error on the
    stick-slip case with the tuned PGS solver, 7.2e-2 with TGS, against the sphere's
    3.0e-3 and 5.2e-2. Bands: 10 % of the measurements."""
    for profile, measured in (("tuned", 2.16e-2), ("default", 7.17e-2)):
        traj = BOX.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT, profile=profile)
        err = max_error_xs(STICK_SLIP, traj)
        assert 0.9 * measured < err < 1.1 * measured, (profile, err)
        assert traj.meta["block_shape"] == "box"


def test_plate_is_dragged_on_its_prescribed_path(stick_slip: dict[str, Trajectory]) -> None:
    """The kinematic target lands the plate on x_b every step to float32 rounding
    (measured 1.1e-7 x_s; bar 1e-6), and PhysX gives the plate the velocity that reaches
    the target, the secant (measured to 4.5e-5 m/s: the float32 position difference / dt;
    bar 1e-4 m/s, 5e-5 of the plate's peak speed): the block is dragged by a moving
    body, not placed."""
    s = STICK_SLIP
    for traj in stick_slip.values():
        assert traj.meta["plate_tracking_error_xs"] < 1e-6
        secant = np.diff(s.plate_position(traj.t)) / DT
        np.testing.assert_allclose(traj.v_b[1:], secant, rtol=0, atol=1e-4)


@pytest.mark.parametrize("profile", ["default", "tuned"])
def test_friction_and_normal_forces(stick_slip: dict[str, Trajectory], profile: str) -> None:
    """F_k = mu_k N against the relative velocity in every slide (PhysX's dynamic
    coefficient), within F_s in sticks, N = m g + P. The case slides ~91 % of its
    samples and sticks ~9 %."""
    s, traj = STICK_SLIP, stick_slip[profile]
    sliding = assert_coulomb_forces(traj, rtol=FRICTION_RTOL, rest_fraction=REST_FRACTION)
    np.testing.assert_allclose(traj.normal, s.normal_force, rtol=NORMAL_RTOL)
    assert sliding.sum() > 0.5 * len(traj.t) and (~sliding).sum() > 0.05 * len(traj.t)


@pytest.mark.parametrize(
    ("mode", "measured"),
    [
        # One coefficient against the one-coefficient systems they simulate.
        ("kinetic", 1.71e-3),
        ("static", 1.29e-4),
        # The paper's law emulated: a little worse than PhysX's own on this case.
        ("switch", 3.95e-3),
    ],
)
def test_other_friction_modes(mode: str, measured: float) -> None:
    """Each mode against the system it simulates (``kinetic``: mu_s = mu_k; ``static``:
    mu_k = mu_s), tuned: error to 10 % of the measurement and the reference's events."""
    s = STICK_SLIP
    ref = {"kinetic": s.replace(mu_s=s.mu_k), "static": s.replace(mu_k=s.mu_s)}.get(mode, s)
    traj = ENGINE.simulate(s, t_end=2 * s.period_b, dt=DT, friction=mode)
    err = max_error_xs(ref, traj)
    assert 0.9 * measured < err < 1.1 * measured, err
    assert event_kinds(traj) == reference_kinds(ref, traj)


@pytest.mark.parametrize(("profile", "measured"), [("tuned", 1.29e-4), ("default", 2.99e-4)])
def test_one_coefficient_matches_the_reference(profile: str, measured: float) -> None:
    """eta = 1, friction "kinetic": no emulation, only PhysX. Bars 10 % above."""
    s = ONE_COEFFICIENT
    traj = ENGINE.simulate(s, t_end=2 * s.period_b, dt=DT, friction="kinetic", profile=profile)
    assert max_error_xs(s, traj) < 1.1 * measured
    assert event_kinds(traj) == reference_kinds(s, traj)


@pytest.mark.parametrize("profile", ["default", "tuned"])
def test_continuous_stick_creep(profile: str) -> None:
    """Issue 14's bar, 1e-4 x_s over 20 surface periods: measured 2.2e-7 (tuned) and
    3.3e-7 x_s (default) against the engine's plate, float32 rounding of positions of
    ~3 mm. Bar 1e-6 x_s."""
    s = CONTINUOUS_STICK
    traj = ENGINE.simulate(s, t_end=20 * s.period_b, dt=DT, profile=profile)
    assert creep_xs(traj) < 1e-6
    assert creep_xs(traj, prescribed=True) < 1e-6


def test_native_friction_is_the_classic_law() -> None:
    """On the reversal case (force to stick 0.74 and 0.70 F_s at its two reversals, eta
    0.5) PhysX's own static friction sticks at both, as the classic Coulomb law does, where
    the paper's law slides on (measured 0.29 x_s off); the switch follows the paper's law
    (measured 7.3e-3 x_s, bar 1e-2)."""
    s = REVERSAL
    ref = solution(s, s.period_b)
    assert len(classic_law_stops(ref)) == 2
    native = ENGINE.simulate(s, t_end=s.period_b, dt=DT, friction="native")
    assert event_kinds(native) == ["slip", "stick", "slip", "stick", "slip"]
    assert reference_kinds(s, native) == ["slip", "reversal", "reversal"]
    assert max_error_xs(s, native) > 0.2
    switch = ENGINE.simulate(s, t_end=s.period_b, dt=DT, friction="switch")
    assert event_kinds(switch) == reference_kinds(s, switch)
    assert max_error_xs(s, switch) < 1e-2


def test_runs_leave_the_global_scene_config_alone(capfd: pytest.CaptureFixture[str]) -> None:
    """SAPIEN takes its solver settings from a process-wide config: a tuned (PGS) run sets
    it only while it makes its system, so SAPIEN's default (TGS) is what comes after; and
    a run prints nothing."""
    from sapien import physx

    before = physx.get_scene_config().enable_tgs
    traj = ENGINE.simulate(STICK_SLIP, t_end=50 * DT, dt=DT, profile="tuned")
    assert traj.meta["settings"]["enable_tgs"] is False
    assert physx.get_scene_config().enable_tgs == before
    assert capfd.readouterr() == ("", "")


def test_declared_defaults_are_sapiens() -> None:
    """The ``"default"`` profile is what a new SAPIEN user gets: every declared setting's
    default is the value a fresh `PhysxSceneConfig` (the scene's) or a fresh
    `PhysxRigidDynamicComponent` (the block's) reads back, bit for bit, and every
    declared setting is one of the two."""
    from sapien import physx

    config, body = physx.PhysxSceneConfig(), physx.PhysxRigidDynamicComponent()
    assert set(SETTINGS) == set(SCENE_SETTINGS) | set(BODY_SETTINGS)
    for key in SCENE_SETTINGS:
        assert SETTINGS[key].default == getattr(config, key), key
    for key in BODY_SETTINGS:
        assert SETTINGS[key].default == getattr(body, key), key


def test_changed_settings_reach_the_engine() -> None:
    """A point with every setting changed is what the engine reads back (meta's settings,
    from the system's config and the block), and it changes the run: with PGS the block
    holds static friction to 0.9966 F_s before it lets go (measured), where SAPIEN's TGS
    lets go at 0.875 F_s (`test_breakaway_from_rest`); bar 0.99 between them."""
    point = {
        "enable_tgs": False,
        "solver_position_iterations": 4,
        "solver_velocity_iterations": 2,
        "enable_pcm": False,
        "enable_friction_every_iteration": False,
        "sleep_threshold": 0.0,
    }
    assert all(point[key] != SETTINGS[key].default for key in SETTINGS)
    changed = ENGINE.simulate(STICK_SLIP, t_end=3e-3, dt=DT, profile="changed", settings=point)
    default = ENGINE.simulate(STICK_SLIP, t_end=3e-3, dt=DT, profile="default")
    assert changed.meta["settings"] == point
    assert default.meta["settings"] == SETTINGS.defaults()
    held = {
        "changed": first_breakaway(changed, REST_FRACTION)[1],
        "default": first_breakaway(default, REST_FRACTION)[1],
    }
    assert held["changed"] > 0.99 > held["default"], held


def test_bad_block_shape() -> None:
    with pytest.raises(ValueError, match="block_shape must be one of"):
        PhysxEngine(block_shape="capsule")


def test_a_run_prints_and_writes_nothing(tmp_path: Path) -> None:
    """In a fresh process (the engine imported there first), with every warning shown: no
    output, and nothing written in the working directory."""
    done = run_in_fresh_process("physx", tmp_path)
    assert done.returncode == 0, done.stderr
    assert (done.stdout, done.stderr) == ("", "")
    assert list(tmp_path.iterdir()) == []
