"""The suite on Dask, on real LocalClusters and real engines: the same table on one worker
or two, rows and recordings in plan order, a task that raises as a failed row, Ctrl-C to
the whole process group, and the command line's flags."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rerun.chunk import RrdReader
from test_sweep import loopback_cluster  # noqa: F401 (a fixture: a scheduler and two workers)
from typer.testing import CliRunner

from compare.cli import app
from compare.engine_runs import EngineRun, installed_engines
from compare.suite import run as suite_run
from compare.suite.recording import entity_root
from compare.suite.run import SuiteRun, plan, run_suite, task_cost
from compare.suite.suite_file import Suite, default_suite_path, load_suite
from engines import REGISTRY

BIN = Path(sys.executable).parent
ENGINES = ["pymunk", "mujoco-joint"]
#: Two short scenarios (stick-slip over 2 surface periods = 48 ms, resonant locking over
#: 3 = 29 ms) x 2 engines x 2 friction modes x 2 steps: 16 runs of well under a second.
SUITE = """
name = "parallel"
[defaults]
dt = [1e-4, 5e-5]
engines = ["pymunk", "mujoco-joint"]
frictions = ["switch", "kinetic"]
profiles = ["tuned"]

[[scenario]]
name = "stick-slip"
alpha = 3.0
Omega = 0.4
eta = 0.6666666666666666
periods = 2

[[scenario]]
name = "locking"
alpha = 5.0
Omega = 1.0
eta = 0.6666666666666666
periods = 3
"""
#: Columns that measure the machine, not the run.
TIMING = ["wall_time", "reference_wall_time"]


def _suite(tmp_path: Path, text: str = SUITE) -> Suite:
    path = tmp_path / "suite.toml"
    path.write_text(text)
    return load_suite(path)


def _planned(suite: Suite) -> list[tuple[str, str, str, str, float]]:
    """Every run of ``suite`` in plan order, as (scenario, variant, friction, profile, dt):
    the suite's scenarios, each with the installed engines in registry order."""
    return [
        (spec.name, job.variant, job.friction, job.profile, job.dt)
        for spec in suite.scenarios
        for job in plan(spec, installed_engines())
    ]


def _keys(rows: pd.DataFrame) -> list[tuple[str, str, str, str, float]]:
    columns = ["scenario", "variant", "friction", "profile", "dt"]
    return list(rows[columns].itertuples(index=False, name=None))


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Suite:
    return _suite(tmp_path_factory.mktemp("suite"))


@pytest.fixture(scope="module")
def done(suite: Suite, tmp_path_factory: pytest.TempPathFactory) -> dict[int, SuiteRun]:
    """The suite run on a LocalCluster of one worker and of two."""
    out = tmp_path_factory.mktemp("runs")
    return {n: run_suite(suite, out / f"workers-{n}", workers=n) for n in (1, 2)}


def test_one_worker_or_two_give_the_same_table(done: dict[int, SuiteRun]) -> None:
    one, two = (pd.read_parquet(done[n].outputs.results) for n in (1, 2))
    assert len(one) == 16 and set(one["status"]) == {"ok"}
    pd.testing.assert_frame_equal(one.drop(columns=TIMING), two.drop(columns=TIMING))
    pd.testing.assert_frame_equal(one, done[1].results)  # what run_suite returns is on disk


def test_rows_are_in_plan_order(suite: Suite, done: dict[int, SuiteRun]) -> None:
    for run in done.values():
        assert _keys(pd.read_parquet(run.outputs.results)) == _planned(suite)


def _entities(path: Path) -> dict[str, int]:
    """Each entity of a recording and its number of rows."""
    counts: dict[str, int] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        counts[chunk.entity_path] = counts.get(chunk.entity_path, 0) + chunk.num_rows
    return counts


def _x(path: Path, root: str) -> np.ndarray:
    """The values of ``/<root>/x`` in ``path``, in time order."""
    times, values = [], []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path == f"/{root}/x":
            batch = chunk.to_record_batch()
            if "sim_time" in batch.schema.names:
                times += batch.column("sim_time").to_pylist()
                values += [v[0] for v in batch.column("Scalars:scalars").to_pylist()]
    return np.array(values)[np.argsort(times, kind="stable")]


