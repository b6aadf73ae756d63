"""The DART adapter against the exact reference: the issue's bars, the friction law, and the
dartpy 6.20 behaviours the model relies on or works around.

Every accuracy run is the real engine at dt = 1e-5 (the bars' step); each case is a few
thousand to ~2.4e4 steps (a fraction of a second to a second each).
"""

from __future__ import annotations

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
    sliding_samples,
    solution,
)

from compare.events import segment
from engines.dart_adapter import BLOCK_SIZE, SETTINGS, DartEngine, build_model
from reference import STICK, Scenario, Trajectory

dart = pytest.importorskip("dartpy")

DT = 1e-5
ENGINE = DartEngine()
#: Relative speed under which a sample is at rest, as a fraction of the speed scale
#: max(A omega_b, x_s omega) (`engine_cases.sliding_samples`). DART's stick leaves the
#: relative velocity exactly 0 (the plate's velocity is the commanded secant, the LCP
#: holds the block to it); a slide sample is at least one step of friction deceleration
#: away (measured >= 9e-4 of the scale).
REST_FRACTION = 1e-9


@pytest.fixture(scope="module")
def runs() -> dict[str, Trajectory]:
    """The stick-slip case over two surface periods, per profile."""
    return {
        profile: ENGINE.simulate(STICK_SLIP, t_end=2 * STICK_SLIP.period_b, dt=DT, profile=profile)
        for profile in ("tuned", "default")
    }


def test_stick_slip_accuracy(runs: dict[str, Trajectory]) -> None:
    """Issue's bar 0.01 x_s; measured 1.32e-3 x_s (first order in dt: 1.9e-2 at 1e-4),
    the same as pymunk's. The band is the measurement with 15 % headroom either way."""
    err = max_error_xs(STICK_SLIP, runs["tuned"])
    assert 1.1e-3 < err < 1.5e-3, f"max |x - x_ref| = {err:.3g} x_s"


def test_stick_slip_events_kind_for_kind(runs: dict[str, Trajectory]) -> None:
    assert event_kinds(runs["tuned"]) == reference_kinds(STICK_SLIP, runs["tuned"])


@pytest.mark.parametrize("profile", ["tuned", "default"])
def test_friction_and_normal_forces(runs: dict[str, Trajectory], profile: str) -> None:
    """The block's generalized constraint forces: N = m g + P, F_k against the relative
    velocity in every slide, within F_s in sticks. Measured exact to rounding (0 relative
    deviation; one rigid contact, the PGS fallback converges on it); the tolerance 1e-12
    leaves a few ulps."""
    traj = runs[profile]
    sliding = assert_coulomb_forces(traj, rtol=1e-12, rest_fraction=REST_FRACTION)
    assert np.all(traj.v_rel[~sliding] == 0.0)  # a DART stick is exact


@pytest.mark.parametrize("profile", ["tuned", "default"])
def test_stick_friction_is_the_predicted_force(runs: dict[str, Trajectory], profile: str) -> None:
    """What the switch's predictive check relies on: in a stick step DART's friction is
    exactly the force needed to stick, m (s - v*) / dt, with v* the velocity after the
    spring force (explicit for the applied force, at the end position for the joint
    spring). Measured 4e-16 (tuned) and 5e-14 F_s (default); bar 1e-12 F_s."""
    traj, s = runs[profile], STICK_SLIP
    m, k = s.mass, s.stiffness
    x, v, plate = traj.x[:-1], traj.v[:-1], traj.v_b[1:]
    if profile == "tuned":
        v_star = v - DT * k * x / m
    else:
        v_star = (m * v - DT * k * x) / (m + DT * DT * k)
    stuck = ~sliding_samples(traj, REST_FRACTION)[1:]
    needed = m * (plate - v_star) / DT
    assert stuck.sum() > 100
    assert np.max(np.abs(needed[stuck] - traj.friction[1:][stuck])) < 1e-12 * s.F_s


def test_plate_is_prescribed_exactly(runs: dict[str, Trajectory]) -> None:
    """The VELOCITY actuator with the secant command: measured 3.2e-18 x_s (rounding)."""
    for traj in runs.values():
        assert traj.meta["plate_tracking_error_xs"] < 1e-15


def test_continuous_stick_creep() -> None:
    """Issue's bar 1e-4 x_s over 20 surface periods (2.4e4 steps); measured exactly 0:
    the commanded plate velocity and the rigid LCP contact hold the block to the plate."""
    s = CONTINUOUS_STICK
    for profile in ("tuned", "default"):
        creep = creep_xs(ENGINE.simulate(s, t_end=20 * s.period_b, dt=DT, profile=profile))
        assert creep < 1e-14, f"{profile}: max |x - x_b| = {creep:.3g} x_s"


