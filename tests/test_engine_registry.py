"""The same checks for every registered engine x variant x friction mode x profile.

Each case is short -- a quarter of a surface period of the stick-slip case at dt = 2e-5
(~240 steps, a slip and part of a slide; fewer for the slow variants of `SHORT_CASES`) --
so the whole matrix runs in seconds; the accuracy bars live in the per-engine tests.
"""

from __future__ import annotations

import numpy as np
import pytest
from engine_cases import REVERSAL, reversal_needs

import engines
from engines import FRICTION_MODES, PROFILES, REGISTRY, Engine
from reference import Scenario, Trajectory

SCENARIO = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)
T_END = 0.25 * SCENARIO.period_b
DT = 2e-5
#: The tolerance where an engine should reproduce a value it was given or
#: computed twice: a few ulps of the problem's scales (x_s ~ 2 mm, A omega_b ~ 2 m/s).
X_TOL = 1e-12 * SCENARIO.x_s
V_TOL = 1e-12 * SCENARIO.amplitude * SCENARIO.omega_b
CASES = [
    pytest.param(name, mode, profile, id=f"{name}-{mode}-{profile}")
    for name, engine in REGISTRY.items()
    for mode in engine.capabilities.friction_modes
    for profile in PROFILES
]
#: The variants whose cases run a share of T_END, with why: MuJoCo Warp steps ~200 times a
#: second on the CPU (~70 on the loaded machine: its ~45 runs of the whole horizon took
#: 125 s there); 0.4 T_END is 96 steps, past the slip at step 71.
SHORT_CASES = {"mujoco-warp": 0.4}
ARRAYS = ("t", "x", "v", "x_b", "v_b", "friction")
OPTIONAL = ("phase", "normal", "stuck")


def _engine(name: str) -> Engine:
    engine = engines.get(name)
    if not engine.available():
        pytest.skip(f"{name}: engine package {engine.package!r} is not installed")
    return engine


def _t_end(name: str) -> float:
    """The horizon of ``name``'s cases: T_END, or its share of it (`SHORT_CASES`)."""
    return T_END * SHORT_CASES.get(name, 1.0)


def _run(name: str, mode: str, profile: str, **kwargs: object) -> Trajectory:
    traj = _engine(name).simulate(
        SCENARIO,
        t_end=_t_end(name),
        dt=DT,
        friction=mode,
        profile=profile,
        **kwargs,  # type: ignore[arg-type]
    )
    assert traj.ok, traj.message
    return traj


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, str, str], Trajectory]:
    """One plain run per case, shared by the checks that only read it."""
    return {}


def _plain(
    runs: dict[tuple[str, str, str], Trajectory], name: str, mode: str, profile: str
) -> Trajectory:
    case = (name, mode, profile)
    if case not in runs:
        runs[case] = _run(name, mode, profile)
    return runs[case]


@pytest.mark.parametrize(("name", "mode", "profile"), CASES)
def test_output_is_finite_with_consistent_shapes(
    runs: dict[tuple[str, str, str], Trajectory], name: str, mode: str, profile: str
) -> None:
    traj = _plain(runs, name, mode, profile)
    n = len(traj.t)
    assert n >= 2
    for key in ARRAYS:
        arr = getattr(traj, key)
        assert arr.shape == (n,), key
        assert np.all(np.isfinite(arr)), key
    for key in OPTIONAL:
        arr = getattr(traj, key)
        assert arr is None or arr.shape == (n,), key
    if traj.normal is not None:
        assert np.all(np.isfinite(traj.normal))
    engine = _engine(name)
    assert (traj.normal is not None) == engine.capabilities.normal_force
    assert (traj.stuck is not None) == engine.capabilities.stick_flag
    assert traj.phase is None  # an engine does not know its phases exactly
    run = traj.run
    assert (run.variant, run.engine, run.version) == (name, engine.package, engine.version)
    assert (run.friction, run.profile, run.dt, run.record_every) == (mode, profile, DT, 1)
    assert run.steps == len(traj.t) - 1  # every step recorded, from t = 0
    assert run.wall_time > 0


