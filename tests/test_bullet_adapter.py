"""The PyBullet adapter against the exact reference: issue 3's bars and the friction law.

Every run here is the real engine at dt = 1e-5 (the bars' step) unless a check is about
dt; each case is a few thousand to ~2.4e4 steps (a fraction of a second to ~1 s each).
"""

from __future__ import annotations

import subprocess
import sys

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
)

from engines.bullet_adapter import SETTINGS, BulletEngine, build_model
from reference import Scenario, Trajectory

pybullet = pytest.importorskip("pybullet")

DT = 1e-5
ENGINE = BulletEngine()
#: The same with one coefficient (eta = 1): the engine's own friction is then the
#: paper's law, no switch involved.
ONE_COEFFICIENT = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=1.0)
#: Relative speed under which a sample is at rest, as a fraction of the speed scale
#: max(A omega_b, x_s omega). Bullet's stick leaves the relative velocity at rounding
#: level (measured 1.7e-18 of the scale); a slide sample is at least one step of friction
#: deceleration away (measured 1.5e-3 of the scale).
REST_FRACTION = 1e-9


@pytest.fixture(scope="module")
def stick_slip() -> dict[str, Trajectory]:
    return {
        profile: ENGINE.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT, profile=profile)
        for profile in ("default", "tuned")
    }


@pytest.mark.parametrize(("profile", "measured"), [("default", 1.22e-3), ("tuned", 1.32e-3)])
def test_stick_slip_accuracy(
    stick_slip: dict[str, Trajectory], profile: str, measured: float
) -> None:
    """Issue 3's bar is 0.01 x_s; measured 1.22e-3 (default) and 1.32e-3 x_s (tuned). The
    switch's first-order error dominates (one coefficient errs 1.2e-5 x_s, below); the
    default's drag happens to cancel a little of it. Asserted to 10 % of the measurement."""
    err = max_error_xs(STICK_SLIP, stick_slip[profile])
    assert 0.9 * measured < err < 1.1 * measured, f"max |x - x_ref| = {err:.3g} x_s"


def test_stick_slip_error_is_first_order_in_dt(stick_slip: dict[str, Trajectory]) -> None:
    """dt = 1e-4 (386 steps): measured 1.94e-2 x_s, 14.7x the 1e-5 figure (first order,
    the transition steps' share growing with dt). Bars: 10x to 20x."""
    coarse = ENGINE.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=10 * DT)
    ratio = max_error_xs(STICK_SLIP, coarse) / max_error_xs(STICK_SLIP, stick_slip["tuned"])
    assert 10 < ratio < 20, ratio


@pytest.mark.parametrize("profile", ["default", "tuned"])
def test_stick_slip_events_kind_for_kind(stick_slip: dict[str, Trajectory], profile: str) -> None:
    traj = stick_slip[profile]
    assert event_kinds(traj) == reference_kinds(STICK_SLIP, traj)


def test_plate_tracks_the_prescribed_motion(stick_slip: dict[str, Trajectory]) -> None:
    """The velocity motor given the secant lands the plate on x_b every step: measured
    3.2e-18 x_s (rounding of x_b ~ 6 mm). Bar 1e-14 x_s."""
    for traj in stick_slip.values():
        assert traj.meta["plate_tracking_error_xs"] < 1e-14
        track = np.max(np.abs(traj.x_b - STICK_SLIP.plate_position(traj.t))) / STICK_SLIP.x_s
        assert track < 1e-14


def test_friction_and_normal_forces(stick_slip: dict[str, Trajectory]) -> None:
    """The contact points' forces: F_k against the relative velocity in every slide,
    within F_s in sticks, N = m g + P, and relative rest in sticks. Tolerance 1e-10
    relative: measured 4.4e-12 (a resting contact at the slop depth, solved exactly). The
    case slides 91 % of its samples and sticks 9 %."""
    s, traj = STICK_SLIP, stick_slip["tuned"]
    sliding = assert_coulomb_forces(traj, rtol=1e-10, rest_fraction=REST_FRACTION)
    assert sliding.sum() > 0.5 * len(traj.t) and (~sliding).sum() > 0.05 * len(traj.t)
    scale = max(s.amplitude * s.omega_b, s.x_s * s.omega_n)
    assert np.max(np.abs(traj.v_rel[~sliding])) < 1e-15 * scale