@pytest.mark.slow
def test_wiper_stick_phases() -> None:
    """Section 5's wiper over one surface period (1.4e5 steps, ~2 s): every one of the
    reference's 126 stick phases and its events kind for kind; measured 7.5e-3 x_s, bar
    8.5e-3."""
    s = Scenario.wiper()
    traj = ENGINE.simulate(s, t_end=s.period_b, dt=DT)
    sol = solution(s, float(traj.t[-1]))
    assert len(segment(traj).runs(STICK)) == sum(p.kind == "stick" for p in sol.phases)
    assert event_kinds(traj) == reference_kinds(s, traj)
    assert max_error_xs(s, traj) < 8.5e-3


def test_reversal_follows_the_papers_law() -> None:
    """Where a slide ends with |f| between eta and 1 the block slides on (eq. 15): the
    predictive check keeps the reference's events; measured 7.8e-4 x_s, bar 1e-3."""
    s = REVERSAL
    traj = ENGINE.simulate(s, t_end=s.period_b, dt=DT)
    assert event_kinds(traj) == reference_kinds(s, traj)
    err = max_error_xs(s, traj)
    assert err < 1e-3, f"{err:.3g} x_s"


def test_default_profile_is_measured_and_worse(runs: dict[str, Trajectory]) -> None:
    """The default profile uses DART's joint spring, integrated implicitly (numerical
    damping k dt / (2 m omega_n) = 3e-3): measured 2.39e-2 x_s against 1.32e-3 (18x).
    The bar is the measurement with 15 % headroom and a factor 10 between the two."""
    default, tuned = (
        max_error_xs(STICK_SLIP, runs["default"]),
        max_error_xs(STICK_SLIP, runs["tuned"]),
    )
    assert 2.0e-2 < default < 2.8e-2
    assert default > 10 * tuned
    springs = (runs["default"].meta["settings"]["spring"], runs["tuned"].meta["settings"]["spring"])
    assert springs == ("joint", "force")


