"""The Simbody (OpenSim) adapters against the exact reference: issue 14's bars, the two
contact models' own static/kinetic friction, what their defaults do, and a run that prints
and writes nothing.

Every run here is the real engine at dt = 1e-5 (the bars' step). OpenSim integrates at
~1-6e3 steps of dt a second here (a few hundred in a HuntCrossley stick), so the cases
are short: the stick-slip case over two surface periods (3853 steps), the breakaway over
3 ms, the continuous stick and the reversal case over one surface period. Everything is
double precision: the bands below are the measurements to 10 % (they are deterministic;
10 % leaves room for a platform's libm), or bars.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from engine_cases import (
    CONTINUOUS_STICK,
    REVERSAL,
    STICK_SLIP,
    creep_xs,
    event_kinds,
    first_breakaway,
    max_error_xs,
    reference_kinds,
    run_in_fresh_process,
    sliding_samples,
    solution,
)

from compare.classic_law import classic_law_stops
from engines.simbody_adapter import (
    ECF_SETTINGS,
    HC_SETTINGS,
    SimbodyExponential,
    SimbodyHuntCrossley,
    _opensim,
)
from reference import Trajectory

DT = 1e-5
HC = SimbodyHuntCrossley()
ECF = SimbodyExponential()
if not HC.available():
    pytest.skip("opensim is not installed (pip install -e '.[simbody]')", allow_module_level=True)
ENGINES = {"simbody-hc": HC, "simbody-ecf": ECF}
#: Relative speed under which a sample is at rest, as a fraction of the speed scale
#: max(A omega_b, x_s omega_n) = 2.07 m/s: 2.1e-3 m/s, 21 times the tuned HuntCrossley
#: transition velocity (its held block creeps below 1e-4 m/s), and far below the first
#: step of a slide.
REST_FRACTION = 1e-3


@pytest.fixture(scope="module")
def stick_slip() -> dict[tuple[str, str], Trajectory]:
    """The stick-slip case in each variant's own friction (``native``), both profiles."""
    s = STICK_SLIP
    return {
        (name, profile): engine.simulate(s, t_end=2 * s.period_b, dt=DT, profile=profile)
        for name, engine in ENGINES.items()
        for profile in ("default", "tuned")
    }


@pytest.mark.parametrize(
    ("name", "profile", "measured"),
    [
        # Transition velocity 1e-3 m/s at accuracy 1e-7.
        ("simbody-hc", "tuned", 5.60e-3),
        # OpenSim's v_t = 0.01 m/s: the held block creeps at up to v_t.
        ("simbody-hc", "default", 3.74e-2),
        # Anchor spring 5e5 N/m, critically damped, accuracy 1e-7.
        ("simbody-ecf", "tuned", 1.08e-3),
        # OpenSim's exponential spring (made for a person's foot on a floor).
        ("simbody-ecf", "default", 1.26e-2),
    ],
)
def test_stick_slip_accuracy(
    stick_slip: dict[tuple[str, str], Trajectory], name: str, profile: str, measured: float
) -> None:
    """Issue 14's bar is 0.02 x_s: both tuned profiles meet it, HuntCrossley's default
    misses it (its creep), the exponential spring's default meets it."""
    traj = stick_slip[name, profile]
    assert traj.run.friction == "native"
    err = max_error_xs(STICK_SLIP, traj)
    assert 0.9 * measured < err < 1.1 * measured, f"max |x - x_ref| = {err:.4g} x_s"
    assert (err < 0.02) == (measured < 0.02)


@pytest.mark.parametrize(
    ("name", "profile"),
    [("simbody-hc", "tuned"), ("simbody-ecf", "tuned"), ("simbody-ecf", "default")],
)
def test_stick_slip_events_kind_for_kind(
    stick_slip: dict[tuple[str, str], Trajectory], name: str, profile: str
) -> None:
    traj = stick_slip[name, profile]
    assert event_kinds(traj) == reference_kinds(STICK_SLIP, traj)


