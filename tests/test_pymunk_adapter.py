"""The pymunk adapter against the exact reference: issue 3's bars and the friction law.

Every run here is the real engine at dt = 1e-5 (the bars' step); each case is a few
thousand to ~1.4e5 steps (a fraction of a second each).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from engine_cases import (
    CONTINUOUS_STICK,
    REVERSAL,
    STICK_SLIP,
    assert_coulomb_forces,
    creep_xs,
    event_kinds,
    max_error_xs,
    reference_kinds,
    solution,
)

from compare.events import segment
from engines.pymunk_adapter import PymunkEngine, build_model
from reference import STICK, Scenario, Trajectory

pytest.importorskip("pymunk")

DT = 1e-5
ENGINE = PymunkEngine()
VELOCITY_CHECK = PymunkEngine(switch_check="velocity")

#: Relative speed under which a pymunk sample is at rest (for the friction check), as a
#: fraction of the speed scale max(A omega_b, x_s omega). Chipmunk's stick leaves the
#: relative velocity at rounding level (the plate's reported velocity is the secant it
#: moved with); a slide sample is at least one step of friction deceleration,
#: F_k dt / m ~ 1e-3 of the scale, away.
REST_FRACTION = 1e-9


@pytest.fixture(scope="module")
def stick_slip() -> Trajectory:
    return ENGINE.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT)


def test_stick_slip_accuracy(stick_slip: Trajectory) -> None:
    """Issue 3's bar, 0.01 x_s; measured 1.3e-3 x_s (first order in dt)."""
    err = max_error_xs(STICK_SLIP, stick_slip)
    assert err < 0.01, f"max |x - x_ref| = {err:.3g} x_s"


def test_stick_slip_events_kind_for_kind(stick_slip: Trajectory) -> None:
    assert event_kinds(stick_slip) == reference_kinds(STICK_SLIP, stick_slip)


def test_friction_and_normal_forces(stick_slip: Trajectory) -> None:
    """The contact impulse / dt: F_k against the relative velocity in every slide, within
    F_s in sticks, and N = m g + P. Tolerance 1e-9 relative: Chipmunk's impulses are exact
    to rounding (one body, one persistent contact), far below any discretisation error."""
    assert_coulomb_forces(stick_slip, rtol=1e-9, rest_fraction=REST_FRACTION)


def test_continuous_stick_creep() -> None:
    """Issue 3's bar, 1e-4 x_s over 20 surface periods; measured ~5e-17 x_s (rounding):
    the secant plate velocity and the consistent position track the plate exactly."""
    s = CONTINUOUS_STICK
    creep = creep_xs(ENGINE.simulate(s, t_end=20 * s.period_b, dt=DT))
    assert creep < 1e-4, f"max |x - x_b| = {creep:.3g} x_s"


@pytest.mark.slow
def test_wiper_stick_phases() -> None:
    """Section 5's wiper over one surface period (1.4e5 steps): 127 stick phases."""
    s = Scenario.wiper()
    traj = ENGINE.simulate(s, t_end=s.period_b, dt=DT)
    expected = sum(p.kind == "stick" for p in solution(s, float(traj.t[-1])).phases)
    assert len(segment(traj).runs(STICK)) == expected


def test_reversal_follows_the_papers_law() -> None:
    """Where a slide ends with |f| between eta and 1 the block slides on (eq. 15).

    The plain velocity test grants mu_s at that stop and sticks: a different law, and the
    reason the predictive check exists. Bars: the predictive run keeps the reference's
    events and 0.01 x_s (measured 7.8e-4 x_s); the velocity test is off by more than
    0.05 x_s (measured 0.17 x_s) and shows a stick the reference does not have.
    """
    s = REVERSAL
    for engine, matches in ((ENGINE, True), (VELOCITY_CHECK, False)):
        traj = engine.simulate(s, t_end=s.period_b, dt=DT)
        err = max_error_xs(s, traj)
        assert (event_kinds(traj) == reference_kinds(s, traj)) is matches, engine.switch_check
        assert (err < 0.01) if matches else (err > 0.05), f"{engine.switch_check}: {err:.3g}"


def test_predictive_check_beats_velocity_test(stick_slip: Trajectory) -> None:
    """DESIGN's note (3-15x): measured 3.4x on the stick-slip case at dt = 1e-5
    (1.3e-3 against 4.5e-3 x_s); the bar is a factor 2."""
    plain = VELOCITY_CHECK.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT)
    assert max_error_xs(STICK_SLIP, plain) > 2 * max_error_xs(STICK_SLIP, stick_slip)


def test_default_profile_is_measured_and_worse(stick_slip: Trajectory) -> None:
    """The default profile reads `body.position`, one step behind the solved velocity.

    Its numbers are a finding (README): measured 4.70e-3 x_s on the stick-slip case and an
    apparent creep of 1.25e-2 x_s in continuous stick (the one-step lag A omega_b dt),
    where the tuned profile has 1.32e-3 and 5e-17 x_s. Bands: a factor 2 either way of the
    default's measurements, which stay above the tuned ones.
    """
    traj = ENGINE.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT, profile="default")
    s = CONTINUOUS_STICK
    stick = ENGINE.simulate(s, t_end=20 * s.period_b, dt=DT, profile="default")
    err, creep = max_error_xs(STICK_SLIP, traj), creep_xs(stick)
    assert 2.3e-3 < err < 9.4e-3, err
    assert 6.2e-3 < creep < 2.5e-2, creep
    assert err > 2 * max_error_xs(STICK_SLIP, stick_slip)


def test_fast_path_equals_the_public_api() -> None:
    """The adapter steps through `pymunk.cp`; a plain loop over pymunk's public API on the
    same model gives the same numbers bit for bit (nothing is hidden or changed)."""
    s = STICK_SLIP
    traj = ENGINE.simulate(s, t_end=500 * DT, dt=DT, friction="kinetic")
    spec = ENGINE.run_spec(s, t_end=500 * DT, dt=DT, friction="kinetic")
    model = build_model(spec)
    secant = np.diff(s.plate_position(traj.t)) / DT
    impulses: list[tuple[float, float]] = []
    x, friction = [], []
    for v_plate in secant:
        model.plate.velocity = (float(v_plate), 0.0)
        model.block.force = (0.0, -s.load)
        model.space.step(DT)
        model.block.each_arbiter(lambda arb: impulses.append(tuple(arb.total_impulse)))
        x.append(model.block.position.x + model.block.velocity.x * DT)
        jx, jy = impulses[-1]
        friction.append(jx * math.copysign(1.0, jy) / DT)
    np.testing.assert_array_equal(traj.x[1:], x)
    np.testing.assert_array_equal(traj.friction[1:], friction)


def test_bad_switch_check() -> None:
    with pytest.raises(ValueError, match="switch_check must be one of"):
        PymunkEngine(switch_check="late")
