"""The suite runner: solve each scenario exactly, run the engines, keep every row on disk.

Each scenario's reference is solved once (`reference.solve`), in this process; a scenario
whose reference fails is a failed scenario -- each of its runs a failed row with the
solver's message, none of them run, no recording or figures -- and the suite goes on. Every
engine
variant x friction mode x profile x dt of every scenario is then one task on a Dask
cluster (`compare.cluster`: an embedded LocalCluster, one single-threaded worker process
per core, or a running scheduler): the worker runs the engine, samples the reference on the
run's own time grid and summarises the run (`compare.metrics.summarize`); it returns the
row and the trajectory. The longest runs are submitted first (`task_cost`), so the
workers finish together.

As each task finishes its row is added to ``results.parquet`` (rewritten through a
temporary file and an atomic rename), so an interrupted suite leaves the finished rows
readable; the file's rows are always in plan order (scenario, then variant, friction mode,
profile, dt), whatever order the tasks finish in, so a suite's table is the same on any
number of workers (its wall times aside). A failed engine run, or a task that raised on the
cluster, is a row with its message, never a crash. Each scenario's rerun recording takes
its runs in plan order too: a run that finishes early waits until those planned before it
are recorded, and the recording is closed with its last run. A scenario's figures are drawn
as soon as its finest-dt runs are in (they finish first); at the end the HTML report
completes the output directory. A file that cannot be written (a full disk) stops the suite
with an `OutputError` naming it; the files written before it stay whole.
"""

from __future__ import annotations

import math
import signal
import threading
import time
import uuid
from collections.abc import Iterator, Sequence
from contextlib import AbstractContextManager, ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd

from engines import PROFILES
from reference import RunInfo, Solution, Trajectory, solve
from reference.maps import region

from ..cluster import Call, as_finished, check_workers, dask_client
from ..engine_runs import EngineRun, SettingsProfile, expand, installed_engines
from ..files import (
    atomic_write,
    check_free_to_record,
    claim_output,
    prepare_outputs,
    writing,
)
from ..metrics import summarize
from . import report
from .decision import check_tolerance
from .figures import Figure, scenario_figures
from .recording import Recording
from .suite_file import Suite, SuiteScenario

__all__ = [
    "Outputs",
    "Progress",
    "ResultsFile",
    "horizon",
    "plan",
    "run_suite",
    "run_task",
    "task_cost",
    "time_grid",
]

RESULTS_NAME = "results.parquet"
REPORT_NAME = "report.html"


class Progress(Protocol):
    """What the runner tells its caller (the CLI draws progress bars from it)."""

    def start(self, total: int) -> None:
        """``total`` engine runs are planned."""

    def running(self, label: str) -> None:
        """A step of this process (a reference solve, the engine runs, a scenario's
        figures, the report) begins."""

    def finished(self, row: dict[str, Any]) -> None:
        """An engine run's row is on disk (rows come in the order the runs finish)."""


class _Silent:
    def start(self, total: int) -> None:
        pass

    def running(self, label: str) -> None:
        pass

    def finished(self, row: dict[str, Any]) -> None:
        pass


@dataclass(frozen=True)
class Outputs:
    """Where a suite's files go."""

    directory: Path
    results: Path
    report: Path
    recordings: dict[str, Path]

    @classmethod
    def for_suite(cls, suite: Suite, directory: str | Path) -> Outputs:
        """The paths of ``suite``'s outputs under ``directory`` (one recording per scenario)."""
        d = Path(directory)
        recordings = {sc.name: d / f"{sc.name}.rrd" for sc in suite.scenarios}
        return cls(d, d / RESULTS_NAME, d / REPORT_NAME, recordings)

    def prepare(self, *, force: bool = False) -> None:
        """Create the directory; check it is writable and holds none of the outputs -- or,
        with ``force``, remove those it holds (and only those: `prepare_outputs`)."""
        paths = (self.results, self.report, *self.recordings.values())
        prepare_outputs(self.directory, paths, force=force)


