"""Drake adapters against the exact reference, and the Stribeck stick law measured.

Every run is a real Drake simulation compared with `reference.solve`; the measured
numbers are printed (``pytest -s``). Continuous mode at the tuned stiction tolerance
(1e-5 m/s) is slow -- ~220 k integrator steps, ~9 s for the 38 ms stick-slip case and
~28 s for one period of continuous stick -- so the creep law is measured at larger
tolerances (it scales linearly with v_s, measured 1e-3 .. 1e-5) and the tuned profile
only on the stick-slip case.
"""

from __future__ import annotations

import numpy as np
import pytest
from engine_cases import CONTINUOUS_STICK, STICK_SLIP

from compare.events import extract_events
from engines import REGISTRY
from engines.drake_adapter import ContinuousSettings, DrakeContinuous
from reference import Scenario, Trajectory, solve

DT = 1e-5


def _reference_scenario(s: Scenario, mode: str) -> Scenario:
    """The system a friction mode actually simulates (one coefficient, or both)."""
    if mode == "kinetic":
        return s.replace(mu_s=s.mu_k)
    if mode == "static":
        return s.replace(mu_k=s.mu_s)
    return s


def _max_error_xs(traj: Trajectory, scenario: Scenario, t_end: float) -> float:
    """max|x - x_ref| against ``scenario``'s solution, in x_s of the run's own scenario
    (the problem's length scale whatever single coefficient a mode uses)."""
    ref = solve(scenario, t_end).sample(np.clip(traj.t, 0.0, t_end))
    return float(np.max(np.abs(traj.x - ref.x)) / traj.scenario.x_s)


def _step5(s: np.ndarray) -> np.ndarray:
    """Quintic smoothstep, Drake's Stribeck stiction curve below v_s."""
    return s**3 * (10.0 + s * (6.0 * s - 15.0))


# (variant, mode, profile): (lower, upper) bounds of max|x - x_ref| / x_s at dt = 1e-5 on
# two surface periods, around the measured value (x 0.5 .. 1.5 for headroom).
STICK_SLIP_ERRORS = {
    # Stribeck onset delay at v_s = 1e-5, RK3 at accuracy 1e-7: 7.4e-4 measured.
    ("drake-continuous", "native", "tuned"): (3.5e-4, 1.1e-3),
    # Drake's defaults (RK3, accuracy 1e-4, v_s = 1e-4): 8.4e-2 measured -- the default
    # accuracy, not the model: the same v_s at accuracy 1e-6 gives 3.0e-3.
    ("drake-continuous", "native", "default"): (4e-2, 0.13),
    # One coefficient: the regularised law is smooth, 1.3e-4 measured.
    ("drake-continuous", "kinetic", "default"): (6e-5, 2e-4),
    # TAMSI, v_s = 1e-6: first order in dt (1.4e-3 / 1.7e-4 measured).
    ("drake-discrete", "kinetic", "tuned"): (7e-4, 2.1e-3),
    ("drake-discrete", "static", "tuned"): (8e-5, 2.6e-4),
    # Drake's default kLagged (SAP), v_s = 1e-4: 1.7e-3 / 1.2e-3 measured.
    ("drake-discrete", "kinetic", "default"): (8e-4, 2.5e-3),
    ("drake-discrete", "static", "default"): (6e-4, 1.8e-3),
}


@pytest.mark.parametrize(("name", "mode", "profile"), list(STICK_SLIP_ERRORS))
def test_stick_slip_case(name: str, mode: str, profile: str) -> None:
    s, t_end = STICK_SLIP, 2 * STICK_SLIP.period_b
    traj = REGISTRY[name].simulate(s, t_end=t_end, dt=DT, friction=mode, profile=profile)
    assert traj.ok, traj.message
    ref_s = _reference_scenario(s, mode)
    err = _max_error_xs(traj, ref_s, t_end)
    kinds = [e.kind for e in extract_events(traj)]
    ref_kinds = [e.kind for e in solve(ref_s, t_end).events]
    rate = traj.run.steps / traj.run.wall_time
    print(f"{name} {mode} {profile}: max|x - x_ref| = {err:.3g} x_s, {rate:.3g} samples/s")
    low, high = STICK_SLIP_ERRORS[(name, mode, profile)]
    assert low < err < high
    # The servo holds the plate on x_b: 1e-7 x_s (continuous) and 1.6e-4 x_s (discrete:
    # the PD acts on the sampled state) measured.
    assert traj.meta["plate_tracking_error_xs"] < (5e-4 if name == "drake-discrete" else 1e-6)
    # The normal force is constant: no normal motion couples in (measured to 6 digits).
    np.testing.assert_allclose(traj.normal, s.normal_force, rtol=1e-5)
    if (name, mode, profile) != ("drake-discrete", "static", "default"):
        # kLagged at v_s = 1e-4 misses the last stick of the static case (a reversal).
        assert kinds == ref_kinds


