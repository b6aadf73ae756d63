"""Drake adapters against the exact reference, and the Stribeck stick law measured.

Every run is a real Drake simulation compared with `reference.solve`; the measured
numbers are printed (``pytest -s``). Continuous mode at the tuned stiction tolerance
(1e-5 m/s) is slow -- ~220 k integrator steps, ~9 s for the 38 ms stick-slip case and
~28 s for one period of continuous stick -- so the creep law is measured at larger
tolerances (it scales linearly with v_s, measured 1e-3 .. 1e-5) and the tuned profile
only on the stick-slip case.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from engine_cases import (
    CONTINUOUS_STICK,
    STICK_SLIP,
    creep_xs,
    event_kinds,
    max_error_xs,
    reference_kinds,
)

from engines import REGISTRY
from engines.drake_adapter import (
    CONTINUOUS_SETTINGS,
    DISCRETE_SETTINGS,
    SIMULATOR_FIELDS,
    DrakeContinuous,
    DrakeDiscrete,
)
from reference import Scenario

DT = 1e-5


def _reference_scenario(s: Scenario, mode: str) -> Scenario:
    """The system a friction mode actually simulates (one coefficient, or both)."""
    if mode == "kinetic":
        return s.replace(mu_s=s.mu_k)
    if mode == "static":
        return s.replace(mu_k=s.mu_s)
    return s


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
    err = max_error_xs(ref_s, traj)
    kinds, ref_kinds = event_kinds(traj), reference_kinds(ref_s, traj)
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
    point = {"stiction_tolerance": stiction_tolerance, "accuracy": 1e-7}  # RK3, the default
    traj = DrakeContinuous().simulate(s, t_end=t_end, dt=DT, profile="creep", settings=point)
    assert traj.ok, traj.message
    creep = creep_xs(traj)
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
    creep, absolute = creep_xs(traj), creep_xs(traj, prescribed=True)
    print(f"drake-discrete {profile}: creep {creep:.3g} x_s on the plate, {absolute:.3g} on x_b")
    # Against x_b the plate's own tracking error dominates (1.6e-4 / 2.1e-4 x_s measured);
    # on the plate the regularised stick creeps 4.3e-7 x_s (TAMSI, v_s = 1e-6) and
    # 8.4e-5 x_s (kLagged, v_s = 1e-4) measured: bars at ~1.5 .. 5 x that.
    assert absolute < 3e-4
    assert creep < (2e-6 if profile == "tuned" else 1.3e-4)


def test_native_mode_breaks_away_at_F_s_and_slides_at_F_k() -> None:
    """What ``"native"`` (mu_s != mu_k, declared by drake-continuous only) does: the block
    holds up to F_s and breaks away there, at a slip speed near v_s (the Stribeck peak;
    measured max|f| = (1 - 1.7e-6) F_s at |v_rel| = 1.02 v_s), and beyond 3 v_s the
    friction is F_k = eta F_s (measured to 5e-13 relative). Tolerances: 1e-5 of F_s for
    the peak (the sampled friction passes the peak within a step), 0.5 .. 2 v_s for where,
    1e-9 on the plateau."""
    s, v_s = STICK_SLIP, 1e-4  # Drake's default stiction tolerance
    traj = REGISTRY["drake-continuous"].simulate(s, t_end=5e-3, dt=DT, profile="default")
    assert traj.run.friction == "native"
    friction, slip_speed = np.abs(traj.friction), np.abs(traj.v_rel)
    peak = int(np.argmax(friction))
    assert abs(friction[peak] / s.F_s - 1) < 1e-5
    assert 0.5 * v_s < slip_speed[peak] < 2 * v_s
    sliding = slip_speed > 3 * v_s
    assert sliding.sum() > 100
    np.testing.assert_allclose(friction[sliding], s.F_k, rtol=1e-9)
    assert np.max(friction) <= s.F_s * (1 + 1e-9)


def test_discrete_static_mode_uses_mu_s() -> None:
    """Discrete mode has one coefficient: "static" slides at mu_s N."""
    s = STICK_SLIP
    traj = REGISTRY["drake-discrete"].simulate(s, t_end=5e-3, dt=DT, friction="static")
    assert np.isclose(np.max(np.abs(traj.friction)), s.F_s, rtol=1e-6)


class _DiscreteGivenBoth(DrakeDiscrete):
    """drake-discrete with a ``"native"`` mode: Drake gets CoulombFriction(mu_s, mu_k)."""

    capabilities = replace(
        DrakeDiscrete.capabilities,
        native_static_kinetic=True,
        friction_modes=("native", *DrakeDiscrete.capabilities.friction_modes),
    )


@pytest.mark.parametrize("profile", ["tuned", "default"])
def test_discrete_solver_ignores_the_static_coefficient(profile: str) -> None:
    """Why drake-discrete declares no ``"native"`` mode: given mu_s != mu_k, Drake's
    discrete solvers (TAMSI tuned, SAP/lagged default) run exactly the ``"kinetic"``
    trajectory, bit for bit (measured), and the friction never exceeds F_k."""
    s = STICK_SLIP
    both = _DiscreteGivenBoth().simulate(s, t_end=5e-3, dt=DT, friction="native", profile=profile)
    kinetic = REGISTRY["drake-discrete"].simulate(
        s, t_end=5e-3, dt=DT, friction="kinetic", profile=profile
    )
    assert both.ok and kinetic.ok
    np.testing.assert_array_equal(both.x, kinetic.x)
    np.testing.assert_array_equal(both.friction, kinetic.friction)
    # Measured max|f| = (1 + 3e-13) F_k (TAMSI) and (1 - 1.5e-9) F_k (lagged); F_s is
    # 1.5 F_k, so 1e-8 of headroom tells the two bounds apart by far.
    assert np.max(np.abs(both.friction)) <= s.F_k * (1 + 1e-8)


def test_declared_defaults_are_drakes() -> None:
    """The declared defaults are what a new Drake user gets: the fields of a fresh
    `MultibodyPlantConfig` ("field names and defaults match MultibodyPlant's defaults
    exactly", its docs) and `SimulatorConfig`, and where the plant and simulator have
    getters, those of a fresh plant of each kind and of a fresh `Simulator`'s integrator
    (the stiction tolerance and penetration allowance have none: the config's only)."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlantConfig
    from pydrake.systems.analysis import ExtractSimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder

    from engines.drake_adapter import _config_name

    plant_config, simulator_config = MultibodyPlantConfig(), SimulatorConfig()
    for space in (CONTINUOUS_SETTINGS, DISCRETE_SETTINGS):
        for name, value in space.defaults().items():
            config = simulator_config if name in SIMULATOR_FIELDS else plant_config
            assert getattr(config, name) == value, name
    for time_step, space in ((0.0, CONTINUOUS_SETTINGS), (DT, DISCRETE_SETTINGS)):
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlantSceneGraph(builder, time_step)
        plant.Finalize()
        assert _config_name(plant.get_contact_model()) == space["contact_model"].default
        if time_step:
            approximation = _config_name(plant.get_discrete_contact_approximation())
            assert approximation == space["discrete_contact_approximation"].default
            threshold = plant.get_sap_near_rigid_threshold()
            assert threshold == space["sap_near_rigid_threshold"].default
        else:
            in_force = ExtractSimulatorConfig(Simulator(builder.Build()))
            for name in SIMULATOR_FIELDS:
                assert getattr(in_force, name) == space[name].default, name


def test_changed_settings_reach_drake() -> None:
    """A point's settings are the ones in force, read back from Drake (meta["settings"]),
    and change the run: continuous, another integrator at another accuracy; discrete,
    another approximation (and the solver with it; the SAP threshold is read back though
    TAMSI does not use it). Short runs (5 ms)."""
    s, t_end = STICK_SLIP, 5e-3
    continuous = {"integration_scheme": "runge_kutta5", "accuracy": 1e-6, "contact_model": "point"}
    discrete = {"discrete_contact_approximation": "tamsi", "sap_near_rigid_threshold": 0.5}
    for engine, point in ((DrakeContinuous(), continuous), (DrakeDiscrete(), discrete)):
        default = engine.simulate(s, t_end=t_end, dt=DT, friction="kinetic", profile="default")
        changed = engine.simulate(
            s, t_end=t_end, dt=DT, friction="kinetic", profile="changed", settings=point
        )
        assert default.ok and changed.ok
        assert changed.meta["settings"] == engine.settings_space.point(point)
        assert default.meta["settings"] == engine.settings_space.defaults()
        assert not np.array_equal(changed.x, default.x), engine.name
    assert changed.meta["discrete_contact_solver"] == "tamsi"
    assert default.meta["discrete_contact_solver"] == "sap"  # lagged is a SAP approximation