class ResultsFile:
    """``results.parquet``, rewritten atomically after every added row, in plan order."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._rows: dict[int, dict[str, Any]] = {}

    def add(self, position: int, row: dict[str, Any]) -> None:
        """Add ``row``, the run at ``position`` of the plan, and replace the file with one
        holding every row so far, in plan order."""
        self._rows[position] = row
        with writing(self.path, "results"):
            atomic_write(self.path, lambda tmp: self.frame().to_parquet(tmp, index=False))

    @property
    def rows(self) -> list[dict[str, Any]]:
        """The rows so far, in plan order."""
        return [self._rows[k] for k in sorted(self._rows)]

    def frame(self) -> pd.DataFrame:
        """The rows as a table (metrics missing from failed rows are NaN)."""
        return pd.DataFrame(self.rows)


def plan(
    spec: SuiteScenario, engines: Sequence[str], settings: Sequence[SettingsProfile] = ()
) -> list[EngineRun]:
    """Every run of ``spec`` on ``engines``, after the scenario's own filters, in the
    built-in profiles and the user's ``settings`` profiles."""
    variants = [v for v in engines if spec.engines is None or v in spec.engines]
    runs, _ = expand(
        variants,
        frictions="all" if spec.frictions is None else spec.frictions,
        profiles=spec.profiles or PROFILES,
        dts=spec.dts,
        settings=settings,
    )
    return runs


@dataclass
class SuiteRun:
    """What a finished suite left: the rows and the files written."""

    outputs: Outputs
    results: pd.DataFrame
    figures: dict[str, list[Figure]] = field(default_factory=dict)


def run_suite(
    suite: Suite,
    out_dir: str | Path,
    *,
    engines: Sequence[str] | None = None,
    progress: Progress | None = None,
    force: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    tolerance: float | None = None,
) -> SuiteRun:
    """Run ``suite`` on Dask and write ``results.parquet``, one ``.rrd`` per scenario and
    ``report.html``.

    Every run is a row of ``results.parquet`` and a source of its scenario's recording
    (written as the runs come, in plan order); the overlay figures of a scenario hold its
    runs at the finest dt (the coarser ones are the error-vs-dt points).

    Parameters
    ----------
    suite : Suite
        The scenarios.
    out_dir : str or Path
        Output directory; created if needed; must hold none of the outputs yet.
    engines : sequence of str, optional
        Engine variants (`engines.REGISTRY` names); default every installed one.
    progress : Progress, optional
        Receives the plan size, each step as it starts and each row once it is on disk.
        An exception it raises (e.g. KeyboardInterrupt) stops the suite; the rows
        finished so far stay in ``results.parquet``.
    force : bool
        Reuse an output directory that holds a previous run's outputs: remove them (only
        the files this suite writes, and their temporaries) before starting.
    workers : int, optional
        Worker processes of the embedded LocalCluster (default: the machine's cores).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``) to use instead; its
        workers must be able to import this project and the engines.
    tolerance : float, optional
        The report's error tolerance [x_s] (`report.write_report`; default
        `report.DEFAULT_TOLERANCE`).

    Raises
    ------
    InputError
        For an unknown or uninstalled engine (``field = "engines"``), a scenario's dt
        above an engine's bound (``field = "dt"``), a bad ``workers`` or ``tolerance``,
        or an unreachable scheduler (``field = "scheduler"``).
    OutputError
        When the output directory cannot be written or (without ``force``) already holds
        an output, or an output cannot be written during the run (a full disk: the files
        written before stay whole).

    A scenario whose exact reference fails (the solver raises) raises nothing: its runs
    are failed rows with the solver's message, and the other scenarios run.
    """
    progress = progress or _Silent()
    check_workers(workers)
    if tolerance is not None:
        check_tolerance(tolerance)
    chosen = installed_engines(engines)
    outputs = Outputs.for_suite(suite, out_dir)
    plans = [(spec, plan(spec, chosen, suite.settings)) for spec in suite.scenarios]
    for spec, jobs in plans:
        for job in jobs:
            job.validate(spec.scenario)
    with claim_output(outputs.directory):  # one run at a time in the directory
        outputs.prepare(force=force)  # after every check: bad input leaves earlier outputs
        progress.start(sum(len(jobs) for _, jobs in plans))
        scenarios: list[_ScenarioRuns] = []
        first = 0  # the plan position of a scenario's first run
        for spec, jobs in plans:
            progress.running(f"{spec.name}: exact reference")
            scenarios.append(_ScenarioRuns.solve(suite, spec, jobs, first, outputs))
            first += len(jobs)
        table = ResultsFile(outputs.results)
        figures = _run_engines(scenarios, table, progress, scheduler=scheduler, workers=workers)
        progress.running("report")
        results = table.frame()
        with writing(outputs.report, "report"):
            report.write_report(outputs.report, suite, results, figures, tolerance=tolerance)
        return SuiteRun(outputs, results, figures)