@pytest.mark.parametrize(("name", "mode", "profile"), CASES)
def test_time_is_monotonic_on_the_step_grid(
    runs: dict[tuple[str, str, str], Trajectory], name: str, mode: str, profile: str
) -> None:
    """t starts at 0, grows by dt and covers [0, t_end] to within one step."""
    t, t_end = _plain(runs, name, mode, profile).t, _t_end(name)
    assert t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), DT, rtol=1e-9)  # dt * k in floating point
    assert t_end - DT < t[-1] < t_end + DT


@pytest.mark.parametrize(("name", "mode", "profile"), CASES)
def test_rerun_is_identical(
    runs: dict[tuple[str, str, str], Trajectory], name: str, mode: str, profile: str
) -> None:
    """Determinism: the same call gives the same numbers, bit for bit."""
    first = _plain(runs, name, mode, profile)
    again = _run(name, mode, profile)
    for key in ARRAYS + OPTIONAL:
        a, b = getattr(first, key), getattr(again, key)
        assert (a is None) == (b is None), key
        if a is not None:
            np.testing.assert_array_equal(a, b, err_msg=key)


@pytest.mark.parametrize(("name", "mode", "profile"), CASES)
def test_default_initial_state_is_relative_rest(
    runs: dict[tuple[str, str, str], Trajectory], name: str, mode: str, profile: str
) -> None:
    """Same convention as `reference.solve`: x = x_b(0), v = x_b'(0) at t = 0."""
    traj = _plain(runs, name, mode, profile)
    assert abs(traj.x[0] - SCENARIO.plate_position(0.0)) <= X_TOL
    assert abs(traj.v[0] - SCENARIO.plate_velocity(0.0)) <= V_TOL


@pytest.mark.parametrize(("name", "mode", "profile"), CASES)
def test_explicit_initial_state_is_honoured(name: str, mode: str, profile: str) -> None:
    """A sliding start away from the plate point (0.5 x_s, a third of the plate's speed)."""
    x0, v0 = 0.5 * SCENARIO.x_s, SCENARIO.amplitude * SCENARIO.omega_b / 3
    traj = _run(name, mode, profile, x0=x0, v0=v0)
    assert abs(traj.x[0] - x0) <= X_TOL
    assert abs(traj.v[0] - v0) <= V_TOL
    assert np.all(np.isfinite(traj.x))


@pytest.mark.parametrize(("name", "mode", "profile"), CASES)
def test_record_every_keeps_every_nth_step(
    runs: dict[tuple[str, str, str], Trajectory], name: str, mode: str, profile: str
) -> None:
    """Recording is not physics: the samples are those of the full run at every 3rd step."""
    every = 3
    full = _plain(runs, name, mode, profile)
    thin = _run(name, mode, profile, record_every=every)
    np.testing.assert_allclose(np.diff(thin.t), every * DT, rtol=1e-9)
    assert _t_end(name) - every * DT < thin.t[-1] < _t_end(name) + every * DT
    n = min(len(thin.t), len(full.t[::every]))
    assert n >= len(thin.t) - 1  # at most the last sample lies past the full run's end
    np.testing.assert_array_equal(thin.t[:n], full.t[::every][:n])
    np.testing.assert_allclose(thin.x[:n], full.x[::every][:n], rtol=0, atol=X_TOL)
    np.testing.assert_allclose(thin.v[:n], full.v[::every][:n], rtol=0, atol=V_TOL)


#: Where a chunked run is stopped and resumed, in units of its horizon (`_t_end`): off the
#: record grid (0.37), twice at the same time (0.1: no step), and at the end.
CHUNKS = (0.1, 0.1, 0.37, 0.6, 1.0)


def _chunked(name: str, mode: str, profile: str, record_every: int = 1) -> Trajectory:
    """The run of `_run`, advanced in the chunks of `CHUNKS` (`Engine.start`)."""
    with _engine(name).start(
        SCENARIO, dt=DT, friction=mode, profile=profile, record_every=record_every
    ) as run:
        for share in CHUNKS:
            traj = run.advance(share * _t_end(name))
            assert traj.ok, traj.message
    return traj


