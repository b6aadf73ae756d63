"""MuJoCo adapters against the exact reference: the accuracy bars of issue 3.

Every run is a real MuJoCo simulation compared with `reference.solve`; the measured
numbers are printed (``pytest -s``) so the findings for the untested combinations
(``mujoco-contact`` accuracy, default profiles) are on record.
"""

from __future__ import annotations

import numpy as np
import pytest
from engine_cases import CONTINUOUS_STICK, STICK_SLIP

from compare.events import extract_events
from engines import REGISTRY
from engines.mujoco_adapter import MujocoJoint
from reference import Scenario, solve

DT = 1e-5
VARIANTS = ("mujoco-joint", "mujoco-contact")


def _max_error_xs(traj, scenario: Scenario, t_end: float) -> float:
    ref = solve(scenario, t_end).sample(np.clip(traj.t, 0.0, t_end))
    return float(np.max(np.abs(traj.x - ref.x)) / scenario.x_s)


@pytest.mark.parametrize("name", VARIANTS)
@pytest.mark.parametrize("profile", ["tuned", "default"])
def test_stick_slip_case(name: str, profile: str) -> None:
    s, t_end = STICK_SLIP, 2 * STICK_SLIP.period_b
    traj = REGISTRY[name].simulate(s, t_end=t_end, dt=DT, profile=profile)
    assert traj.ok, traj.message
    err = _max_error_xs(traj, s, t_end)
    kinds = [e.kind for e in extract_events(traj)]
    ref_kinds = [e.kind for e in solve(s, t_end).events]
    print(f"{name} {profile}: max|x - x_ref| = {err:.3g} x_s, events {kinds}")
    assert np.isfinite(err)
    # The servo holds the plate on x_b; ~1e-7 x_s measured, 1e-5 leaves room.
    assert traj.meta["plate_tracking_error_xs"] < 1e-5
    if name == "mujoco-joint" and profile == "tuned":
        # Issue 3 bar: 1 % of x_s (1.2e-3 measured: first order in dt at 1e-5 s).
        assert err < 0.01
        assert kinds == ref_kinds


@pytest.mark.parametrize("name", VARIANTS)
@pytest.mark.parametrize("profile", ["tuned", "default"])
def test_continuous_sticking_creep(name: str, profile: str) -> None:
    s = CONTINUOUS_STICK
    traj = REGISTRY[name].simulate(s, t_end=20 * s.period_b, dt=DT, profile=profile)
    assert traj.ok, traj.message
    creep = float(np.max(np.abs(traj.x - s.plate_position(traj.t))) / s.x_s)
    print(f"{name} {profile}: creep max|x - x_b| = {creep:.3g} x_s over 20 periods")
    assert np.isfinite(creep)
    if profile == "tuned":
        # Issue 3 bar: a held stick may creep at most 1e-4 x_s (measured ~1e-7, the
        # plate's tracking error).
        assert creep < 1e-4


@pytest.mark.parametrize("name", VARIANTS)
@pytest.mark.parametrize("profile", ["tuned", "default"])
def test_wiper_stick_count(name: str, profile: str) -> None:
    s = Scenario.wiper()
    traj = REGISTRY[name].simulate(s, t_end=s.period_b, dt=DT, profile=profile)
    assert traj.ok, traj.message
    sticks = sum(e.kind == "stick" for e in extract_events(traj))
    expected = solve(s, s.period_b).count("stick")
    print(f"{name} {profile}: wiper {sticks} stick phases, reference {expected}")
    assert isinstance(traj.meta["switch_sticks"], int)  # the switch's own count is reported
    if name == "mujoco-joint" and profile == "tuned":
        assert sticks == expected  # issue 3 bar: the same number of stick phases


def test_redo_beats_predict() -> None:
    """The kept slip check (redo the step) is the more accurate one (1.2e-3 vs 1.8e-3)."""
    s, t_end = STICK_SLIP, 2 * STICK_SLIP.period_b
    errors = {
        check: _max_error_xs(
            MujocoJoint(slip_check=check).simulate(s, t_end=t_end, dt=DT), s, t_end
        )
        for check in ("redo", "predict")
    }
    print(f"mujoco-joint slip check errors [x_s]: {errors}")
    assert errors["redo"] <= errors["predict"]


@pytest.mark.parametrize("name", VARIANTS)
def test_rollout_matches_stepping_loop(name: str) -> None:
    """With mu_s = mu_k the switch loop and the rollout fast path run the same law."""
    s = STICK_SLIP.replace(mu_k=STICK_SLIP.mu_s)
    engine = REGISTRY[name]
    fast = engine.simulate(s, t_end=s.period_b, dt=DT, friction="static")
    loop = engine.simulate(s, t_end=s.period_b, dt=DT, friction="switch")
    # Same model, same steps: only the order of floating-point work may differ.
    np.testing.assert_allclose(loop.x, fast.x, rtol=0, atol=1e-9 * s.x_s)
    np.testing.assert_allclose(loop.friction, fast.friction, rtol=0, atol=1e-6 * s.F_s)


def test_joint_friction_is_the_constraint_force() -> None:
    """The reported friction is bounded by the frictionloss and matches it while sliding."""
    s = STICK_SLIP
    traj = REGISTRY["mujoco-joint"].simulate(s, t_end=s.period_b, dt=DT, friction="kinetic")
    # Rounding of m a + k x at forces of ~1 N: 1e-9 of F_k.
    assert np.max(np.abs(traj.friction)) <= s.F_k * (1 + 1e-9)
    assert np.isclose(np.max(np.abs(traj.friction)), s.F_k, rtol=1e-9)


def test_contact_reports_normal_force() -> None:
    s = STICK_SLIP
    traj = REGISTRY["mujoco-contact"].simulate(s, t_end=0.5e-3, dt=DT, friction="static")
    # Before the first slip (1.4 ms) the block rests: N = m g + P to 1e-6 (the settle).
    assert traj.normal is not None
    np.testing.assert_allclose(traj.normal, s.normal_force, rtol=1e-6)


@pytest.mark.parametrize("name", VARIANTS)
def test_capabilities_are_honest(name: str) -> None:
    caps = REGISTRY[name].capabilities
    assert not caps.native_static_kinetic
    assert "native" not in caps.friction_modes
    with pytest.raises(ValueError, match="friction must be one of"):
        REGISTRY[name].simulate(STICK_SLIP, t_end=1e-3, dt=DT, friction="native")


def test_bad_slip_check() -> None:
    with pytest.raises(ValueError, match="slip_check must be one of"):
        MujocoJoint(slip_check="late")
