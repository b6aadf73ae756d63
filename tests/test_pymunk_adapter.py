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
    event_kinds,
    reference_at,
)

from compare.events import segment
from engines.pymunk_adapter import PymunkEngine, build_model
from reference import STICK, Scenario, Trajectory
from reference.solver import solve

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
    ref = reference_at(STICK_SLIP, stick_slip)
    err = np.max(np.abs(stick_slip.x - ref.x)) / STICK_SLIP.x_s
    assert err < 0.01, f"max |x - x_ref| = {err:.3g} x_s"


def test_stick_slip_events_kind_for_kind(stick_slip: Trajectory) -> None:
    sol = solve(STICK_SLIP, float(stick_slip.t[-1]))
    assert event_kinds(stick_slip) == [e.kind for e in sol.events]


def test_friction_and_normal_forces(stick_slip: Trajectory) -> None:
    """The contact impulse / dt: F_k against the relative velocity in every slide, within
    F_s in sticks, and N = m g + P. Tolerance 1e-9 relative: Chipmunk's impulses are exact
    to rounding (one body, one persistent contact), far below any discretisation error."""
    s = STICK_SLIP
    rel = 1e-9
    assert stick_slip.normal is not None
    np.testing.assert_allclose(stick_slip.normal, s.normal_force, rtol=rel)
    assert np.all(np.abs(stick_slip.friction) <= s.F_s * (1 + rel))
    scale = max(s.amplitude * s.omega_b, s.x_s * s.omega_n)
    sliding = np.abs(stick_slip.v_rel) > REST_FRACTION * scale
    sliding[0] = False  # the start repeats the first step's forces
    np.testing.assert_allclose(
        stick_slip.friction[sliding], -np.sign(stick_slip.v_rel[sliding]) * s.F_k, rtol=rel
    )


def test_continuous_stick_creep() -> None:
    """Issue 3's bar, 1e-4 x_s over 20 surface periods; measured ~5e-17 x_s (rounding):
    the secant plate velocity and the consistent position track the plate exactly."""
    s = CONTINUOUS_STICK
    traj = ENGINE.simulate(s, t_end=20 * s.period_b, dt=DT)
    creep = np.max(np.abs(traj.x - traj.x_b)) / s.x_s
    assert creep < 1e-4, f"max |x - x_b| = {creep:.3g} x_s"


@pytest.mark.slow
def test_wiper_stick_phases() -> None:
    """Section 5's wiper over one surface period (1.4e5 steps): 127 stick phases."""
    s = Scenario.wiper()
    traj = ENGINE.simulate(s, t_end=s.period_b, dt=DT)
    sol = solve(s, float(traj.t[-1]))
    expected = sum(p.kind == "stick" for p in sol.phases)
    assert len(segment(traj).runs(STICK)) == expected


def test_reversal_follows_the_papers_law() -> None:
    """Where a slide ends with |f| between eta and 1 the block slides on (eq. 15).

    The plain velocity test grants mu_s at that stop and sticks: a different law, and the
    reason the predictive check exists. Bars: the predictive run keeps the reference's
    events and 0.01 x_s (measured 7.8e-4 x_s); the velocity test is off by more than
    0.05 x_s (measured 0.17 x_s) and shows a stick the reference does not have.
    """
    s = REVERSAL
    sol = solve(s, s.period_b + 10 * DT)
    reversals = [e for e in sol.events if e.kind == "reversal"]
    a_b = -s.amplitude * s.omega_b**2 * np.sin(s.omega_b * np.array([e.t for e in reversals]))
    f = np.abs(s.stiffness * np.array([e.x for e in reversals]) + s.mass * a_b) / s.F_s
    assert len(f) > 0 and np.all((s.eta < f) & (f < 1)), f"the case must distinguish: {f}"

    kinds = [e.kind for e in sol.events]
    for engine, matches in ((ENGINE, True), (VELOCITY_CHECK, False)):
        traj = engine.simulate(s, t_end=s.period_b, dt=DT)
        err = np.max(np.abs(traj.x - sol.sample(traj.t).x)) / s.x_s
        assert (event_kinds(traj) == kinds) is matches, engine.switch_check
        assert (err < 0.01) if matches else (err > 0.05), f"{engine.switch_check}: {err:.3g}"


def test_predictive_check_beats_velocity_test(stick_slip: Trajectory) -> None:
    """DESIGN's note (3-15x): measured 3.4x on the stick-slip case at dt = 1e-5
    (1.3e-3 against 4.5e-3 x_s); the bar is a factor 2."""
    ref = reference_at(STICK_SLIP, stick_slip)
    plain = VELOCITY_CHECK.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT)
    err_predictive = np.max(np.abs(stick_slip.x - ref.x))
    err_velocity = np.max(np.abs(plain.x - ref.x))
    assert err_velocity > 2 * err_predictive


def test_default_profile_is_measured_and_worse() -> None:
    """The default profile reads `body.position`, one step behind the solved velocity.

    Its numbers are a finding (README): measured 4.7e-3 x_s on the stick-slip case and an
    apparent creep of 1.3e-2 x_s in continuous stick (the one-step lag A omega_b dt), where
    the tuned profile has 1.3e-3 and ~1e-16 x_s. The test asserts they are computed,
    finite, and larger than the tuned ones.
    """
    numbers = {}
    for profile in ("default", "tuned"):
        traj = ENGINE.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT, profile=profile)
        ref = reference_at(STICK_SLIP, traj)
        stick = ENGINE.simulate(
            CONTINUOUS_STICK, t_end=20 * CONTINUOUS_STICK.period_b, dt=DT, profile=profile
        )
        numbers[profile] = (
            np.max(np.abs(traj.x - ref.x)) / STICK_SLIP.x_s,
            np.max(np.abs(stick.x - stick.x_b)) / CONTINUOUS_STICK.x_s,
        )
    print(f"pymunk error, creep [x_s]: {numbers}")
    assert np.all(np.isfinite(numbers["default"]))
    assert all(d > t for d, t in zip(numbers["default"], numbers["tuned"], strict=True))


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


def test_capabilities_are_honest() -> None:
    caps = ENGINE.capabilities
    assert not caps.native_static_kinetic
    assert "native" not in caps.friction_modes
    with pytest.raises(ValueError, match="friction must be one of"):
        ENGINE.simulate(STICK_SLIP, t_end=1e-3, dt=DT, friction="native")


def test_bad_switch_check() -> None:
    with pytest.raises(ValueError, match="switch_check must be one of"):
        PymunkEngine(switch_check="late")