def test_default_transition_velocity_hides_the_stick(
    stick_slip: dict[tuple[str, str], Trajectory],
) -> None:
    """With OpenSim's transition velocity (0.01 m/s) the block held on the plate creeps
    at up to 0.01 m/s, five times the harness's rest speed (2.1e-3 m/s): the reference's
    stick (and the slip after it) is seen as two reversals."""
    traj = stick_slip["simbody-hc", "default"]
    assert reference_kinds(STICK_SLIP, traj) == [
        "slip",
        "reversal",
        "reversal",
        "stick",
        "slip",
        "reversal",
    ]
    assert event_kinds(traj) == ["slip", "reversal", "reversal", "reversal", "reversal"]


@pytest.mark.parametrize(
    ("name", "profile", "median", "largest", "smallest"),
    [
        # HuntCrossley, tuned: slip speeds above 2.1 v_t, where mu(v) = mu_d + 2 (mu_s -
        # mu_d) / (1 + (v / v_t)^2) is up to 13 % above mu_d (measured 1.1297); F_k within
        # 1e-4 from 30 v_t on.
        ("simbody-hc", "tuned", 1.0, 1.12967, 1.0),
        # HuntCrossley, default: slip speeds from 0.2 v_t, where the friction is still on
        # its ramp to mu_s (0.4073 F_k at the slowest, 1.4974 near v_t).
        ("simbody-hc", "default", 1.00005, 1.49741, 0.40731),
        # The exponential spring: mu_k N in most of a slide, but the anchor spring's force
        # (from 0.2383 F_k) until the contact has switched to sliding, and mu_s N (1.5
        # F_k) in the samples the block moves before the switch.
        ("simbody-ecf", "tuned", 1.0, 1.5, 0.23826),
        ("simbody-ecf", "default", 1.0, 1.5, 1.0),
    ],
)
def test_sliding_friction_and_normal_force(
    stick_slip: dict[tuple[str, str], Trajectory],
    name: str,
    profile: str,
    median: float,
    largest: float,
    smallest: float,
) -> None:
    """Sliding friction / F_k against the relative velocity (median, largest and smallest
    over the sliding samples, 90-99 % of the case, to 1e-4 of the measurements), within
    F_s everywhere (1e-12), and the normal force m g + P (to 1e-12: the block rests at its
    contact's equilibrium and the friction has no normal part)."""
    s, traj = STICK_SLIP, stick_slip[name, profile]
    sliding = sliding_samples(traj, REST_FRACTION)
    assert 0.9 < sliding.mean() < 0.99
    ratio = -np.sign(traj.v_rel[sliding]) * traj.friction[sliding] / s.F_k
    assert abs(np.median(ratio) - median) < 1e-4
    assert abs(ratio.max() - largest) < 1e-4
    assert abs(ratio.min() - smallest) < 1e-4
    assert np.max(np.abs(traj.friction)) <= s.F_s * (1 + 1e-12)
    assert traj.normal is not None
    np.testing.assert_allclose(traj.normal, s.normal_force, rtol=1e-12)


@pytest.mark.parametrize(
    ("engine", "profile", "held", "late"),
    [
        # HuntCrossley's friction reaches mu_s N at v_t: 0.997 F_s, 2.8 steps late.
        (HC, "tuned", 0.99731, 2.8),
        # OpenSim's v_t = 0.01 m/s: the held block creeps faster than the rest speed from
        # 0.264 F_s on, 103 steps (1 ms) before the reference's slip.
        (HC, "default", 0.26428, -103.2),
        # The anchor spring holds to F_s; tuned it lets go 1.8 steps late.
        (ECF, "tuned", 0.99960, 1.8),
        # OpenSim's anchor spring is soft and 46 times critically damped for this block:
        # it stretches faster than the rest speed 73 steps before the reference's slip.
        (ECF, "default", 1.0, -73.2),
    ],
)
def test_breakaway_from_rest(
    engine: SimbodyHuntCrossley | SimbodyExponential, profile: str, held: float, late: float
) -> None:
    """How much static friction holds before the first slip (largest |friction| / F_s
    before it, see `first_breakaway`), and how many steps after the reference's slip the
    block lets go (negative: before it). Bands: the friction to 1e-3 F_s, the timing to
    one step."""
    traj = engine.simulate(STICK_SLIP, t_end=3e-3, dt=DT, profile=profile)
    t_slip, got = first_breakaway(traj, REST_FRACTION)
    ref = solution(STICK_SLIP, 3e-3).events[0]
    assert ref.kind == "slip"
    assert abs(got - held) < 1e-3, got
    assert got <= 1.0 + 1e-12
    assert abs((t_slip - ref.t) / DT - late) <= 1.0, (t_slip - ref.t) / DT