@pytest.mark.parametrize("profile", ["default", "tuned"])
def test_one_coefficient_matches_the_reference(profile: str) -> None:
    """eta = 1, friction "kinetic": no emulation, only Bullet. Measured 5.1e-4 x_s with the
    default damping drag, 1.2e-5 x_s without it (tuned); bars 10 % above."""
    s = ONE_COEFFICIENT
    traj = ENGINE.simulate(s, t_end=2 * s.period_b, dt=DT, friction="kinetic", profile=profile)
    bar = {"default": 5.6e-4, "tuned": 1.3e-5}[profile]
    assert max_error_xs(s, traj) < bar
    assert event_kinds(traj) == reference_kinds(s, traj)


def test_default_damping_decays_a_free_oscillation() -> None:
    """Frictionless (mu_k = 0), still plate, from x_s at rest, 20 natural periods: the
    default link damping (a drag the paper has no term for) loses 0.80 % of the amplitude
    in the last period, the tuned profile 4e-6 (semi-implicit Euler keeps it). Bars: more
    than 0.5 % and less than 1e-5."""
    s = STICK_SLIP.replace(mu_k=0.0, amplitude=0.0)
    loss = {}
    for profile in ("default", "tuned"):
        traj = ENGINE.simulate(
            s, t_end=20 * s.period_n, dt=DT, friction="kinetic", profile=profile, x0=s.x_s, v0=0.0
        )
        last = traj.t > traj.t[-1] - s.period_n
        loss[profile] = abs(1.0 - np.max(np.abs(traj.x[last])) / s.x_s)
        assert np.all(traj.friction == 0.0)
    assert loss["default"] > 5e-3 and loss["tuned"] < 1e-5, loss


@pytest.mark.parametrize("profile", ["default", "tuned"])
def test_continuous_stick_creep(profile: str) -> None:
    """Issue 3's bar, 1e-4 x_s over 20 surface periods; measured exactly 0: the block
    moves with the plate's solved velocity, to the last bit."""
    s = CONTINUOUS_STICK
    creep = creep_xs(ENGINE.simulate(s, t_end=20 * s.period_b, dt=DT, profile=profile))
    assert creep < 1e-12, f"max |x - x_b| = {creep:.3g} x_s"


def test_reversal_follows_the_papers_law() -> None:
    """Where a slide ends with |f| between eta and 1 the block slides on (eq. 15): the
    switch keeps the reference's events, error measured 7.8e-4 x_s (bar 1e-3)."""
    s = REVERSAL
    traj = ENGINE.simulate(s, t_end=s.period_b, dt=DT)
    assert event_kinds(traj) == reference_kinds(s, traj)
    assert max_error_xs(s, traj) < 1e-3


def _public_loop(steps: int, plate_mu: float, block_mu: float) -> tuple[list[float], list[float]]:
    """The kinetic stick-slip run stepped by a plain loop of PyBullet calls on
    `build_model`'s model, with the given plate and block coefficients: block positions
    and friction on the block (from the contact points) after each step."""
    s = STICK_SLIP
    spec = ENGINE.run_spec(s, t_end=steps * DT, dt=DT, friction="kinetic")
    model = build_model(spec)
    cid, plate, block = model.client, model.plate, model.block
    try:
        pybullet.changeDynamics(plate, 0, lateralFriction=plate_mu, physicsClientId=cid)
        pybullet.changeDynamics(block, 1, lateralFriction=block_mu, physicsClientId=cid)
        secant = np.diff(s.plate_position(np.arange(steps + 1) * DT)) / DT
        x, xs, friction = spec.x0, [], []
        for v_plate in secant:
            pybullet.setJointMotorControl2(
                plate,
                0,
                pybullet.VELOCITY_CONTROL,
                targetVelocity=float(v_plate),
                force=model.plate_max_force,
                physicsClientId=cid,
            )
            force = [-s.stiffness * x, 0.0, -s.load]
            pybullet.applyExternalForce(
                block, 1, force, [0.0, 0.0, 0.0], pybullet.LINK_FRAME, physicsClientId=cid
            )
            pybullet.stepSimulation(physicsClientId=cid)
            x = pybullet.getJointState(block, 1, physicsClientId=cid)[0]
            points = pybullet.getContactPoints(plate, block, physicsClientId=cid)
            xs.append(x)
            friction.append(-sum(c[10] * c[11][0] + c[12] * c[13][0] for c in points))
        return xs, friction
    finally:
        pybullet.disconnect(physicsClientId=cid)


