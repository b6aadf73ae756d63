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
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from compare.atlas.cells import Axis, reference_rows
from compare.atlas.figures import Frame, regime_figure
from compare.atlas.sweep import (
    CELLS_DIR,
    SPEC_NAME,
    Sweep,
    load_rows,
    run_sweep,
    run_task,
    task_failed_rows,
)
from compare.files import InputError, OutputError
from reference import Scenario, solve
from reference.maps import region

BIN = Path(sys.executable).parent
SWEEP = Sweep(eta=0.2, omega=Axis("Omega", 0.3, 2.5, 6), alpha=Axis("alpha", 0.2, 6.0, 5))
TINY = Sweep(eta=0.5, omega=Axis("Omega", 0.5, 1.5, 2), alpha=Axis("alpha", 0.5, 2, 2))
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


@dataclass
class Loopback:
    """A real `dask scheduler` and ``dask worker`` processes on 127.0.0.1."""

    address: str
    scheduler: subprocess.Popen[bytes]
    workers: list[subprocess.Popen[bytes]] = field(default_factory=list)

    def add_workers(self, count: int) -> None:
        """Start one ``dask worker`` process (a nanny) running ``count`` worker processes,
        and wait until they have joined."""
        from distributed import Client

        with Client(self.address, timeout="30s") as client:
            before = len(client.nthreads())
            self.workers.append(
                subprocess.Popen(
                    [str(BIN / "dask"), "worker", self.address, "--nworkers", str(count),
                     "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"],
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                )
            )  # fmt: skip
            client.wait_for_workers(before + count, timeout=60)

    def stop(self) -> None:
        for proc in [*reversed(self.workers), self.scheduler]:
            if proc.poll() is None:
                proc.terminate()
        for proc in [*self.workers, self.scheduler]:
            proc.wait(timeout=30)


@contextlib.contextmanager
def loopback(directory: Path, workers: int = 2, **env: str) -> Iterator[Loopback]:
    """A `Loopback` cluster with ``workers`` worker processes (none: a scheduler alone);
    ``env`` is added to the scheduler's environment (e.g. its Dask config)."""
    info = directory / f"scheduler-{time.monotonic_ns()}.json"
    scheduler = subprocess.Popen(
        [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--scheduler-file", str(info), "--no-dashboard"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, **env},
    )  # fmt: skip
    cluster = Loopback("", scheduler)
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        cluster.address = json.loads(info.read_text())["address"]
        if workers:
            cluster.add_workers(workers)
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture
def loopback_cluster(tmp_path):
    """A real `dask scheduler` and two `dask worker` processes on 127.0.0.1: its address."""
    with loopback(tmp_path) as cluster:
        yield cluster.address


def test_sweep_on_an_existing_scheduler(tmp_path, loopback_cluster):
    assert loopback_cluster.startswith("tcp://127.0.0.1:")
    rows = run_sweep(SWEEP, tmp_path / "out", scheduler=loopback_cluster)
    pd.testing.assert_frame_equal(_comparable(rows), _expected(SWEEP), check_dtype=False)


def test_unreachable_scheduler_is_input_error_and_a_retry_starts_afresh(tmp_path):
    """An unreachable scheduler leaves no sweep.json behind (it is written once the cluster
    is reached), so the same sweep can be run again at once -- before, the retry was
    refused: "already holds a sweep"."""
    with pytest.raises(InputError, match="cannot connect to the scheduler") as info:
        run_sweep(TINY, tmp_path, scheduler="tcp://127.0.0.1:9")
    assert info.value.field == "scheduler"  # the CLI names its flag from it
    assert not (tmp_path / SPEC_NAME).exists()
    assert len(run_sweep(TINY, tmp_path, workers=1)) == len(_expected(TINY))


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


def test_a_failed_task_has_the_rows_of_the_states_that_exist():
    """A task that failed on the cluster (its worker died under it) has one failed row per
    initial state that exists in its cells -- the rows it would have had, x0 and v0
    included -- not one per state asked for (the sliding cycle exists only above g0:
    before, a failed strip had rows for cycles that do not exist, 516 rows for 510)."""
    sweep = Sweep(eta=0.85, omega=Axis("Omega", 0.3, 0.6, 2), alpha=Axis("alpha", 0.1, 20, 3))
    for task in sweep.tasks():
        computed = run_task(task, sweep)
        failed = task_failed_rows(task, sweep, "KilledWorker: the engine took it down")
        columns = ["source", "i_omega", "i_alpha", "Omega", "alpha", "region", "state", "x0"]
        assert [[r[c] for c in columns] for r in failed] == [
            [r[c] for c in columns] for r in computed
        ]
        assert {(r["regime"], r["error"]) for r in failed} == {
            ("failed", "KilledWorker: the engine took it down")
        }
        assert len(failed) < len(task.cells) * len(sweep.states)  # cycles missing below g0


def test_output_holding_a_sweep_needs_resume(tmp_path):
    tiny = TINY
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
        # a value given twice is refused, naming the flag and the value
        (("--engines", "pymunk,pymunk"), "--engines lists 'pymunk' twice"),
        (("--engines", "pymunk", "--dt", "1e-5", "--dt", "1e-5"), "--dt lists 1e-05 twice"),
        (("--states", "rest,still,rest"), "--states lists 'rest' twice"),
        (
            ("--engines", "pymunk", "--friction", "switch", "--friction", "switch"),
            "--friction lists 'switch' twice",
        ),
        (
            ("--engines", "pymunk", "--profile", "tuned", "--profile", "tuned"),
            "--profile lists 'tuned' twice",
        ),
        # where float64 stops resolving the grid (the figure crashed on 1e-320:1e308)
        (("--omega", "1e-320:1e308:3"), "--omega must lie within [1e-06, 1e+06], got"),
        (("--alpha", "1:1e9:2"), "--alpha must lie within [0, 1e+08], got 1.0:1000000000.0"),
        # the sweep: the sliding cycle exists nowhere below alpha = 0.2
        (
            (
                "--eta",
                "0.85",
                "--omega",
                "0.3:0.6:2",
                "--alpha",
                "0.1:0.2:2",
                "--states",
                "cycle",
                "--periods",
                "5",
            ),
            "--states ['cycle'] exist in no cell of this grid",
        ),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    base = {"--eta": "0.5", "--omega": "0.5:1:2", "--alpha": "1:2:2"}
    argv = [x for k, v in base.items() if k not in args for x in (k, v)] + list(args)
    done = subprocess.run(_cli(*argv, "--out", str(tmp_path / "o")), capture_output=True,
                          text=True)  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and message in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "o").exists()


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