@pytest.mark.parametrize(
    ("engine", "profile", "measured"),
    [
        # Creep linear in v_t: 6.1e-4 at 1e-3 m/s, 6.0e-3 at OpenSim's 1e-2 (6.1e-5 at 1e-4).
        (HC, "tuned", 6.081e-4),
        (HC, "default", 6.019e-3),
        # The anchor spring's stretch |f| / k_xy: 0.43 F_s / 5e5 N/m = 1.7e-4 x_s tuned.
        (ECF, "tuned", 1.727e-4),
        (ECF, "default", 2.020e-3),
    ],
)
def test_continuous_stick_creep(
    engine: SimbodyHuntCrossley | SimbodyExponential, profile: str, measured: float
) -> None:
    """Issue 14's bar is 1e-4 x_s over 20 surface periods. HuntCrossley's stick is a slide
    at the speed where mu(v) N is the friction needed (below v_t): the creep is its time
    integral over a half period of f(t), ~v_t / (2 omega_b) in size; the exponential
    spring's stick is its anchor spring's stretch, |f| / k_xy, bounded. One period (a held
    HuntCrossley block integrates at only ~1e3 steps of dt a second tuned): over 20
    periods the creep measured the same, 6.081e-4, 6.019e-3 and 1.727e-4 x_s, but for the
    exponential spring's default, 2.359e-3 (its soft anchor). Asserted to 10 %."""
    s = CONTINUOUS_STICK
    traj = engine.simulate(s, t_end=s.period_b, dt=DT, profile=profile)
    assert event_kinds(traj) == []
    creep = creep_xs(traj)
    assert 0.9 * measured < creep < 1.1 * measured, creep
    # the plate is x_b(t) to rounding (2.0e-12 x_s measured here, HuntCrossley)
    assert abs(creep_xs(traj, prescribed=True) - creep) < 1e-11


@pytest.mark.parametrize(
    ("engine", "profile", "kinds", "measured"),
    [
        (HC, "tuned", ["slip", "stick", "slip", "stick", "slip"], 0.2951),
        (ECF, "tuned", ["slip", "stick", "slip", "stick", "slip"], 0.2970),
        # The defaults' slow creep and soft anchor blur the first stop into a reversal.
        (HC, "default", ["slip", "reversal", "stick", "slip"], 0.3072),
        (ECF, "default", ["slip", "reversal", "stick", "slip"], 0.2074),
    ],
)
def test_native_friction_is_the_classic_law(
    engine: SimbodyHuntCrossley | SimbodyExponential,
    profile: str,
    kinds: list[str],
    measured: float,
) -> None:
    """On the reversal case (force to stick 0.74 and 0.70 F_s at its two reversals, eta
    0.5) both contact models stick where the relative speed passes through zero, as the
    classic Coulomb law does (HuntCrossley's mu(v) reaches mu_s at any slip below v_t; the
    exponential spring settles to static below its settle velocity), where the paper's
    law (eq. 15) slides on: ~0.3 x_s off."""
    s = REVERSAL
    ref = solution(s, s.period_b)
    assert len(classic_law_stops(ref)) == 2
    traj = engine.simulate(s, t_end=s.period_b, dt=DT, profile=profile)
    assert reference_kinds(s, traj) == ["slip", "reversal", "reversal"]
    assert event_kinds(traj) == kinds
    err = max_error_xs(s, traj)
    assert 0.9 * measured < err < 1.1 * measured, err


