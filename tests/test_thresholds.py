"""``--fail-on`` threshold files: checked before anything runs, so a typo cannot pass a gate."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from compare.cli import app
from compare.suite.report import ERROR_METRIC
from compare.suite.run import plan
from compare.suite.suite_file import parse_suite
from compare.suite.thresholds import (
    METRICS,
    ThresholdError,
    check_plan,
    load_thresholds,
    violations,
)

#: Two scenarios: "a" runs only the switch, "b" also the kinetic mode, both on pymunk.
SUITE = parse_suite(
    {
        "defaults": {"engines": ["pymunk"], "profiles": ["tuned"], "dt": [1e-4]},
        "scenario": [
            {"name": "a", "alpha": 3.0, "Omega": 0.4, "eta": 0.5, "frictions": ["switch"]},
            {
                "name": "b",
                "alpha": 2.0,
                "Omega": 2.0,
                "eta": 0.5,
                "frictions": ["switch", "kinetic"],
            },
        ],
    },
    source="test",
)
RUNS = [(spec.name, run) for spec in SUITE.scenarios for run in plan(spec, ["pymunk"])]


def write(tmp_path: Path, text: str, name: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def checks(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "t.toml"
    path.write_text(f'[[check]]\nmetric = "max_abs_err_xs"\nmax = 0.01\n{body}\n')
    return path


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('engines = ["pymnuk"]', "'engines' must name engine variants this suite runs (pymunk)"),
        ('frictions = ["swich"]', "'frictions' must name friction modes this suite runs (switch,"),
        ('scenarios = ["nosuch"]', "'scenarios' must name scenarios this suite runs (a, b)"),
        ('profiles = ["default"]', "'profiles' must name profiles this suite runs (tuned)"),
        (
            'scenarios = ["a"]\nfrictions = ["kinetic"]',
            "its filters together select no planned run",
        ),
    ],
)
def test_a_filter_that_selects_nothing_is_refused_before_the_run(
    tmp_path: Path, body: str, message: str
) -> None:
    loaded = load_thresholds(checks(tmp_path, body))
    with pytest.raises(ThresholdError, match=re.escape(message)) as caught:
        check_plan(loaded, RUNS)
    assert "check #1: " in str(caught.value)


def test_a_filter_that_selects_runs_is_accepted(tmp_path: Path) -> None:
    loaded = load_thresholds(checks(tmp_path, 'scenarios = ["b"]\nfrictions = ["kinetic"]'))
    check_plan(loaded, RUNS)  # raises nothing
    assert loaded[0].filters == {"scenario": ("b",), "friction": ("kinetic",)}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('metric = "max_abs_err"\nmax = 1', "field 'metric' must be a numeric result column"),
        ('metric = "regime_run"\nmax = 1', "got 'regime_run'"),  # a text column
        ('metric = "creep_max_xs"\nmin = 1\nmax = 0', "'min' must not exceed 'max'"),
    ],
)
def test_bad_checks_are_refused_when_the_file_is_read(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "t.toml"
    path.write_text(f"[[check]]\n{text}\n")
    with pytest.raises(ThresholdError, match=message):
        load_thresholds(path)


def test_every_numeric_metric_can_be_bounded() -> None:
    assert "max_abs_err_xs" in METRICS and "wall_time" in METRICS
    assert "regime_run" not in METRICS and "status" not in METRICS


def results_frame() -> pd.DataFrame:
    """Two rows as the runner writes them: one ok run, one failed run."""
    base = {"scenario": "s", "variant": "pymunk", "profile": "tuned", "dt": 1e-4}
    return pd.DataFrame([
        {**base, "friction": "switch", "status": "ok", "message": "", ERROR_METRIC: 0.02},
        {**base, "friction": "kinetic", "status": "failed", "message": "diverged",
         ERROR_METRIC: math.nan},
    ])  # fmt: skip


def test_thresholds_flag_exceeded_bounds_and_failed_runs(tmp_path: Path) -> None:
    path = write(tmp_path, f'[[check]]\nmetric = "{ERROR_METRIC}"\nmax = 0.01\n', "t.toml")
    found = violations(load_thresholds(path), results_frame())
    assert len(found) == 2
    assert "switch" in found[0] and "0.02" in found[0]
    assert "failed (diverged)" in found[1]
    lenient = write(
        tmp_path,
        f'[[check]]\nmetric = "{ERROR_METRIC}"\nmax = 0.05\nfrictions = ["switch"]\n',
        "l.toml",
    )
    assert violations(load_thresholds(lenient), results_frame()) == []


def test_bad_threshold_files(tmp_path: Path) -> None:
    with pytest.raises(ThresholdError, match="give a bound"):
        load_thresholds(write(tmp_path, '[[check]]\nmetric = "rms_err_xs"\n', "t.toml"))
    with pytest.raises(ThresholdError, match="unknown field 'maximum'"):
        load_thresholds(write(tmp_path, '[[check]]\nmetric = "x"\nmaximum = 1\n', "t.toml"))


def test_fail_on_with_a_typo_exits_2_before_any_run(tmp_path: Path) -> None:
    suite = write(
        tmp_path,
        '[defaults]\nengines = ["pymunk"]\ndt = [1e-4]\nperiods = 1\n'
        '[[scenario]]\nname = "a"\nalpha = 3.0\nOmega = 0.4\neta = 0.5\n',
        "suite.toml",
    )
    gate = checks(tmp_path, 'engines = ["pymnuk"]')
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["suite", "--suite", str(suite), "--fail-on", str(gate), "--out", str(out)]
    )
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and "'pymnuk'" in result.stderr
    assert not (out / "results.parquet").exists()  # refused before anything ran
