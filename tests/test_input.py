"""A user's own numbers: SI-first scenarios, reused output directories, costs said up front
and the shipped thresholds example, through the library and the real command line."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from importlib import resources
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from compare.cli import app
from compare.cli.commands import LEFT_OUT_OF_COMPARE
from compare.cost import (
    ADAPTIVE,
    SECONDS_PER_SIMULATED_SECOND,
    START_SECONDS,
    STEPS_PER_SECOND,
    estimate_seconds,
)
from compare.engine_runs import EngineRun, installed_engines
from compare.files import OutputError, prepare_outputs, remove_outputs
from compare.suite.run import plan, run_suite
from compare.suite.suite_file import (
    Suite,
    SuiteError,
    default_suite_path,
    load_suite,
    parse_suite,
)
from compare.suite.thresholds import check_plan, load_thresholds, violations
from engines import BUILT_IN, PROFILES, REGISTRY
from reference import Scenario

#: The default suite's stick-slip case (alpha = 3, Omega = 0.4, eta = 2/3 on the wiper
#: blade), and the same system in SI units: A = alpha x_s [m], f = Omega omega / 2 pi
#: [Hz], mu_k = eta mu_s.
GROUPS = Scenario.from_dimensionless(alpha=3.0, Omega=0.4, eta=2 / 3)
SI = {
    "amplitude": GROUPS.amplitude,
    "frequency": GROUPS.omega_b / (2 * math.pi),
    "mu_k": GROUPS.mu_k,
}
SI_FLAGS = ["--amplitude", repr(SI["amplitude"]), "--frequency", repr(SI["frequency"]),
            "--mu-k", repr(SI["mu_k"])]  # fmt: skip
GROUP_FLAGS = ["--alpha", "3", "--omega", "0.4", "--eta", repr(2 / 3)]


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.stdout, result.stderr


def one_line_error(code: int, stderr: str) -> str:
    """The single stderr line of a bad-input exit (status 2)."""
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1, stderr
    assert lines[0].startswith("stickslip: error: ")
    return lines[0]


# --- SI-first input ----------------------------------------------------------------------


def suite_of(**fields: object) -> Suite:
    return parse_suite({"scenario": [{"name": "s", **fields}]}, source="mine.toml")


def test_si_fields_give_the_scenario_of_the_groups() -> None:
    si = suite_of(**SI).scenarios[0].scenario
    groups = suite_of(alpha=3.0, Omega=0.4, eta=2 / 3).scenarios[0].scenario
    for name in ("mass", "stiffness", "mu_s", "mu_k", "load", "amplitude", "omega_b"):
        assert getattr(si, name) == pytest.approx(getattr(groups, name), rel=1e-14), name
    assert si.alpha == pytest.approx(3.0, rel=1e-14)
    assert si.Omega == pytest.approx(0.4, rel=1e-14)


def test_each_quantity_can_be_given_either_way() -> None:
    """One way per quantity, but the three quantities are independent of each other."""
    own = {"mass": 2e-3, "stiffness": 500.0, "mu_s": 0.8, "load": 1.5}
    s = suite_of(**own, amplitude=0.01, Omega=0.05, eta=0.5).scenarios[0].scenario
    x_s = 0.8 * (2e-3 * s.gravity + 1.5) / 500.0
    assert s.x_s == pytest.approx(x_s, rel=1e-14)
    assert s.alpha == pytest.approx(0.01 / x_s, rel=1e-14)
    assert s.omega_b == pytest.approx(0.05 * math.sqrt(500.0 / 2e-3), rel=1e-14)
    assert s.mu_k == pytest.approx(0.4, rel=1e-14)


@pytest.mark.parametrize(
    ("fields", "expected"),
    [
        ({**SI, "alpha": 3.0}, ["field 'amplitude'", "field 'alpha'", "both"]),
        ({**SI, "Omega": 0.4}, ["field 'frequency'", "field 'Omega'", "both"]),
        ({**SI, "eta": 0.5}, ["field 'mu_k'", "field 'eta'", "both"]),
        ({"frequency": 40.0, "mu_k": 0.4}, ["field 'amplitude' or field 'alpha' is required"]),
        ({**SI, "frequency": 0.0}, ["field 'frequency' must be > 0 Hz, got 0.0"]),
        ({**SI, "mu_k": 0.7}, ["field 'mu_k' must be <= mu_s = 0.6, got 0.7"]),
        ({**SI, "amplitude": -1e-3}, ["field 'amplitude' must be >= 0 m, got -0.001"]),
        ({**SI, "load": -1.0}, ["field 'load' = -1 N leaves no positive normal force"]),
    ],
)
def test_suite_file_errors_name_file_scenario_and_fields(
    fields: dict[str, float], expected: list[str]
) -> None:
    with pytest.raises(SuiteError) as err:
        suite_of(**fields)
    message = str(err.value)
    assert message.startswith("mine.toml: scenario #1 's': ") and "\n" not in message
    for part in expected:
        assert part in message


def test_compare_in_si_units_is_the_run_of_the_groups(tmp_path: Path) -> None:
    """The same system given in SI units and by the paper's groups: the same results rows
    (to rounding: the two ways differ in the last bits of A and omega_b)."""
    common = ["--periods", "1", "--dt", "1e-4", "--engines", "pymunk"]
    frames = []
    for way, flags in (("si", SI_FLAGS), ("groups", GROUP_FLAGS)):
        code, _, stderr = invoke("compare", *flags, *common, "--out", str(tmp_path / way))
        assert code == 0, stderr
        frames.append(pd.read_parquet(tmp_path / way / "results.parquet"))
    si, groups = frames
    assert len(si) == len(groups) == 3 * len(PROFILES)  # pymunk's modes x profiles
    timing = {"wall_time", "reference_wall_time"}
    for column in si.columns.difference(list(timing)):
        if pd.api.types.is_numeric_dtype(si[column]):
            pd.testing.assert_series_equal(si[column], groups[column], rtol=1e-9, atol=1e-12)
        else:
            assert si[column].equals(groups[column]), column
    assert si["frequency"].iloc[0] == pytest.approx(SI["frequency"], rel=1e-14)


def test_solve_prints_the_same_events_either_way() -> None:
    code_si, si, err_si = invoke("solve", *SI_FLAGS, "--periods", "2")
    code_groups, groups, _ = invoke("solve", *GROUP_FLAGS, "--periods", "2")
    assert code_si == code_groups == 0, err_si
    assert si == groups
    assert "slip" in si and "stick" in si


@pytest.mark.parametrize(
    ("extra", "flags"),
    [
        (["--alpha", "3"], ["--amplitude", "--alpha"]),
        (["--omega", "0.4"], ["--frequency", "--omega"]),
        (["--eta", "0.5"], ["--mu-k", "--eta"]),
    ],
)
@pytest.mark.parametrize("command", ["compare", "solve"])
def test_both_ways_of_one_quantity_is_one_line_naming_both_flags(
    tmp_path: Path, command: str, extra: list[str], flags: list[str]
) -> None:
    code, _, stderr = invoke(command, *SI_FLAGS, *extra, "--out", str(tmp_path / "o"))
    line = one_line_error(code, stderr)
    assert all(flag in line for flag in flags) and "both give" in line
    assert not (tmp_path / "o").exists()


def test_a_missing_quantity_is_one_line_naming_its_flags() -> None:
    code, _, stderr = invoke("solve", "--amplitude", "1e-3", "--frequency", "40")
    assert "--mu-k or --eta is required" in one_line_error(code, stderr)


def test_command_line_errors_name_the_flag_expected_and_actual() -> None:
    code, _, stderr = invoke("solve", *SI_FLAGS[:4], "--mu-k", "0.9")
    assert "--mu-k must be <= mu_s = 0.6, got 0.9" in one_line_error(code, stderr)
    code, _, stderr = invoke("solve", *GROUP_FLAGS, "--mass", "-1")
    assert "--mass must be > 0 kg, got -1.0" in one_line_error(code, stderr)


# --- --force --------------------------------------------------------------------------------


def test_force_removes_only_the_named_outputs_and_their_temporaries(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "cells" / "source=x").mkdir(parents=True)
    named = [out / "results.parquet", out / "cells" / "source=x" / "a.parquet"]
    leftovers = [out / ".results.parquet.tmp", out / ".results.parquet.0f3a.partial"]
    for path in (*named, *leftovers, out / "notes.txt", out / "results.parquet.bak"):
        path.write_text("x")
    with pytest.raises(OutputError, match=r"results.parquet already exists; .* --force"):
        prepare_outputs(out, named)
    prepare_outputs(out, named, force=True)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "results.parquet.bak"]


def test_force_keeps_a_directory_that_holds_other_files(tmp_path: Path) -> None:
    rows = tmp_path / "cells" / "source=x"
    rows.mkdir(parents=True)
    (rows / "a.parquet").write_text("x")
    (rows / "mine.txt").write_text("x")
    remove_outputs([rows / "a.parquet"], within=tmp_path)
    assert [p.name for p in rows.iterdir()] == ["mine.txt"]
    (rows / "mine.txt").unlink()
    (rows / "b.parquet").mkdir()  # a directory where an output file belongs
    with pytest.raises(OutputError, match="cannot remove the earlier output"):
        remove_outputs([rows / "b.parquet"], within=tmp_path)


def test_a_used_directory_named_like_the_flag_is_named_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An output directory whose name begins with "out" stays whole in the message (the
    command line prefixes --out to a message that begins with the field's name)."""
    monkeypatch.chdir(tmp_path)
    Path("outputs").mkdir()
    Path("outputs/reference.png").write_bytes(b"mine")
    code, _, stderr = invoke("solve", *GROUP_FLAGS, "--out", "outputs")
    assert "--out: the output outputs/reference.png already exists" in one_line_error(code, stderr)