@pytest.mark.parametrize(
    ("engine", "mode", "measured"),
    [
        (HC, "kinetic", 7.834e-4),
        (HC, "static", 1.204e-3),
        (ECF, "kinetic", 6.159e-3),
        (ECF, "static", 1.339e-2),
    ],
)
def test_one_coefficient_modes(
    engine: SimbodyHuntCrossley | SimbodyExponential, mode: str, measured: float
) -> None:
    """Each single-coefficient mode against the system it simulates (``kinetic``:
    mu_s = mu_k; ``static``: mu_k = mu_s), tuned: error to 10 % of the measurement, and
    the reference's events for ``kinetic``. With eta = 1 (``static``) every slide ends
    tangentially (the relative acceleration vanishes with the velocity), and the smooth
    models tell a stick from a reversal differently there (measured: HuntCrossley slides
    through the last stick, the exponential spring sticks at the reversal)."""
    s = STICK_SLIP
    ref = {"kinetic": s.replace(mu_s=s.mu_k), "static": s.replace(mu_k=s.mu_s)}[mode]
    traj = engine.simulate(s, t_end=2 * s.period_b, dt=DT, friction=mode)
    err = max_error_xs(ref, traj)
    assert 0.9 * measured < err < 1.1 * measured, err
    if mode == "kinetic":
        assert event_kinds(traj) == reference_kinds(ref, traj)


def test_settings_in_force_are_in_meta(stick_slip: dict[tuple[str, str], Trajectory]) -> None:
    """A run says which settings it ran with: its profile's point, the contact's read back
    from the force element and the integrator's method from the Manager."""
    for (name, profile), traj in stick_slip.items():
        assert traj.meta["settings"] == ENGINES[name].profile_settings(profile)


def test_declared_defaults_are_opensims() -> None:
    """The declared defaults are what a new OpenSim user gets, read back from fresh
    objects: a `HuntCrossleyForce`'s transition velocity, an `ExponentialContactForce`'s
    friction elasticity, viscosity and settle velocity, a `Manager`'s integrator. Two
    cannot be read back:

    - HuntCrossley's stiffness and dissipation, which OpenSim leaves at 0 (read here): no
      contact force at all, so the model's values (1e8 N/m^2, 1 s/m) are the defaults;
    - the integrator's accuracy: OpenSim's Python bindings do not expose the Manager's
      integrator, and the Manager sets none, so Simbody's 1e-3 applies. Checked by a run:
      a spring-mass integrated at the declared default is, bit for bit, the run of a
      Manager given no accuracy (and 1e-5 is not, so the check can tell).
    """
    opensim = _opensim()
    hc = opensim.HuntCrossleyForce()
    assert HC_SETTINGS["transition_velocity"].default == hc.getTransitionVelocity()
    assert hc.getStiffness() == 0.0 and hc.getDissipation() == 0.0
    model = opensim.Model()
    body = opensim.Body("block", 1.0, opensim.Vec3(0), opensim.Inertia(1, 1, 1))
    model.addBody(body)
    slider = opensim.SliderJoint("slider", model.getGround(), body)
    model.addJoint(slider)
    ecf = opensim.ExponentialContactForce(opensim.Transform(), body, opensim.Vec3(0))
    for key, value in (
        ("friction_elasticity", ecf.getFrictionElasticity()),
        ("friction_viscosity", ecf.getFrictionViscosity()),
        ("settle_velocity", ecf.getSettleVelocity()),
    ):
        assert ECF_SETTINGS[key].default == value, key
    spring = opensim.SpringGeneralizedForce(slider.updCoordinate().getName())
    spring.setStiffness(1.0)
    model.addForce(spring)
    model.initSystem()

    def end_state(accuracy: float | None) -> tuple[float, float]:
        state = model.initializeState()
        slider.updCoordinate().setValue(state, 1.0)
        manager = opensim.Manager(model)
        if accuracy is not None:
            manager.setIntegratorAccuracy(accuracy)
        manager.initialize(state)
        end = manager.integrate(2.0)
        return slider.getCoordinate().getValue(end), slider.getCoordinate().getSpeedValue(end)

    for space in (HC_SETTINGS, ECF_SETTINGS):
        method = space["integrator_method"].default
        assert opensim.Manager(model).getIntegratorMethod() == getattr(
            opensim.Manager, f"IntegratorMethod_{method}"
        )
        assert end_state(space["integrator_accuracy"].default) == end_state(None)
    assert end_state(1e-5) != end_state(None)