@pytest.mark.parametrize("stiction_tolerance", [1e-3, 1e-4])
def test_stribeck_stick_is_a_creep(stiction_tolerance: float) -> None:
    """A held stick slides at |v_rel| = v_s step5^-1(|f| / F_s): Drake's stiction law.

    Measured over one period of continuous stick (RK3, accuracy 1e-7): max|x - x_plate|
    = 1.03e-3, 1.03e-4, 1.03e-5 x_s at v_s = 1e-3, 1e-4, 1e-5 (the last is the tuned
    profile, 28 s of run time, not repeated here): the creep is linear in v_s, oscillates
    with the friction and does not accumulate (end of period ~1e-6 .. 1e-9 x_s).
    """
    s, t_end = CONTINUOUS_STICK, CONTINUOUS_STICK.period_b
    engine = DrakeContinuous(ContinuousSettings(stiction_tolerance, "runge_kutta3", 1e-7))
    traj = engine.simulate(s, t_end=t_end, dt=DT)
    assert traj.ok, traj.message
    creep = float(np.max(np.abs(traj.x - traj.x_b)) / s.x_s)
    print(f"v_s = {stiction_tolerance:g}: creep max|x - x_plate| = {creep:.3g} x_s")
    # 1.03 x_s per (m/s) of v_s measured (at 1e-3 and 1e-4 alike).
    assert 0.9 * stiction_tolerance / 1e-3 < creep / 1.03e-3 < 1.1 * stiction_tolerance / 1e-3
    # The stick law, sample by sample, away from the first samples (the start is relative
    # rest, the creep velocity builds up in ~1 us) : friction = F_s step5(|v_rel| / v_s).
    slip_speed = np.abs(traj.v - traj.v_b)[10:]
    assert np.all(slip_speed < stiction_tolerance)  # never leaves the stiction regime
    law = s.F_s * _step5(slip_speed / stiction_tolerance)
    np.testing.assert_allclose(np.abs(traj.friction[10:]), law, rtol=0, atol=1e-3 * s.F_s)


@pytest.mark.parametrize("profile", ["tuned", "default"])
def test_discrete_sticking_creep(profile: str) -> None:
    s = CONTINUOUS_STICK
    traj = REGISTRY["drake-discrete"].simulate(
        s, t_end=20 * s.period_b, dt=DT, friction="static", profile=profile
    )
    assert traj.ok, traj.message
    creep = float(np.max(np.abs(traj.x - traj.x_b)) / s.x_s)
    absolute = float(np.max(np.abs(traj.x - s.plate_position(traj.t))) / s.x_s)
    print(f"drake-discrete {profile}: creep {creep:.3g} x_s on the plate, {absolute:.3g} on x_b")
    # Against x_b the plate's own tracking error dominates (1.6e-4 / 2.1e-4 x_s measured);
    # on the plate the regularised stick creeps 4.3e-7 x_s (TAMSI, v_s = 1e-6) and
    # 8.4e-5 x_s (kLagged, v_s = 1e-4) measured: bars at ~1.5 .. 5 x that.
    assert absolute < 3e-4
    assert creep < (2e-6 if profile == "tuned" else 1.3e-4)


def test_continuous_sliding_friction_is_kinetic() -> None:
    """Beyond 3 v_s the reported contact friction is mu_k N (Stribeck's plateau)."""
    s = STICK_SLIP
    traj = REGISTRY["drake-continuous"].simulate(s, t_end=5e-3, dt=DT, profile="default")
    sliding = np.abs(traj.v - traj.v_b) > 3e-4  # 3 v_s at the default v_s = 1e-4
    assert sliding.sum() > 100
    np.testing.assert_allclose(np.abs(traj.friction[sliding]), s.F_k, rtol=1e-9)
    assert np.max(np.abs(traj.friction)) <= s.F_s * (1 + 1e-9)


def test_discrete_static_mode_uses_mu_s() -> None:
    """Discrete mode has one coefficient: "static" slides at mu_s N."""
    s = STICK_SLIP
    traj = REGISTRY["drake-discrete"].simulate(s, t_end=5e-3, dt=DT, friction="static")
    assert np.isclose(np.max(np.abs(traj.friction)), s.F_s, rtol=1e-6)


def test_capabilities_are_honest() -> None:
    cont = REGISTRY["drake-continuous"].capabilities
    assert cont.native_static_kinetic and "native" in cont.friction_modes
    assert "creep" in cont.notes
    disc = REGISTRY["drake-discrete"].capabilities
    assert not disc.native_static_kinetic
    assert set(disc.friction_modes) == {"kinetic", "static"}
    assert "ignores the static coefficient" in disc.notes
    for name in ("drake-continuous", "drake-discrete"):
        caps = REGISTRY[name].capabilities
        assert caps.normal_force and not caps.stick_flag
        with pytest.raises(ValueError, match="friction must be one of"):
            REGISTRY[name].simulate(STICK_SLIP, t_end=1e-3, dt=DT, friction="switch")
    with pytest.raises(ValueError, match="friction must be one of"):
        REGISTRY["drake-discrete"].simulate(STICK_SLIP, t_end=1e-3, dt=DT, friction="native")
