"""Suite files, the runner and the fail-on thresholds, on real engines and real files."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from compare.engine_runs import installed_engines
from compare.files import InputError, OutputError
from compare.suite.report import ERROR_METRIC
from compare.suite.run import plan, run_suite
from compare.suite.suite_file import SuiteError, default_suite_path, load_suite, parse_suite
from engines import REGISTRY
from reference.maps import region

#: A tiny suite: one short stick-slip scenario (region 3, 3 surface periods = 72 ms) on
#: pymunk, the fastest engine, with two steps so that error vs dt has two points.
TINY = """
name = "tiny"
[defaults]
dt = [1e-4, 5e-5]
engines = ["pymunk"]
frictions = ["switch", "kinetic"]
profiles = ["tuned"]

[[scenario]]
name = "stick-slip"
alpha = 3.0
Omega = 0.4
eta = 0.6666666666666666
periods = 3
"""


def write(tmp_path: Path, text: str, name: str = "suite.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


class Interrupt:
    """A `Progress` that presses Ctrl-C once ``after`` rows are on disk."""

    def __init__(self, after: int) -> None:
        self.after = after
        self.rows: list[dict[str, Any]] = []

    def start(self, total: int) -> None:
        self.total = total

    def running(self, label: str) -> None:
        pass

    def finished(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if len(self.rows) == self.after:
            raise KeyboardInterrupt


# --- suite files ---------------------------------------------------------------------------


def test_default_suite_covers_the_papers_cases() -> None:
    suite = load_suite(default_suite_path())
    by_name = {sc.name: sc for sc in suite.scenarios}
    regions = {
        name: int(region(alpha=sc.scenario.alpha, Omega=sc.scenario.Omega, eta=sc.scenario.eta))
        for name, sc in by_name.items()
    }
    assert regions == {
        "wiper": 3,
        "stick": 1,
        "slide": 2,
        "stick-slip": 3,
        "bistable-stick": 4,
        "bistable-slide": 4,
        "resonant-locking": 1,
        "native-stick-slip": 2,  # eq. 22 holds at alpha = 3, Omega = 0.5; it stick-slips
    }
    # every installed engine runs somewhere; the slow ones (drake-continuous, Simbody's
    # error-controlled integrator) only the short case
    assert {e for sc in suite.scenarios for e in sc.engines or ()} == set(REGISTRY)
    assert by_name["native-stick-slip"].periods == 2
    for slow in ("drake-continuous", "simbody-hc", "simbody-ecf"):
        assert all(slow not in (sc.engines or ()) for sc in suite.scenarios[:-1]), slow
    wiper = by_name["wiper"].scenario
    assert (wiper.alpha, wiper.Omega, wiper.mass, wiper.load) == pytest.approx(
        (111.4, 0.007, 4.7e-4, 0.7),
        rel=1e-12,  # the section 5 values, up to rounding
    )
    assert by_name["wiper"].periods == 1
    assert by_name["bistable-stick"].scenario.eta == by_name["bistable-slide"].scenario.eta == 0.2
    assert by_name["bistable-slide"].v0 is not None and by_name["bistable-stick"].v0 is None
    assert by_name["resonant-locking"].scenario.Omega == 1.0
    assert all(len(sc.dts) >= 2 for sc in suite.scenarios)  # error vs dt needs two steps


def test_initial_state_is_scaled_by_x_s_and_omega(tmp_path: Path) -> None:
    text = TINY.replace("periods = 3", "periods = 3\nx0 = 0.5\nv0 = -2.0")
    sc = load_suite(write(tmp_path, text)).scenarios[0]
    s = sc.scenario
    assert sc.x0_si == pytest.approx(0.5 * s.x_s, rel=1e-15)
    assert sc.v0_si == pytest.approx(-2.0 * s.x_s * s.omega_n, rel=1e-15)
    assert sc.t_end == pytest.approx(3 * s.period_b, rel=1e-15)
    assert sc.dts == (5e-5, 1e-4)  # sorted, finest first


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (("alpha = 3.0", "alpha = [3.0"), ["suite.toml", "not valid TOML", "line"]),
        (("alpha = 3.0", "alpha = 3.0\nbeta = 1"), ["'stick-slip'", "unknown field 'beta'"]),
        (("alpha = 3.0", ""), ["'stick-slip'", "'alpha' is required"]),
        (("alpha = 3.0", "alpha = 'big'"), ["'stick-slip'", "'alpha'", "'big'"]),
        (("eta = 0.6666666666666666", "eta = 1.5"), ["'stick-slip'", "eta", "1.5"]),
        (("dt = [1e-4, 5e-5]", "dt = [1e-3]"), ["'stick-slip'", "'dt'", "0.001"]),
        (("periods = 3", "periods = 0"), ["'stick-slip'", "'periods'", "> 0"]),
        (('engines = ["pymunk"]', 'engines = ["bullet"]'), ["'engines'", "'bullet'"]),
        (
            ('frictions = ["switch", "kinetic"]', 'frictions = ["sticky"]'),
            ["'frictions'", "'sticky'"],
        ),
        (('name = "stick-slip"', 'name = "a/b"'), ["'name'", "'a/b'"]),
        (("[defaults]", "[defaults]\nsteps = 3"), ["[defaults]", "'steps'"]),
    ],
)
def test_bad_suite_files_name_the_file_scenario_and_field(
    tmp_path: Path, edit: tuple[str, str], expected: list[str]
) -> None:
    assert edit[0] in TINY
    path = write(tmp_path, TINY.replace(edit[0], edit[1], 1))
    with pytest.raises(SuiteError) as err:
        load_suite(path)
    message = str(err.value)
    assert "\n" not in message
    assert str(path) in message
    for part in expected:
        assert part in message


def test_duplicate_names_and_missing_files_are_suite_errors(tmp_path: Path) -> None:
    block = TINY[TINY.index("[[scenario]]") :]
    with pytest.raises(SuiteError, match="'stick-slip' is used twice"):
        load_suite(write(tmp_path, TINY + block))
    with pytest.raises(SuiteError, match="cannot read"):
        load_suite(tmp_path / "missing.toml")


# --- the runner ----------------------------------------------------------------------------


def test_engine_selection_rejects_unknown_names() -> None:
    with pytest.raises(InputError, match=r"engine must be one of .*, got 'bullet'"):
        installed_engines(["bullet"])
    assert set(installed_engines(None)) == {n for n, e in REGISTRY.items() if e.available()}


def test_plan_applies_the_scenario_filters(tmp_path: Path) -> None:
    sc = load_suite(write(tmp_path, TINY)).scenarios[0]
    jobs = plan(sc, list(REGISTRY))
    assert {(j.variant, j.friction, j.profile) for j in jobs} == {
        ("pymunk", "switch", "tuned"),
        ("pymunk", "kinetic", "tuned"),
    }
    assert sorted(j.dt for j in jobs) == [5e-5, 5e-5, 1e-4, 1e-4]


def test_run_suite_writes_every_row_and_reads_back(tmp_path: Path) -> None:
    suite = load_suite(write(tmp_path, TINY))
    done = run_suite(suite, tmp_path / "out")
    rows = pd.read_parquet(done.outputs.results)
    assert len(rows) == 4  # 2 modes x 2 dt
    assert set(rows["status"]) == {"ok"}
    for column in ("scenario", "region", "alpha", "Omega", "eta", "engine", "variant", "friction",
                   "profile", "dt", "version", "wall_time", "message", ERROR_METRIC,
                   "missed_events", "regime_run"):  # fmt: skip
        assert column in rows.columns
    assert (rows["region"] == 3).all()
    assert (rows["version"] == REGISTRY["pymunk"].version).all()
    assert (rows[ERROR_METRIC] > 0).all() and rows[ERROR_METRIC].notna().all()
    assert done.outputs.recordings["stick-slip"].stat().st_size > 0
    assert done.outputs.report.stat().st_size > 0
    assert not list(done.outputs.directory.glob(".*.tmp"))  # no temporary file left over


def test_interrupt_keeps_the_finished_rows(tmp_path: Path) -> None:
    suite = load_suite(write(tmp_path, TINY))
    out = tmp_path / "out"
    stop = Interrupt(after=2)
    with pytest.raises(KeyboardInterrupt):
        run_suite(suite, out, progress=stop)
    rows = pd.read_parquet(out / "results.parquet")
    assert stop.total == 4
    assert len(rows) == 2
    # the rows that finished, in plan order (the file's order, whatever order they came in)
    key = ["friction", "dt"]
    finished = {tuple(row[k] for k in key) for row in stop.rows}
    assert set(rows[key].itertuples(index=False, name=None)) == finished
    planned = [(j.friction, j.dt) for j in plan(suite.scenarios[0], ["pymunk"])]
    kept = list(rows[key].itertuples(index=False, name=None))
    assert kept == sorted(kept, key=planned.index)
    assert not (out / "report.html").exists()  # the report is written only at the end
    assert not list(out.glob(".*.tmp"))


def test_outputs_are_never_overwritten(tmp_path: Path) -> None:
    suite = load_suite(write(tmp_path, TINY))
    out = tmp_path / "out"
    out.mkdir()
    (out / "stick-slip.rrd").write_bytes(b"keep me")
    with pytest.raises(OutputError, match=r"stick-slip\.rrd already exists"):
        run_suite(suite, out)
    assert (out / "stick-slip.rrd").read_bytes() == b"keep me"
    assert not (out / "results.parquet").exists()
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError, match="not writable"):
        run_suite(suite, blocker / "out")


def test_a_failed_reference_is_a_failed_scenario_and_the_suite_goes_on(tmp_path: Path) -> None:
    """A scenario whose exact solver raises (x0 = 1e300 x_s, past the suite file's bounds,
    built directly: "slide end not found after 200000 certified steps") is a failed
    scenario -- each of its runs a failed row with the solver's message, none run, no
    recording -- and the scenarios after it run, the report is written."""
    body = {"alpha": 3.0, "Omega": 0.4, "eta": 2 / 3, "periods": 1}
    defaults = {"dt": [1e-4], "engines": ["pymunk"], "frictions": ["switch", "kinetic"],
                "profiles": ["tuned"]}  # fmt: skip
    names = ("before", "huge", "after")
    suite = parse_suite(
        {"defaults": defaults, "scenario": [{"name": n, **body} for n in names]}, source="x"
    )
    huge = dataclasses.replace(suite.scenarios[1], x0=1e300)
    suite = dataclasses.replace(suite, scenarios=(suite.scenarios[0], huge, suite.scenarios[2]))
    done = run_suite(suite, tmp_path, workers=1)
    rows = pd.read_parquet(tmp_path / "results.parquet")
    assert list(rows["scenario"]) == ["before", "before", "huge", "huge", "after", "after"]
    failed = rows[rows["scenario"] == "huge"]
    assert set(failed["status"]) == {"failed"}
    assert all(m.startswith("exact reference failed: RuntimeError: slide end not found")
               for m in failed["message"])  # fmt: skip
    assert set(rows[rows["scenario"] != "huge"]["status"]) == {"ok"}
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "after.rrd", "before.rrd", "report.html", "results.parquet"
    ]  # fmt: skip
    assert "huge" in (tmp_path / "report.html").read_text()
    assert done.figures["huge"] == [] and done.figures["after"]