def _assert_same_run(one: Trajectory, chunked: Trajectory) -> None:
    for key in ARRAYS + OPTIONAL:
        a, b = getattr(one, key), getattr(chunked, key)
        assert (a is None) == (b is None), key
        if a is not None:
            np.testing.assert_array_equal(a, b, err_msg=key)
    assert chunked.meta == one.meta
    assert chunked.run.steps == one.run.steps


@pytest.mark.parametrize(("name", "mode", "profile"), CASES)
def test_chunked_run_is_the_one_shot_run(
    runs: dict[tuple[str, str, str], Trajectory], name: str, mode: str, profile: str
) -> None:
    """Resumable: a run advanced in chunks, each continuing from the engine's own state,
    is the one-shot run bit for bit (the same steps in the same order; no rebuild from
    (x, v)), its meta and step count included."""
    _assert_same_run(_plain(runs, name, mode, profile), _chunked(name, mode, profile))


@pytest.mark.parametrize(("name", "mode", "profile"), CASES)
def test_declared_points_reproduce_the_profiles(
    runs: dict[tuple[str, str, str], Trajectory], name: str, mode: str, profile: str
) -> None:
    """A caller's profile holding a built-in profile's point (the declared defaults, or
    those with the tuned changes) is that profile's run, bit for bit, meta included: the
    adapter builds its engine from ``spec.settings`` alone (contract rule 18)."""
    engine = _engine(name)
    point = engine.profile_settings(profile)
    assert list(point) == list(engine.settings_space)
    same = _run(name, mode, "declared", settings=point)
    plain = _plain(runs, name, mode, profile)
    _assert_same_run(plain, same)
    assert same.run.profile == "declared"


@pytest.mark.parametrize("name", list(REGISTRY))
def test_settings_space_is_declared(name: str) -> None:
    """Every declared setting says what it means and takes, its default is in its range,
    and the tuned changes are declared settings at values they take, each one a change."""
    engine = engines.get(name)
    space = engine.settings_space
    assert len(space) >= 1, f"{name} declares no settings"
    for setting in space.values():
        assert setting.meaning and setting.takes
        assert setting.check(setting.default) == setting.default
    for key, value in engine.tuned_settings.items():
        assert key in space, key
        assert space[key].check(value) == value
        assert value != space[key].default, f"{key}: a tuned 'change' to its default"


@pytest.mark.parametrize("name", list(REGISTRY))
def test_bad_settings_are_value_errors(name: str) -> None:
    """An unknown setting, a value out of range or of another type, and a caller's profile
    named like a built-in one are `ValueError`s that name the setting and the value."""
    engine = engines.get(name)
    kwargs = {"t_end": T_END, "dt": DT}
    with pytest.raises(ValueError, match=rf"setting nosuch is not a setting of {name}"):
        engine.run_spec(SCENARIO, profile="mine", settings={"nosuch": 1}, **kwargs)
    setting = next(iter(engine.settings_space.values()))
    wrong = "text" if setting.kind is not str else 1.5
    with pytest.raises(ValueError, match=rf"setting {setting.name} must be .*, got {wrong!r}"):
        engine.run_spec(SCENARIO, profile="mine", settings={setting.name: wrong}, **kwargs)
    if setting.high is not None:
        high = setting.high * 2 + 1
        with pytest.raises(ValueError, match=rf"setting {setting.name} must be .* in \["):
            engine.run_spec(SCENARIO, profile="mine", settings={setting.name: high}, **kwargs)
    for profile in ("tuned", "my profile", ""):
        with pytest.raises(ValueError, match=r"^profile must"):
            engine.run_spec(SCENARIO, profile=profile, settings={}, **kwargs)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_chunked_thinned_run_is_the_one_shot_run(name: str) -> None:
    """The same with every 3rd step kept, chunks ending off the record grid (the run
    resumes at its last recorded step, past the time asked)."""
    mode = _engine(name).default_friction
    one = _run(name, mode, "tuned", record_every=3)
    _assert_same_run(one, _chunked(name, mode, "tuned", record_every=3))