def test_the_wedge_next_to_1_over_omega_3_in_the_sweeps_summary(tmp_path):
    """Two columns next to 1/Omega = 3 at eta = 0.2, alpha/eta 70 and 80 (below g0/eta,
    about 128: region 3): the sweep names the family of period-1 slides with 6 reversals
    (counted here from the solver's events, independently of the atlas's classifier),
    below g0, with its lower edge in alpha/eta, and the exact partition's line counts the
    four cells as contradicting the paper; the figures are drawn against 1/Omega."""
    out = tmp_path / "wedge"
    inverse = (3.01, 3.02)
    omega = f"{1 / inverse[1]!r}:{1 / inverse[0]!r}:2"
    done = subprocess.run(
        _cli("--eta", "0.2", "--omega", omega, "--alpha", "14:16:2", "--states", "rest",
             "--scaled-axes", "--out", str(out)),
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    for inv in inverse:
        for alpha in (14.0, 16.0):
            s = Scenario.from_dimensionless(alpha=alpha, Omega=1 / inv, eta=0.2)
            assert region(alpha=alpha, Omega=1 / inv, eta=0.2) == 3
            sol = solve(s, 50 * s.period_b)
            last = [e.kind for e in sol.events if e.t > 49 * s.period_b]
            assert last == ["reversal"] * 6, (inv, alpha, last)
    (family,) = json.loads((out / "summary.json").read_text())["sources"]["reference"][
        "sliding_families"
    ]
    assert family["reversals"] == 6 and family["near_inverse_omega"] == 3
    assert family["cells"] == 4
    assert family["inverse_omega"] == pytest.approx(list(inverse), rel=1e-12)
    assert family["below_g0_inverse_omega"] == pytest.approx(list(inverse), rel=1e-12)
    assert family["lower_edge_alpha_over_eta"] == pytest.approx([70.0, 70.0], rel=1e-12)
    said = " ".join(done.stdout.split())
    assert "6 reversals next to 1/Omega = 3 in 4 cells" in said
    assert "4 cells contradict the paper (0 of them region 2 or 4" in said  # region 3 slides
    assert "0 contradict the exact partition" in said
    assert imread(out / "atlas-reference.png").ndim == 3


def test_tasks_without_rows_are_stored_and_resumed(tmp_path):
    """Only the sliding cycle: a strip and three engine cells below g0 have no rows. Each
    is stored as a file without rows (before: ``KeyError: "['source'] not found in
    axis"``, and --resume crashed the same way), the atlas is written, and --resume
    finds nothing left to do."""
    out = tmp_path / "cycles"
    args = ("--eta", "0.85", "--omega", "0.3:0.6:2", "--alpha", "0.1:4:2", "--states",
            "cycle", "--periods", "5", "--engines", "pymunk", "--workers", "1")  # fmt: skip
    done = subprocess.run(_cli(*args, "--out", str(out)), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    files = {p.parent.name + "/" + p.stem: p for p in (out / CELLS_DIR).glob("*/*.parquet")}
    assert len(files) == 2 + 4
    empty = {k for k, p in files.items() if pd.read_parquet(p).empty}
    engine = "source=pymunk_switch_tuned_1e-05"
    assert empty == {"source=reference/omega-0000", f"{engine}/cell-0000-0000",
                     f"{engine}/cell-0000-0001", f"{engine}/cell-0001-0000"}  # fmt: skip
    rows = load_rows(out)
    assert list(rows[["source", "i_omega", "i_alpha", "state"]].itertuples(index=False)) == [
        ("pymunk_switch_tuned_1e-05", 1, 1, "cycle"), ("reference", 1, 1, "cycle")
    ]  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())["sources"]
    assert summary["reference"]["cells"] == 1
    assert imread(out / "atlas-reference.png").ndim == 3
    mtimes = {p: p.stat().st_mtime_ns for p in files.values()}
    again = subprocess.run(_cli(*args, "--out", str(out), "--resume"), capture_output=True,
                           text=True)  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert {p: p.stat().st_mtime_ns for p in files.values()} == mtimes


def test_no_batch_is_part_of_the_sweep(tmp_path):
    """--no-batch is recorded in sweep.json (as every field: a resume must match it),
    batching by default; an engine whose runs do not batch (pymunk) runs its cells one
    task each either way (mjx's strips against its cells: tests/test_atlas.py)."""
    args = ("--eta", "0.85", "--omega", "0.6:0.7:1", "--alpha", "1:1.2:2", "--states", "rest",
            "--periods", "2", "--engines", "pymunk", "--workers", "1")  # fmt: skip
    for flag, batch in (("--no-batch", False), ("", True)):
        out = tmp_path / str(batch)
        done = subprocess.run(_cli(*args, *([flag] if flag else []), "--out", str(out)),
                              capture_output=True, text=True)  # fmt: skip
        assert done.returncode == 0, done.stderr
        assert json.loads((out / SPEC_NAME).read_text())["batch"] is batch
        names = sorted(p.stem for p in (out / CELLS_DIR).glob("source=pymunk*/*.parquet"))
        assert names == ["cell-0000-0000", "cell-0000-0001"]


def test_no_early_stop_is_part_of_the_sweep(tmp_path):
    """--no-early-stop runs every engine state the whole horizon (the rows say how long),
    is recorded in sweep.json, and a resume without it is refused as another sweep; by
    default a state that sticks at once stops at an early look."""
    args = ("--eta", "0.85", "--omega", "0.6:0.7:1", "--alpha", "1:1.2:1", "--states", "rest",
            "--periods", "10", "--engines", "pymunk", "--workers", "1")  # fmt: skip
    full, early = tmp_path / "full", tmp_path / "early"
    done = subprocess.run(_cli(*args, "--no-early-stop", "--out", str(full)),
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert json.loads((full / SPEC_NAME).read_text())["early_stop"] is False
    again = subprocess.run(_cli(*args, "--out", str(full), "--resume"), capture_output=True,
                           text=True)  # fmt: skip
    assert again.returncode == 2
    assert "differs in early_stop" in again.stderr
    done = subprocess.run(_cli(*args, "--out", str(early)), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert json.loads((early / SPEC_NAME).read_text())["early_stop"] is True
    ran = {}
    for out in (full, early):
        rows = load_rows(out).set_index("source")
        ran[out.name] = rows.loc["pymunk_switch_tuned_1e-05", ["regime", "periods_run"]].tolist()
    assert ran["full"] == ["stick", 10]
    assert ran["early"][0] == "stick" and ran["early"][1] < 10


def test_close_steps_are_two_sources(tmp_path):
    """Two dts that print alike at six digits ({dt:g}) are two sources: the source name
    writes dt as the shortest text that reads back as the same float (before, both runs
    were stored under pymunk_switch_tuned_1e-05, one over the other)."""
    out = tmp_path / "steps"
    args = ("--eta", "0.5", "--omega", "1.5:2:1", "--alpha", "2:3:1", "--states", "rest",
            "--periods", "2", "--engines", "pymunk", "--dt", "1e-5", "--dt", "1.0000001e-5",
            "--workers", "1")  # fmt: skip
    done = subprocess.run(_cli(*args, "--out", str(out)), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = load_rows(out)
    engines = rows[rows["source"] != "reference"]
    assert dict(zip(engines["source"], engines["dt"], strict=True)) == {
        "pymunk_switch_tuned_1e-05": 1e-5,
        "pymunk_switch_tuned_1.0000001e-05": 1.0000001e-5,
    }


def test_resume_needs_the_sweeps_definition(tmp_path):
    """--resume without sweep.json is refused in one line saying what to do, whether the
    directory holds rows (they could be of any sweep: before, a resume at eta 0.8 adopted
    rows of eta 0.85 and summarised them as 0.8) or nothing (it is not even created)."""
    out = tmp_path / "atlas"
    run_sweep(TINY, out, workers=1)
    (out / SPEC_NAME).unlink()
    argv = ("--eta", "0.8", "--omega", "0.5:1.5:2", "--alpha", "0.5:2:2", "--resume")
    done = subprocess.run(_cli(*argv, "--out", str(out)), capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert f"--resume needs {out / SPEC_NAME}" in done.stderr
    assert "replace its rows with --force" in done.stderr
    assert not (out / "summary.json").exists()
    nothing = tmp_path / "nothing"
    done = subprocess.run(_cli(*argv, "--out", str(nothing)), capture_output=True, text=True)
    assert done.returncode == 2 and "start the sweep without --resume" in done.stderr
    assert not nothing.exists()


def test_resume_recomputes_an_unreadable_task_file(tmp_path):
    """A truncated task file: reading the rows says to resume, and --resume says in one
    line that it recomputes it, and does (before: never recomputed, the file exists)."""
    out = tmp_path / "atlas"
    run_sweep(TINY, out, workers=1)
    broken = out / CELLS_DIR / "source=reference" / "omega-0001.parquet"
    broken.write_bytes(broken.read_bytes()[:100])
    kept = out / CELLS_DIR / "source=reference" / "omega-0000.parquet"
    mtime = kept.stat().st_mtime_ns
    with pytest.raises(OutputError, match="resume the sweep to recompute"):
        load_rows(out)
    argv = ("--eta", "0.5", "--omega", "0.5:1.5:2", "--alpha", "0.5:2:2", "--workers", "1")
    done = subprocess.run(_cli(*argv, "--out", str(out), "--resume"), capture_output=True,
                          text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    notes = [line for line in done.stderr.splitlines() if "unreadable" in line]
    assert len(notes) == 1 and notes[0].startswith("note: 1 unreadable task file in ")
    assert "omega-0001.parquet" in notes[0] and notes[0].endswith("; recomputing")
    pd.testing.assert_frame_equal(_comparable(load_rows(out)), _expected(TINY), check_dtype=False)
    assert kept.stat().st_mtime_ns == mtime


@pytest.mark.parametrize("scaled", [False, True])
@pytest.mark.parametrize("log", [False, True])
def test_the_regime_figure_draws_at_the_grid_bounds(tmp_path, log, scaled):
    """The widest grids the axes accept draw (a linear one puts cells at negative Omega
    edges, a log one spans twelve decades), with hatched cells and the exact edge, against
    (Omega, alpha) and against (1/Omega, alpha/eta)."""
    omega = Axis("Omega", 1e-6, 1e6, 3, log=log)
    alpha = Axis("alpha", 1e-3, 1e8, 3, log=log)
    cells = pd.DataFrame(
        [{"i_omega": i, "i_alpha": j, "Omega": o, "alpha": a, "reached": "stick",
          "verdict": "agrees", "contradicts_paper": i == j == 0, "contradicts_exact": False,
          "cycle_possible": j == 2, "multi_reversal_slide": i == j == 1}
         for i, o in enumerate(omega.values()) for j, a in enumerate(alpha.values())]
    )  # fmt: skip
    frame = Frame(0.85, scaled)
    path = regime_figure(cells, frame, omega, alpha, "bounds", tmp_path / "atlas.png")
    assert imread(path).ndim == 3
