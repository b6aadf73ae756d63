"""The Newton (XPBD on Warp's CPU device) adapter against the exact reference: issue 14's
bars, whether the kinematic plate drags the block, and Newton's SemiImplicit solver.

Newton steps at ~500 steps/s here (every step a dozen Warp kernel launches), so the cases
are short: two surface periods of the stick-slip and continuous-stick cases at most
(~3900 and ~2400 steps at dt = 1e-5, the bars' step), a few hundred steps for the
rest; each run is shared by the tests that read it. Warp compiles its kernels on first
use (~1 min on an empty cache, ``~/.cache/warp/<version>``) and loads them from the cache
after. Newton computes in float32, so "exact" below means to single-precision rounding.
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

from engines.newton_adapter import SETTINGS, SHAPE_SETTINGS, XPBD_SETTINGS, NewtonEngine
from reference import Trajectory

DT = 1e-5
ENGINE = NewtonEngine()
if not ENGINE.available():
    pytest.skip("newton is not installed (pip install -e '.[newton]')", allow_module_level=True)
#: Newton's SemiImplicit solver, at its defaults (a caller's settings).
SEMI_IMPLICIT = {"solver": "semi_implicit"}
TELEPORTED = NewtonEngine(plate_drive="pose")
#: Relative speed under which a sample is at rest, as a fraction of the speed scale
#: max(A omega_b, x_s omega_n) (~2 m/s): XPBD's held block moves with the plate to
#: float32 rounding of the velocity (~1e-7 of it); a slide sample is at least one step of
#: friction deceleration away (~3e-3).
REST_FRACTION = 1e-3
#: The breakaway window: the reference's first slip is at 1.41 ms.
BREAKAWAY_T_END = 3e-3


@pytest.fixture(scope="module")
def stick_slip() -> dict[str, Trajectory]:
    """The stick-slip case over two surface periods (3853 steps), switch, both profiles."""
    s = STICK_SLIP
    return {
        profile: ENGINE.simulate(s, t_end=2 * s.period_b, dt=DT, profile=profile)
        for profile in ("default", "tuned")
    }


@pytest.mark.parametrize(
    ("profile", "measured"),
    # XPBD with rigid contact relaxation 1.0; Newton's default 0.8.
    [("tuned", 1.33e-3), ("default", 1.81e-2)],
)
def test_stick_slip_accuracy(
    stick_slip: dict[str, Trajectory], profile: str, measured: float
) -> None:
    """Issue 14's bar is 0.02 x_s (tuned, switch): measured 1.33e-3 x_s. The default's
    under-relaxed contact lets static friction go early and slides a little above F_k
    (see below): 1.81e-2 x_s, just inside the bar. Asserted to 10 % of the measurement."""
    traj = stick_slip[profile]
    assert traj.ok, traj.message
    assert traj.run.friction == "switch"
    err = max_error_xs(STICK_SLIP, traj)
    assert 0.9 * measured < err < 1.1 * measured, f"max |x - x_ref| = {err:.3g} x_s"
    assert err < 0.02


@pytest.mark.parametrize("profile", ["default", "tuned"])
def test_stick_slip_events_kind_for_kind(stick_slip: dict[str, Trajectory], profile: str) -> None:
    traj = stick_slip[profile]
    assert event_kinds(traj) == reference_kinds(STICK_SLIP, traj)
    assert traj.meta["coefficient_switches"] == 3  # slip, stick, slip


@pytest.mark.parametrize(
    ("profile", "held", "early"),
    [
        # Relaxation 1.0: holds to the bound, lets go 1.8 steps after the reference.
        ("tuned", 0.99997, -1.8),
        # Newton's default relaxation 0.8: lets go at 0.960 F_s, 4.2 steps early.
        ("default", 0.95962, 4.2),
    ],
)
def test_breakaway_from_rest(
    stick_slip: dict[str, Trajectory], profile: str, held: float, early: float
) -> None:
    """How much static friction holds before the first slip (largest |friction| / F_s
    before it, see `first_breakaway`) and how many steps before the reference's slip the
    block lets go. Bands: the measured friction to 1e-3 F_s (the float32 momentum balance
    is good to ~1e-4 F_s: a velocity ulp ~2e-7 m/s is 2e-5 F_k) and the timing to one
    step."""
    t_slip, got = first_breakaway(stick_slip[profile], REST_FRACTION)
    ref = solution(STICK_SLIP, BREAKAWAY_T_END).events[0]
    assert ref.kind == "slip"
    assert abs(got - held) < 1e-3, got
    assert got <= 1.0 + 1e-4
    assert abs((ref.t - t_slip) / DT - early) <= 1.0, (ref.t - t_slip) / DT


@pytest.mark.parametrize(
    ("profile", "median", "worst"),
    # Median and largest | |f| / F_k - 1 | over the sliding samples (91 % of the run).
    [("tuned", 1.72e-4, 2.95e-3), ("default", 3.90e-3, 6.05e-3)],
)
def test_sliding_friction_is_kinetic(
    stick_slip: dict[str, Trajectory], profile: str, median: float, worst: float
) -> None:
    """While the block slides the friction is F_k = mu_k N against the relative velocity,
    from the block's momentum balance: the tuned profile to 1.7e-4 (median; 3e-3 at worst,
    in the step after a transition), the default 3.9e-3 above F_k (its relaxed normal
    correction leaves a residual penetration whose removal the friction bound follows).
    Bands: 20 % of the measurements (the median and worst of float32 differences)."""
    s, traj = STICK_SLIP, stick_slip[profile]
    sliding = sliding_samples(traj, REST_FRACTION)
    assert 0.85 < sliding.mean() < 0.95
    np.testing.assert_array_equal(np.sign(traj.friction[sliding]), -np.sign(traj.v_rel[sliding]))
    rel = np.abs(np.abs(traj.friction[sliding]) / s.F_k - 1)
    assert 0.8 * median < np.median(rel) < 1.2 * median, np.median(rel)
    assert 0.8 * worst < rel.max() < 1.2 * worst, rel.max()


def test_plate_drags_the_block_and_a_teleported_one_does_not(
    stick_slip: dict[str, Trajectory],
) -> None:
    """The question a Newton user asks: a kinematic plate written each step with its pose
    *and* velocity drags the block through friction (XPBD adds the kinematic body's
    surface motion v dt to the friction constraint's slip): the block rides on it until
    the reference's slip (|x - x_plate| below 1e-6 x_s while held, measured 1.1e-7;
    float32 rounding). The same plate given its pose alone is teleported: Newton finds
    the contact anew each step and the friction sees a plate at rest, so the block slips
    in the first step (no static friction held) and stays behind (more than 1 x_s off
    the reference within 3 ms). The plate lands on x_b every step either way (float32:
    below 1e-6 x_s), and its reported velocity is the secant (velocity drive) or 0."""
    s = STICK_SLIP
    dragged = stick_slip["tuned"]
    held = dragged.t < solution(s, BREAKAWAY_T_END).events[0].t
    assert np.max(np.abs(dragged.x - dragged.x_b)[held]) < 1e-6 * s.x_s
    secant = np.diff(s.plate_position(dragged.t)) / DT
    np.testing.assert_allclose(dragged.v_b[1:], secant, rtol=1e-6)
    assert dragged.meta["plate_tracking_error_xs"] < 1e-6

    teleported = TELEPORTED.simulate(s, t_end=BREAKAWAY_T_END, dt=DT)
    assert teleported.meta["plate_drive"] == "pose"
    t_slip, got = first_breakaway(teleported, REST_FRACTION)
    assert t_slip == DT and got == 0.0
    assert max_error_xs(s, teleported) > 1.0
    assert teleported.meta["plate_tracking_error_xs"] < 1e-6
    np.testing.assert_array_equal(teleported.v_b[1:], 0.0)


@pytest.mark.parametrize(("profile", "measured"), [("tuned", 1.43e-6), ("default", 2.93e-4)])
def test_continuous_stick_creep(profile: str, measured: float) -> None:
    """Issue 14's bar, 1e-4 x_s over 20 surface periods: measured (tuned, a 20-period run)
    5.2e-6 x_s, and 1.43e-6 x_s over the 2 periods run here: 3.6 times as much in 10 times
    as long, as a random walk of float32 roundings would (a position of ~2 mm is rounded to
    1.1e-7 x_s). The default profile slips 2.9e-4 x_s off the plate within the first half
    period (1.5e-4 at 3 ms, 2.93e-4 at 6 ms) and no further (2.93e-4 over 2 and over 20
    periods): it misses the bar. Bands: a factor 1.5 of the 2-period measurements (the tuned
    figure is a sum of roundings)."""
    s = CONTINUOUS_STICK
    traj = ENGINE.simulate(s, t_end=2 * s.period_b, dt=DT, profile=profile)
    creep = creep_xs(traj)
    assert measured / 1.5 < creep < 1.5 * measured, creep
    assert creep_xs(traj, prescribed=True) < creep + 1e-6
    assert event_kinds(traj) == reference_kinds(s, traj) == []


@pytest.mark.parametrize(
    ("mode", "measured"),
    # One coefficient against the one-coefficient systems they simulate, one period.
    [("kinetic", 1.34e-3), ("static", 1.17e-5)],
)
def test_one_coefficient_modes(mode: str, measured: float) -> None:
    """Each constant mode against the system it simulates (``kinetic``: mu_s = mu_k;
    ``static``: mu_k = mu_s), tuned, one surface period: the error to 10 % of the
    measurement and the reference's events."""
    s = STICK_SLIP
    ref = {"kinetic": s.replace(mu_s=s.mu_k), "static": s.replace(mu_k=s.mu_s)}[mode]
    traj = ENGINE.simulate(s, t_end=s.period_b, dt=DT, friction=mode)
    assert "coefficient_switches" not in traj.meta
    err = max_error_xs(ref, traj)
    assert 0.9 * measured < err < 1.1 * measured, err
    assert event_kinds(traj) == reference_kinds(ref, traj)


