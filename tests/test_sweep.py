"""The atlas sweep on real Dask clusters: LocalCluster, a `dask scheduler` with `dask worker`
processes on loopback, a killed sweep resumed, failures as rows, and the CLI around it."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from compare.atlas.cells import Axis, reference_rows
from compare.atlas.sweep import (
    CELLS_DIR,
    Sweep,
    Task,
    dask_client,
    load_rows,
    run_sweep,
    submit_tasks,
)
from compare.files import InputError, OutputError

BIN = Path(sys.executable).parent
SWEEP = Sweep(eta=0.2, omega=Axis("Omega", 0.3, 2.5, 6), alpha=Axis("alpha", 0.2, 6.0, 5))
#: Columns that hold measurements of the machine, not results.
TIMING = ["wall_time"]


def _expected(sweep: Sweep) -> pd.DataFrame:
    """The sweep's rows computed in this process, without Dask."""
    rows = pd.DataFrame(reference_rows(sweep.eta, sweep.cells(), periods=sweep.periods))
    return _comparable(rows)


def _comparable(rows: pd.DataFrame) -> pd.DataFrame:
    key = ["source", "i_omega", "i_alpha", "state"]
    rows = rows.drop(columns=TIMING).sort_values(key).reset_index(drop=True)
    return rows[sorted(rows.columns)]


def test_local_cluster_sweep_stores_one_file_per_task(tmp_path):
    rows = run_sweep(SWEEP, tmp_path, workers=2)
    files = sorted((tmp_path / CELLS_DIR / "source=reference").glob("*.parquet"))
    assert [f.stem for f in files] == [f"omega-{i:04d}" for i in range(6)]
    pd.testing.assert_frame_equal(_comparable(rows), _expected(SWEEP), check_dtype=False)
    assert json.loads((tmp_path / "sweep.json").read_text()) == json.loads(
        json.dumps(SWEEP.to_json())
    )


@pytest.fixture
def loopback_cluster(tmp_path):
    """A real `dask scheduler` and two `dask worker` processes on 127.0.0.1."""
    info = tmp_path / "scheduler.json"
    common = ["--no-dashboard"]
    procs = [
        subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--scheduler-file", str(info), *common],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        procs.append(
            subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nworkers", "2", "--nthreads", "1",
                 "--host", "127.0.0.1", *common],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )
        )  # fmt: skip
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            proc.wait(timeout=30)


def test_sweep_on_an_existing_scheduler(tmp_path, loopback_cluster):
    assert loopback_cluster.startswith("tcp://127.0.0.1:")
    rows = run_sweep(SWEEP, tmp_path / "out", scheduler=loopback_cluster)
    pd.testing.assert_frame_equal(_comparable(rows), _expected(SWEEP), check_dtype=False)


def test_unreachable_scheduler_is_input_error(tmp_path):
    with pytest.raises(InputError, match="cannot connect to the scheduler") as info:
        run_sweep(SWEEP, tmp_path, scheduler="tcp://127.0.0.1:9")
    assert info.value.field == "scheduler"  # the CLI names its flag from it


def _cli(*args: str) -> list[str]:
    return [str(BIN / "stickslip"), "sweep", *args]


ENGINE_ARGS = (
    "--eta", "0.85", "--omega", "0.5:1.5:3", "--alpha", "0.5:4:3", "--engines", "pymunk",
    "--periods", "30", "--states", "rest,still", "--workers", "1",
)  # fmt: skip


def _start_engine_sweep(out: Path, *, stderr: int) -> subprocess.Popen[str]:
    """The CLI running the engine sweep into ``out``, in a session of its own (so that a
    signal to its group reaches the cluster's workers too)."""
    return subprocess.Popen(
        _cli(*ENGINE_ARGS, "--out", str(out)),
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=stderr,
        text=True,
    )


def _wait_for_cells(proc: subprocess.Popen[str], out: Path, count: int) -> Path:
    """Wait until ``count`` engine cells of the running sweep are on disk; their folder."""
    engine_dir = out / CELLS_DIR / "source=pymunk_switch_tuned_1e-05"
    deadline = time.monotonic() + 120
    while len(list(engine_dir.glob("*.parquet"))) < count and time.monotonic() < deadline:
        assert proc.poll() is None, "the sweep ended before it could be stopped"
        time.sleep(0.05)
    return engine_dir