def test_solve_force_replaces_its_outputs_and_keeps_the_users(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "reference.png").write_bytes(b"old")
    code, _, stderr = invoke("solve", *GROUP_FLAGS, "--out", str(tmp_path))
    assert "--force" in one_line_error(code, stderr)
    code, _, stderr = invoke("solve", *GROUP_FLAGS, "--out", str(tmp_path), "--force")
    assert code == 0, stderr
    assert (tmp_path / "reference.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "reference.rrd").stat().st_size > 0
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_suite_force_replaces_its_outputs_and_keeps_the_users(tmp_path: Path) -> None:
    def tiny(periods: int) -> Suite:
        return parse_suite(
            {"defaults": {"dt": [1e-4], "engines": ["pymunk"], "frictions": ["switch"],
                          "profiles": ["tuned"]},
             "scenario": [{"name": "ss", **SI, "periods": periods}]},
            source="tiny",
        )  # fmt: skip

    run_suite(tiny(1), tmp_path)
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="--force"):
        run_suite(tiny(2), tmp_path)
    done = run_suite(tiny(2), tmp_path, force=True)
    rows = pd.read_parquet(tmp_path / "results.parquet")
    assert list(rows["periods"]) == [2.0] == list(done.results["periods"])
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "notes.txt", "report.html", "results.parquet", "ss.rrd"
    ]  # fmt: skip