def test_recordings_hold_the_same_runs(suite: Suite, done: dict[int, SuiteRun]) -> None:
    for spec in suite.scenarios:
        one, two = (done[n].outputs.recordings[spec.name] for n in (1, 2))
        entities = _entities(one)
        assert entities == _entities(two)
        for job in plan(spec, ENGINES):
            root = entity_root(job)
            assert f"/{root}/x" in entities
            assert np.array_equal(_x(one, root), _x(two, root))
    for run in done.values():
        assert not list(run.outputs.directory.glob(".*"))  # no temporary file left


def test_a_running_scheduler_gives_the_same_table(
    suite: Suite, done: dict[int, SuiteRun], tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    """The suite on a `dask scheduler` with two `dask worker` processes (test_sweep's
    fixture) gives the LocalCluster's table."""
    address = request.getfixturevalue("loopback_cluster")
    remote = run_suite(suite, tmp_path / "remote", scheduler=address)
    one = pd.read_parquet(done[1].outputs.results)
    pd.testing.assert_frame_equal(
        pd.read_parquet(remote.outputs.results).drop(columns=TIMING), one.drop(columns=TIMING)
    )


def test_longest_runs_are_submitted_first() -> None:
    specs = {s.name: s for s in load_suite(default_suite_path()).scenarios}
    wiper, short = specs["wiper"], specs["native-stick-slip"]
    costs = [
        task_cost(wiper, EngineRun("pybullet", "switch", "tuned", 1e-5)),
        task_cost(wiper, EngineRun("pymunk", "switch", "tuned", 1e-5)),
        task_cost(wiper, EngineRun("pymunk", "switch", "tuned", 1e-4)),
        task_cost(short, EngineRun("pymunk", "switch", "tuned", 1e-4)),
    ]
    assert costs == sorted(costs, reverse=True)
    # an error-controlled integrator costs what its simulated time costs, whatever dt
    fine, coarse = (EngineRun("drake-continuous", "native", "tuned", dt) for dt in (1e-5, 1e-4))
    assert task_cost(short, fine) == task_cost(short, coarse) > costs[-1]


def test_a_task_that_raises_is_a_failed_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run the worker cannot even start (dt above pymunk's bound: `Engine.simulate`
    raises before it runs) is a failed row with the error, and the suite goes on. The
    suite checks every run before it starts, so the check is skipped in this process."""
    suite = _suite(tmp_path, SUITE.replace('"pymunk", "mujoco-joint"', '"pymunk"'))
    spec = suite.scenarios[0]
    bad = EngineRun("pymunk", "switch", "tuned", 1e-3)
    planned = plan(spec, ["pymunk"])
    monkeypatch.setattr(EngineRun, "validate", lambda self, scenario: None)
    monkeypatch.setattr(
        suite_run,
        "plan",
        lambda s, engines, settings=(): [*planned, bad] if s is spec else plan(s, engines),
    )
    done = run_suite(suite, tmp_path / "out", workers=1)
    rows = pd.read_parquet(done.outputs.results)
    failed = rows[rows["dt"] == 1e-3]
    assert len(failed) == 1 and failed["status"].item() == "failed"
    assert failed["message"].item().startswith("ValueError: dt must be in (0,")
    assert failed["engine"].item() == "pymunk" and np.isnan(failed["max_abs_err_xs"].item())
    assert set(rows.loc[rows["dt"] != 1e-3, "status"]) == {"ok"}
    assert len(rows) == len(planned) + len(plan(suite.scenarios[1], ["pymunk"])) + 1
    assert done.outputs.report.exists()
    assert all(path.exists() for path in done.outputs.recordings.values())


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN / "stickslip"), *args], capture_output=True, text=True)


def _invoke(*args: str) -> tuple[int, str]:
    """The command line in this process: exit status and stderr."""
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.stderr


@pytest.mark.parametrize("tolerance", ["1e-12", "1e6"])
def test_the_tolerance_bounds_themselves_give_a_report(tmp_path: Path, tolerance: str) -> None:
    """At either end of `TOLERANCE_RANGE` the report is drawn (1e281 overflowed the cost
    chart's log axis in matplotlib: a traceback after every run had finished)."""
    code, stderr = _invoke("compare", "--alpha", "3", "--omega", "0.4", "--eta", "0.5",
                           "--engines", "pymunk", "--periods", "0.2", "--dt", "1e-4",
                           "--workers", "1", "--tolerance", tolerance,
                           "--out", str(tmp_path / "o"))  # fmt: skip
    assert code == 0, stderr
    assert f"{float(tolerance):g}" in (tmp_path / "o" / "report.html").read_text()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--workers", "0"), "--workers must be an integer >= 1, got 0"),
        (("--tolerance", "0"), "--tolerance must be a number in [1e-12, 1e+06] [x_s] "),
        (("--tolerance", "abc"), "got 'abc'"),
        (("--tolerance", "nan"), "--tolerance must be a number in [1e-12, 1e+06]"),
        (("--tolerance", "1e281"), "above it any run passes), got 1e+281"),
    ],
)
def test_bad_flags_are_one_line_and_exit_2(
    tmp_path: Path, args: tuple[str, ...], message: str
) -> None:
    path = tmp_path / "suite.toml"
    path.write_text(SUITE)
    for command in (
        ["suite", "--suite", str(path)],
        ["compare", "--alpha", "3", "--omega", "0.4", "--eta", "0.5", "--engines", "pymunk"],
    ):
        code, stderr = _invoke(*command, *args, "--out", str(tmp_path / "o"))
        assert code == 2, stderr
        assert stderr.count("\n") == 1 and message in stderr
        assert not (tmp_path / "o").exists()  # nothing written