@pytest.mark.parametrize(
    ("name", "changed", "measured"),
    [
        # Mostly the transition velocity: the held block creeps at a third of the speed.
        (
            "simbody-hc",
            {
                "transition_velocity": 3e-3,
                "stiffness": 1e9,
                "dissipation": 10.0,
                "integrator_method": "RungeKuttaFeldberg",
                "integrator_accuracy": 1e-5,
            },
            7.26e-3,
        ),
        # Mostly the anchor spring: five times as stiff, stretched a fifth as far.
        (
            "simbody-ecf",
            {
                "friction_elasticity": 1e5,
                "friction_viscosity": 100.0,
                "settle_velocity": 3e-3,
                "integrator_method": "RungeKuttaFeldberg",
                "integrator_accuracy": 1e-5,
            },
            2.14e-3,
        ),
    ],
)
def test_changed_settings_reach_the_engine(
    name: str, changed: dict[str, float | str], measured: float
) -> None:
    """A point with every setting changed is what the engine reads back (meta's settings:
    the contact's from the force element, the method from the Manager), and it moves the
    block: over the first 3 ms (the breakaway) the run is this far off the default's, in
    x_s (measured; band 10 %)."""
    engine = ENGINES[name]
    assert set(changed) == set(engine.settings_space)
    assert all(changed[key] != engine.settings_space[key].default for key in changed)
    traj = engine.simulate(STICK_SLIP, t_end=3e-3, dt=DT, profile="changed", settings=changed)
    default = engine.simulate(STICK_SLIP, t_end=3e-3, dt=DT, profile="default")
    assert traj.meta["settings"] == changed
    off = np.max(np.abs(traj.x - default.x)) / STICK_SLIP.x_s
    assert 0.9 * measured < off < 1.1 * measured, off


def test_a_run_prints_and_writes_nothing(tmp_path: Path) -> None:
    """In a fresh process (the engine imported there first), with every warning shown: no
    output (OpenSim logs every integrate at its Info level), and nothing written in the
    working directory (OpenSim opens opensim.log there at its first message)."""
    for variant in ENGINES:
        done = run_in_fresh_process(variant, tmp_path)
        assert done.returncode == 0, done.stderr
        assert (done.stdout, done.stderr) == ("", "")
        assert list(tmp_path.iterdir()) == []


def test_plate_moves_on_its_prescribed_path(stick_slip: dict[tuple[str, str], Trajectory]) -> None:
    """HuntCrossley's plate is a prescribed coordinate: its state is x_b(t), x_b'(t) to
    rounding (measured 1.3e-12 x_s over the two periods, a few hundred ulps of A: OpenSim
    evaluates the sine at its own clock; bar 1e-11 x_s and 1e-11 of the plate's peak
    speed).
    The exponential spring's model is built in the plate's frame: its plate is x_b(t)."""
    s = STICK_SLIP
    for (name, _), traj in stick_slip.items():
        bar = 1e-11 if name == "simbody-hc" else 0.0
        assert traj.meta["plate_tracking_error_xs"] <= bar
        np.testing.assert_allclose(
            traj.v_b, s.plate_velocity(traj.t), rtol=0, atol=bar * s.amplitude * s.omega_b
        )