class _ScenarioRuns:
    """One scenario of a running suite: its exact solution, its planned runs, and its
    recording and figures, which take the runs in plan order as they come.

    A scenario whose exact solution failed (``sol`` None, ``error`` the solver's message)
    runs nothing: `unsolved` gives its failed rows, and it has no recording or figures.

    A run that finishes before runs planned ahead of it waits to be recorded (`add`); the
    recording is closed once the last one is in (`close`). The figures need only the
    finest-dt runs, the first to finish (the longest runs go first): they are drawn as soon
    as those are in (`draw`), while the workers still run the coarser ones.
    """

    def __init__(
        self,
        spec: SuiteScenario,
        sol: Solution | None,
        jobs: list[EngineRun],
        first: int,
        columns: dict[str, Any],
        path: Path,
        error: str = "",
    ) -> None:
        self.spec, self.sol, self.jobs, self.path = spec, sol, jobs, path
        self.error = error
        self.first = first  # the plan position (over the suite) of jobs[0]
        self.columns = columns  # the scenario's columns of every row
        self.waiting: dict[int, Trajectory] = {}
        self.recorded = 0
        # the figures' runs; the coarser ones only add points to error vs dt
        self.finest: dict[int, Trajectory] | None = {}
        self.finest_planned = sum(job.dt == spec.dts[0] for job in jobs)
        self.stack = ExitStack()
        self.recording: Recording | None = None

    @classmethod
    def solve(
        cls, suite: Suite, spec: SuiteScenario, jobs: list[EngineRun], first: int, outputs: Outputs
    ) -> _ScenarioRuns:
        """Solve ``spec`` exactly (timed: the row's ``reference_wall_time``); a solver that
        raises leaves the scenario unsolved, with its message."""
        start = time.perf_counter()
        sol: Solution | None = None
        error = ""
        try:
            end = horizon(spec, [job.dt for job in jobs])
            sol = solve(spec.scenario, end, x0=spec.x0_si, v0=spec.v0_si)
        except Exception as exc:  # the reference's failure is this scenario's, not the suite's
            error = f"exact reference failed: {type(exc).__name__}: {exc}"
        columns = _scenario_columns(suite, spec, time.perf_counter() - start)
        return cls(spec, sol, jobs, first, columns, outputs.recordings[spec.name], error)

    def unsolved(self) -> list[tuple[int, dict[str, Any]]]:
        """The failed row of every planned run of a scenario without an exact solution,
        with its plan position; the scenario is then complete (nothing is recorded)."""
        rows = [(self.first + i, {**self.columns, **self.failed(i, self.error)[1]})
                for i in range(len(self.jobs))]  # fmt: skip
        self.recorded, self.finest = len(self.jobs), None
        return rows

    def calls(self, token: str) -> list[tuple[float, Call[tuple[_ScenarioRuns, int]]]]:
        """Each planned run as a Dask call (tagged with this scenario and the run's index,
        keyed by ``token`` and its plan position) and its estimated cost (`task_cost`); none
        without an exact solution."""
        if self.sol is None:
            return []
        calls = []
        for i, job in enumerate(self.jobs):
            key = f"stickslip-suite-{token}-{self.first + i}"
            call = Call((self, i), run_task, (self.spec, self.sol, job), key)
            calls.append((task_cost(self.spec, job), call))
        return calls

    def failed(self, index: int, error: str) -> tuple[Trajectory, dict[str, Any]]:
        """The failed run and row of ``jobs[index]``, whose task raised ``error``."""
        job = self.jobs[index]
        engine = job.engine
        info = RunInfo(
            variant=job.variant,
            engine=engine.package,
            version=engine.version,
            friction=job.friction,
            profile=job.profile,
            dt=job.dt,
        )
        run = Trajectory.failed(self.spec.scenario, error, run=info)
        return run, _row(self.sol, job, run)

    @property
    def complete(self) -> bool:
        """Every planned run is recorded."""
        return self.recorded == len(self.jobs)

    @property
    def drawable(self) -> bool:
        """Every finest-dt run is in and the figures are not drawn yet."""
        return self.finest is not None and len(self.finest) == self.finest_planned

    def add(self, index: int, run: Trajectory) -> None:
        """Take the run of ``jobs[index]``; record it and every waiting run after it once
        the runs planned before it are recorded."""
        if self.finest is not None and self.jobs[index].dt == self.spec.dts[0]:
            self.finest[index] = run
        self.waiting[index] = run
        while self.recorded in self.waiting:
            job, run = self.jobs[self.recorded], self.waiting.pop(self.recorded)
            with self._writing():
                self._open().add(job, run)
            self.recorded += 1

    def draw(self) -> list[Figure]:
        """The scenario's figures, from its finest-dt runs in plan order (then let go)."""
        finest = [] if self.finest is None else [self.finest[k] for k in sorted(self.finest)]
        self.finest = None
        assert self.sol is not None  # a scenario without a solution is never drawable
        return scenario_figures(self.spec, self.sol, finest)

    def close(self) -> None:
        """Close the complete recording: it appears at its path (none without an exact
        solution)."""
        if self.sol is None:
            return
        with self._writing():
            self._open()
            self.stack.close()
        self.recording = None

    def abandon(self, exc: BaseException) -> None:
        """Drop an unfinished recording (its temporary file is removed)."""
        self.stack.__exit__(type(exc), exc, exc.__traceback__)

    def _writing(self) -> AbstractContextManager[None]:
        """Writing the recording: rerun reports its file's errors (a full disk) as a
        RuntimeError, which is then an `OutputError` naming the file."""
        return writing(self.path, "recording", errors=(OSError, RuntimeError))

    def _open(self) -> Recording:
        if self.recording is None:
            assert self.sol is not None  # a scenario without a solution records nothing
            reference = self.sol.sample(time_grid(self.spec))
            check_free_to_record(self.path)
            recording = Recording(self.path, self.spec.name, reference, self.sol.events, self.jobs)
            try:
                self.recording = self.stack.enter_context(recording)
            except BaseException:  # it failed as it opened: no exit will remove its file
                recording.tmp.unlink(missing_ok=True)
                raise
        return self.recording


