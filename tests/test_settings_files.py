"""Settings files: a user's own settings, read, checked and run as a profile of their own
(``--settings``, a suite's ``settings``), and `stickslip settings ENGINE`."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from compare.cli import app
from compare.engine_runs import EngineRun, expand
from compare.files import InputError
from compare.settings_file import format_settings, load_settings
from compare.suite.suite_file import load_suite
from engines import REGISTRY
from engines.pymunk_adapter import TUNED_SETTINGS
from reference import Scenario

SCENARIO = Scenario.from_dimensionless(alpha=3.0, Omega=0.5, eta=2 / 3)
#: A short compare: 2 plate periods of the stick-slip case on pymunk (~10k steps a run).
COMPARE = ("compare", "--alpha", "3", "--omega", "0.5", "--eta", "0.6666666666666666",
           "--periods", "2", "--engines", "pymunk", "--workers", "1")  # fmt: skip


def _file(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.stdout, result.stderr


def test_a_settings_file_is_a_profile_named_after_it(tmp_path: Path) -> None:
    """Each table's settings as given (the rest keep the defaults), dt apart, the profile
    named after the file; its runs are the variant's in each mode, at the file's dt."""
    profile = load_settings(_file(tmp_path, "my-gripper.toml", """
        [pymunk]
        dt = 2e-5
        iterations = 20
        collision_slop = 1
        [example-euler]
        integrator = "explicit"
    """))  # fmt: skip
    assert profile.name == "my-gripper"
    assert dict(profile.settings["pymunk"]) == {"iterations": 20, "collision_slop": 1.0}
    assert isinstance(profile.settings["pymunk"]["collision_slop"], float)
    assert dict(profile.dts) == {"pymunk": 2e-5}
    runs = profile.runs("pymunk", ["switch", "kinetic"], [1e-5, 3e-5])
    assert runs == [EngineRun("pymunk", "switch", "my-gripper", 2e-5),
                    EngineRun("pymunk", "kinetic", "my-gripper", 2e-5)]  # fmt: skip
    assert runs[0].settings_point == {"iterations": 20, "collision_slop": 1.0}
    steps = [r.dt for r in profile.runs("example-euler", ["switch"], [1e-5, 3e-5])]
    assert steps == [1e-5, 3e-5]  # no dt in the file: the run's
    assert profile.runs("dart", ["switch"], [1e-5]) == []


def test_format_settings_reads_back_to_the_same_values(tmp_path: Path) -> None:
    settings = {"pymunk": {"iterations": 7, "collision_slop": 1.0000000000000002e-9,
                           "position_readout": "solved"}}  # fmt: skip
    text = format_settings(settings, {"pymunk": 1.0000001e-5}, comment="made by a test\nline 2")
    assert text.startswith("# made by a test\n# line 2\n\n[pymunk]\n")
    back = load_settings(_file(tmp_path, "round.toml", text))
    assert dict(back.settings["pymunk"]) == settings["pymunk"]
    assert back.dts["pymunk"] == 1.0000001e-5


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("a.toml", "[nosuch]\nx = 1\n", r"a.toml: \[nosuch\]: engine must be one of"),
        ("a.toml", "[pymunk]\nnosuch = 1\n",
         r"a.toml: \[pymunk\]: setting nosuch is not a setting of pymunk, which has "
         r"\['iterations'"),
        ("a.toml", "[pymunk]\niterations = 0\n",
         r"setting iterations must be an integer in \[1, 200\], got 0"),
        ("a.toml", "[pymunk]\niterations = 2.5\n", r"must be an integer .*, got 2.5"),
        ("a.toml", '[pymunk]\nposition_readout = "x"\n',
         r"must be one of \['body', 'solved'\], got 'x'"),
        ("a.toml", "[pymunk]\ndt = -1\n", r"\[pymunk\]: dt must be a step > 0 s, got -1"),
        ("a.toml", "pymunk = 3\n", r"\[pymunk\] must be a table of settings, got 3"),
        ("a.toml", "", r"a.toml: no engine table"),
        ("a.toml", "[pymunk\n", r"a.toml: not valid TOML"),
        ("tuned.toml", "[pymunk]\n", r"the file's name 'tuned' names its profile: profile "
         r"must not be a built-in"),
        ("my file.toml", "[pymunk]\n", r"names its profile: profile must be 1 to 40 letters"),
    ],
)  # fmt: skip
def test_bad_settings_files_are_named_errors(
    tmp_path: Path, name: str, text: str, message: str
) -> None:
    with pytest.raises(InputError, match=message) as caught:
        load_settings(_file(tmp_path, name, text))
    assert caught.value.field == "settings"


def test_expand_runs_the_users_profiles_after_the_built_in_ones(tmp_path: Path) -> None:
    mine = load_settings(_file(tmp_path, "mine.toml", "[pymunk]\niterations = 3\n"))
    runs, _ = expand(["pymunk"], frictions=["switch"], dts=[1e-5], settings=[mine])
    assert [r.profile for r in runs] == ["default", "tuned", "mine"]
    only, _ = expand(["pymunk"], frictions=["switch"], profiles=["mine"], dts=[1e-5],
                     settings=[mine])  # fmt: skip
    assert [r.profile for r in only] == ["mine"]
    tuned, _ = expand(["pymunk"], frictions=["switch"], profiles=["tuned"], dts=[1e-5],
                      settings=[mine])  # fmt: skip
    assert [r.profile for r in tuned] == ["tuned"]
    with pytest.raises(InputError, match=r"profile must be one of \['default', 'tuned', 'mine'\]"):
        expand(["pymunk"], profiles=["nosuch"], dts=[1e-5], settings=[mine])
    with pytest.raises(InputError, match="settings lists 'mine' twice"):
        expand(["pymunk"], dts=[1e-5], settings=[mine, mine])


def test_compare_with_settings_runs_a_third_profile(tmp_path: Path) -> None:
    """``compare --settings tuned-again.toml``: the file's runs are rows of profile
    "tuned-again"; holding pymunk's tuned changes, they are the tuned rows' numbers
    exactly (the same trajectory: the engine is built from the settings alone)."""
    again = format_settings({"pymunk": TUNED_SETTINGS}, {})
    path = _file(tmp_path, "tuned-again.toml", again)
    out = tmp_path / "out"
    code, _, stderr = invoke(*COMPARE, "--settings", str(path), "--out", str(out))
    assert code == 0, stderr
    rows = pd.read_parquet(out / "results.parquet")
    assert list(dict.fromkeys(rows["profile"])) == ["default", "tuned", "tuned-again"]
    metrics = ["max_abs_err_xs", "rms_err_xs", "creep_max_xs", "run_events"]
    tuned = rows[rows["profile"] == "tuned"].set_index("friction")[metrics]
    mine = rows[rows["profile"] == "tuned-again"].set_index("friction")[metrics]
    pd.testing.assert_frame_equal(mine, tuned)
    assert not np.allclose(rows[rows["profile"] == "default"]["max_abs_err_xs"],
                           tuned["max_abs_err_xs"])  # fmt: skip
    assert "tuned-again" in (out / "report.html").read_text()


def test_a_suites_settings_field_and_its_profile_filter(tmp_path: Path) -> None:
    """A suite's ``settings`` (relative to the suite file) and a scenario's ``profiles``
    filter naming the file's profile; a second file of the same name is refused."""
    folder = tmp_path / "suites"
    folder.mkdir()
    _file(folder, "slack.toml", "[pymunk]\ndt = 5e-5\niterations = 1\n")
    suite = load_suite(_file(folder, "s.toml", """
        settings = "slack.toml"
        [[scenario]]
        name = "a"
        alpha = 3.0
        Omega = 0.5
        eta = 0.5
        periods = 1
        engines = ["pymunk"]
        frictions = ["switch"]
        profiles = ["slack"]
    """))  # fmt: skip
    assert [p.name for p in suite.settings] == ["slack"]
    out = tmp_path / "out"
    code, _, stderr = invoke("suite", "--suite", str(folder / "s.toml"), "--out", str(out),
                             "--workers", "1")  # fmt: skip
    assert code == 0, stderr
    rows = pd.read_parquet(out / "results.parquet")
    assert rows[["profile", "dt"]].values.tolist() == [["slack", 5e-5]]
    other = _file(tmp_path, "slack.toml", "[pymunk]\niterations = 2\n")
    code, _, stderr = invoke("suite", "--suite", str(folder / "s.toml"), "--settings",
                             str(other), "--out", str(tmp_path / "o2"))  # fmt: skip
    assert code == 2
    assert stderr == (
        "stickslip: error: --settings: two settings files name the profile 'slack' (rename one)\n"
    )