def test_compare_force_replaces_its_outputs_and_keeps_the_users(tmp_path: Path) -> None:
    run = ["compare", *SI_FLAGS, "--dt", "1e-4", "--engines", "pymunk", "--out", str(tmp_path)]
    code, _, stderr = invoke(*run, "--periods", "0.5")
    assert code == 0, stderr
    (tmp_path / "notes.txt").write_text("mine")
    code, _, stderr = invoke(*run, "--periods", "1")
    assert "--force" in one_line_error(code, stderr)
    code, _, stderr = invoke(*run, "--periods", "1", "--force")
    assert code == 0, stderr
    assert set(pd.read_parquet(tmp_path / "results.parquet")["periods"]) == {1.0}
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_sweep_force_replaces_the_earlier_sweep_and_says_its_cost(tmp_path: Path) -> None:
    sweep = ["sweep", "--eta", "0.5", "--omega", "1.5:2:2", "--alpha", "2:3:2", "--periods",
             "2", "--states", "rest", "--engines", "pymunk", "--workers", "1", "--out",
             str(tmp_path)]  # fmt: skip
    code, _, stderr = invoke(*sweep)
    assert code == 0, stderr
    assert "note: 4 engine runs, " in stderr and "on 1 worker" in stderr
    (tmp_path / "notes.txt").write_text("mine")
    code, _, stderr = invoke(*sweep, "--log-alpha")
    assert code == 2 and "already holds a sweep" in stderr
    code, _, stderr = invoke(*sweep, "--log-alpha", "--force")
    assert code == 0, stderr
    assert '"log": true' in (tmp_path / "sweep.json").read_text()
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert {p.name for p in tmp_path.iterdir()} == {
        "notes.txt", "sweep.json", "cells", "summary.json", "agreement.png",
        "atlas-reference.png", "atlas-pymunk_switch_tuned_1e-05.png",
    }  # fmt: skip
    code, _, stderr = invoke(*sweep, "--force", "--resume")
    assert "--force" in one_line_error(code, stderr)


# --- costs ---------------------------------------------------------------------------------


def test_every_engine_run_configuration_has_a_measured_cost() -> None:
    """Every built-in one (a plug-in's is counted at UNMEASURED_STEPS_PER_SECOND)."""
    for variant, engine in BUILT_IN.items():
        assert variant in START_SECONDS, variant
        table = SECONDS_PER_SIMULATED_SECOND if variant in ADAPTIVE else STEPS_PER_SECOND
        for friction in engine.capabilities.friction_modes:
            for profile in PROFILES:
                assert (variant, friction, profile) in table, (variant, friction, profile)


#: The measured wall time must be within this factor of the estimate, either way: the
#: rates were measured on 2 cores shared with other work, and one run's time on them
#: varies by up to ~2x with the load (and drake-continuous's by the motion it follows).
FACTOR = 3.0