@pytest.mark.parametrize("name", list(REGISTRY))
def test_run_advance_checks_and_closes(name: str) -> None:
    """`Run.advance` refuses a bad t_end (like `simulate`), takes no step when the run is
    there already, and a closed run refuses to go on."""
    engine = _engine(name)
    run = engine.start(SCENARIO, dt=DT)
    with run:
        first = run.advance(0.2 * T_END)
        for bad in (0.0, -1.0, float("nan"), float("inf")):
            with pytest.raises(ValueError, match="t_end must be"):
                run.advance(bad)
        again = run.advance(0.1 * T_END)
        np.testing.assert_array_equal(again.x, first.x)
        planned = engine.run_spec(SCENARIO, t_end=0.2 * T_END, dt=DT).steps
        assert again.run.steps == first.run.steps == planned
    with pytest.raises(RuntimeError, match="closed"):
        run.advance(T_END)
    with pytest.raises(ValueError, match="dt must be in"):
        engine.start(SCENARIO, dt=0.0)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_bad_input_is_a_value_error(name: str) -> None:
    """`Engine.simulate` checks its arguments once for every adapter (`Engine.run_spec`)."""
    engine = _engine(name)
    too_coarse = SCENARIO.period_n / 10
    for kwargs, match in (
        ({"dt": too_coarse}, "dt must be in"),
        ({"dt": 0.0}, "dt must be in"),
        ({"t_end": 0.0}, "t_end must be"),
        ({"t_end": -1.0}, "t_end must be"),
        ({"t_end": float("nan")}, "t_end must be"),
        ({"friction": "no-such-mode"}, "friction must be one of"),
        ({"profile": "no-such-profile"}, "profile must be one of"),
        ({"record_every": 0}, "record_every must be"),
        ({"record_every": 1.5}, "record_every must be"),
    ):
        args: dict[str, object] = {"t_end": T_END, "dt": DT, **kwargs}
        with pytest.raises(ValueError, match=match):
            engine.simulate(SCENARIO, **args)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", list(REGISTRY))
def test_undeclared_friction_modes_raise(name: str) -> None:
    """A mode the capabilities do not declare is refused, naming the ones they do (the
    declared ones all run: every case above)."""
    engine = _engine(name)
    undeclared = [m for m in FRICTION_MODES if m not in engine.capabilities.friction_modes]
    for mode in undeclared:
        with pytest.raises(ValueError, match="friction must be one of") as info:
            engine.simulate(SCENARIO, t_end=T_END, dt=DT, friction=mode)
        assert str(list(engine.capabilities.friction_modes)) in str(info.value)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_run_spec_is_the_validated_run(name: str) -> None:
    """`Engine.run_spec` is what `simulate` hands the adapter: defaults filled in (the
    default friction, relative rest on the plate), dt checked against `Engine.max_dt`."""
    engine = _engine(name)
    spec = engine.run_spec(SCENARIO, t_end=T_END, dt=DT)
    assert (spec.friction, spec.profile, spec.record_every) == (
        engine.default_friction,
        "tuned",
        1,
    )
    assert (spec.x0, spec.v0) == SCENARIO.initial_state()
    assert spec.steps == round(T_END / DT)
    dt_max = engine.max_dt(SCENARIO)
    assert dt_max == SCENARIO.period_n / engines.base.MIN_STEPS_PER_NATURAL_PERIOD
    assert engine.run_spec(SCENARIO, t_end=T_END, dt=dt_max).dt == dt_max
    with pytest.raises(ValueError, match=r"dt must be in \(0, "):
        engine.run_spec(SCENARIO, t_end=T_END, dt=dt_max * (1 + 1e-12))
    with pytest.raises(TypeError):
        engine.run_spec(SCENARIO, T_END, DT)  # type: ignore[misc]  # keyword-only


#: The variants that time their bare engine (`Engine.bare_steps_per_second`); Drake's
#: and Simbody's cost is their error-controlled integrator's, not the adapter's, MJX's
#: its compiled scan's and MuJoCo Warp's its kernel launches' (timed per world by
#: `MujocoWarp.world_steps_per_second`; the engine benchmark's 20-period runs would take
#: minutes each), so they have none.
BARE_BENCHMARKS = {
    "mujoco-joint",
    "mujoco-contact",
    "pymunk",
    "pybullet",
    "dart",
    "box2d",
    "physx",
    "newton",
}


