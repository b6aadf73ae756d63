"""Engine plug-ins: a third-party package's adapter, found through its entry point.

The example plug-in (``tests/plugin``, put on the path by ``conftest.py`` as an installed
package would be) is registered, passes the registry's conformance matrix, and runs
through the real CLI (`compare`, `sweep` on Dask) beside the built-in engines; broken
plug-ins are left out with a warning that says why, and the rest of the registry stands.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
from test_engine_registry import CASES

import engines
from engines import REGISTRY

BIN = Path(sys.executable).parent
#: The adapters' stick-slip case (alpha 3, Omega 0.5, eta 2/3), one surface period.
CASE = ("--alpha", "3", "--omega", "0.5", "--eta", "0.6666666666666666", "--periods", "1")


def test_the_example_plug_in_is_registered_through_its_entry_point() -> None:
    engine = engines.get("example-euler")
    assert type(engine).__module__ == "stickslip_example_plugin"  # no stickslip code names it
    assert REGISTRY.plugins == {"example-euler": "stickslip-example-plugin"}
    assert engine.version == "0.1.0" and engine.available()


def test_the_registry_conformance_matrix_runs_on_the_plug_in() -> None:
    ids = {case.id for case in CASES}
    modes = REGISTRY["example-euler"].capabilities.friction_modes
    assert {f"example-euler-{m}-{p}" for m in modes for p in ("default", "tuned")} <= ids


def test_compare_runs_the_plug_in_beside_a_built_in_engine(tmp_path: Path) -> None:
    """Its switch is the paper's law on the same velocity-level step as pymunk's: within
    2e-2 x_s of the exact reference at dt = 1e-5 s (the bar the built-in engines meet),
    with no event missed or spurious."""
    out = tmp_path / "cmp"
    done = subprocess.run(
        [str(BIN / "stickslip"), "compare", *CASE, "--dt", "1e-5",
         "--engines", "example-euler,pymunk", "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = pd.read_parquet(out / "results.parquet")
    mine = rows[(rows["variant"] == "example-euler") & (rows["friction"] == "switch")]
    assert len(mine) == 2 and (mine["status"] == "ok").all()  # both profiles
    assert (mine["max_abs_err_xs"] < 2e-2).all(), mine["max_abs_err_xs"]
    assert (mine["missed_events"] == 0).all() and (mine["spurious_events"] == 0).all()
    assert "example-euler" in (out / "report.html").read_text()


def test_tune_searches_the_plug_ins_declared_settings(tmp_path: Path) -> None:
    """``stickslip tune example-euler``: its one declared setting and dt are searched on
    Dask workers; explicit Euler, which gains energy, is measured worse than the default
    semi-implicit step at the same dt (the sensitivity scan), and best.toml names the
    plug-in's table."""
    out = tmp_path / "tune"
    done = subprocess.run(
        [str(BIN / "stickslip"), "tune", "example-euler", *CASE, "--trials", "8",
         "--workers", "1", "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    trials = pd.read_parquet(out / "trials.parquet")
    assert len(trials) == 8 and set(trials["integrator"]) <= {"semi-implicit", "explicit"}
    scan = pd.read_parquet(out / "sensitivity.parquet")
    by = scan[scan["name"] == "integrator"].set_index("value")["error"]
    assert by["explicit"] > by["semi-implicit"]
    assert "[example-euler]" in (out / "best.toml").read_text()


def test_a_sweep_runs_the_plug_in_on_dask_workers(tmp_path: Path) -> None:
    out = tmp_path / "atlas"
    done = subprocess.run(
        [str(BIN / "stickslip"), "sweep", "--eta", "0.5", "--omega", "0.5:1.5:2",
         "--alpha", "0.5:3:2", "--engines", "example-euler", "--periods", "10",
         "--states", "rest", "--workers", "1", "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    sources = json.loads((out / "summary.json").read_text())["sources"]
    plug_in = sources["example-euler_switch_tuned_1e-05"]
    assert plug_in["states"] == 4 and plug_in["regimes"].get("failed", 0) == 0


SUITE = """name = "plug-in"
description = "One short scenario."
[defaults]
periods = 1
dt = [1e-5]
frictions = ["switch"]
profiles = ["tuned"]
[[scenario]]
name = "stick-slip"
alpha = 3.0
Omega = 0.5
eta = 0.6666666666666666
"""


def test_a_suite_runs_the_plug_in_beside_the_built_in_engines(tmp_path: Path) -> None:
    """`stickslip suite --engines` with the plug-in: its rows beside pymunk's, within the
    built-in engines' 2e-2 x_s bar on the stick-slip case."""
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    out = tmp_path / "suite"
    done = subprocess.run(
        [str(BIN / "stickslip"), "suite", "--suite", str(suite), "--engines",
         "example-euler,pymunk", "--workers", "1", "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = pd.read_parquet(out / "results.parquet")
    assert sorted(rows["variant"]) == ["example-euler", "pymunk"]
    assert (rows["status"] == "ok").all() and (rows["max_abs_err_xs"] < 2e-2).all()


BROKEN = """[stickslip.engines]
no-such-module = stickslip_no_such_module:Engine
not-an-engine = json:JSONDecoder
wrong-name = stickslip_example_plugin:EulerEngine
pymunk = stickslip_example_plugin:EulerEngine
"""


def test_broken_plug_ins_are_left_out_with_the_reason(tmp_path: Path) -> None:
    """A missing module, an object that is no Engine, a name that is not the entry
    point's and a name already taken: four warnings, none registered, the rest intact."""
    info = tmp_path / "broken_plugins-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugins\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(BROKEN)
    env_path = f"{tmp_path}:{Path(__file__).parent / 'plugin'}"
    done = subprocess.run(
        [sys.executable, "-c", "import engines; print(sorted(engines.REGISTRY.plugins)); "
         "print(type(engines.REGISTRY['pymunk']).__name__)"],
        capture_output=True, text=True, env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:2] == ["['example-euler']", "PymunkEngine"]
    warned = [line for line in done.stderr.splitlines() if "PluginWarning" in line]
    assert len(warned) == 4, done.stderr
    why = {
        "no-such-module": "cannot be loaded: ModuleNotFoundError",
        "not-an-engine": "it is a JSONDecoder, not an engines.Engine",
        "wrong-name": "its name is 'example-euler', its entry point's 'wrong-name'",
        "pymunk": "the name 'pymunk' is taken by PymunkEngine",
    }
    for name, reason in why.items():
        assert any(f"'{name}'" in line and reason in line for line in warned), (name, warned)


def test_a_plug_in_imported_before_the_registry_registers(tmp_path: Path) -> None:
    """A user's script that imports their adapter first (which imports engines.base, and
    so engines, as it loads) still finds it in the registry, with no warning."""
    done = subprocess.run(
        [sys.executable, "-W", "error::UserWarning", "-c",
         "import stickslip_example_plugin, engines; print(engines.get('example-euler').name)"],
        capture_output=True, text=True,
        env={"PYTHONPATH": str(Path(__file__).parent / "plugin"), "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "example-euler" and "Warning" not in done.stderr
