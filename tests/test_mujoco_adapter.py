"""MuJoCo adapters against the exact reference: the accuracy bars of issue 3, for both
variants and both profiles.

Every run is a real MuJoCo simulation compared with `reference.solve` at dt = 1e-5. The
bands are measured values (MuJoCo 3.x/4.0 on this machine) with their headroom; the
default profile's results are findings and are asserted as such: MuJoCo's soft default
constraints creep during a stick, and the stick-slip is lost.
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
    max_error_xs,
    reference_kinds,
)

from engines import REGISTRY
from engines.mujoco_adapter import CONES, INTEGRATORS, MujocoJoint
from reference import Scenario, Trajectory

mujoco = pytest.importorskip("mujoco")

DT = 1e-5
VARIANTS = ("mujoco-joint", "mujoco-contact")
COMBINATIONS = [(name, profile) for name in VARIANTS for profile in ("tuned", "default")]

# (variant, profile): (low, high) of max|x - x_ref| / x_s on the stick-slip case over two
# surface periods. Measured: joint tuned 1.23e-3 (first order in dt; issue 3's bar is
# 1e-2), contact tuned 1.62e-2 (the contact's error floor: the block hops at every slip
# onset); the bands are a factor 2 either way. The defaults are findings: 3.05 (joint)
# and 4.83 x_s (contact) -- more than 1 x_s, the stick-slip is lost (see the events);
# their bands are a factor 2 either way too, the lower end above 1 x_s.
STICK_SLIP_ERRORS = {
    ("mujoco-joint", "tuned"): (6e-4, 2.5e-3),
    ("mujoco-contact", "tuned"): (8e-3, 3.2e-2),
    ("mujoco-joint", "default"): (1.5, 6.1),
    ("mujoco-contact", "default"): (2.4, 9.7),
}
# (variant, profile): (low, high) of the creep max|x - x_b(t)| / x_s over 20 surface
# periods of continuous stick. Tuned: the plate's own tracking error (1.28e-7 joint,
# 4.6e-8 contact measured; the block is on the plate body to 4e-16 x_s), bands a factor 3
# either way, far inside issue 3's bar of 1e-4. Defaults, findings: the soft friction
# constraint lets a held block creep 0.213 (joint) and 0.033 x_s (contact) measured,
# bands a factor 2 either way.
CREEP = {
    ("mujoco-joint", "tuned"): (4e-8, 4e-7),
    ("mujoco-contact", "tuned"): (1.5e-8, 1.5e-7),
    ("mujoco-joint", "default"): (0.1, 0.43),
    ("mujoco-contact", "default"): (1.6e-2, 6.6e-2),
}
# (variant, profile): (low, high) of max|x - x_ref| / x_s over the wiper's surface period.
# Measured 7.5e-3 (joint tuned), 0.104 (contact tuned: its slip-onset hops, 140 times),
# 2.45 and 3.22 x_s (defaults); bands a factor 2 either way.
WIPER_ERRORS = {
    ("mujoco-joint", "tuned"): (3.7e-3, 1.5e-2),
    ("mujoco-contact", "tuned"): (5e-2, 0.21),
    ("mujoco-joint", "default"): (1.2, 4.9),
    ("mujoco-contact", "default"): (1.6, 6.4),
}


@pytest.fixture(scope="module")
def stick_slip() -> dict[tuple[str, str], Trajectory]:
    s = STICK_SLIP
    return {
        (name, profile): REGISTRY[name].simulate(s, t_end=2 * s.period_b, dt=DT, profile=profile)
        for name, profile in COMBINATIONS
    }


@pytest.mark.parametrize(("name", "profile"), COMBINATIONS)
def test_stick_slip_case(
    stick_slip: dict[tuple[str, str], Trajectory], name: str, profile: str
) -> None:
    traj = stick_slip[(name, profile)]
    assert traj.ok, traj.message
    low, high = STICK_SLIP_ERRORS[(name, profile)]
    err = max_error_xs(STICK_SLIP, traj)
    assert low < err < high, f"max |x - x_ref| = {err:.3g} x_s"
    # The servo holds the plate on x_b: 1.3e-7 .. 3.2e-7 x_s measured (all four), bar 3x
    # the largest.
    assert traj.meta["plate_tracking_error_xs"] < 1e-6
    kinds, ref_kinds = event_kinds(traj), reference_kinds(STICK_SLIP, traj)
    if profile == "tuned":
        assert kinds == ref_kinds  # slip, 2 reversals, stick, slip, reversal
    else:
        # Finding: no stick at all (the reference has one); the block creeps through it.
        assert "stick" in ref_kinds and "stick" not in kinds, kinds


@pytest.mark.parametrize(("name", "profile"), COMBINATIONS)
def test_switch_counts(
    stick_slip: dict[tuple[str, str], Trajectory], name: str, profile: str
) -> None:
    """The switch's own counts (``meta``) on the stick-slip case. Tuned: exactly the
    reference's slips and sticks (2 and 1), each slip's step redone. Default, a finding:
    the switch grants sticks (4 joint, 5 contact measured) that the samples never show
    as a stick phase -- the soft constraint lets the held block creep off the plate."""
    traj = stick_slip[(name, profile)]
    meta, ref_kinds = traj.meta, reference_kinds(STICK_SLIP, traj)
    assert meta["redone_steps"] == meta["switch_slips"]  # redo: every slip step again
    if profile == "tuned":
        counts = (meta["switch_slips"], meta["switch_sticks"])
        assert counts == (ref_kinds.count("slip"), ref_kinds.count("stick"))
    else:
        assert 2 <= meta["switch_sticks"] <= 10  # 4 and 5 measured: a factor 2 either way


@pytest.mark.parametrize(("name", "profile"), COMBINATIONS)
def test_continuous_sticking_creep(name: str, profile: str) -> None:
    s = CONTINUOUS_STICK
    traj = REGISTRY[name].simulate(s, t_end=20 * s.period_b, dt=DT, profile=profile)
    assert traj.ok, traj.message
    low, high = CREEP[(name, profile)]
    creep = creep_xs(traj, prescribed=True)
    assert low < creep < high, f"max |x - x_b| = {creep:.3g} x_s"
    if profile == "tuned":
        # On the plate body the NoSlip sweep holds the block to rounding: 3e-18 (joint)
        # and 4e-16 x_s (contact) measured; bar 25x the larger.
        assert creep_xs(traj) < 1e-14


@pytest.mark.parametrize(("name", "profile"), COMBINATIONS)
def test_wiper_stick_count(name: str, profile: str) -> None:
    """Section 5's wiper over one surface period (1.4e5 steps): the reference's 125 stick
    phases. Tuned, both variants: all 125 (issue 3's bar: the same number). Default, a
    finding: 0 (joint) and 2 (contact) measured -- the wiper's stick-slip is gone."""
    s = Scenario.wiper()
    traj = REGISTRY[name].simulate(s, t_end=s.period_b, dt=DT, profile=profile)
    assert traj.ok, traj.message
    sticks = event_kinds(traj).count("stick")
    expected = reference_kinds(s, traj).count("stick")
    low, high = WIPER_ERRORS[(name, profile)]
    err = max_error_xs(s, traj)
    assert low < err < high, f"max |x - x_ref| = {err:.3g} x_s"
    if profile == "tuned":
        assert sticks == expected
        # The switch grants a stick at each of them (joint: 125 exactly); the contact's
        # hops add stops it grants that the samples do not show as sticks (139 measured,
        # bar 1.25x the phases).
        assert expected <= traj.meta["switch_sticks"] <= 1.25 * expected
    else:
        assert sticks <= 5, sticks


@pytest.mark.parametrize(
    ("name", "measured"), [("mujoco-joint", 7.5e-4), ("mujoco-contact", 9.3e-3)]
)
def test_reversal_follows_the_papers_law(name: str, measured: float) -> None:
    """Where a slide ends with |f| between eta and 1 the block slides on (eq. 15): the
    switch keeps the reference's events kind for kind (its reversals stay reversals).
    Errors measured 7.5e-4 (joint) and 9.3e-3 x_s (contact); bands a factor 2 either way."""
    s = REVERSAL
    traj = REGISTRY[name].simulate(s, t_end=s.period_b, dt=DT)
    assert event_kinds(traj) == reference_kinds(s, traj)
    err = max_error_xs(s, traj)
    assert measured / 2 < err < 2 * measured, f"{err:.3g} x_s"


def test_redo_beats_predict(stick_slip: dict[tuple[str, str], Trajectory]) -> None:
    """The kept slip check (redo the step) is the more accurate one: measured 1.23e-3
    against 1.83e-3 x_s with a predictive check (the README's 1.5x, 1.49 measured); bars
    1.3x to 1.7x."""
    s = STICK_SLIP
    redo = max_error_xs(s, stick_slip[("mujoco-joint", "tuned")])
    predict = max_error_xs(
        s, MujocoJoint(slip_check="predict").simulate(s, t_end=2 * s.period_b, dt=DT)
    )
    assert 1.3 < predict / redo < 1.7, (redo, predict)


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


def test_bad_slip_check() -> None:
    with pytest.raises(ValueError, match="slip_check must be one of"):
        MujocoJoint(slip_check="late")


@pytest.mark.parametrize("friction", ["kinetic", "switch"])  # rollout in C, stepping loop
@pytest.mark.parametrize("name", VARIANTS)
def test_an_unstable_run_is_failed_with_mujocos_warning(
    name: str, friction: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """At alpha = 1e12 MuJoCo warns "Nan, Inf or huge value ... The simulation is unstable"
    and resets the state: the run must not come back ``ok`` (it did, with an error of
    5e11 x_s), but failed with MuJoCo's words."""
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warnings to ./MUJOCO_LOG.TXT
    s = Scenario.from_dimensionless(alpha=1e12, Omega=0.4, eta=2 / 3)
    run = REGISTRY[name].simulate(s, t_end=0.1 * s.period_b, dt=DT, friction=friction)
    assert run.status == "failed"
    assert run.message.startswith("MuJoCo: Nan, Inf or huge value in ")
    assert "The simulation is unstable" in run.message and "warning" in run.message
    # in chunks, the chunk where MuJoCo warns fails the run, and it goes no further
    with REGISTRY[name].start(s, dt=DT, friction=friction) as chunked:
        trajs = [chunked.advance(k * 0.02 * s.period_b) for k in range(1, 6)]
    failed = [t for t in trajs if not t.ok]
    assert failed and failed[0].message.startswith("MuJoCo: Nan, Inf or huge value in ")
    assert all(t is failed[0] for t in failed)  # advanced no further


#: A fresh MuJoCo model with MuJoCo's defaults: a body on a slide joint with dry friction
#: (its frictionloss row has the joint's solref/solimp) and a geom (a contact's).
FRESH_MJCF = """<mujoco><worldbody><body>
  <joint type="slide" frictionloss="1"/><geom size="1" mass="1"/>
</body></worldbody></mujoco>"""


def test_declared_defaults_are_mujocos() -> None:
    """Both variants' declared defaults are what a fresh MuJoCo model holds, bit for bit
    (the ``_steps`` time constants are the adapter's, off by default), and the integrator
    and cone choices are MJCF's names in MuJoCo's enum order."""
    fresh = mujoco.MjModel.from_xml_string(FRESH_MJCF)
    opt = fresh.opt
    option = {
        "integrator": INTEGRATORS[opt.integrator],
        "cone": CONES[opt.cone],
        "impratio": opt.impratio,
        "noslip_iterations": opt.noslip_iterations,
    }
    rows = {
        "mujoco-joint": ("solreffriction", "solimpfriction", fresh.dof_solref, fresh.dof_solimp),
        "mujoco-contact": ("solref", "solimp", fresh.geom_solref, fresh.geom_solimp),
    }
    for name, (ref, imp, solref, solimp) in rows.items():
        defaults = REGISTRY[name].settings_space.defaults()
        expected = {k: v for k, v in option.items() if k in defaults} | {
            f"{ref}_timeconst": solref[0, 0],
            f"{ref}_timeconst_steps": 0.0,
            f"{imp}_dmin": solimp[0, 0],
            f"{imp}_dmax": solimp[0, 1],
        }
        assert defaults == expected, name
    for attribute, names in (("integrator", INTEGRATORS), ("cone", CONES)):
        for index, word in enumerate(names):
            model = mujoco.MjModel.from_xml_string(
                FRESH_MJCF.replace("<worldbody>", f'<option {attribute}="{word}"/><worldbody>')
            )
            assert getattr(model.opt, attribute) == index, word


#: Every setting of each variant away from its default (the ``_steps`` one below).
CHANGED = {
    "mujoco-joint": {
        "integrator": "implicitfast",
        "noslip_iterations": 2,
        "solreffriction_timeconst": 5e-3,
        "solimpfriction_dmin": 0.5,
        "solimpfriction_dmax": 0.6,
    },
    "mujoco-contact": {
        "integrator": "RK4",
        "cone": "elliptic",
        "impratio": 10.0,
        "noslip_iterations": 2,
        "solref_timeconst": 5e-3,
        "solimp_dmin": 0.5,
        "solimp_dmax": 0.6,
    },
}


@pytest.mark.parametrize("name", VARIANTS)
def test_changed_settings_reach_mujoco(name: str) -> None:
    """Settings away from their defaults are what the compiled model holds (read back into
    ``meta["settings"]``) and change the run; a time constant in steps is that many dt."""
    s, engine = STICK_SLIP, REGISTRY[name]
    changed = CHANGED[name]
    assert set(changed) | {k for k in engine.settings_space if k.endswith("_steps")} == set(
        engine.settings_space
    )
    kwargs = {"t_end": 300 * DT, "dt": DT, "friction": "kinetic"}
    default = engine.simulate(s, profile="default", **kwargs)
    run = engine.simulate(s, profile="changed", settings=changed, **kwargs)
    assert run.ok and run.meta["settings"] == engine.settings_space.point(changed)
    assert default.meta["settings"] == engine.settings_space.defaults()
    assert not np.array_equal(run.x, default.x)
    steps = next(k for k in engine.settings_space if k.endswith("_steps"))
    scaled = engine.simulate(s, profile="scaled", settings={steps: 3.0}, **kwargs)
    assert scaled.meta["settings"][steps.removesuffix("_steps")] == 3.0 * DT
    assert not np.array_equal(scaled.x, default.x)