def _run_engines(
    scenarios: list[_ScenarioRuns],
    table: ResultsFile,
    progress: Progress,
    *,
    scheduler: str | None,
    workers: int | None,
) -> dict[str, list[Figure]]:
    """Run every planned engine run on Dask, longest first; add each row to ``table`` and
    each run to its scenario as it finishes; return the figures of each scenario."""
    figures = {sc.spec.name: sc.draw() for sc in scenarios if sc.drawable}
    for sc in scenarios:
        if sc.sol is None:  # failed: every run a failed row, nothing recorded or drawn
            figures[sc.spec.name] = []
            for position, row in sc.unsolved():
                table.add(position, row)
                progress.finished(row)
        elif sc.complete:  # no run planned: the recording holds the reference alone
            sc.close()
    token = uuid.uuid4().hex[:12]  # keys unique on a scheduler that other suites share
    costed = [pair for sc in scenarios for pair in sc.calls(token)]
    calls = [call for _, call in sorted(costed, key=lambda pair: pair[0], reverse=True)]
    if not calls:
        return figures
    ctrl_c = _DeferredInterrupt()
    try:
        with ctrl_c.installed(), dask_client(scheduler, workers) as client:
            progress.running("engine runs")
            for (sc, i), result, error in as_finished(client, calls):
                with ctrl_c.deferred():
                    run, row = result if error is None else sc.failed(i, error)
                    row = {**sc.columns, **row}
                    table.add(sc.first + i, row)
                    progress.finished(row)
                    sc.add(i, run)
                    if sc.drawable:
                        progress.running(f"{sc.spec.name}: figures")
                        figures[sc.spec.name] = sc.draw()
                        progress.running("engine runs")
                    if sc.complete:
                        sc.close()
    except BaseException as exc:  # Ctrl-C included: no partial recording is left
        for sc in scenarios:
            sc.abandon(exc)
        raise
    return {sc.spec.name: figures[sc.spec.name] for sc in scenarios}