def test_the_estimate_is_within_a_factor_of_a_real_run() -> None:
    scenario = GROUPS
    plan = [
        (EngineRun(variant, REGISTRY[variant].default_friction, profile, 1e-5), 0.03)
        for variant in ("pymunk", "mujoco-joint", "dart", "pybullet", "drake-discrete")
        for profile in PROFILES
        if REGISTRY[variant].available()
    ]
    if REGISTRY["drake-continuous"].available():  # its cost is per simulated second
        plan.append((EngineRun("drake-continuous", "native", "default", 1e-5), 0.024))
    estimate = estimate_seconds(plan)
    measured = min(_wall(plan, scenario) for _ in range(2))  # best of two: a burst of load
    assert estimate / FACTOR < measured < estimate * FACTOR, (estimate, measured)


def _wall(plan: list[tuple[EngineRun, float]], scenario: Scenario) -> float:
    """Wall seconds of the runs of ``plan`` (each an (EngineRun, t_end) pair), one by one."""
    start = time.perf_counter()
    for run, t_end in plan:
        assert run.simulate(scenario, t_end=t_end).ok
    return time.perf_counter() - start


def test_compare_leaves_the_costliest_engines_out_and_says_so(tmp_path: Path) -> None:
    """drake-continuous (and mjx, mujoco-warp where installed) run only when named: one
    note each."""
    if not REGISTRY["drake-continuous"].available():
        pytest.skip("drake is not installed")
    code, _, stderr = invoke(
        "compare", *SI_FLAGS, "--periods", "0.5", "--dt", "1e-4", "--out", str(tmp_path)
    )
    assert code == 0, stderr
    left_out = [name for name in LEFT_OUT_OF_COMPARE if REGISTRY[name].available()]
    assert "drake-continuous" in left_out
    variants = set(pd.read_parquet(tmp_path / "results.parquet")["variant"])
    for name in left_out:
        notes = [line for line in stderr.splitlines() if f"{name} left out" in line]
        assert len(notes) == 1 and "--engines" in notes[0], stderr
        assert name not in variants
    drake_note = next(line for line in stderr.splitlines() if "drake-continuous left" in line)
    assert " s of compute per" in drake_note
    assert "pymunk" in variants


# --- the shipped thresholds example -----------------------------------------------------


EXAMPLE = Path(str(resources.files("compare.suite") / "thresholds.example.toml"))


def test_thresholds_example_holds_on_a_real_suite_run(tmp_path: Path) -> None:
    """The shipped example on the default suite's accuracy case and its continuous stick,
    run by pymunk (the fastest engine) and box2d (the fastest float32 one) at every step
    of the suite: no bound is broken, and every check that names either selects rows."""
    assert EXAMPLE.is_file()  # package data: compare/suite/*.toml
    checks = load_thresholds(EXAMPLE)
    default = load_suite(default_suite_path())
    picked = tuple(s for s in default.scenarios if s.name in ("native-stick-slip", "stick"))
    suite = Suite("example", "", picked, default.source)
    results = run_suite(suite, tmp_path, engines=["pymunk", "box2d"]).results
    assert violations(checks, results) == []
    for check in checks:
        rows = results
        for column, names in check.filters.items():
            rows = rows[rows[column].isin(names)]
        assert len(rows) > 0 or not {"pymunk", "box2d"} & set(check.filters["variant"]), check


def test_thresholds_example_bounds_simbody_on_a_real_suite_run(tmp_path: Path) -> None:
    """The example's Simbody bound on the runs it selects (tuned, native, the accuracy
    case at the suite's four steps, both variants: ~10 s): none broken, all 8 selected."""
    if not REGISTRY["simbody-hc"].available():
        pytest.skip("opensim is not installed")
    bound = [c for c in load_thresholds(EXAMPLE) if "simbody-hc" in c.filters["variant"]]
    default = load_suite(default_suite_path())
    accuracy = next(s for s in default.scenarios if s.name == "native-stick-slip")
    picked = replace(accuracy, frictions=("native",), profiles=("tuned",))
    suite = Suite("simbody", "", (picked,), default.source)
    results = run_suite(suite, tmp_path, engines=["simbody-hc", "simbody-ecf"]).results
    assert len(bound) == 1 and len(results) == 8 and (results["status"] == "ok").all()
    assert violations(bound, results) == []


def test_thresholds_example_fits_the_default_suite_on_every_engine() -> None:
    """Every name in the example is one the default suite runs on all the engines, and
    every check selects planned runs (`check_plan`, which ``--fail-on`` applies)."""
    named = {name for check in load_thresholds(EXAMPLE) for name in check.filters["variant"]}
    if not all(REGISTRY[name].available() for name in named):
        pytest.skip("the example names engines that are not installed")
    default = load_suite(default_suite_path())
    chosen = installed_engines(None)
    runs = [(spec.name, job) for spec in default.scenarios for job in plan(spec, chosen)]
    check_plan(load_thresholds(EXAMPLE), runs)