@pytest.mark.parametrize("name", list(REGISTRY))
def test_bare_benchmark_hook(name: str) -> None:
    """The bench hook times the bare loop of the adapter's model (a short run: only that
    it runs and gives a rate); an adapter without one says so and refuses."""
    engine = _engine(name)
    assert engine.has_bare_benchmark == (name in BARE_BENCHMARKS)
    if not engine.has_bare_benchmark:
        with pytest.raises(NotImplementedError, match="has no bare benchmark"):
            engine.bare_steps_per_second(SCENARIO, t_end=20 * DT, dt=DT)
        return
    for mode in ("kinetic", "switch"):
        for profile in PROFILES:
            rate = engine.bare_steps_per_second(
                SCENARIO, t_end=20 * DT, dt=DT, friction=mode, profile=profile
            )
            assert np.isfinite(rate) and rate > 0, (mode, profile)
    with pytest.raises(ValueError, match="dt must be in"):
        engine.bare_steps_per_second(SCENARIO, t_end=T_END, dt=SCENARIO.period_n)


def test_reversal_case_tells_the_laws_apart() -> None:
    """The adapters' reversal case (`engine_cases.REVERSAL`) is one where the paper's law
    and "mu_s at every stop" differ: at each of its reversals the friction a stick would
    need, |m x_b'' + k x|, lies between F_k and F_s (0.74 and 0.70 F_s, eta = 0.5)."""
    needs = reversal_needs(REVERSAL)
    assert len(needs) == 2
    assert np.all((REVERSAL.eta < needs) & (needs < 1)), needs


def test_registry_has_the_issue_variants() -> None:
    assert {
        "mujoco-joint",
        "mujoco-contact",
        "pymunk",
        "drake-continuous",
        "drake-discrete",
        "pybullet",
        "dart",
        "box2d",
        "physx",
        "mjx",
        "simbody-hc",
        "simbody-ecf",
        "newton",
        "mujoco-warp",
    } <= set(REGISTRY)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_default_friction_is_the_closest_to_the_papers_law(name: str) -> None:
    """Without ``friction`` an engine runs its own static/kinetic law where it has one,
    else the emulated switch; the run says which."""
    engine = _engine(name)
    modes = engine.capabilities.friction_modes
    expected = "native" if "native" in modes else "switch" if "switch" in modes else modes[0]
    assert engine.default_friction == expected
    assert ("native" in modes) == engine.capabilities.native_static_kinetic
    traj = engine.simulate(SCENARIO, t_end=20 * DT, dt=DT)
    assert traj.ok and traj.run.friction == expected


def test_unknown_engine_lists_the_valid_names() -> None:
    with pytest.raises(ValueError, match="engine must be one of") as info:
        engines.get("no-such-engine")
    for name in REGISTRY:
        assert name in str(info.value)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_missing_package_reads_unavailable(name: str) -> None:
    """`available()` looks the package up without importing it; one that is not installed
    is unavailable, and the registry tests skip it with the reason (see `_engine`)."""
    absent = type(
        "Absent",
        (type(REGISTRY[name]),),
        {"package": "stickslip_absent_engine", "distribution": "stickslip-absent-engine"},
    )()
    assert not absent.available()
    assert absent.version == "not installed"


@pytest.mark.parametrize("name", list(REGISTRY))
def test_only_an_engine_with_a_batch_stepper_batches(name: str) -> None:
    """`Engine.batched` is whether the adapter steps runs together (MJX's and MuJoCo
    Warp's `_start_batch`); the others refuse a batch before they build anything
    (tests/test_mjx_batch.py and tests/test_mjwarp_batch.py run the batches)."""
    engine = REGISTRY[name]
    assert engine.batched == (name in ("mjx", "mujoco-warp"))
    if not engine.batched:
        with pytest.raises(NotImplementedError, match="has no batched runs"):
            engine.start_batch([(SCENARIO, None, None)], dt=DT)