@pytest.mark.slow
@pytest.mark.skipif(not REGISTRY["drake-discrete"].available(), reason="drake not installed")
def test_an_engine_failure_is_one_line_under_the_bar(tmp_path: Path) -> None:
    """Drake's discrete solver gives up on this stick-slip case at dt = 1e-4 s (kinetic,
    tuned) with a RuntimeError of several lines: one line on stderr, the whole message in
    the results."""
    out = tmp_path / "o"
    done = _cli("compare", "--alpha", "3", "--omega", "0.4", "--eta", "0.6666666666666666",
                "--periods", "8", "--dt", "1e-4", "--engines", "drake-discrete",
                "--out", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = pd.read_parquet(out / "results.parquet")
    failed = rows[rows["status"] != "ok"]
    assert len(failed) >= 1
    assert all("\n" in message for message in failed["message"])  # several lines there
    lines = [line for line in done.stderr.splitlines() if line.startswith("failed")]
    assert len(lines) == len(failed)
    assert all(line.startswith("failed compare: drake-discrete · ") for line in lines)
    assert "Possible solutions" not in done.stderr and "Traceback" not in done.stderr


def _alive(group: int) -> list[str]:
    """The processes of ``group`` that are not zombies (``ps`` lines)."""
    ps = subprocess.run(["ps", "-o", "stat=,cmd=", "-g", str(group)], capture_output=True,
                        text=True)  # fmt: skip
    return [line for line in ps.stdout.splitlines() if line.strip() and "Z" not in line.split()[0]]


@pytest.mark.slow
def test_ctrl_c_to_the_process_group_keeps_rows_and_closes_the_cluster(tmp_path: Path) -> None:
    """SIGINT to the whole process group, as a terminal's Ctrl-C sends it (the workers get
    it too): exit 130 within seconds, finished rows kept in plan order, no traceback from
    the workers, no recording half-written, no process left."""
    path = tmp_path / "long.toml"
    path.write_text(
        SUITE.replace("periods = 2", "periods = 40").replace("periods = 3", "periods = 30")
    )
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [str(BIN / "stickslip"), "suite", "--suite", str(path), "--workers", "2",
         "--out", str(out)],
        start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        results = out / "results.parquet"
        deadline = time.monotonic() + 120
        while not results.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert results.exists(), "no row was written"
        os.killpg(proc.pid, signal.SIGINT)
        start = time.monotonic()
        _, stderr = proc.communicate(timeout=60)
        assert time.monotonic() - start < 20
        assert proc.returncode == 130, stderr
        assert "Traceback" not in stderr and "Exception ignored" not in stderr
        assert len(stderr.splitlines()) <= 3  # the estimate, the bar, the line saying what was kept
        rows = pd.read_parquet(results)
        assert 1 <= len(rows) < 16
        assert f"interrupted; {len(rows)} finished rows kept" in stderr
        order = _planned(load_suite(path))
        assert _keys(rows) == sorted(_keys(rows), key=order.index)
        assert not (out / "report.html").exists()
        assert not list(out.glob(".*"))  # no temporary results or partial recording
        deadline = time.monotonic() + 30
        while _alive(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _alive(proc.pid), "the cluster outlived the suite"
    finally:
        if proc.poll() is None or _alive(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