def test_joint_spring_damps_a_free_oscillation() -> None:
    """Why the tuned profile applies the spring as a force: without friction, over two
    natural periods DART's joint spring loses 3 % of the amplitude (measured 0.970), the
    applied force none (measured 1.000005, the symplectic step's phase error)."""
    s = STICK_SLIP
    amplitudes = {}
    for profile in ("default", "tuned"):
        spec = ENGINE.run_spec(
            s, t_end=1.0, dt=DT, x0=s.x_s, v0=0.0, friction="kinetic", profile=profile
        )
        model = build_model(spec)
        for aspect in model.aspects:
            aspect.setFrictionCoeff(0.0)
        steps = int(2 * s.period_n / DT)
        x = np.empty(steps)
        for i in range(steps):
            model.plate_joint.setCommand(0, 0.0)
            model.block_joint.setForce(1, -s.load)
            if model.spring == "force":
                model.block_joint.setForce(0, -s.stiffness * model.block_joint.getPosition(0))
            model.world.step()
            x[i] = model.block_joint.getPosition(0)
        amplitudes[profile] = np.max(np.abs(x[-steps // 4 :])) / s.x_s
    assert 0.96 < amplitudes["default"] < 0.98
    assert abs(amplitudes["tuned"] - 1) < 1e-4


def test_contact_takes_the_smaller_coefficient() -> None:
    """DART combines the two shapes' coefficients with the minimum (ContactSurface.cpp):
    a block at rest on the moving plate slides with 0.4 N whichever shape has 0.4 (the
    other 0.5 or 2)."""
    s = STICK_SLIP
    spec = ENGINE.run_spec(s, t_end=1.0, dt=DT, v0=0.0, friction="kinetic")
    for block_mu, plate_mu in ((0.4, 0.5), (0.5, 0.4), (0.4, 2.0)):
        model = build_model(spec)
        model.aspects[0].setFrictionCoeff(block_mu)
        model.aspects[1].setFrictionCoeff(plate_mu)
        for _ in range(10):
            model.plate_joint.setCommand(0, float(s.plate_velocity(0.0)))
            model.block_joint.setForce(1, -s.load)
            model.world.step()
            friction = model.block.getConstraintForces()[0]
            assert friction == pytest.approx(0.4 * s.normal_force, rel=1e-12)


def test_finding_translational_joint_2d_ignores_its_plane() -> None:
    """dartpy 6.20: `setZXPlane` reports the new axes, but the joint still moves in x, y
    (its Jacobian stays the XY plane's), so the model uses the XY plane with gravity
    along -y. Should a release fix it, this test fails and the note can go."""
    skeleton = dart.dynamics.Skeleton("probe")
    joint, _ = skeleton.createTranslationalJoint2DAndBodyNodePair()
    joint.setZXPlane()
    np.testing.assert_array_equal(joint.getTranslationalAxis1(), [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(joint.getRelativeJacobian()[3:, 0], [1.0, 0.0, 0.0])


def test_finding_dantzig_fails_without_the_pgs_fallback() -> None:
    """dartpy 6.20: the default Dantzig LCP cannot solve this model (the 2-D block's
    out-of-plane friction rows are empty); with the PGS fallback removed DART zeroes the
    impulses and the block falls through the plate. The adapter keeps the fallback."""
    s = STICK_SLIP
    spec = ENGINE.run_spec(s, t_end=1.0, dt=DT, friction="kinetic", profile="default")
    model = build_model(spec)
    model.world.getConstraintSolver().setSecondaryBoxedLcpSolver(None)
    for _ in range(20):
        model.plate_joint.setCommand(0, float(s.plate_velocity(0.0)))
        model.block_joint.setForce(1, -s.load)
        model.world.step()
    assert model.block.getConstraintForces()[1] == 0.0
    assert model.block_joint.getPosition(1) < BLOCK_SIZE / 2


def test_modes_and_meta(runs: dict[str, Trajectory]) -> None:
    """The constant modes keep one coefficient (no switches); the switch counts its own:
    measured 3 over the stick-slip case's two periods (slip, stick, slip)."""
    s = STICK_SLIP
    for mode in ("kinetic", "static"):
        traj = ENGINE.simulate(s, t_end=0.2 * s.period_b, dt=DT, friction=mode)
        bound = s.F_k if mode == "kinetic" else s.F_s
        assert np.all(np.abs(traj.friction) <= bound * (1 + 1e-12))
        assert "coefficient_switches" not in traj.meta
    traj = runs["tuned"]
    assert traj.meta["coefficient_switches"] == 3
    assert traj.meta["settings"]["lcp_solver"] == "dantzig_pgs"


def test_declared_defaults_are_darts() -> None:
    """The declared defaults are a new `World`'s, read back from one: Dantzig with the PGS
    fallback, PGS's iteration limit (a new `PgsBoxedLcpSolverOption`'s: the solver has no
    getter), FCL with primitive shapes, no split impulse, deactivation on; and the spring
    is DART's joint spring, the one a new user reaches for (not an engine value)."""
    world = dart.simulation.World()
    solver = world.getConstraintSolver()
    defaults = SETTINGS.defaults()
    assert solver.getBoxedLcpSolver().getType() == "DantzigBoxedLcpSolver"
    assert solver.getSecondaryBoxedLcpSolver().getType() == "PgsBoxedLcpSolver"
    assert defaults["lcp_solver"] == "dantzig_pgs"
    option = dart.constraint.PgsBoxedLcpSolverOption()
    assert option.mMaxIteration == defaults["pgs_max_iteration"]
    detector = world.getCollisionDetector()
    assert detector.getType() == defaults["collision_detector"]
    assert detector.getPrimitiveShapeType() == dart.collision.FCLCollisionDetector.PRIMITIVE
    assert solver.isSplitImpulseEnabled() == defaults["split_impulse"]
    assert world.getDeactivationOptions().mEnabled == defaults["deactivation"]
    assert defaults["spring"] == "joint"


def test_changed_settings_reach_dart() -> None:
    """A changed setting is the engine's: read back in meta["settings"], and the run
    differs from the default's (5 ms of the stick-slip case): one PGS iteration (the
    fallback's) by 4e-16 x_s, Bullet's detector lets the block sink (9e-6 x_s), the applied
    spring force is another integration (9e-3 x_s). PGS alone at its default iterations is
    the default's run bit for bit at this dt (measured); with one iteration it fails from
    the first step, DART zeroes the impulses and the block falls: a failed run (where
    Bullet's detector finds no contact in a step, the zero normal force is no failure)."""
    s, t_end = STICK_SLIP, 5e-3
    default = ENGINE.simulate(s, t_end=t_end, dt=DT, profile="default")
    changes = ({"pgs_max_iteration": 1}, {"collision_detector": "bullet"}, {"spring": "force"})
    for point in changes:
        changed = ENGINE.simulate(s, t_end=t_end, dt=DT, profile="changed", settings=point)
        assert changed.ok and changed.meta["settings"] == SETTINGS.point(point)
        assert not np.array_equal(changed.x, default.x), point
    alone = ENGINE.simulate(s, t_end=t_end, dt=DT, profile="pgs", settings={"lcp_solver": "pgs"})
    assert alone.meta["settings"]["lcp_solver"] == "pgs"
    np.testing.assert_array_equal(alone.x, default.x)
    fallen = ENGINE.simulate(
        s,
        t_end=t_end,
        dt=DT,
        profile="pgs1",
        settings={"lcp_solver": "pgs", "pgs_max_iteration": 1},
    )
    assert not fallen.ok and fallen.message.startswith("the LCP solver failed at t = 1e-05 s")