def test_killed_sweep_resumes_to_the_same_table(tmp_path):
    """Kill a running engine sweep (SIGKILL to its whole process group, workers included)
    once some cells are on disk; --resume recomputes only the rest, and the table equals
    an uninterrupted sweep's."""
    out = tmp_path / "killed"
    proc = _start_engine_sweep(out, stderr=subprocess.DEVNULL)
    engine_dir = _wait_for_cells(proc, out, 2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    kept = {p: p.stat().st_mtime_ns for p in (out / CELLS_DIR).glob("*/*.parquet")}
    assert 2 <= len([p for p in kept if p.parent == engine_dir]) < 9, "not killed mid-sweep"

    resumed = subprocess.run(_cli(*ENGINE_ARGS, "--out", str(out), "--resume"),
                             capture_output=True, text=True)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    for path, mtime in kept.items():
        assert path.stat().st_mtime_ns == mtime, f"{path} was recomputed"
    whole = tmp_path / "whole"
    again = subprocess.run(_cli(*ENGINE_ARGS, "--out", str(whole)), capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    pd.testing.assert_frame_equal(_comparable(load_rows(out)), _comparable(load_rows(whole)))
    # the outputs of a finished engine sweep: summary, the maps and the agreement figure
    summary = json.loads((out / "summary.json").read_text())["sources"]
    engine = summary["pymunk_switch_tuned_1e-05"]
    assert engine["cells"] == 9 and engine["states"] == 18
    assert 0.0 <= engine["agreement"] <= 1.0
    assert 0 <= engine["both_settled"] <= 18
    if engine["both_settled"]:
        assert 0.0 <= engine["agreement_when_both_settled"] <= 1.0
    assert sum(map(sum, (row.values() for row in engine["confusion"].values()))) == 18
    for name in ("atlas-reference.png", "atlas-pymunk_switch_tuned_1e-05.png", "agreement.png"):
        assert imread(out / name).ndim == 3


def test_ctrl_c_stops_the_sweep_and_says_how_to_resume(tmp_path):
    """SIGINT (Ctrl-C) mid-sweep: exit status 130, the finished tasks stay on disk, and the
    message says how to continue; no traceback."""
    out = tmp_path / "interrupted"
    proc = _start_engine_sweep(out, stderr=subprocess.PIPE)
    engine_dir = _wait_for_cells(proc, out, 1)
    proc.send_signal(signal.SIGINT)
    try:
        _, stderr = proc.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):  # whatever is left of the cluster
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130
    assert "interrupted" in stderr and "rerun with --resume" in stderr
    assert "Traceback" not in stderr
    assert list(engine_dir.glob("*.parquet"))


def test_a_task_that_raises_becomes_failed_rows():
    """A cell the worker cannot even build (alpha < 0 fails Scenario's validation before
    any state runs) comes back as rows with regime "failed" and the error; the other
    task's rows are computed as usual."""
    good = Task("reference", "good", [(0, 0, 0.8, 1.2)])
    bad = Task("reference", "bad", [(0, 1, 0.8, -1.0)])
    sweep = Sweep(eta=0.5, omega=Axis("Omega", 0.8, 1.0, 1), alpha=Axis("alpha", 1.2, 2, 1))
    with dask_client(None, 1) as client:
        results = dict((t.name, rows) for t, rows in submit_tasks(client, [good, bad], sweep))
    assert {r["regime"] for r in results["bad"]} == {"failed"}
    assert len(results["bad"]) == len(sweep.states)
    assert all("alpha" in r["error"] for r in results["bad"])
    assert results["good"][0]["regime"] == "stick"


def test_output_holding_a_sweep_needs_resume(tmp_path):
    tiny = Sweep(eta=0.5, omega=Axis("Omega", 0.5, 1.5, 2), alpha=Axis("alpha", 0.5, 2, 2))
    run_sweep(tiny, tmp_path, workers=1)
    with pytest.raises(OutputError, match="already holds a sweep; resume it") as info:
        run_sweep(tiny, tmp_path, workers=1)
    assert info.value.field == "resume"
    other = Sweep(eta=0.6, omega=tiny.omega, alpha=tiny.alpha)
    with pytest.raises(InputError, match=r"holds a different sweep \(differs in eta\)"):
        run_sweep(other, tmp_path, resume=True)
    # a finished sweep resumes at once: nothing left to run, no cluster started
    start = time.perf_counter()
    assert len(run_sweep(tiny, tmp_path, resume=True)) == len(load_rows(tmp_path))
    assert time.perf_counter() - start < 2.0  # a LocalCluster alone takes longer to start


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--omega", "0.05:3"), "--omega must be START:STOP:COUNT"),
        (("--eta", "1.5"), "--eta must be in [0, 1], got 1.5"),
        (("--states", "rest,upside-down"), "--states must name some of"),
        (("--engines", "no-such-engine"), "--engines: engine must be one of"),
        (("--engines", "pymunk", "--dt", "0.01"), "--dt must be in (0, 0.000482] s (natural"),
        (("--engines", "pymunk", "--profile", "best"), "--profile must be one of"),
        (("--engines", "pymunk", "--friction", "sticky"), "--friction must be one of"),
        (("--alpha", "1:inf:2"), "--alpha bounds must be finite"),
        (("--workers", "0"), "--workers must be an integer >= 1, got 0"),
        (("--periods", "0"), "--periods must be in [1, 100000], got 0"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    base = {"--eta": "0.5", "--omega": "0.5:1:2", "--alpha": "1:2:2"}
    pairs = dict(zip(args[::2], args[1::2], strict=True))
    argv = [x for k, v in (base | pairs).items() for x in (k, v)]
    done = subprocess.run(_cli(*argv, "--out", str(tmp_path / "o")), capture_output=True,
                          text=True)  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and message in done.stderr
    assert "Traceback" not in done.stderr


def test_cli_reference_sweep_writes_the_atlas(tmp_path):
    out = tmp_path / "atlas"
    done = subprocess.run(
        _cli("--eta", "0.2", "--omega", "0.3:2.5:6", "--alpha", "0.2:6:5", "--out", str(out)),
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    ref = summary["sources"]["reference"]
    rows = load_rows(out)
    assert ref["cells"] == 30 and ref["states"] == len(rows)
    assert ref["settled_share"] == pytest.approx(
        np.mean(rows["regime"].isin(["stick", "slide", "stick-slip"]))
    )
    assert imread(out / "atlas-reference.png").ndim == 3
    assert "regime atlas" in done.stdout