def test_switch_follows_the_papers_law_at_reversals() -> None:
    """On the reversal case (force to stick 0.74 and 0.70 F_s at its two reversals) the
    switch slides on as the paper's law does (eq. 15), tuned, one surface period:
    measured 7.8e-4 x_s, asserted to 10 %."""
    s = REVERSAL
    traj = ENGINE.simulate(s, t_end=s.period_b, dt=DT)
    assert event_kinds(traj) == reference_kinds(s, traj) == ["slip", "reversal", "reversal"]
    err = max_error_xs(s, traj)
    assert 0.9 * 7.82e-4 < err < 1.1 * 7.82e-4, err


def test_semi_implicit_cannot_stick() -> None:
    """Newton's SemiImplicit solver (a new user's other choice) has a penalty friction
    min(kf |v_rel|, mu N) (kf = 1000 N s/m by default): a held block slides at F / kf.
    From rest it lets go in the 4th step at 0.0603 F_s (measured; bands 1e-3 F_s and
    one step), and on the continuous-stick case it is 2.34e-2 x_s off the plate within
    half a surface period (measured; band 10 %), 200 times issue 14's bar for 20 periods.
    """
    s = STICK_SLIP
    traj = ENGINE.simulate(
        s, t_end=BREAKAWAY_T_END, dt=DT, profile="semi-implicit", settings=SEMI_IMPLICIT
    )
    assert traj.meta["settings"]["solver"] == "semi_implicit"
    t_slip, held = first_breakaway(traj, REST_FRACTION)
    assert abs(t_slip / DT - 4) <= 1 and abs(held - 0.0603) < 1e-3, (t_slip, held)
    c = CONTINUOUS_STICK
    semi = ENGINE.simulate(
        c, t_end=0.5 * c.period_b, dt=DT, profile="semi-implicit", settings=SEMI_IMPLICIT
    )
    creep = creep_xs(semi)
    assert 0.9 * 2.34e-2 < creep < 1.1 * 2.34e-2, creep