class _DeferredInterrupt:
    """Ctrl-C (SIGINT) that waits for the end of a result's handling.

    Python drops an exception raised in a ``__del__`` method ("Exception ignored in"). A
    SIGINT that comes during a call into native code (rerun, pyarrow, matplotlib) is raised
    at the next Python instruction once it returns, and that can be a ``__del__``: seen with
    the `rerun.RecordingStream` that a recording drops as it opens, and the suite went on
    to its end. While a result is handled (`deferred`: recording, writing, drawing) a SIGINT
    is only noted, and raised as KeyboardInterrupt when the handling ends; while the runner
    waits for results it is raised at once.
    """

    def __init__(self) -> None:
        self.deferring = False
        self.pending = False

    def _handler(self, signum: int, frame: object) -> None:
        if not self.deferring:
            raise KeyboardInterrupt
        self.pending = True

    @contextmanager
    def installed(self) -> Iterator[None]:
        """Handle SIGINT so (in the main thread only: elsewhere Python's own handling)."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        previous = signal.signal(signal.SIGINT, self._handler)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)

    @contextmanager
    def deferred(self) -> Iterator[None]:
        """Hold a SIGINT until the block ends (then raise KeyboardInterrupt)."""
        self.deferring = True
        try:
            yield
        finally:
            self.deferring = False
        if self.pending:
            raise KeyboardInterrupt


def task_cost(spec: SuiteScenario, job: EngineRun) -> float:
    """The estimated engine seconds of ``job`` on ``spec`` (`compare.cost.run_seconds`), to
    submit the longest runs first; a run of a configuration never measured counts as the
    longest (it goes first: it may well be long)."""
    from ..cost import run_seconds  # here: compare.cost plans suites with this module's plan

    try:
        return run_seconds(job, spec.t_end)
    except KeyError:
        return math.inf


def horizon(spec: SuiteScenario, dts: Sequence[float] = ()) -> float:
    """The latest time an engine run of ``spec`` at one of its steps, or of ``dts`` (a
    settings profile's own), reaches: its last step may end past t_end."""
    return max(math.ceil(spec.t_end / dt - 1e-9) * dt for dt in (*spec.dts, *dts))


def time_grid(spec: SuiteScenario) -> np.ndarray:
    """The finest engine time grid of ``spec``: 0, dt, 2 dt, ... up to t_end."""
    dt = spec.dts[0]
    return np.arange(math.ceil(spec.t_end / dt - 1e-9) + 1) * dt


def _scenario_columns(suite: Suite, spec: SuiteScenario, solve_time: float) -> dict[str, Any]:
    s = spec.scenario
    return {
        "suite": suite.name,
        "scenario": spec.name,
        "region": int(region(alpha=s.alpha, Omega=s.Omega, eta=s.eta)),
        **spec.parameters(),
        "t_end": spec.t_end,
        "reference_wall_time": solve_time,
    }


def run_task(
    spec: SuiteScenario, sol: Solution, job: EngineRun
) -> tuple[Trajectory, dict[str, Any]]:
    """One suite task (on a Dask worker): run ``job`` on ``spec`` and summarise it against
    the exact solution ``sol``; return the trajectory and the row's engine and metric
    columns."""
    run = job.simulate(spec.scenario, t_end=spec.t_end, x0=spec.x0_si, v0=spec.v0_si)
    return run, _row(sol, job, run)


def _row(sol: Solution | None, job: EngineRun, run: Trajectory) -> dict[str, Any]:
    """The row of ``run`` against ``sol`` (None: the scenario has no exact solution, and the
    run is a failed one; its metrics are NaN)."""
    row: dict[str, Any] = {
        "engine": run.run.engine,
        "variant": job.variant,
        "friction": job.friction,
        "profile": job.profile,
        "dt": job.dt,
        "steps": run.run.steps,
        "version": run.run.version,
        "wall_time": run.run.wall_time,
        "status": run.status,
        "message": run.message,
    }
    try:
        if sol is None:
            metrics = dict(summarize(run, Trajectory.failed(run.scenario, run.message), ()))
        else:
            metrics = dict(summarize(run, sol.sample(run.t), sol.events))
    except Exception as exc:  # a metric that breaks on one run must not end the suite
        metrics = {"status": "failed", "message": f"metrics: {type(exc).__name__}: {exc}"}
    status, message = metrics.pop("status"), metrics.pop("message")
    if run.ok and status != "ok":
        row.update(status=status, message=str(message))
    clash = sorted(set(metrics) & set(row))
    if clash:
        raise RuntimeError(f"metric names clash with result columns: {clash}")
    row.update(metrics)
    return row
