"""The atlas sweep when the cluster misbehaves, on real Dask processes: a scheduler killed
mid-sweep (an interruption, resumed), a worker killed under a task (that task's failed
rows), a scheduler without workers, Dask keys shared with another sweep, and the client's
memory on a grid of millions of tasks."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import tracemalloc
import uuid
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from distributed import Client
from test_sweep import BIN, TINY, _cli, _comparable, _expected, _wait_for_cells, loopback
from typer.testing import CliRunner

from compare import cluster
from compare.atlas.cells import Axis
from compare.atlas.sweep import CELLS_DIR, SPEC_NAME, Sweep, Task, load_rows, run_sweep, run_task
from compare.cli import app
from compare.cluster import Call, ClusterInterrupted, as_finished, dask_client
from compare.engine_runs import EngineRun
from compare.files import InputError
from compare.suite.run import run_suite
from compare.suite.suite_file import parse_suite
from reference import REFERENCE

ENGINE = "pymunk_switch_tuned_1e-05"
#: An engine sweep of 16 cells x 2 states that runs ~10 s on two workers (~1 s a cell).
LONG = ("--eta", "0.85", "--omega", "0.5:1.5:4", "--alpha", "0.5:4:4", "--engines", "pymunk",
        "--periods", "100", "--states", "rest,still")  # fmt: skip


def _start(out: Path, address: str) -> subprocess.Popen[str]:
    argv = _cli(*LONG, "--scheduler", address, "--out", str(out))
    return subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_a_lost_scheduler_interrupts_the_sweep_and_resume_completes_it(tmp_path):
    """kill -9 the scheduler mid-sweep: the sweep stops at once with one line saying to
    resume, exit status 130, and writes no rows for the tasks in flight (before: every
    pending task became rows of regime "failed", exit 0, and --resume skipped them). On a
    new cluster --resume computes the rest and leaves the finished tasks alone."""
    out = tmp_path / "atlas"
    with loopback(tmp_path) as first:
        proc = _start(out, first.address)
        _wait_for_cells(proc, out, 2)
        os.kill(first.scheduler.pid, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=90)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("stickslip: interrupted: lost the connection to the Dask scheduler")
    assert last.endswith("rerun with --resume to continue")
    stored = load_rows(out)
    assert "failed" not in set(stored["regime"])
    kept = {p: p.stat().st_mtime_ns for p in (out / CELLS_DIR).glob("*/*.parquet")}
    assert len(kept) < 4 + 16, "the sweep ended before the scheduler was killed"

    with loopback(tmp_path) as second:
        resumed = subprocess.run(_cli(*LONG, "--scheduler", second.address, "--out", str(out),
                                      "--resume"), capture_output=True, text=True)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert {p: p.stat().st_mtime_ns for p in kept} == kept
    rows = load_rows(out)
    assert len(rows) == 2 * 16 * 2 and "failed" not in set(rows["regime"])


@pytest.mark.slow
def test_a_lost_scheduler_interrupts_the_suite(tmp_path):
    """kill -9 the scheduler under a running suite (`stickslip compare` on ``--scheduler``):
    one line, exit status 130, and the rows on disk are finished runs only -- none for the
    runs that were in flight (before: a traceback of the lost connection)."""
    out = tmp_path / "suite"
    results = out / "results.parquet"
    with loopback(tmp_path) as lent:
        argv = [str(BIN / "stickslip"), "compare", "--alpha", "3", "--omega", "0.4", "--eta",
                "0.6667", "--periods", "20", "--engines", "pymunk", "--out", str(out),
                "--scheduler", lent.address]  # fmt: skip
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True)  # fmt: skip
        deadline = time.monotonic() + 120
        while not results.exists() and time.monotonic() < deadline:
            assert proc.poll() is None, "the suite ended before its scheduler was killed"
            time.sleep(0.05)
        os.kill(lent.scheduler.pid, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=90)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("stickslip: interrupted: lost the connection to the Dask scheduler")
    rows = pd.read_parquet(results)
    assert 0 < len(rows) and set(rows["status"]) == {"ok"}


@pytest.mark.slow
def test_a_worker_killed_under_a_task_gives_that_tasks_failed_rows(tmp_path):
    """kill -9 the worker process that runs an engine cell (the scheduler allows no retry):
    the task itself failed, so it is rows of regime "failed" with the KilledWorker error,
    one per initial state of the cell; the sweep goes on and ends with status 0. (Which
    other task the worker held at the kill is a race: the one seen running must fail.)"""
    out = tmp_path / "atlas"
    with loopback(tmp_path, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0") as lent:
        proc = _start(out, lent.address)
        with Client(lent.address, timeout="30s") as client:
            client.wait_for_workers(2)
            pids = client.run(os.getpid)  # before the look, so that the kill follows it at once
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                busy = {w: [str(k) for k in keys if "-cell-" in str(k)]
                        for w, keys in client.processing().items()}  # fmt: skip
                busy = {w: keys for w, keys in busy.items() if keys and w in pids}
                if busy:
                    break
                time.sleep(0.05)
            worker, keys = next(iter(busy.items()))
            os.kill(pids[worker], signal.SIGKILL)
        _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    rows = load_rows(out)
    failed = rows[rows["regime"] == "failed"]
    cells = failed[failed["source"] == ENGINE]
    names = {f"cell-{i:04d}-{j:04d}" for i, j in zip(cells["i_omega"], cells["i_alpha"],
                                                       strict=True)}  # fmt: skip
    # the task seen on the worker failed; the worker may have been handed others between
    # the look and the kill -- an engine cell or a reference column -- whose rows fail too
    # (their KilledWorker is as real)
    assert any(key.endswith(f"{ENGINE}-{n}") for key in keys for n in names)
    assert set(failed["source"]) <= {ENGINE, REFERENCE}
    assert failed["error"].str.startswith("KilledWorker").all()
    assert len(cells) == 2 * len(names)  # rest and still, both exist in every cell
    assert len(rows) == 2 * 16 * 2


def test_as_finished_holds_a_bounded_window_of_calls():
    """Calls are taken from a generator only as results come, ``window`` at most in flight:
    the client's memory does not grow with the number of calls (a 4e6-task sweep held 8.4
    GB with no task done after 10 min). A call that raises is an error beside its tag."""
    taken = 0

    def calls():
        nonlocal taken
        token = uuid.uuid4().hex
        for i in range(120):
            taken += 1
            args = (1, 0) if i == 7 else (i, 2)
            yield Call(i, divmod, args, f"window-{token}-{i}")

    seen: dict[int, Any] = {}
    with dask_client(None, 1) as client:
        for tag, result, error in as_finished(client, calls(), window=5):
            assert taken - len(seen) <= 5
            seen[tag] = result if error is None else error
    assert sorted(seen) == list(range(120))
    assert seen[7].startswith("ZeroDivisionError")
    assert seen[9] == (4, 1)


class _StopAfter:
    """A progress that interrupts the sweep after ``count`` finished tasks."""

    def __init__(self, count: int) -> None:
        self.count, self.total = count, 0

    def start(self, total: int, done: int) -> None:
        self.total = total

    def finished(self, task: Task, rows: list[dict[str, Any]]) -> None:
        self.count -= 1
        if not self.count:
            raise KeyboardInterrupt


@pytest.mark.slow
def test_a_grid_of_millions_of_tasks_keeps_the_client_small(tmp_path):
    """A 2000 x 2000 engine sweep (4,002,000 tasks) runs its first tasks with the client's
    Python memory (the embedded scheduler's included) under 200 MB: the tasks are made as
    they are submitted, a window at a time. Measured: 76 MB in 5 s; before, every task and
    its future at once: 1 GB and 160 s for a 300 x 300 grid's 90,300 tasks."""
    omega, alpha = Axis("Omega", 0.05, 3, 2000), Axis("alpha", 0.1, 20, 2000)
    sweep = Sweep(eta=0.85, omega=omega, alpha=alpha, engines=(EngineRun("pymunk", "switch"),),
                  periods=1, states=("rest",))  # fmt: skip
    progress = _StopAfter(3)
    tracemalloc.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_sweep(sweep, tmp_path / "huge", workers=1, progress=progress)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert progress.total == 2000 + 2000 * 2000
    assert peak < 200e6, f"{peak / 1e6:.0f} MB"


def test_a_scheduler_without_workers_is_refused(tmp_path, monkeypatch):
    """A scheduler no worker joins: the sweep, the suite and the command line refuse it
    once WORKERS_TIMEOUT is over, in one line (before: they waited silently forever), and
    the sweep leaves no sweep.json in the way of a retry."""
    monkeypatch.setattr(cluster, "WORKERS_TIMEOUT", 2.0)
    with loopback(tmp_path, workers=0) as lent:
        with pytest.raises(InputError, match="has no workers: none joined within 2 s") as info:
            run_sweep(TINY, tmp_path / "sweep", scheduler=lent.address)
        assert info.value.field == "scheduler"
        assert not (tmp_path / "sweep" / SPEC_NAME).exists()
        suite = parse_suite(
            {"defaults": {"dt": [1e-4], "engines": ["pymunk"], "frictions": ["switch"],
                          "profiles": ["tuned"]},
             "scenario": [{"name": "ss", "alpha": 2.0, "Omega": 0.8, "eta": 0.5,
                           "periods": 1}]},
            source="tiny",
        )  # fmt: skip
        with pytest.raises(InputError, match="has no workers"):
            run_suite(suite, tmp_path / "suite", scheduler=lent.address)
        result = CliRunner().invoke(app, ["sweep", "--eta", "0.5", "--omega", "0.5:1.5:2",
                                          "--alpha", "0.5:2:2", "--scheduler", lent.address,
                                          "--out", str(tmp_path / "cli")])  # fmt: skip
    assert result.exit_code == 2
    errors = [line for line in result.stderr.splitlines() if not line.startswith("note: ")]
    assert len(errors) == 1  # the cost estimate's note aside
    assert errors[0].startswith(f"stickslip: error: --scheduler {lent.address} has no workers")


def test_workers_that_all_leave_mid_sweep_interrupt_it(tmp_path, monkeypatch):
    """Every worker gone mid-sweep, none back within WORKERS_TIMEOUT: the sweep is
    interrupted (resumable), not left waiting forever."""
    monkeypatch.setattr(cluster, "WORKERS_TIMEOUT", 2.0)
    sweep = Sweep(eta=0.5, omega=Axis("Omega", 0.5, 1.5, 40), alpha=Axis("alpha", 0.5, 2, 40))

    with loopback(tmp_path, workers=1) as lent:

        class KillWorkers(_StopAfter):
            def finished(self, task: Task, rows: list[dict[str, Any]]) -> None:
                if self.count:
                    with Client(lent.address, timeout="10s") as client:
                        pids = list(client.run(os.getpid).values())
                    for proc in lent.workers:  # the nannies, which would restart them
                        proc.kill()
                    for pid in pids:
                        os.kill(pid, signal.SIGKILL)
                    self.count = 0

        with pytest.raises(ClusterInterrupted, match="no workers for 2 s"):
            run_sweep(sweep, tmp_path / "atlas", scheduler=lent.address,
                      progress=KillWorkers(1))  # fmt: skip
    assert (tmp_path / "atlas" / SPEC_NAME).exists()  # resumable


def test_keys_of_another_sweep_on_the_scheduler_are_not_taken(tmp_path):
    """Another sweep's task held on a shared scheduler under the key this sweep's first
    strip had (``stickslip-reference-omega-0000``): this sweep's rows are its own (before:
    the scheduler gave it the other sweep's rows, eta 0.2 for 0.5)."""
    other = Sweep(eta=0.2, omega=TINY.omega, alpha=TINY.alpha)
    first = next(iter(other.tasks()))
    with loopback(tmp_path) as lent, Client(lent.address, timeout="30s") as client:
        held = client.submit(run_task, first, other, key="stickslip-reference-omega-0000",
                             pure=False)  # fmt: skip
        assert {r["eta"] for r in held.result()} == {0.2}
        rows = run_sweep(TINY, tmp_path / "atlas", scheduler=lent.address)
    pd.testing.assert_frame_equal(_comparable(rows), _expected(TINY), check_dtype=False)