def test_declared_defaults_are_newtons() -> None:
    """The declared defaults are what a new Newton user gets, read back from fresh
    objects: a `SolverXPBD` on an empty model (its iterations, contact relaxation and
    weighting) and a `ModelBuilder.ShapeConfig` (the penalty gains). One cannot be read
    back: the solver, which a Newton user constructs (there is no default object); XPBD
    is the one Newton's basic examples construct."""
    import newton
    import warp as wp

    with wp.ScopedDevice("cpu"):
        xpbd = newton.solvers.SolverXPBD(newton.ModelBuilder().finalize())
    shape = newton.ModelBuilder.ShapeConfig()
    assert set(SETTINGS) == {"solver", *XPBD_SETTINGS, *SHAPE_SETTINGS}
    for key in XPBD_SETTINGS:
        assert SETTINGS[key].default == getattr(xpbd, key), key
    for key in SHAPE_SETTINGS:
        assert SETTINGS[key].default == getattr(shape, key), key


@pytest.mark.parametrize(
    ("changed", "held"),
    [
        # XPBD with more passes, a fuller correction and no weighting: holds to 0.998 F_s
        # where its defaults let go at 0.960 (`test_breakaway_from_rest`).
        (
            {
                "iterations": 4,
                "rigid_contact_relaxation": 0.9,
                "rigid_contact_con_weighting": False,
            },
            0.99763,
        ),
        # SemiImplicit with a stiffer, less damped contact and a tenth of the friction gain:
        # lets go at 0.258 F_s where its defaults do at 0.060 (`test_semi_implicit_cannot_stick`).
        ({"solver": "semi_implicit", "ke": 1e4, "kd": 10.0, "kf": 90.0}, 0.25758),
    ],
)
def test_changed_settings_reach_the_engine(changed: dict[str, float | str], held: float) -> None:
    """Every setting changed, in two points (the solver's own ones and the shapes' gains,
    each point read by one solver), is what the engine reads back (meta's settings: the
    XPBD solver's attributes, the model's shape gains), and it changes how much static
    friction holds before the first slip (measured; band 1e-3 F_s, as in
    `test_breakaway_from_rest`)."""
    assert all(changed[key] != SETTINGS[key].default for key in changed)
    traj = ENGINE.simulate(
        STICK_SLIP, t_end=BREAKAWAY_T_END, dt=DT, profile="changed", settings=changed
    )
    assert traj.meta["settings"] == {"solver": "xpbd"} | changed
    _, got = first_breakaway(traj, REST_FRACTION)
    assert abs(got - held) < 1e-3, got


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="setting solver must be one of"):
        ENGINE.simulate(
            STICK_SLIP, t_end=1e-3, dt=DT, profile="mine", settings={"solver": "featherstone"}
        )
    with pytest.raises(ValueError, match="plate_drive must be one of"):
        NewtonEngine(plate_drive="joint")


def test_a_run_prints_and_writes_nothing(tmp_path: Path) -> None:
    """In a fresh process (the engine imported there first), with every warning shown: no
    output (Warp's banner, CUDA-driver warning and module-load lines silenced), and
    nothing written in the working directory (Warp's kernel cache lives elsewhere)."""
    done = run_in_fresh_process("newton", tmp_path)
    assert done.returncode == 0, done.stderr
    assert (done.stdout, done.stderr) == ("", "")
    assert list(tmp_path.iterdir()) == []