def test_settings_prints_a_settings_file_to_start_from(tmp_path: Path) -> None:
    """`stickslip settings pymunk` is a settings file of every setting at its default,
    each under a comment of what it takes and the tuned value: read back, it is the
    default point exactly."""
    code, out, _ = invoke("settings", "pymunk")
    assert code == 0
    assert "# position_readout: one of ['body', 'solved']. The position reported" in out
    assert 'Tuned: "solved".\nposition_readout = "body"\n' in out
    back = load_settings(_file(tmp_path, "start.toml", out))
    assert dict(back.settings["pymunk"]) == REGISTRY["pymunk"].profile_settings("default")
    code, _, err = invoke("settings", "nosuch")
    assert code == 2
    assert err.startswith("stickslip: error: ENGINE: engine must be one of [")


def test_sweep_with_settings_runs_the_files_profile(tmp_path: Path) -> None:
    """``sweep --settings tuned-again.toml`` (pymunk's tuned changes, and a table for an
    engine not run): beside ``--profile tuned`` its rows are the tuned rows' regimes state
    by state (the same engine runs), sweep.json records the file's settings, and without
    ``--profile`` the file's profile runs alone; the table not run is a note; a resume
    after the file changed is refused."""
    again = format_settings({"pymunk": TUNED_SETTINGS, "box2d": {}}, {})
    path = _file(tmp_path, "tuned-again.toml", again)
    grid = ("sweep", "--eta", "0.85", "--omega", "0.5:1.5:2", "--alpha", "0.5:4:2",
            "--engines", "pymunk", "--periods", "10", "--states", "rest", "--workers", "1",
            "--settings", str(path))  # fmt: skip
    code, _, stderr = invoke(*grid, "--profile", "tuned", "--out", str(tmp_path / "both"))
    assert code == 0, stderr
    assert "[box2d] is not run" in stderr
    rows = pd.read_parquet(tmp_path / "both" / "cells")
    columns = ["i_omega", "i_alpha", "regime", "period_multiple", "settled_after", "periods_run"]
    tuned = rows[rows["profile"] == "tuned"][columns].reset_index(drop=True)
    mine = rows[rows["profile"] == "tuned-again"][columns].reset_index(drop=True)
    assert len(tuned) == 4
    pd.testing.assert_frame_equal(mine, tuned)
    spec = json.loads((tmp_path / "both" / "sweep.json").read_text())
    recorded = {e["profile"]: e["settings"] for e in spec["engines"]}
    assert recorded["tuned"] is None
    assert dict(recorded["tuned-again"]) == pytest.approx(TUNED_SETTINGS)
    code, _, stderr = invoke(*grid, "--out", str(tmp_path / "alone"))
    assert code == 0, stderr
    alone = pd.read_parquet(tmp_path / "alone" / "cells")
    assert set(alone["profile"].dropna()) - {""} == {"tuned-again"}
    path.write_text(format_settings({"pymunk": {}}, {}))  # the file changed: defaults
    code, _, stderr = invoke(*grid, "--resume", "--out", str(tmp_path / "alone"))
    assert code == 2 and "differs in engines" in stderr, stderr