def test_adapter_equals_the_public_api() -> None:
    """A plain loop of public PyBullet calls on the same model gives the adapter's numbers
    bit for bit (nothing is hidden or changed)."""
    steps = 500
    traj = ENGINE.simulate(STICK_SLIP, t_end=steps * DT, dt=DT, friction="kinetic")
    x, friction = _public_loop(steps, 1.0, STICK_SLIP.mu_k)
    np.testing.assert_array_equal(traj.x[1:], x)
    np.testing.assert_array_equal(traj.friction[1:], friction)


@pytest.mark.parametrize(("plate_mu", "block_mu"), [(0.5, 0.8), (2.0, 0.2)])
def test_bullet_multiplies_the_coefficients(plate_mu: float, block_mu: float) -> None:
    """Any split of mu_k = 0.4 between plate and block slides alike: Bullet's combined
    coefficient is the product (the adapter's plate keeps 1). Measured equal to 1e-12."""
    x_ref, f_ref = _public_loop(500, 1.0, STICK_SLIP.mu_k)
    x, f = _public_loop(500, plate_mu, block_mu)
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12 * STICK_SLIP.x_s)
    np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=0)
    assert np.max(np.abs(f)) == pytest.approx(STICK_SLIP.F_k, rel=1e-10)


def test_runs_leave_no_client_connected() -> None:
    """Each run connects its own DIRECT client and disconnects it: none is left over."""
    before = _connected_clients()
    ENGINE.simulate(STICK_SLIP, t_end=100 * DT, dt=DT)
    assert _connected_clients() == before


def _connected_clients() -> list[int]:
    return [c for c in range(64) if pybullet.isConnected(physicsClientId=c)]


def test_import_banner_is_silenced() -> None:
    """pybullet prints a build-time banner to stderr at import; the adapter's import keeps
    it out of the CLI's output (and stderr still works afterwards)."""
    code = (
        "import sys; from engines import REGISTRY; from reference import Scenario; "
        "s = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3); "
        "assert REGISTRY['pybullet'].simulate(s, t_end=1e-4, dt=1e-5).ok; "
        "print('after', file=sys.stderr)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "build time" not in done.stderr + done.stdout
    assert done.stderr.strip() == "after"


def test_declared_defaults_are_pybullets() -> None:
    """The declared defaults are a new PyBullet client's. PyBullet reads back only
    numSolverIterations (`getPhysicsEngineParameters`, checked here on a fresh client);
    the others it does not report, so they are the values of its source, set by the
    physics server when it makes the world (contactERP 0.08, frictionERP 0.2,
    warmStartingFactor 0.1, the sequential-impulse solver, cone friction: the solver mode
    lacks SOLVER_DISABLE_IMPLICIT_CONE_FRICTION) and by btMultiBody (damping 0.04f). The
    adapter sets them all on every run, and the golden runs of the code before it did
    (which set none) are reproduced bit for bit."""
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        read = pybullet.getPhysicsEngineParameters(physicsClientId=cid)
    finally:
        pybullet.disconnect(physicsClientId=cid)
    assert read["numSolverIterations"] == SETTINGS["numSolverIterations"].default
    assert SETTINGS["linearDamping"].default == float(np.float32(0.04))  # a C++ 0.04f


def test_changed_settings_reach_pybullet(capfd: pytest.CaptureFixture[str]) -> None:
    """A changed setting is the engine's: one solver iteration is read back and changes
    the run (measured 7.2e-7 x_s in 5 ms), so does the pyramid friction (1.1e-7 x_s) and
    the drag off (1.1e-4 x_s); the MLCP PGS solver diverges on this model (a failed run,
    measured) and prints nothing (PyBullet's "switched solver" line is silenced)."""
    s, t_end = STICK_SLIP, 5e-3
    default = ENGINE.simulate(s, t_end=t_end, dt=DT, profile="default")
    changes = ({"numSolverIterations": 1}, {"enableConeFriction": False}, {"linearDamping": 0.0})
    for point in changes:
        changed = ENGINE.simulate(s, t_end=t_end, dt=DT, profile="changed", settings=point)
        assert changed.ok and not np.array_equal(changed.x, default.x), point
        assert changed.meta["settings"] == SETTINGS.point(point)
    capfd.readouterr()
    pgs = ENGINE.simulate(
        s, t_end=t_end, dt=DT, profile="pgs", settings={"constraintSolverType": "lcp_pgs"}
    )
    assert not pgs.ok and "diverged" in pgs.message
    assert capfd.readouterr() == ("", "")
